//! The validating zero-copy reader.

use alloc::vec;
use alloc::vec::Vec;

use crate::FormatError;
use crate::encoding::{Coefficients, Encoding, RawCoefficients, decode_sample};
use crate::layout::*;
use crate::volume::{Gradients, Metadata, PathSamples, VolumeData};

/// A validated volume borrowing the file's bytes: nodes, links, positions and
/// coefficients are read in place.
#[derive(Clone, Debug)]
pub struct Volume<'a> {
    version: (u16, u16),
    sections: &'a [SectionEntry],
    record: &'a VolumeRecord,
    nodes: &'a [Node],
    links: &'a [Link],
    positions: &'a [[f32; 3]],
    coeffs: RawCoefficients<'a>,
    gradients: Option<GradientsView<'a>>,
    validity: &'a [u8],
    metadata: Metadata,
    path: Option<PathView<'a>>,
    visibility: Option<VisibilityView<'a>>,
}

/// The visibility section, in place (see [`crate::Visibility`] for what it means and
/// [`VisibilityEntry`] for the packing).
#[derive(Clone, Copy, Debug)]
pub struct VisibilityView<'a> {
    /// Lattice intervals per axis.
    pub side: u32,
    /// One per leaf that has a lattice, in node order.
    pub entries: &'a [VisibilityEntry],
    /// Palettes and packed indices.
    pub pool: &'a [u8],
}

/// One entry's lattice: its palette and packed indices, found once for several points.
#[derive(Clone, Copy, Debug)]
pub struct LatticeView<'a> {
    palette: &'a [u8],
    indices: &'a [u8],
    bits: u32,
}

impl LatticeView<'_> {
    /// The byte every lattice point has, where the lattice has one palette entry (no
    /// indices).
    #[inline]
    pub fn uniform(&self) -> Option<u8> {
        if self.bits == 0 {
            Some(self.palette.first().copied().unwrap_or(0xff))
        } else {
            None
        }
    }

    /// The byte at lattice point `point` (bit `k`: the point sees corner `k`);
    /// out-of-range points read as "every corner visible".
    #[inline]
    pub fn byte(&self, point: usize) -> u8 {
        let index = if self.bits == 0 {
            0
        } else {
            let bit = point * self.bits as usize;
            let word = self.indices.get(bit / 8).copied().unwrap_or(0);
            (word >> (bit % 8)) as usize & ((1 << self.bits) - 1)
        };
        self.palette.get(index).copied().unwrap_or(0xff)
    }

    /// The bytes at lattice points `point` and `point + 1` (as [`Self::byte`]), from
    /// one read of their indices: a power-of-two index width never straddles a byte, so
    /// two neighbours' indices lie within 16 bits.
    #[inline]
    pub fn pair(&self, point: usize) -> [u8; 2] {
        if self.bits == 0 {
            let b = self.palette.first().copied().unwrap_or(0xff);
            return [b, b];
        }
        let bit = point * self.bits as usize;
        let at = bit / 8;
        let lo = self.indices.get(at).copied().unwrap_or(0) as u32;
        let hi = self.indices.get(at + 1).copied().unwrap_or(0) as u32;
        let window = (lo | hi << 8) >> (bit % 8);
        let mask = (1u32 << self.bits) - 1;
        let entry = |index: u32| self.palette.get(index as usize).copied().unwrap_or(0xff);
        [entry(window & mask), entry(window >> self.bits & mask)]
    }
}

impl<'a> VisibilityView<'a> {
    /// Entry `entry`'s lattice, if there is such an entry.
    #[inline]
    pub fn lattice(&self, entry: u32) -> Option<LatticeView<'a>> {
        let e = self.entries.get(entry as usize)?;
        let at = e.offset as usize;
        let len = e.palette_len as usize;
        let palette = self.pool.get(at..at + len)?;
        let indices = self.pool.get(at + len..).unwrap_or(&[]);
        Some(LatticeView {
            palette,
            indices,
            bits: e.index_bits as u32,
        })
    }
}

impl VisibilityView<'_> {
    /// Lattice points per entry, `(side + 1)³`.
    #[inline]
    pub fn points(&self) -> usize {
        let n = self.side as usize + 1;
        n * n * n
    }

    /// Entry `entry`'s byte at lattice point `point` (bit `k`: the point sees corner
    /// `k`). Out-of-range arguments read as "every corner visible".
    #[inline]
    pub fn byte(&self, entry: u32, point: usize) -> u8 {
        self.lattice(entry).map_or(0xff, |l| l.byte(point))
    }
}

