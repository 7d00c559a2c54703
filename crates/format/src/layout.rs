//! On-disk layout: constants and the fixed-size records (all little-endian, `repr(C)`,
//! read in place). `docs/FORMAT.md` is the normative description.

use bytemuck::{Pod, Zeroable};

/// The first eight bytes of every file: non-ASCII first byte, then "IRV", then CR LF,
/// Ctrl-Z, LF, so text-mode transfers and truncated downloads are caught (as PNG does).
pub const MAGIC: [u8; 8] = [0x89, b'I', b'R', b'V', b'\r', b'\n', 0x1A, b'\n'];
/// Major version this crate writes and the newest it reads.
pub const VERSION_MAJOR: u16 = 1;
/// Minor version this crate writes (readers of the same major accept any minor).
pub const VERSION_MINOR: u16 = 1;
/// Size of the fixed header.
pub const HEADER_SIZE: usize = 64;
/// Size of one section-table entry.
pub const SECTION_ENTRY_SIZE: usize = 32;
/// Most sections a file may list (bounds the table a reader walks).
pub const MAX_SECTIONS: u32 = 64;
/// Alignment the writer uses for every section.
pub const SECTION_ALIGN: u32 = 16;
/// Largest band count stored (L15).
pub const MAX_BANDS: u8 = 16;
/// Deepest octree level.
pub const MAX_LEVEL: u8 = 20;
/// Marks a leaf in [`Node::first_child`].
pub const NO_CHILD: u32 = u32::MAX;

/// Section kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u32)]
#[non_exhaustive]
pub enum SectionKind {
    /// [`VolumeRecord`]: bounds, grid, levels, bands, encoding, counts.
    Volume = 1,
    /// Nodes then links.
    Octree = 2,
    /// Sample positions then coefficients.
    Samples = 3,
    /// Sparse gradients (optional).
    Gradients = 4,
    /// One flag byte per sample.
    Validity = 5,
    /// UTF-8 JSON.
    Metadata = 6,
    /// Samples along an animation path (optional).
    PathSamples = 7,
    /// Which corners each part of a leaf sees (optional, minor version 1).
    Visibility = 8,
}

impl SectionKind {
    /// Every kind this version knows, in the order the writer emits them.
    pub const ALL: [SectionKind; 8] = [
        SectionKind::Volume,
        SectionKind::Octree,
        SectionKind::Samples,
        SectionKind::Gradients,
        SectionKind::Validity,
        SectionKind::Metadata,
        SectionKind::PathSamples,
        SectionKind::Visibility,
    ];

    /// The kind with this number, if this version knows it.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == v)
    }

    /// Lower-case name, as `irv info` prints it.
    pub fn name(self) -> &'static str {
        match self {
            SectionKind::Volume => "volume",
            SectionKind::Octree => "octree",
            SectionKind::Samples => "samples",
            SectionKind::Gradients => "gradients",
            SectionKind::Validity => "validity",
            SectionKind::Metadata => "metadata",
            SectionKind::PathSamples => "path samples",
            SectionKind::Visibility => "visibility",
        }
    }

    /// Whether a file must have this section.
    pub fn required(self) -> bool {
        !matches!(
            self,
            SectionKind::Gradients | SectionKind::PathSamples | SectionKind::Visibility
        )
    }
}

/// One entry of the section table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct SectionEntry {
    /// [`SectionKind`] number; unknown kinds are skipped.
    pub kind: u32,
    /// Power of two >= 16; `offset` is a multiple of it.
    pub alignment: u32,
    /// Byte offset of the payload from the start of the file.
    pub offset: u64,
    /// Payload length in bytes.
    pub length: u64,
    /// CRC-32C of the payload.
    pub crc32c: u32,
    /// Zero.
    pub reserved: u32,
}

/// The volume section (64 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct VolumeRecord {
    /// World-space minimum corner (metres, glTF frame).
    pub bounds_min: [f32; 3],
    /// World-space maximum corner.
    pub bounds_max: [f32; 3],
    /// Root cells per axis; the root cell size is `(max - min) / root_dims`.
    pub root_dims: [u32; 3],
    /// Number of samples.
    pub sample_count: u32,
    /// Shallowest leaf level.
    pub min_level: u8,
    /// Deepest level (<= [`MAX_LEVEL`]).
    pub max_level: u8,
    /// SH bands per sample (1..=[`MAX_BANDS`]; 3 = L2).
    pub bands: u8,
    /// [`crate::Encoding`] number.
    pub encoding: u8,
    /// Number of octree nodes (roots included).
    pub node_count: u32,
    /// Number of face/edge links.
    pub link_count: u32,
    /// Zero.
    pub reserved: [u32; 3],
}

/// An octree node (48 bytes). Children are 8 consecutive nodes in octant order
/// (bit 0: +x half, bit 1: +y, bit 2: +z), always after their parent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct Node {
    /// Index of the first of 8 children, or [`NO_CHILD`] for a leaf.
    pub first_child: u32,
    /// Sample index at each corner, in octant order.
    pub corners: [u32; 8],
    /// First entry of this node's links.
    pub first_link: u32,
    /// Number of links: samples of finer neighbours on this cell's faces and edges.
    pub link_count: u16,
    /// Depth: 0 for root cells.
    pub level: u8,
    /// Bit 0: the cell contains geometry. Other bits reserved (ignored).
    pub flags: u8,
    /// Bit `k` set: corner `k` is a level junction, a point where leaves of different
    /// levels meet (or where it hangs on a coarser leaf's face or edge). Tricubic
    /// interpolation blends to the linear scheme there so that it stays continuous.
    /// Derived from the tree by [`crate::link_octree`].
    pub junctions: u8,
    /// A leaf's entry in the visibility section plus one, as a 24-bit little-endian
    /// number; 0: none (every part of the leaf sees every corner). Minor version 1; the
    /// writer fills it from [`crate::VolumeData::visibility`].
    pub visibility: [u8; 3],
}

