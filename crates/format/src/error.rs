//! The crate's error type, with a stable numeric code per kind.

use core::fmt;

/// Everything that can be wrong with a volume file or a volume to write.
///
/// [`code`](Self::code) is stable across versions (tools and bug reports quote it); new
/// kinds get new codes.
#[derive(Debug)]
#[non_exhaustive]
pub enum FormatError {
    /// The input is shorter than the header, or than a length it declares. Code 1.
    Truncated {
        /// Bytes needed.
        needed: u64,
        /// Bytes present.
        found: u64,
    },
    /// The first eight bytes are not the irv magic. Code 2.
    BadMagic,
    /// The file's major version is newer than this reader. Code 3.
    NewerMajorVersion {
        /// The file's major version.
        found: u16,
        /// The newest this reader reads.
        supported: u16,
    },
    /// The header's total length disagrees with the input length. Code 4.
    LengthMismatch {
        /// Declared.
        declared: u64,
        /// Actual.
        actual: u64,
    },
    /// The header and section table fail their CRC. Code 5.
    HeaderCrc,
    /// A section lies outside the file, overlaps another or is out of order. Code 6.
    SectionBounds {
        /// Index in the section table.
        index: u32,
    },
    /// A section's alignment is not a power of two >= 16, or its offset is not a multiple
    /// of it; or the input itself is not 16-byte aligned (use `AlignedBytes`). Code 7.
    Misaligned {
        /// Index in the section table (`u32::MAX` for the input buffer).
        index: u32,
    },
    /// A section's payload fails its CRC. Code 8.
    SectionCrc {
        /// Section kind.
        kind: u32,
    },
    /// A required section is missing. Code 9.
    MissingSection {
        /// Section kind.
        kind: u32,
    },
    /// A section kind appears twice. Code 10.
    DuplicateSection {
        /// Section kind.
        kind: u32,
    },
    /// A section's length does not match what its counts require. Code 11.
    SectionSize {
        /// Section kind.
        kind: u32,
        /// Bytes required.
        expected: u64,
        /// Bytes present.
        found: u64,
    },
    /// Counts whose product overflows, or exceed the format's limits. Code 12.
    CountOverflow {
        /// Which count.
        what: &'static str,
    },
    /// A field of the volume description is invalid. Code 13.
    InvalidField {
        /// Which field, and why.
        what: &'static str,
    },
    /// A stored number is NaN or infinite. Code 14.
    NonFinite {
        /// Where.
        what: &'static str,
        /// Element index.
        index: u64,
    },
    /// An index points past the end of what it indexes. Code 15.
    IndexOutOfRange {
        /// Which index.
        what: &'static str,
        /// Its value.
        index: u64,
        /// The number of elements.
        limit: u64,
    },
    /// The octree is not a tree: a child before its parent, a node with two parents,
    /// or a node no root reaches. Code 16.
    OctreeStructure {
        /// The offending node.
        node: u32,
    },
    /// A node's level is not its depth, or exceeds the declared maximum. Code 17.
    OctreeDepth {
        /// The offending node.
        node: u32,
        /// Its level.
        level: u8,
    },
    /// The metadata is not valid UTF-8 JSON of the expected shape. Code 18.
    Metadata,
    /// The gradient presence bitmap disagrees with its counts. Code 19.
    Gradients,
    /// Path samples are malformed (times not strictly increasing, ...). Code 20.
    PathSamples {
        /// What is wrong.
        what: &'static str,
    },
    /// A face/edge link is malformed (off the cell's boundary, on a corner, deeper than
    /// the maximum level, out of depth order, on an inner node), or, when deriving links,
    /// two leaves disagree on the sample at one position. Code 22.
    OctreeLinks {
        /// The node.
        node: u32,
        /// What is wrong.
        what: &'static str,
    },
    /// The file is the other kind of irv file (a transfer file handed to the volume
    /// reader, or the reverse). Code 23.
    WrongFileType {
        /// What the file is.
        found: &'static str,
    },
    /// A transfer file's meshes, indices or transfer vectors are malformed. Code 24.
    Transfer {
        /// The mesh (or `u32::MAX` for the file as a whole).
        mesh: u32,
        /// What is wrong.
        what: &'static str,
    },
    /// The visibility section, or a node's reference to it, is invalid. Code 25.
    Visibility {
        /// The entry (or `u32::MAX` for the section as a whole).
        entry: u32,
        /// What is wrong.
        what: &'static str,
    },
    /// A tile index (`.irvset`) breaks a rule of its specification. Code 26.
    TileSet {
        /// The tile (or `u32::MAX` for the index as a whole).
        tile: u32,
        /// What is wrong.
        what: &'static str,
    },
    /// A texture to export (KTX2, [`crate::ktx2`]) is not one the writer can encode.
    /// Code 27.
    Texture {
        /// What is wrong.
        what: &'static str,
    },
    /// A file could not be read or written. Code 21.
    #[cfg(feature = "std")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl FormatError {
    /// The stable numeric code of this kind of error.
    pub fn code(&self) -> u16 {
        match self {
            FormatError::Truncated { .. } => 1,
            FormatError::BadMagic => 2,
            FormatError::NewerMajorVersion { .. } => 3,
            FormatError::LengthMismatch { .. } => 4,
            FormatError::HeaderCrc => 5,
            FormatError::SectionBounds { .. } => 6,
            FormatError::Misaligned { .. } => 7,
            FormatError::SectionCrc { .. } => 8,
            FormatError::MissingSection { .. } => 9,
            FormatError::DuplicateSection { .. } => 10,
            FormatError::SectionSize { .. } => 11,
            FormatError::CountOverflow { .. } => 12,
            FormatError::InvalidField { .. } => 13,
            FormatError::NonFinite { .. } => 14,
            FormatError::IndexOutOfRange { .. } => 15,
            FormatError::OctreeStructure { .. } => 16,
            FormatError::OctreeDepth { .. } => 17,
            FormatError::Metadata => 18,
            FormatError::Gradients => 19,
            FormatError::PathSamples { .. } => 20,
            FormatError::OctreeLinks { .. } => 22,
            FormatError::WrongFileType { .. } => 23,
            FormatError::Transfer { .. } => 24,
            FormatError::Visibility { .. } => 25,
            FormatError::TileSet { .. } => 26,
            FormatError::Texture { .. } => 27,
            #[cfg(feature = "std")]
            FormatError::Io { .. } => 21,
        }
    }
}