#[derive(Clone, Copy, Debug)]
struct GradientsView<'a> {
    bitmap: &'a [u32],
    rank: &'a [u32],
    values: &'a [f32],
}

/// The path-samples section, in place (see [`crate::PathSamples`] for the layout).
#[derive(Clone, Copy, Debug)]
pub struct PathView<'a> {
    /// SH bands per sample.
    pub bands: u32,
    /// Sample times (seconds), strictly increasing.
    pub times: &'a [f32],
    /// Position at each time.
    pub positions: &'a [[f32; 3]],
    /// `bands² · 3` coefficients per sample.
    pub coefficients: &'a [f32],
    /// `bands² · 9` gradient floats per sample, when baked.
    pub gradients: Option<&'a [f32]>,
}

/// A 16-byte-aligned copy of a byte buffer, for input whose address is not aligned
/// (the zero-copy reader needs 16).
#[derive(Clone, Debug)]
pub struct AlignedBytes {
    words: Vec<u128>,
    len: usize,
}

impl AlignedBytes {
    /// Copies `bytes` into aligned storage.
    pub fn copy_from(bytes: &[u8]) -> Self {
        let mut words = vec![0u128; bytes.len().div_ceil(16)];
        bytemuck::cast_slice_mut::<u128, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
        Self {
            words,
            len: bytes.len(),
        }
    }

    /// Reads a whole file into aligned storage (one copy, from the kernel).
    #[cfg(feature = "std")]
    pub fn read_file(path: &std::path::Path) -> Result<Self, FormatError> {
        use std::io::Read;
        let io = |source| FormatError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut f = std::fs::File::open(path).map_err(io)?;
        let len = f.metadata().map_err(io)?.len();
        let len = usize::try_from(len).map_err(|_| FormatError::CountOverflow {
            what: "file length",
        })?;
        let mut words = vec![0u128; len.div_ceil(16)];
        f.read_exact(&mut bytemuck::cast_slice_mut::<u128, u8>(&mut words)[..len])
            .map_err(io)?;
        Ok(Self { words, len })
    }

    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &bytemuck::cast_slice::<u128, u8>(&self.words)[..self.len]
    }
}

/// Memory-maps a volume file (feature `mmap`). Pages are aligned far beyond the 16 bytes
/// [`Volume::from_bytes`] needs, so the map is read in place:
/// `Volume::from_bytes(&map_file(path)?)`. The file must not change while mapped.
#[cfg(feature = "mmap")]
pub fn map_file(path: &std::path::Path) -> Result<memmap2::Mmap, FormatError> {
    let io = |source| FormatError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    // SAFETY: the map is read-only; the caller keeps the file unchanged while it is mapped
    // (documented above), which is the contract every memory-mapped loader has.
    unsafe { memmap2::Mmap::map(&file) }.map_err(io)
}

fn mul(a: u64, b: u64, what: &'static str) -> Result<u64, FormatError> {
    a.checked_mul(b).ok_or(FormatError::CountOverflow { what })
}

fn add(a: u64, b: u64, what: &'static str) -> Result<u64, FormatError> {
    a.checked_add(b).ok_or(FormatError::CountOverflow { what })
}

fn cast<T: bytemuck::Pod>(b: &[u8]) -> &[T] {
    // Offsets are multiples of 16 from a 16-aligned base and lengths are exact multiples,
    // both checked before any cast.
    bytemuck::cast_slice(b)
}

fn check_finite(values: &[f32], what: &'static str) -> Result<(), FormatError> {
    // Branch-free scan first (fast path); locate only on failure.
    if values.iter().fold(true, |ok, v| ok & v.is_finite()) {
        return Ok(());
    }
    let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0) as u64;
    Err(FormatError::NonFinite { what, index })
}

fn check_finite_f16(values: &[u16], what: &'static str) -> Result<(), FormatError> {
    let bad = |h: &u16| h & 0x7c00 == 0x7c00;
    if !values.iter().fold(false, |any, h| any | bad(h)) {
        return Ok(());
    }
    let index = values.iter().position(bad).unwrap_or(0) as u64;
    Err(FormatError::NonFinite { what, index })
}