impl Node {
    /// The leaf's entry in the visibility section, if it has one.
    #[inline]
    pub fn visibility_entry(&self) -> Option<u32> {
        let [a, b, c] = self.visibility;
        let v = a as u32 | (b as u32) << 8 | (c as u32) << 16;
        v.checked_sub(1)
    }
}

/// Points along each axis of a leaf's visibility lattice are `side + 1`; the largest
/// `side` a file may use.
pub const MAX_VISIBILITY_SIDE: u32 = 8;

/// Header of the visibility section (16 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct VisibilityRecord {
    /// Lattice intervals per axis, 1..=[`MAX_VISIBILITY_SIDE`]: each entry holds
    /// `(side + 1)³` points, x fastest.
    pub side: u32,
    /// Entries that follow.
    pub entry_count: u32,
    /// Bytes of the pool after the entries.
    pub pool_bytes: u32,
    /// Zero.
    pub reserved: u32,
}

/// One leaf's lattice (8 bytes): `palette_len` bytes at `offset` in the pool, then an
/// index of `index_bits` bits (0, 1, 2, 4 or 8) per lattice point, packed from the
/// lowest bit of each byte. A point's byte (the palette entry) has bit `k` set when the
/// point sees corner `k` of the leaf.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct VisibilityEntry {
    /// Start of the palette in the pool.
    pub offset: u32,
    /// Palette entries, 1..=256 (at most `2^index_bits`).
    pub palette_len: u16,
    /// Bits per lattice point's index.
    pub index_bits: u8,
    /// Zero.
    pub reserved: u8,
}

/// A face/edge link (16 bytes): a sample lying on the boundary of a coarser leaf, where
/// a finer neighbour put it. Interpolating with it keeps lighting continuous across levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct Link {
    /// The sample.
    pub sample: u32,
    /// Its exact position in the cell in units of 2⁻²⁰ of the cell's size
    /// (0 = min face, [`LINK_ONE`] = max face): on the boundary, never a corner.
    pub local: [u32; 3],
}

/// Bits of fixed point in [`Link::local`]: levels are at most [`MAX_LEVEL`] deep, so
/// every point of the finest grid is exact.
pub const LINK_BITS: u32 = 20;
/// [`Link::local`] of the cell's max face.
pub const LINK_ONE: u32 = 1 << LINK_BITS;

impl Link {
    /// How many levels finer than the cell the link's grid is: the smallest `d >= 1` with
    /// every coordinate a multiple of `2^(20 - d)` (its tent function spans `2^-d` of the
    /// cell on each side). 0 for a corner; meaningful when coordinates are `<= LINK_ONE`.
    #[inline]
    pub fn depth(&self) -> u32 {
        let tz = self
            .local
            .iter()
            .map(|&c| c.trailing_zeros().min(LINK_BITS))
            .min();
        LINK_BITS - tz.unwrap_or(LINK_BITS)
    }
}

/// Header of the gradients section (16 bytes), followed by the presence bitmap, its rank
/// table and the packed gradients.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct GradientsRecord {
    /// Samples that carry gradients.
    pub present_count: u32,
    /// Zero.
    pub reserved: [u32; 3],
}

/// Header of the path-samples section (16 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct PathRecord {
    /// Number of samples along the path.
    pub count: u32,
    /// SH bands per path sample.
    pub bands: u32,
    /// 1 when gradients follow the coefficients.
    pub has_gradients: u32,
    /// Zero.
    pub reserved: u32,
}

/// Validity flags, one byte per sample.
pub mod validity {
    /// The sample saw the scene from open space and may be used.
    pub const VALID: u8 = 1;
    /// The sample was moved out of geometry before baking.
    pub const RELOCATED: u8 = 2;
    /// The sample's value was filled in from valid neighbours.
    pub const DILATED: u8 = 4;
    /// The sample's position is inside solid geometry.
    pub const INSIDE_GEOMETRY: u8 = 8;
    /// The sample received no light and is cut off, by surfaces, from every sample that
    /// did (under a floor slab, outside a closed building): blended, like a dilated one,
    /// only where no other sample carries weight.
    pub const UNREACHABLE: u8 = 16;
}

const _: () = {
    assert!(core::mem::size_of::<SectionEntry>() == SECTION_ENTRY_SIZE);
    assert!(core::mem::size_of::<VolumeRecord>() == 64);
    assert!(core::mem::size_of::<Node>() == 48);
    assert!(core::mem::size_of::<Link>() == 16);
    assert!(core::mem::size_of::<GradientsRecord>() == 16);
    assert!(core::mem::size_of::<PathRecord>() == 16);
    assert!(core::mem::size_of::<VisibilityRecord>() == 16);
    assert!(core::mem::size_of::<VisibilityEntry>() == 8);
};
