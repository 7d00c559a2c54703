//! The crate's error type.

use core::fmt;

/// Everything that can go wrong in `irv-sh`.
#[derive(Debug)]
#[non_exhaustive]
pub enum ShError {
    /// A band count outside `1..=max`.
    BandCount {
        /// The band count asked for.
        bands: usize,
        /// The largest supported.
        max: usize,
    },
    /// A coefficient count that is not a perfect square.
    NotSquare {
        /// The count found.
        count: usize,
    },
    /// A buffer of the wrong length.
    LengthMismatch {
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// An environment file could not be read.
    #[cfg(feature = "std")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// An environment file is malformed, truncated or of an unsupported kind.
    #[cfg(feature = "std")]
    Decode {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// An environment map holds NaN or infinite texels.
    #[cfg(feature = "std")]
    NonFinite {
        /// The file.
        path: std::path::PathBuf,
        /// How many texels are non-finite.
        count: usize,
        /// The first one: face (0 unless a cube map), column, row.
        first: (usize, usize, usize),
    },
}

impl fmt::Display for ShError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShError::BandCount { bands, max } => {
                write!(
                    f,
                    "band count {bands} is outside the supported range 1..={max}"
                )
            }
            ShError::NotSquare { count } => {
                write!(
                    f,
                    "{count} coefficients is not a whole number of bands (need a perfect square)"
                )
            }
            ShError::LengthMismatch { expected, found } => {
                write!(
                    f,
                    "buffer holds {found} elements where {expected} are needed"
                )
            }
            #[cfg(feature = "std")]
            ShError::Io { path, .. } => write!(f, "{}: cannot read the file", path.display()),
            #[cfg(feature = "std")]
            ShError::Decode { path, message } => write!(f, "{}: {message}", path.display()),
            #[cfg(feature = "std")]
            ShError::NonFinite {
                path,
                count,
                first: (face, x, y),
            } => write!(
                f,
                "{}: {count} texel(s) are NaN or infinite (first at face {face}, column {x}, row {y})",
                path.display()
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ShError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ShError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}
