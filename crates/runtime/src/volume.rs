//! [`Volume`]: a validated `.irv` file viewed in place, its identity (so a cursor never
//! trusts another volume's leaf), its kernel choice, and which leaves take the direct
//! path (one bit per node, found once by walking the octree from its roots).

use alloc::vec::Vec;
use core::sync::atomic::{AtomicUsize, Ordering};

use irv_format::layout::{NO_CHILD, Node};
use irv_sh::glam::Vec3;

use crate::RuntimeError;
use crate::stencil;

/// A validated volume, read in place.
#[derive(Clone, Debug)]
pub struct Volume<'a> {
    pub(crate) file: irv_format::Volume<'a>,
    pub(crate) min: Vec3,
    pub(crate) max: Vec3,
    pub(crate) root_cell: Vec3,
    pub(crate) inv_root_cell: Vec3,
    /// The coefficients in place when the file is f32 (the fast kernel's input).
    pub(crate) coefficients_f32: Option<&'a [f32]>,
    /// Or as binary16 bits when it is f16 (the same kernel, converting as it loads).
    pub(crate) coefficients_f16: Option<&'a [u16]>,
    /// Coefficients per sample.
    pub(crate) coefficient_count: usize,
    /// Every sample's gradients, sample-major, when every sample has them (no rank to
    /// look up per sample).
    pub(crate) all_gradients: Option<&'a [f32]>,
    pub(crate) dims: [u32; 3],
    /// Bit `i % 64` of word `i / 64` set: node `i` is a leaf whose queries blend its eight
    /// corners directly ([`direct_leaves`]). Found once here, one bit per node, so that
    /// a query reads one word instead of its leaf's eight validity flags, which lie
    /// scattered over the samples (docs/BENCHMARKS.md, direct leaves by bit).
    pub(crate) direct_leaves: Vec<u64>,
    /// The CPU has AVX2, FMA, F16C and POPCNT: queries run the `*_fused` entry points
    /// and the intrinsics kernels (`simd.rs`), with the `kernel::Avx2` made from this.
    pub(crate) fused: bool,
    /// Unique per [`Volume::new`] (clones share it: they read the same data), so a
    /// [`Cursor`](crate::Cursor) knows whether its leaf, and the verdict it keeps about it, belong to
    /// this volume, even one that reuses another's memory.
    pub(crate) id: usize,
}

/// Identities handed to volumes (unique until `usize::MAX` volumes have been made).
static NEXT_VOLUME_ID: AtomicUsize = AtomicUsize::new(1);

/// Bits of the fixed-point lattice `locate` descends on: one per possible level.
pub(crate) const LATTICE_BITS: u32 = irv_format::layout::MAX_LEVEL as u32;
pub(crate) const LATTICE: u32 = 1 << LATTICE_BITS;

const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<Volume<'static>>();
};

/// [`Volume::direct_leaves`]: a bit per node of `file`, set for the leaves whose queries
/// take the direct path: [`leaf_is_direct`], and every corner at its cell's corner to
/// rounding ([`corners_on_cell`]). The format's octree builder puts them there; a file
/// may not, and Taylor's blend on the direct path pairs the corners' gradient terms on
/// that condition (`simd::paired_points`). The octree is walked from its roots to know
/// each leaf's cell.
pub(crate) fn direct_leaves(file: &irv_format::Volume<'_>) -> Vec<u64> {
    let r = file.record();
    let (nodes, validity, positions) = (file.nodes(), file.validity(), file.positions());
    let mut bits = alloc::vec![0u64; nodes.len().div_ceil(64)];
    let min = r.bounds_min.map(f64::from);
    let root_cell: [f64; 3] =
        core::array::from_fn(|a| (f64::from(r.bounds_max[a]) - min[a]) / f64::from(r.root_dims[a]));
    // (node, its cell's lattice coordinates at its level, level). The file is validated:
    // every child has one parent, so each node is visited once, and levels stay <= 20.
    // One root at a time, so the stack holds at most seven nodes a level.
    let mut stack: Vec<(u32, [u64; 3], u32)> = Vec::with_capacity(8 * 21);
    let [dx, dy, _] = r.root_dims.map(u64::from);
    let roots = r.root_dims.iter().map(|&d| d as u64).product::<u64>();
    for root in 0..roots {
        stack.push((
            root as u32,
            [root % dx, root / dx % dy, root / (dx * dy)],
            0,
        ));
        while let Some((i, cell, level)) = stack.pop() {
            let Some(node) = nodes.get(i as usize) else {
                continue;
            };
            if node.first_child != NO_CHILD {
                for octant in 0..8u64 {
                    let child = core::array::from_fn(|a| 2 * cell[a] + (octant >> a & 1));
                    let id = node.first_child.saturating_add(octant as u32);
                    stack.push((id, child, level + 1));
                }
                continue;
            }
            // 2^-level exactly.
            let scale = f64::from_bits((1023 - u64::from(level.min(1000))) << 52);
            let size = root_cell.map(|c| c * scale);
            // Validity first: it rejects the leaves with links without the positions' math.
            if leaf_is_direct(node, validity) && corners_on_cell(node, positions, min, size, cell) {
                bits[i as usize / 64] |= 1 << (i % 64);
            }
        }
    }
    bits
}