fn size_check(kind: SectionKind, expected: u64, found: usize) -> Result<(), FormatError> {
    if expected != found as u64 {
        return Err(FormatError::SectionSize {
            kind: kind as u32,
            expected,
            found: found as u64,
        });
    }
    Ok(())
}

impl<'a> Volume<'a> {
    /// Validates `bytes` completely and returns a view of them. `bytes` must start at a
    /// 16-byte-aligned address (a `Vec<u8>` from the allocator usually is; otherwise use
    /// [`AlignedBytes`]). Never panics; allocation is bounded by the input length (a
    /// byte per octree node and the parsed metadata).
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, FormatError> {
        let mut found: [Option<&'a [u8]>; 9] = [None; 9];
        let expect = crate::container::Expect {
            magic: MAGIC,
            major: VERSION_MAJOR,
            other_magic: crate::transfer::MAGIC,
            other_name: "an irv transfer file (.irvt)",
        };
        let header = crate::container::read(bytes, &expect, |kind, payload| {
            if let Some(k) = SectionKind::from_u32(kind) {
                let slot = &mut found[k as usize];
                if slot.is_some() {
                    return Err(FormatError::DuplicateSection { kind });
                }
                *slot = Some(payload);
            }
            // Unknown kinds: skipped, so newer minor versions stay readable.
            Ok(())
        })?;
        let (major, minor) = header.version;
        let sections = header.sections;
        for kind in SectionKind::ALL {
            if kind.required() && found[kind as usize].is_none() {
                return Err(FormatError::MissingSection { kind: kind as u32 });
            }
        }
        let section = |k: SectionKind| found[k as usize].unwrap_or(&[]);

        // Volume description.
        let vb = section(SectionKind::Volume);
        size_check(SectionKind::Volume, 64, vb.len())?;
        let record: &VolumeRecord = &cast::<VolumeRecord>(vb)[0];
        validate_record(record)?;
        let n = record.sample_count as u64;
        let bands = record.bands as u64;
        let encoding = Encoding::from_u8(record.encoding).ok_or(FormatError::InvalidField {
            what: "unknown encoding",
        })?;

        // Octree.
        let ob = section(SectionKind::Octree);
        let node_bytes = mul(record.node_count as u64, 48, "node count")?;
        let link_bytes = mul(record.link_count as u64, 16, "link count")?;
        size_check(
            SectionKind::Octree,
            add(node_bytes, link_bytes, "octree size")?,
            ob.len(),
        )?;
        let nodes: &[Node] = cast(&ob[..node_bytes as usize]);
        let links: &[Link] = cast(&ob[node_bytes as usize..]);
        validate_octree(record, nodes, links)?;

        // Samples.
        let sb = section(SectionKind::Samples);
        let pos_bytes = mul(n, 12, "sample count")?;
        let pos_padded = pos_bytes.div_ceil(16) * 16;
        let coeff_bytes = mul(n, encoding.bytes_per_sample(bands as u32), "sample count")?;
        size_check(
            SectionKind::Samples,
            add(pos_padded, coeff_bytes, "samples size")?,
            sb.len(),
        )?;
        let positions: &[[f32; 3]] = cast(&sb[..pos_bytes as usize]);
        check_finite(bytemuck::cast_slice(positions), "sample position component")?;
        let cb = &sb[pos_padded as usize..];
        let coeffs = match encoding {
            Encoding::F32 => {
                let c: &[f32] = cast(cb);
                check_finite(c, "sample coefficient")?;
                RawCoefficients::F32(c)
            }
            Encoding::F16 => {
                let c: &[u16] = cast(cb);
                check_finite_f16(c, "sample coefficient")?;
                RawCoefficients::F16(c)
            }
            Encoding::Unorm8 => {
                let l0_bytes = (n * 6) as usize;
                let l0: &[u16] = cast(&cb[..l0_bytes]);
                check_finite_f16(l0, "sample L0 term")?;
                RawCoefficients::Unorm8 {
                    l0,
                    rest: &cb[l0_bytes..],
                }
            }
        };

        let validity = section(SectionKind::Validity);
        size_check(SectionKind::Validity, n, validity.len())?;

        let text = core::str::from_utf8(section(SectionKind::Metadata))
            .map_err(|_| FormatError::Metadata)?;
        let metadata: Metadata = serde_json::from_str(text).map_err(|_| FormatError::Metadata)?;

        let gradients = match found[SectionKind::Gradients as usize] {
            None => None,
            Some(gb) => Some(validate_gradients(gb, n, bands)?),
        };
        let path = match found[SectionKind::PathSamples as usize] {
            None => None,
            Some(pb) => Some(validate_path(pb)?),
        };
        let visibility = validate_visibility(found[SectionKind::Visibility as usize], nodes)?;

        Ok(Volume {
            version: (major, minor),
            sections,
            record,
            nodes,
            links,
            positions,
            coeffs,
            gradients,
            validity,
            metadata,
            path,
            visibility,
        })
    }

    /// The visibility section, when the file has one.
    #[inline]
    pub fn visibility(&self) -> Option<VisibilityView<'a>> {
        self.visibility
    }