fn kind_name(kind: u32) -> &'static str {
    // The two file types number their kinds apart, so a number names one section.
    crate::layout::SectionKind::from_u32(kind)
        .map(|k| k.name())
        .or_else(|| crate::transfer::TransferSectionKind::from_u32(kind).map(|k| k.name()))
        .unwrap_or("unknown")
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "E{:03}: ", self.code())?;
        match self {
            FormatError::Truncated { needed, found } => {
                write!(f, "truncated: {needed} bytes needed, {found} present")
            }
            FormatError::BadMagic => write!(f, "not an irv file (bad magic)"),
            FormatError::NewerMajorVersion { found, supported } => write!(
                f,
                "the file is format version {found}.x; this reader supports up to {supported}.x \
                 (a newer irv wrote it: update irv)"
            ),
            FormatError::LengthMismatch { declared, actual } => {
                write!(
                    f,
                    "the header declares {declared} bytes but the input has {actual}"
                )
            }
            FormatError::HeaderCrc => {
                write!(f, "the header or section table is corrupt (CRC mismatch)")
            }
            FormatError::SectionBounds { index } => {
                write!(
                    f,
                    "section {index} lies outside the file, overlaps another or is out of order"
                )
            }
            FormatError::Misaligned { index: u32::MAX } => {
                write!(
                    f,
                    "the input buffer is not 16-byte aligned (copy it into AlignedBytes)"
                )
            }
            FormatError::Misaligned { index } => write!(f, "section {index} is misaligned"),
            FormatError::SectionCrc { kind } => {
                write!(
                    f,
                    "the {} section is corrupt (CRC mismatch)",
                    kind_name(*kind)
                )
            }
            FormatError::MissingSection { kind } => {
                write!(f, "the required {} section is missing", kind_name(*kind))
            }
            FormatError::DuplicateSection { kind } => {
                write!(f, "the {} section appears more than once", kind_name(*kind))
            }
            FormatError::SectionSize {
                kind,
                expected,
                found,
            } => write!(
                f,
                "the {} section holds {found} bytes where its counts require {expected}",
                kind_name(*kind)
            ),
            FormatError::CountOverflow { what } => write!(f, "{what} is too large"),
            FormatError::InvalidField { what } => write!(f, "invalid volume description: {what}"),
            FormatError::NonFinite { what, index } => {
                write!(f, "{what} {index} is NaN or infinite")
            }
            FormatError::IndexOutOfRange { what, index, limit } => {
                write!(f, "{what} {index} is out of range (there are {limit})")
            }
            FormatError::OctreeStructure { node } => {
                write!(
                    f,
                    "octree node {node}: not a tree (child before parent, two parents, or unreachable)"
                )
            }
            FormatError::OctreeDepth { node, level } => {
                write!(
                    f,
                    "octree node {node}: level {level} is not its depth or exceeds the maximum"
                )
            }
            FormatError::Metadata => {
                write!(f, "the metadata is not valid JSON of the expected shape")
            }
            FormatError::Gradients => {
                write!(f, "the gradient presence bitmap disagrees with its counts")
            }
            FormatError::PathSamples { what } => write!(f, "path samples: {what}"),
            FormatError::OctreeLinks { node, what } => {
                write!(f, "octree node {node}: face/edge links: {what}")
            }
            FormatError::WrongFileType { found } => {
                write!(f, "this is {found}, not the kind of file expected here")
            }
            FormatError::Transfer {
                mesh: u32::MAX,
                what,
            } => write!(f, "transfer file: {what}"),
            FormatError::Transfer { mesh, what } => {
                write!(f, "transfer file, mesh {mesh}: {what}")
            }
            FormatError::Visibility {
                entry: u32::MAX,
                what,
            } => write!(f, "visibility: {what}"),
            FormatError::Visibility { entry, what } => {
                write!(f, "visibility entry {entry}: {what}")
            }
            FormatError::TileSet {
                tile: u32::MAX,
                what,
            } => write!(f, "tile index: {what}"),
            FormatError::TileSet { tile, what } => write!(f, "tile index, tile {tile}: {what}"),
            FormatError::Texture { what } => write!(f, "texture: {what}"),
            #[cfg(feature = "std")]
            FormatError::Io { path, .. } => write!(f, "{}: input/output error", path.display()),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for FormatError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            FormatError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}
