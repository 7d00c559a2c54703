//! The baker's error type.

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
    /// The glTF JSON or GLB container is malformed (as the `gltf` crate reports it).
    Gltf {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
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
    /// A position, transform, emission or light value is NaN or infinite.
    NonFinite {
        /// Where.
        item: String,
    },
    /// An image could not be decoded.
    Image {
        /// Image index (and URI when there is one).
        item: String,
        /// The decoder's message.
        message: String,
    },
    /// A bake setting is out of range.
    Settings {
        /// Which, and why.
        what: String,
    },
    /// The scene has nothing to bake.
    EmptyScene {
        /// The file.
        path: PathBuf,
    },
    /// The bake was cancelled (Ctrl-C) before it finished; nothing was written.
    Cancelled,
    /// A Vulkan call failed.
    Vulkan {
        /// What was being done.
        stage: &'static str,
        /// The driver's result or the loader's message.
        message: String,
    },
    /// The device was lost (a reset, a driver crash) or a dispatch timed out.
    DeviceLost {
        /// What was being done.
        stage: &'static str,
    },
}

impl fmt::Display for BakeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BakeError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            BakeError::Gltf { path, message } => {
                write!(f, "{}: not a valid glTF file: {message}", path.display())
            }
            BakeError::Buffer { index, what } => write!(f, "glTF buffer {index}: {what}"),
            BakeError::Accessor { item, what } => write!(f, "{item}: {what}"),
            BakeError::IndexOutOfRange {
                item,
                index,
                vertices,
            } => write!(
                f,
                "{item}: vertex index {index} is out of range ({vertices} vertices)"
            ),
            BakeError::NonFinite { item } => write!(f, "{item} is NaN or infinite"),
            BakeError::Image { item, message } => write!(f, "image {item}: {message}"),
            BakeError::Settings { what } => write!(f, "bake settings: {what}"),
            BakeError::EmptyScene { path } => write!(
                f,
                "{}: the scene has no triangles to bake (no meshes in the default scene)",
                path.display()
            ),
            BakeError::Cancelled => write!(f, "the bake was cancelled"),
            BakeError::Vulkan { stage, message } => write!(f, "Vulkan: {stage}: {message}"),
            BakeError::DeviceLost { stage } => write!(f, "Vulkan device lost: {stage}"),
        }
    }
}

/// No `source()`: `Io`'s message already ends with the operating system's error, and
/// one reported twice (`{:#}` prints the chain) reads as two failures.
impl std::error::Error for BakeError {}
