//! The runtime crate's error type.

use alloc::string::String;
use core::fmt;

/// Errors of the runtime crate.
#[derive(Debug)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The file is not a valid volume.
    Format(irv_format::FormatError),
    /// The slices given to [`Volume::sample_batch`](crate::Volume::sample_batch) differ in length.
    BatchLength {
        /// Length of the x coordinates.
        x: usize,
        /// Of the y coordinates.
        y: usize,
        /// Of the z coordinates.
        z: usize,
        /// Of the output.
        out: usize,
    },
    /// [`PrtObject::shade`](crate::PrtObject::shade) was asked for a mesh the file does not have.
    MeshIndex {
        /// The mesh asked for.
        mesh: usize,
        /// Meshes in the file.
        count: usize,
    },
    /// The output slice does not hold one value per vertex.
    OutputLength {
        /// The mesh's vertices.
        expected: usize,
        /// The slice's length.
        found: usize,
    },
    /// The `ShRotator` given to [`PrtLighting::new`](crate::PrtLighting::new) holds fewer bands than the lighting.
    RotatorBands {
        /// Its bands.
        rotator: usize,
        /// The lighting's.
        needed: usize,
    },
    /// An object's rotation or translation is NaN or infinite.
    NonFiniteTransform,
    /// A tile handed to a [`VolumeSet`](crate::VolumeSet) is not the one its index
    /// names (another length, CRC or bounds), or not one of its tiles.
    Tile {
        /// The tile's number in the index.
        tile: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// A mode name that is none of [`Mode::ALL`](crate::Mode::ALL)'s ([`Mode::from_str`]).
    ///
    /// [`Mode::from_str`]: core::str::FromStr::from_str
    UnknownMode {
        /// The name given.
        name: String,
        /// The names there are ([`Mode::NAMES`](crate::Mode::NAMES)).
        known: &'static [&'static str],
    },
}

impl fmt::Display for RuntimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RuntimeError::Format(e) => write!(f, "invalid volume file: {e}"),
            RuntimeError::BatchLength { x, y, z, out } => write!(
                f,
                "batch slices differ in length: {x} x, {y} y, {z} z and {out} outputs"
            ),
            RuntimeError::MeshIndex { mesh, count } => {
                write!(f, "mesh {mesh} asked for; the transfer file has {count}")
            }
            RuntimeError::OutputLength { expected, found } => write!(
                f,
                "the output holds {found} values for a mesh of {expected} vertices"
            ),
            RuntimeError::RotatorBands { rotator, needed } => write!(
                f,
                "the SH rotator holds {rotator} bands; the lighting needs {needed}"
            ),
            RuntimeError::NonFiniteTransform => {
                write!(f, "the object's rotation or translation is NaN or infinite")
            }
            RuntimeError::Tile { tile, what } => write!(f, "tile {tile}: {what}"),
            RuntimeError::UnknownMode { name, known } => {
                write!(f, "unknown interpolation mode `{name}` (known:")?;
                for (k, m) in known.iter().enumerate() {
                    write!(f, "{}{m}", if k == 0 { " " } else { ", " })?;
                }
                write!(f, ")")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for RuntimeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RuntimeError::Format(e) => Some(e),
            _ => None,
        }
    }
}
