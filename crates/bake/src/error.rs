//! The baker's error type, split by concern: what was being read, configured or run.
//!
//! Rule: a variant that wraps another error (`Io`, `Import`, `Settings`, `Device`)
//! hands it out through `source()` and does not repeat its message, so `{:#}` (anyhow)
//! prints each cause once; concern variants are transparent (their Display and source
//! are the inner error's).

use std::fmt;
use std::path::PathBuf;

/// Everything that can stop a bake, naming the file and the item concerned.
#[derive(Debug)]
#[non_exhaustive]
pub enum BakeError {
    /// A file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The scene could not be imported.
    Import(ImportError),
    /// A setting is out of range or the config file is malformed.
    Settings(SettingsError),
    /// The Vulkan backend failed.
    Device(DeviceError),
    /// A position, transform, emission, light value or traced result is NaN or infinite.
    NonFinite {
        /// Where.
        item: String,
    },
    /// The bake was cancelled (Ctrl-C) before it finished; nothing was written.
    Cancelled,
}

/// What is wrong with a glTF scene.
#[derive(Debug)]
#[non_exhaustive]
pub enum ImportError {
    /// The glTF JSON or GLB container is malformed (as the `gltf` crate reports it).
    Gltf {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: gltf::Error,
    },
    /// A buffer is missing or shorter than the glTF says.
    Buffer {
        /// Buffer index.
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// An accessor points outside its buffer view, or uses a feature irv does not read.
    Accessor {
        /// Mesh name (or `#index`) and primitive.
        item: String,
        /// What is wrong.
        what: String,
    },
    /// A vertex index is out of range.
    IndexOutOfRange {
        /// Mesh and primitive.
        item: String,
        /// The index.
        index: u32,
        /// Vertex count.
        vertices: usize,
    },
    /// An image could not be decoded.
    Image {
        /// Image index (and URI when there is one), or the file.
        item: String,
        /// The decoder's message.
        message: String,
    },
    /// The scene has nothing to bake.
    EmptyScene {
        /// The file.
        path: PathBuf,
    },
}

/// What is wrong with the bake settings.
#[derive(Debug)]
#[non_exhaustive]
pub enum SettingsError {
    /// A value is out of range or inconsistent with another.
    Invalid {
        /// Which, and why.
        what: String,
    },
    /// The config file is not TOML of the settings' shape: syntax, an unknown key, a
    /// wrong type.
    Parse {
        /// The file, when read from one.
        path: Option<PathBuf>,
        /// The parser's error.
        source: toml::de::Error,
    },
    /// A config file's values failed a check.
    InFile {
        /// The file.
        path: PathBuf,
        /// The check that failed.
        source: Box<SettingsError>,
    },
}

/// What went wrong on the Vulkan device.
#[derive(Debug)]
#[non_exhaustive]
pub enum DeviceError {
    /// A Vulkan call failed.
    Vulkan {
        /// What was being done.
        stage: &'static str,
        /// The driver's result or the loader's message.
        message: String,
    },
    /// The device was lost (a reset, a driver crash) or a dispatch timed out.
    Lost {
        /// What was being done.
        stage: &'static str,
    },
}

impl BakeError {
    /// A setting out of range: [`SettingsError::Invalid`].
    pub fn settings(what: impl Into<String>) -> Self {
        BakeError::Settings(SettingsError::Invalid { what: what.into() })
    }

    /// Whether this is a lost device ([`DeviceError::Lost`]), which a fallback retries.
    pub fn is_device_lost(&self) -> bool {
        matches!(self, BakeError::Device(DeviceError::Lost { .. }))
    }
}

impl From<ImportError> for BakeError {
    fn from(e: ImportError) -> Self {
        BakeError::Import(e)
    }
}

impl From<SettingsError> for BakeError {
    fn from(e: SettingsError) -> Self {
        BakeError::Settings(e)
    }
}

impl From<DeviceError> for BakeError {
    fn from(e: DeviceError) -> Self {
        BakeError::Device(e)
    }
}

impl fmt::Display for BakeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BakeError::Io { path, .. } => write!(f, "cannot read {}", path.display()),
            BakeError::Import(e) => e.fmt(f),
            BakeError::Settings(e) => e.fmt(f),
            BakeError::Device(e) => e.fmt(f),
            BakeError::NonFinite { item } => write!(f, "{item} is NaN or infinite"),
            BakeError::Cancelled => write!(f, "the bake was cancelled"),
        }
    }
}

impl fmt::Display for ImportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ImportError::Gltf { path, .. } => {
                write!(f, "{}: not a valid glTF file", path.display())
            }
            ImportError::Buffer { index, what } => write!(f, "glTF buffer {index}: {what}"),
            ImportError::Accessor { item, what } => write!(f, "{item}: {what}"),
            ImportError::IndexOutOfRange {
                item,
                index,
                vertices,
            } => write!(
                f,
                "{item}: vertex index {index} is out of range ({vertices} vertices)"
            ),
            ImportError::Image { item, message } => write!(f, "image {item}: {message}"),
            ImportError::EmptyScene { path } => write!(
                f,
                "{}: the scene has no triangles to bake (no meshes in the default scene)",
                path.display()
            ),
        }
    }
}

impl fmt::Display for SettingsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SettingsError::Invalid { what } => write!(f, "bake settings: {what}"),
            SettingsError::Parse { path: Some(p), .. } => {
                write!(f, "{}: not a bake config", p.display())
            }
            SettingsError::Parse { path: None, .. } => write!(f, "not a bake config"),
            SettingsError::InFile { path, .. } => write!(f, "{}", path.display()),
        }
    }
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceError::Vulkan { stage, message } => write!(f, "Vulkan: {stage}: {message}"),
            DeviceError::Lost { stage } => write!(f, "Vulkan device lost: {stage}"),
        }
    }
}

impl std::error::Error for BakeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            BakeError::Io { source, .. } => Some(source),
            BakeError::Import(e) => e.source(),
            BakeError::Settings(e) => e.source(),
            BakeError::Device(e) => e.source(),
            BakeError::NonFinite { .. } | BakeError::Cancelled => None,
        }
    }
}

impl std::error::Error for ImportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ImportError::Gltf { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl std::error::Error for SettingsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SettingsError::Parse { source, .. } => Some(source),
            SettingsError::InFile { source, .. } => Some(source.as_ref()),
            SettingsError::Invalid { .. } => None,
        }
    }
}

impl std::error::Error for DeviceError {}