    /// `(major, minor)` of the file.
    pub fn version(&self) -> (u16, u16) {
        self.version
    }

    /// The section table, as stored (unknown kinds included).
    pub fn sections(&self) -> &'a [SectionEntry] {
        self.sections
    }

    /// The volume description.
    #[inline]
    pub fn record(&self) -> &'a VolumeRecord {
        self.record
    }

    /// SH bands per sample.
    #[inline]
    pub fn bands(&self) -> u32 {
        self.record.bands as u32
    }

    /// Coefficient encoding.
    #[inline]
    pub fn encoding(&self) -> Encoding {
        Encoding::from_u8(self.record.encoding).expect("validated")
    }

    /// Number of samples.
    #[inline]
    pub fn sample_count(&self) -> usize {
        self.positions.len()
    }

    /// Octree nodes (validated: a forest of trees rooted at the first `root_dims` product).
    #[inline]
    pub fn nodes(&self) -> &'a [Node] {
        self.nodes
    }

    /// Face/edge links.
    #[inline]
    pub fn links(&self) -> &'a [Link] {
        self.links
    }

    /// Sample positions.
    #[inline]
    pub fn positions(&self) -> &'a [[f32; 3]] {
        self.positions
    }

    /// Decodes the coefficients of sample `s` into `out`: the first
    /// `min(out.len(), bands² · 3)` floats (a shorter `out` gets the lowest bands only).
    /// Returns `false` if `s` is out of range.
    #[inline]
    pub fn sample_coefficients(&self, s: usize, out: &mut [f32]) -> bool {
        if s >= self.sample_count() {
            return false;
        }
        decode_sample(self.coeffs, self.bands(), s, out);
        true
    }

    /// The coefficients of sample `s` in place (`bands² · 3` floats) when the encoding is
    /// f32; `None` otherwise or when `s` is out of range.
    #[inline]
    pub fn coefficients_f32(&self, s: usize) -> Option<&'a [f32]> {
        let per = (self.record.bands as usize).pow(2) * 3;
        match self.coeffs {
            RawCoefficients::F32(v) => v.get(s * per..(s + 1) * per),
            _ => None,
        }
    }

    /// Every sample's coefficients (`bands² · 3` floats each, sample-major) when the
    /// encoding is f32.
    #[inline]
    pub fn all_coefficients_f32(&self) -> Option<&'a [f32]> {
        match self.coeffs {
            RawCoefficients::F32(v) => Some(v),
            _ => None,
        }
    }

    /// Every sample's coefficients as binary16 bits (`bands² · 3` per sample,
    /// sample-major) when the encoding is f16.
    #[inline]
    pub fn all_coefficients_f16(&self) -> Option<&'a [u16]> {
        match self.coeffs {
            RawCoefficients::F16(v) => Some(v),
            _ => None,
        }
    }

    /// Coefficient `i` (RGB) of sample `s`, decoded; `None` when either is out of range.
    /// The per-query path of the runtime: no buffer, one branch on the encoding.
    #[inline]
    pub fn coefficient(&self, s: usize, i: usize) -> Option<[f32; 3]> {
        let nb = (self.record.bands as usize).pow(2);
        if i >= nb || s >= self.sample_count() {
            return None;
        }
        let k = (s * nb + i) * 3;
        Some(match self.coeffs {
            RawCoefficients::F32(v) => [v[k], v[k + 1], v[k + 2]],
            RawCoefficients::F16(v) => {
                use irv_sh::half::f16_to_f32;
                [f16_to_f32(v[k]), f16_to_f32(v[k + 1]), f16_to_f32(v[k + 2])]
            }
            RawCoefficients::Unorm8 { l0, rest } => {
                use irv_sh::half::f16_to_f32;
                // As `decode_sample` does, for the one coefficient.
                let base: [f32; 3] = core::array::from_fn(|c| f16_to_f32(l0[s * 3 + c]));
                if i == 0 {
                    base
                } else {
                    let at = s * (nb * 3 - 3) + (i - 1) * 3;
                    core::array::from_fn(|c| {
                        let scale = if base[c] > 0.0 {
                            crate::encoding::unorm_scale(i) * base[c]
                        } else {
                            0.0
                        };
                        (rest[at + c] as f32 - 128.0) / 127.0 * scale
                    })
                }
            }
        })
    }

    /// The gradients of sample `s` (`bands² · 9` floats), if it has any.
    #[inline]
    pub fn gradient(&self, s: usize) -> Option<&'a [f32]> {
        let g = self.gradients?;
        let (w, b) = (s / 32, s % 32);
        let word = *g.bitmap.get(w)?;
        if word & (1 << b) == 0 {
            return None;
        }
        let rank = g.rank[w] as usize + (word & ((1u32 << b) - 1)).count_ones() as usize;
        let per = (self.bands() * self.bands()) as usize * 9;
        g.values.get(rank * per..(rank + 1) * per)
    }

    /// Every sample's gradients (`bands² · 9` floats each, sample-major) when every
    /// sample has them: sample `s`'s are at `s · bands² · 9`, no rank to look up.
    #[inline]
    pub fn all_gradients(&self) -> Option<&'a [f32]> {
        let g = self.gradients?;
        let per = (self.bands() * self.bands()) as usize * 9;
        (g.values.len() == self.sample_count() * per).then_some(g.values)
    }

    /// Number of samples with gradients.
    pub fn gradient_count(&self) -> usize {
        self.gradients
            .map(|g| g.values.len() / ((self.bands() * self.bands()) as usize * 9))
            .unwrap_or(0)
    }

    /// Per-sample validity flags.
    #[inline]
    pub fn validity(&self) -> &'a [u8] {
        self.validity
    }

    /// Bake provenance.
    pub fn metadata(&self) -> &Metadata {
        &self.metadata
    }

    /// The path samples, if the file has them.
    pub fn path(&self) -> Option<PathView<'a>> {
        self.path
    }

    /// Number of path samples (0 without a path section).
    pub fn path_sample_count(&self) -> usize {
        self.path.map(|p| p.times.len()).unwrap_or(0)
    }

    /// Copies everything into an owned [`VolumeData`] (which writes back to the same bytes).
    pub fn to_owned_data(&self) -> VolumeData {
        let coefficients = match self.coeffs {
            RawCoefficients::F32(c) => Coefficients::F32(c.to_vec()),
            RawCoefficients::F16(c) => Coefficients::F16(c.to_vec()),
            RawCoefficients::Unorm8 { l0, rest } => Coefficients::Unorm8 {
                l0: l0.to_vec(),
                rest: rest.to_vec(),
            },
        };
        let gradients = self.gradients.map(|g| Gradients {
            samples: (0..self.sample_count() as u32)
                .filter(|s| g.bitmap[*s as usize / 32] & (1 << (s % 32)) != 0)
                .collect(),
            values: g.values.to_vec(),
        });
        let r = self.record;
        VolumeData {
            bounds_min: r.bounds_min,
            bounds_max: r.bounds_max,
            root_dims: r.root_dims,
            min_level: r.min_level,
            max_level: r.max_level,
            bands: r.bands,
            // Each node's entry is carried by `visibility`; the writer sets them again.
            nodes: self
                .nodes
                .iter()
                .map(|n| Node {
                    visibility: [0; 3],
                    ..*n
                })
                .collect(),
            links: self.links.to_vec(),
            positions: self.positions.to_vec(),
            coefficients,
            gradients,
            validity: self.validity.to_vec(),
            metadata: self.metadata.clone(),
            path: self.path.map(|p| PathSamples {
                bands: p.bands,
                times: p.times.to_vec(),
                positions: p.positions.to_vec(),
                coefficients: p.coefficients.to_vec(),
                gradients: p.gradients.map(<[f32]>::to_vec),
            }),
            visibility: self.visibility.map(|vis| crate::Visibility {
                side: vis.side as u8,
                leaves: self
                    .nodes
                    .iter()
                    .enumerate()
                    .filter_map(|(i, n)| {
                        let e = n.visibility_entry()?;
                        Some((
                            i as u32,
                            (0..vis.points()).map(|p| vis.byte(e, p)).collect(),
                        ))
                    })
                    .collect(),
            }),
        }
    }
}