/// Whether `node`'s corner samples lie on the corners of its cell (lattice coordinates
/// `cell` at cells of `size` from `min`), to two f32 epsilons of the coordinate (or of
/// the cell's size near zero).
pub(crate) fn corners_on_cell(
    node: &Node,
    positions: &[[f32; 3]],
    min: [f64; 3],
    size: [f64; 3],
    cell: [u64; 3],
) -> bool {
    node.corners.iter().enumerate().all(|(c, &s)| {
        let Some(p) = positions.get(s as usize) else {
            return false;
        };
        (0..3).all(|a| {
            let want = min[a] + (cell[a] + (c as u64 >> a & 1)) as f64 * size[a];
            let slack = 2.0 * f64::from(f32::EPSILON) * want.abs().max(size[a]);
            (f64::from(p[a]) - want).abs() <= slack
        })
    })
}

/// Whether queries in `node` blend its corners directly: a leaf with no links whose eight
/// corners are all valid and traced (dilated corners go through the stencil, which prefers
/// traced samples); `validity` holds the samples' flags.
pub(crate) fn leaf_is_direct(node: &Node, validity: &[u8]) -> bool {
    node.first_child == NO_CHILD
        && node.link_count == 0
        && node.corners.iter().all(|&c| {
            validity
                .get(c as usize)
                .is_some_and(|&f| stencil::usable(f, false))
        })
}

/// Whether this CPU runs the fused kernels (AVX2, FMA, F16C and POPCNT, detected once
/// per volume).
pub(crate) fn fused_available() -> bool {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("f16c")
            && std::arch::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
    false
}

impl<'a> Volume<'a> {
    /// Validates `bytes` (16-byte aligned; see `irv_format::AlignedBytes`) and wraps them.
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, RuntimeError> {
        irv_format::Volume::from_bytes(bytes)
            .map(Self::new)
            .map_err(RuntimeError::Format)
    }

    /// Wraps an already validated file. Its data stays in place; what it allocates is a
    /// bit per octree node saying which leaves take the direct path (a walk over the
    /// octree, so that queries need not read their corners' validity or positions), and
    /// the walk's stack while it runs.
    pub fn new(file: irv_format::Volume<'a>) -> Self {
        let r = file.record();
        let min = Vec3::from_array(r.bounds_min);
        let max = Vec3::from_array(r.bounds_max);
        let dims = r.root_dims;
        let root_cell = (max - min) / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        let coefficients_f32 = file.all_coefficients_f32();
        let coefficients_f16 = file.all_coefficients_f16();
        let all_gradients = file.all_gradients();
        let coefficient_count = (r.bands as usize).pow(2);
        let direct_leaves = direct_leaves(&file);
        Self {
            file,
            min,
            max,
            root_cell,
            inv_root_cell: root_cell.recip(),
            coefficients_f32,
            coefficients_f16,
            coefficient_count,
            all_gradients,
            dims,
            direct_leaves,
            fused: fused_available(),
            id: NEXT_VOLUME_ID.fetch_add(1, Ordering::Relaxed),
        }
    }

    /// The same volume, querying with the portable code even where the CPU has AVX2 and
    /// FMA (the fused kernels round each multiply-add once and sum in another order, so
    /// results differ in the last bits). For comparisons and tests.
    pub fn with_portable_kernel(mut self) -> Self {
        self.fused = false;
        self
    }