pub(crate) fn validate_record(r: &VolumeRecord) -> Result<(), FormatError> {
    for a in 0..3 {
        if !r.bounds_min[a].is_finite() || !r.bounds_max[a].is_finite() {
            return Err(FormatError::NonFinite {
                what: "bounds component",
                index: a as u64,
            });
        }
        if r.bounds_min[a] >= r.bounds_max[a] {
            return Err(FormatError::InvalidField {
                what: "bounds: min must be below max on every axis",
            });
        }
        if r.root_dims[a] == 0 {
            return Err(FormatError::InvalidField {
                what: "root grid: zero cells on an axis",
            });
        }
    }
    if r.bands == 0 || r.bands > MAX_BANDS {
        return Err(FormatError::InvalidField {
            what: "band count outside 1..=16",
        });
    }
    if r.min_level > r.max_level || r.max_level > MAX_LEVEL {
        return Err(FormatError::InvalidField {
            what: "levels: need min <= max <= 20",
        });
    }
    let roots = r
        .root_dims
        .iter()
        .try_fold(1u64, |a, d| a.checked_mul(*d as u64));
    match roots {
        Some(roots) if roots <= r.node_count as u64 => Ok(()),
        _ => Err(FormatError::InvalidField {
            what: "root grid has more cells than the octree has nodes",
        }),
    }
}

pub(crate) fn validate_octree(
    r: &VolumeRecord,
    nodes: &[Node],
    links: &[Link],
) -> Result<(), FormatError> {
    let roots = (r.root_dims[0] as u64 * r.root_dims[1] as u64 * r.root_dims[2] as u64) as usize;
    let n = r.sample_count as u64;
    // One byte per node: how many parents point at it (the allocation is bounded by the
    // octree section, 48 bytes per node).
    let mut parents = vec![0u8; nodes.len()];
    for (i, node) in nodes.iter().enumerate() {
        let id = i as u32;
        if i < roots && node.level != 0 {
            return Err(FormatError::OctreeDepth {
                node: id,
                level: node.level,
            });
        }
        if i >= roots && parents[i] != 1 {
            return Err(FormatError::OctreeStructure { node: id });
        }
        for &c in &node.corners {
            if c as u64 >= n {
                return Err(FormatError::IndexOutOfRange {
                    what: "corner sample",
                    index: c as u64,
                    limit: n,
                });
            }
        }
        let link_end = node.first_link as u64 + node.link_count as u64;
        if link_end > links.len() as u64 {
            return Err(FormatError::IndexOutOfRange {
                what: "link range end",
                index: link_end,
                limit: links.len() as u64,
            });
        }
        if node.first_child != NO_CHILD {
            let fc = node.first_child as usize;
            // Children strictly after their parent and never roots: the graph is acyclic.
            if fc <= i || fc < roots || fc as u64 + 8 > nodes.len() as u64 {
                return Err(FormatError::OctreeStructure { node: id });
            }
            if node.level >= r.max_level {
                return Err(FormatError::OctreeDepth {
                    node: id,
                    level: node.level,
                });
            }
            for c in fc..fc + 8 {
                if parents[c] != 0 {
                    return Err(FormatError::OctreeStructure { node: c as u32 });
                }
                parents[c] = 1;
                if nodes[c].level != node.level + 1 {
                    return Err(FormatError::OctreeDepth {
                        node: c as u32,
                        level: nodes[c].level,
                    });
                }
            }
        }
    }
    for l in links {
        if l.sample as u64 >= n {
            return Err(FormatError::IndexOutOfRange {
                what: "link sample",
                index: l.sample as u64,
                limit: n,
            });
        }
    }
    for (i, node) in nodes.iter().enumerate() {
        validate_links(r, i as u32, node, links)?;
    }
    Ok(())
}