    /// Whether queries run the AVX2 + FMA kernels (x86-64 with `std`, where the CPU
    /// reports AVX2, FMA, F16C and POPCNT; detected at construction).
    pub fn uses_fused_kernel(&self) -> bool {
        self.fused
    }

    /// The underlying file view.
    pub fn file(&self) -> &irv_format::Volume<'a> {
        &self.file
    }

    /// World-space bounds.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.min, self.max)
    }

    /// Sample `s`'s gradients (`9 · bands²` floats), if it has any.
    #[inline(always)]
    pub(crate) fn gradient(&self, s: usize) -> Option<&'a [f32]> {
        match self.all_gradients {
            Some(all) => {
                let per = 9 * self.coefficient_count;
                all.get(s * per..(s + 1) * per)
            }
            None => self.file.gradient(s),
        }
    }

    /// Whether queries in leaf `node` blend its corners directly ([`direct_leaves`]).
    #[inline(always)]
    pub(crate) fn direct(&self, node: u32) -> bool {
        self.direct_leaves
            .get(node as usize / 64)
            .is_some_and(|w| (w >> (node % 64)) & 1 == 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use irv_format::layout::validity;
    use irv_format::{AlignedBytes, Coefficients, Encoding, Metadata, VolumeData, to_bytes};

    /// A refined octree of L1 samples, every one valid.
    fn octree() -> VolumeData {
        let (min, max) = ([-3.0, 1.0, 0.25], [5.0, 5.0, 4.25]);
        let tree = irv_format::build_octree(min, max, [2, 1, 1], 3, |level, lo, _| {
            level == 0 || (lo[0] < 0.0 && lo[1] < 3.0)
        })
        .unwrap();
        let n = tree.positions.len();
        let values: Vec<f32> = (0..n * 12).map(|k| k as f32 * 0.01).collect();
        VolumeData {
            bounds_min: min,
            bounds_max: max,
            root_dims: [2, 1, 1],
            min_level: 0,
            max_level: 3,
            bands: 2,
            nodes: tree.nodes,
            links: tree.links,
            positions: tree.positions,
            coefficients: Coefficients::encode(&values, 2, Encoding::F32).0,
            gradients: None,
            validity: alloc::vec![validity::VALID; n],
            metadata: Metadata::default(),
            path: None,
            visibility: None,
        }
    }

    fn direct_nodes(data: &VolumeData) -> Vec<bool> {
        let bytes = AlignedBytes::copy_from(&to_bytes(data).unwrap());
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        (0..data.nodes.len() as u32)
            .map(|i| vol.direct(i))
            .collect()
    }

    #[test]
    fn leaves_whose_corners_sit_on_their_cells_are_direct() {
        // Checks: the walk from the roots finds every leaf's cell: each leaf the builder
        // made without links is direct (the builder puts corners on their cells), inner
        // nodes and leaves with links are not; a corner moved off its cell takes exactly
        // the leaves it belongs to off the direct path; one moved by a rounding step
        // (an f32 position one ulp off) does not.
        let mut data = octree();
        let plain = |n: &Node| n.first_child == NO_CHILD && n.link_count == 0;
        let direct = direct_nodes(&data);
        let expected: Vec<bool> = data.nodes.iter().map(plain).collect();
        assert_eq!(direct, expected);
        assert!(
            direct.iter().filter(|&&d| d).count() > 8,
            "too few direct leaves"
        );
        assert!(
            data.nodes.iter().any(|n| n.link_count > 0),
            "no leaf with links"
        );

        // A corner of a direct leaf, nudged by a rounding step, then by a thousandth of
        // the finest cell.
        let leaf = expected.iter().position(|&d| d).unwrap();
        let s = data.nodes[leaf].corners[7] as usize;
        let on_s: Vec<bool> = data
            .nodes
            .iter()
            .map(|n| n.corners.contains(&(s as u32)))
            .collect();
        data.positions[s][1] = data.positions[s][1].next_up();
        assert_eq!(direct_nodes(&data), expected, "one ulp off");
        data.positions[s][1] += 0.001 * 4.0 / 8.0;
        let moved = direct_nodes(&data);
        for (i, &d) in moved.iter().enumerate() {
            assert_eq!(
                d,
                expected[i] && !on_s[i],
                "node {i} after moving sample {s}"
            );
        }
    }
}