/// Links sit on the boundary of a leaf, not on a corner, no deeper than the maximum
/// level, sorted by depth (the runtime resolves them coarse to fine).
fn validate_links(
    r: &VolumeRecord,
    id: u32,
    node: &Node,
    links: &[Link],
) -> Result<(), FormatError> {
    if node.link_count == 0 {
        return Ok(());
    }
    let bad = |what| Err(FormatError::OctreeLinks { node: id, what });
    if node.first_child != NO_CHILD {
        return bad("an inner node has links (only leaves interpolate)");
    }
    // The range was checked against the link count above.
    let start = node.first_link as usize;
    let mut last_depth = 1;
    for l in &links[start..start + node.link_count as usize] {
        if l.local.iter().any(|&c| c > LINK_ONE) {
            return bad("position outside the cell");
        }
        let on_bound = l.local.iter().filter(|&&c| c == 0 || c == LINK_ONE).count();
        if on_bound == 0 {
            return bad("position inside the cell, not on a face or edge");
        }
        if on_bound == 3 {
            return bad("position on a corner");
        }
        let depth = l.depth();
        if node.level as u32 + depth > r.max_level as u32 {
            return bad("finer than the maximum level");
        }
        if depth < last_depth {
            return bad("not sorted by depth");
        }
        last_depth = depth;
    }
    Ok(())
}

fn validate_gradients<'a>(
    gb: &'a [u8],
    n: u64,
    bands: u64,
) -> Result<GradientsView<'a>, FormatError> {
    if gb.len() < 16 {
        return Err(FormatError::SectionSize {
            kind: SectionKind::Gradients as u32,
            expected: 16,
            found: gb.len() as u64,
        });
    }
    let rec: &GradientsRecord = &cast::<GradientsRecord>(&gb[..16])[0];
    let words = n.div_ceil(32);
    let per = mul(bands * bands, 9 * 4, "gradient size")?;
    let values_bytes = mul(rec.present_count as u64, per, "gradient count")?;
    let expected = add(16 + words * 8, values_bytes, "gradients size")?;
    size_check(SectionKind::Gradients, expected, gb.len())?;
    let w = words as usize;
    let bitmap: &[u32] = cast(&gb[16..16 + 4 * w]);
    let rank: &[u32] = cast(&gb[16 + 4 * w..16 + 8 * w]);
    let values: &[f32] = cast(&gb[16 + 8 * w..]);
    let mut acc = 0u32;
    for (i, (word, r)) in bitmap.iter().zip(rank).enumerate() {
        if *r != acc {
            return Err(FormatError::Gradients);
        }
        // Bits past the last sample must be clear.
        let valid_bits = (n - 32 * i as u64).min(32) as u32;
        if valid_bits < 32 && word >> valid_bits != 0 {
            return Err(FormatError::Gradients);
        }
        acc += word.count_ones();
    }
    if acc != rec.present_count {
        return Err(FormatError::Gradients);
    }
    check_finite(values, "gradient value")?;
    Ok(GradientsView {
        bitmap,
        rank,
        values,
    })
}

fn validate_path<'a>(pb: &'a [u8]) -> Result<PathView<'a>, FormatError> {
    let kind = SectionKind::PathSamples as u32;
    if pb.len() < 16 {
        return Err(FormatError::SectionSize {
            kind,
            expected: 16,
            found: pb.len() as u64,
        });
    }
    let rec: &PathRecord = &cast::<PathRecord>(&pb[..16])[0];
    if rec.bands == 0 || rec.bands > MAX_BANDS as u32 || rec.has_gradients > 1 {
        return Err(FormatError::PathSamples {
            what: "band count or gradient flag out of range",
        });
    }
    let c = rec.count as u64;
    let nb = (rec.bands * rec.bands) as u64;
    let times = mul(c, 4, "path count")?;
    let pos = mul(c, 12, "path count")?;
    let coeffs = mul(c, nb * 12, "path count")?;
    let grads = if rec.has_gradients == 1 {
        mul(c, nb * 36, "path count")?
    } else {
        0
    };
    let expected = [times, pos, coeffs, grads]
        .iter()
        .try_fold(16u64, |a, b| a.checked_add(*b));
    let expected = expected.ok_or(FormatError::CountOverflow { what: "path size" })?;
    size_check(SectionKind::PathSamples, expected, pb.len())?;
    // Payload starts at 16, and times, positions, coefficients are all 4-byte multiples.
    let floats: &[f32] = cast(&pb[16..]);
    check_finite(floats, "path value")?;
    let (t, rest) = floats.split_at(c as usize);
    if t.windows(2).any(|w| w[1] <= w[0]) {
        return Err(FormatError::PathSamples {
            what: "times must be strictly increasing",
        });
    }
    let (p, rest) = rest.split_at(3 * c as usize);
    let (k, g) = rest.split_at((nb * 3 * c) as usize);
    Ok(PathView {
        bands: rec.bands,
        times: t,
        positions: bytemuck::cast_slice(p),
        coefficients: k,
        gradients: (rec.has_gradients == 1).then_some(g),
    })
}

/// The visibility section and the nodes' references to it (code 25): a known lattice
/// side, entries whose palettes and indices lie in the pool and address only palette
/// entries, each entry referred to by exactly one leaf, and no reference without the
/// section.
fn validate_visibility<'a>(
    section: Option<&'a [u8]>,
    nodes: &[Node],
) -> Result<Option<VisibilityView<'a>>, FormatError> {
    let bad = |entry: u32, what| FormatError::Visibility { entry, what };
    let Some(vb) = section else {
        if nodes.iter().any(|n| n.visibility_entry().is_some()) {
            return Err(bad(
                u32::MAX,
                "a node refers to a missing visibility section",
            ));
        }
        return Ok(None);
    };
    if vb.len() < 16 {
        return Err(FormatError::SectionSize {
            kind: SectionKind::Visibility as u32,
            expected: 16,
            found: vb.len() as u64,
        });
    }
    let record: VisibilityRecord = bytemuck::pod_read_unaligned(&vb[..16]);
    if !(1..=MAX_VISIBILITY_SIDE).contains(&record.side) {
        return Err(bad(u32::MAX, "lattice side outside 1..=8"));
    }
    let entry_bytes = mul(record.entry_count as u64, 8, "visibility entries")?;
    let expected = add(
        16 + entry_bytes,
        record.pool_bytes as u64,
        "visibility size",
    )?;
    size_check(SectionKind::Visibility, expected, vb.len())?;
    // The section starts 16-byte aligned, so the entries after the header are 8-aligned.
    let entries: &[VisibilityEntry] = cast(&vb[16..16 + entry_bytes as usize]);
    let pool = &vb[16 + entry_bytes as usize..];
    let view = VisibilityView {
        side: record.side,
        entries,
        pool,
    };
    let points = view.points();
    for (k, e) in entries.iter().enumerate() {
        let k = k as u32;
        let bits = e.index_bits as u32;
        if !matches!(bits, 0 | 1 | 2 | 4 | 8) {
            return Err(bad(k, "index bits not 0, 1, 2, 4 or 8"));
        }
        let len = e.palette_len as u64;
        if len == 0 || len > 1 << bits {
            return Err(bad(k, "palette length outside 1..=2^bits"));
        }
        let end = e.offset as u64 + len + (points as u64 * bits as u64).div_ceil(8);
        if end > pool.len() as u64 {
            return Err(bad(k, "palette or indices past the pool"));
        }
        if bits > 0
            && (0..points).any(|p| {
                let bit = p * bits as usize;
                let word = pool[e.offset as usize + len as usize + bit / 8];
                ((word >> (bit % 8)) as u64 & ((1 << bits) - 1)) >= len
            })
        {
            return Err(bad(k, "an index past the palette"));
        }
    }
    let mut used = alloc::vec![false; entries.len()];
    for n in nodes {
        let Some(e) = n.visibility_entry() else {
            continue;
        };
        if n.first_child != NO_CHILD {
            return Err(bad(e, "only leaves have visibility"));
        }
        let slot = used
            .get_mut(e as usize)
            .ok_or(bad(e, "a node refers to an entry past the section"))?;
        if *slot {
            return Err(bad(e, "two nodes share an entry"));
        }
        *slot = true;
    }
    Ok(Some(view))
}
