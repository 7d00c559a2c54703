//! Run-time queries of baked irradiance volumes: what games embed.
//!
//! [`Volume`] wraps a validated `.irv` file in place (zero-copy), descends its octree to
//! the leaf holding a point and interpolates the leaf's corner samples. It is `no_std` +
//! `alloc` capable, `Send + Sync`, and allocates nothing per query.
//!
//! Every mode except [`Mode::Nearest`] is continuous everywhere in the volume, across
//! octree levels too: a leaf next to finer leaves interpolates with the samples they put
//! on its faces and edges (the file's links), as the talk prescribes, through a
//! hierarchical tent basis that makes the result exactly the fine side's on every shared
//! face (see [`Stencil`]). Invalid samples never contribute.
//!
//! Moving objects: [`Volume::object_lighting`] samples once at the centroid with the
//! gradient there and packs both into the 29 `vec4` of [`ObjectConstants`] for per-vertex
//! extrapolation, as the talk's demo lit its characters. Self-shadowing and bounce light
//! on rigid moving objects: [`prt`] (precomputed radiance transfer from `irv transfer`'s
//! `.irvt` files). Scripted objects: [`PathLighting`] reads a volume's samples along an
//! animation path by time. Many points:
//! [`Volume::sample_batch`]. On the GPU: `shaders/irv_sample.wgsl` computes the same
//! queries (checked against this crate by `irv-render`'s tests). From the command line:
//! `irv query`.
//!
//! # Performance
//! Where the CPU has AVX2, FMA, F16C and POPCNT (detected per volume) each query runs in
//! one function compiled for them, blending 8-float registers; elsewhere a portable loop
//! computes the same. A batch weights a block of eight points in one leaf lane by lane
//! (in AVX registers where those run) and finds the leaf's corners once per run; points
//! in different leaves (random points) descend the octree together, a level at a time,
//! and their data is prefetched a block ahead. Taylor on a link-free leaf blends its
//! corners in pairs (along each axis a pair's gradient weights are equal and opposite),
//! and a batch run blends two points per pass over a table of them. Use
//! [`sample_batch`](Volume::sample_batch) for many points, a [`Cursor`] for one object
//! moving coherently, and f16 coefficients where memory bandwidth bounds the queries.
//! What each costs, by query, mode and octree depth, and the commands that measure it
//! (`cargo xtask bench runtime`, `cargo xtask bench instructions`): `docs/BENCHMARKS.md`.
//!
//! # Conventions
//! Points are world-space metres in the glTF frame; results are radiance SH in irv's
//! convention (see `irv-sh`); `irradiance` convolves with the clamped cosine.

#![cfg_attr(not(feature = "std"), no_std)]

// The query's layers (descent, weights, corner kernel) are `inline(always)` only where
// debug assertions are off, i.e. in optimised builds: unoptimised, every inlined copy keeps
// its own stack slots (`sample_batch` once had a 2.3 MB frame and overflowed a 2 MiB
// thread), and with them forced inline the runtime's tests took 11 min to compile.

extern crate alloc;

use alloc::vec::Vec;
use core::slice;
use core::sync::atomic::{AtomicUsize, Ordering};

mod error;
mod hermite;
mod mode;
mod object;
mod path;
pub mod prt;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod simd;
mod stencil;

pub use error::RuntimeError;
pub use mode::Mode;
pub use object::{ObjectConstants, ObjectLighting};
pub use path::PathLighting;
pub use prt::{PrtConstants, PrtLighting, PrtObject};
pub use stencil::{MAX_LINKS, MAX_STENCIL, Stencil, StencilOf};

use irv_format::layout::{NO_CHILD, Node};
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;
use stencil::{CornerWeights, LANES, LaneWeights, Lanes, PointWeights};

/// The leaf cell holding a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    /// Node index in the octree.
    pub node: u32,
    /// World-space minimum corner of the cell.
    pub min: Vec3,
    /// Cell size.
    pub size: Vec3,
    /// Position of the (clamped) point inside the cell, each component in [0, 1].
    pub local: Vec3,
}

/// The leaf of an object's last query: [`Volume::sample_at_cursor`] reuses it while the
/// object stays inside, skipping the octree descent (a walking character stays in one
/// leaf for many frames). One per object; `Cursor::default()` starts empty. A cursor
/// belongs to one volume: using it with another is safe (it is checked) but useless.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cursor {
    leaf: Option<CursorLeaf>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct CursorLeaf {
    cell: LeafCell,
    /// The leaf takes the direct path (`Volume::direct`), kept so that a step inside it
    /// does not look the bit up again (~9 instructions of a cursor step).
    direct: bool,
    /// Which volume the leaf belongs to ([`Volume`]'s identity).
    volume: usize,
}

/// A leaf as `locate` found it, kept to test later points against it without a descent.
#[derive(Clone, Copy, Debug, PartialEq)]
struct LeafCell {
    node: u32,
    /// `2^level` and the cell's lattice coordinates at its level, as `locate` computes
    /// them, so the local coordinates come out bit for bit the same.
    scale: f32,
    cell: Vec3,
    min: Vec3,
    size: Vec3,
}

/// What the direct path's blend adds to its corners' values.
#[derive(Clone, Copy, PartialEq, Eq)]
enum CornerTerms {
    /// Nothing (trilinear).
    Values,
    /// Their gradients, each with its own weight (tricubic).
    Gradients,
    /// Their gradients with Taylor's weights, which along each axis are equal and
    /// opposite for the two corners of a pair on a direct leaf (`simd::paired_points`).
    Taylor,
}

/// Where a batch block's points lie.
#[derive(Clone, Copy)]
enum Located {
    /// All in one leaf (a path's usual block): the leaf, and the points' local
    /// coordinates lane by lane.
    Shared { cell: LeafCell, local: Lanes<3> },
    /// Each point's own leaf: a block that crosses leaves, the batch's first, or its
    /// short last one (of which only the first points are set).
    Each([Leaf; LANES]),
}

/// Where [`Volume::locate`]'s descent starts: the point in root cells, its root cell, its
/// lattice position in that cell and the root's node.
#[derive(Clone, Copy, Default)]
struct DescentStart {
    g: Vec3,
    root: [u32; 3],
    q: [u32; 3],
    root_node: u32,
}

/// Placeholder for a batch block's unset leaves.
const NO_LEAF: Leaf = Leaf {
    node: 0,
    min: Vec3::ZERO,
    size: Vec3::ZERO,
    local: Vec3::ZERO,
};

/// Points `start..start + LANES` of a batch as lanes; lanes past the end are zero.
#[inline(always)]
fn lanes_at(x: &[f32], y: &[f32], z: &[f32], start: usize) -> Lanes<3> {
    let mut p = [[0.0; LANES]; 3];
    for (p, c) in p.iter_mut().zip([x, y, z]) {
        match c.get(start..start + LANES) {
            Some(c) => p.copy_from_slice(c),
            None => {
                for (p, c) in p.iter_mut().zip(c.get(start..).unwrap_or(&[])) {
                    *p = *c;
                }
            }
        }
    }
    p
}

/// Radiance used outside the volume's bounds, blended in over a distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fallback<const N: usize> {
    /// The lighting far outside, e.g. the sky's SH.
    pub sh: ShRgb<N>,
    /// Distance outside the bounds (metres) over which the clamped boundary sample blends
    /// linearly into `sh`; at the boundary the volume's value is used unchanged.
    pub blend_distance: f32,
}

/// A validated volume, read in place.
#[derive(Clone, Debug)]
pub struct Volume<'a> {
    file: irv_format::Volume<'a>,
    min: Vec3,
    max: Vec3,
    root_cell: Vec3,
    inv_root_cell: Vec3,
    /// The coefficients in place when the file is f32 (the fast kernel's input).
    coefficients_f32: Option<&'a [f32]>,
    /// Or as binary16 bits when it is f16 (the same kernel, converting as it loads).
    coefficients_f16: Option<&'a [u16]>,
    /// Coefficients per sample.
    coefficient_count: usize,
    /// Every sample's gradients, sample-major, when every sample has them (no rank to
    /// look up per sample).
    all_gradients: Option<&'a [f32]>,
    dims: [u32; 3],
    /// Bit `i % 64` of word `i / 64` set: node `i` is a leaf whose queries blend its eight
    /// corners directly ([`direct_leaves`]). Found once here, one bit per node, so that
    /// a query reads one word instead of its leaf's eight validity flags, which lie
    /// scattered over the samples (a fifth of `sample`'s instructions on random points
    /// before, and on a volume whose validity outgrows L2, eight more cache misses).
    direct_leaves: Vec<u64>,
    /// The CPU has AVX2, FMA, F16C and POPCNT: queries run the `*_fused` entry points
    /// and the intrinsics kernels (`simd.rs`).
    fused: bool,
    /// Unique per [`Volume::new`] (clones share it: they read the same data), so a
    /// [`Cursor`] knows whether its leaf, and the verdict it keeps about it, belong to
    /// this volume, even one that reuses another's memory.
    id: usize,
}

/// Identities handed to volumes (unique until `usize::MAX` volumes have been made).
static NEXT_VOLUME_ID: AtomicUsize = AtomicUsize::new(1);

/// Bits of the fixed-point lattice `locate` descends on: one per possible level.
const LATTICE_BITS: u32 = irv_format::layout::MAX_LEVEL as u32;
const LATTICE: u32 = 1 << LATTICE_BITS;

const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<Volume<'static>>();
};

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
    fn gradient(&self, s: usize) -> Option<&'a [f32]> {
        match self.all_gradients {
            Some(all) => {
                let per = 9 * self.coefficient_count;
                all.get(s * per..(s + 1) * per)
            }
            None => self.file.gradient(s),
        }
    }

    /// Finds the leaf holding `p` (clamped to the bounds first).
    #[inline(always)]
    pub fn locate(&self, p: Vec3) -> Leaf {
        let from = self.descent_start(p);
        let nodes = self.file.nodes();
        let (mut node, mut level) = (from.root_node, 0);
        // Depth is bounded by the validated maximum level (<= 20).
        while let Some(child) = self.child(nodes, &from, node, level) {
            node = child;
            level += 1;
        }
        self.leaf_at(&from, node, level)
    }

    /// Where [`locate`](Self::locate)'s descent starts for `p`: its root cell and its
    /// position on the lattice.
    #[inline(always)]
    fn descent_start(&self, p: Vec3) -> DescentStart {
        let p = p.clamp(self.min, self.max);
        // Position in root cells, then a fixed-point lattice 2^20 finer (levels are at
        // most 20 deep): the descent reads one bit per axis and level, no float compares.
        let g = (p - self.min) * self.inv_root_cell;
        // The bounds clamp keeps g in [0, dims] (NaN clamps to 0), so truncation is floor.
        let mut root = trunc_non_negative(g);
        for a in 0..3 {
            root[a] = root[a].min(self.dims[a] - 1);
        }
        let r = Vec3::new(root[0] as f32, root[1] as f32, root[2] as f32);
        let mut q = trunc_non_negative((g - r) * LATTICE as f32);
        for q in &mut q {
            *q = (*q).min(LATTICE - 1);
        }
        DescentStart {
            g,
            root,
            q,
            root_node: root[0] + self.dims[0] * (root[1] + self.dims[1] * root[2]),
        }
    }

    /// The child of `node` (at `level`) on `from`'s way down, or `None` at a leaf.
    #[inline(always)]
    fn child(&self, nodes: &[Node], from: &DescentStart, node: u32, level: u32) -> Option<u32> {
        let first = nodes[node as usize].first_child;
        if first == NO_CHILD {
            return None;
        }
        let (q, shift) = (from.q, LATTICE_BITS - 1 - level);
        let octant = (q[0] >> shift & 1) | (q[1] >> shift & 1) << 1 | (q[2] >> shift & 1) << 2;
        Some(first + octant)
    }

    /// The leaf `node` at `level` that `from`'s descent ended in, with the point in it.
    #[inline(always)]
    fn leaf_at(&self, from: &DescentStart, node: u32, level: u32) -> Leaf {
        let scale = (1u32 << level) as f32;
        // 2^-level exactly, without a division.
        let size = self.root_cell * f32::from_bits((127 - level) << 23);
        let mut cell = Vec3::ZERO;
        for a in 0..3 {
            cell[a] = (from.root[a] as f32) * scale + (from.q[a] >> (LATTICE_BITS - level)) as f32;
        }
        let min = self.min + cell * size;
        let local = (from.g * scale - cell).clamp(Vec3::ZERO, Vec3::ONE);
        Leaf {
            node,
            min,
            size,
            local,
        }
    }

    /// [`locate`](Self::locate) for `points` at once, descending them a level at a time
    /// together: the nodes one level reads are independent loads, so the cache misses of
    /// points far apart overlap instead of waiting one descent after another.
    #[inline(always)]
    fn locate_together(&self, points: &[Vec3]) -> [Leaf; LANES] {
        let nodes = self.file.nodes();
        let count = points.len().min(LANES);
        let mut from = [DescentStart::default(); LANES];
        let mut node = [0u32; LANES];
        for j in 0..count {
            from[j] = self.descent_start(points[j]);
            node[j] = from[j].root_node;
        }
        let mut level = [0u32; LANES];
        // Depth is bounded by the validated maximum level (<= 20); points already at their
        // leaf re-read its node (cached) rather than branch on a mask.
        loop {
            let mut descended = false;
            for j in 0..count {
                if let Some(child) = self.child(nodes, &from[j], node[j], level[j]) {
                    node[j] = child;
                    level[j] += 1;
                    descended = true;
                }
            }
            if !descended {
                break;
            }
        }
        let mut leaves = [NO_LEAF; LANES];
        for j in 0..count {
            leaves[j] = self.leaf_at(&from[j], node[j], level[j]);
        }
        leaves
    }

    /// The samples `p` is interpolated from under `mode` and their weights: the leaf's
    /// corners and the links whose tents reach `p`. What [`sample`](Self::sample)
    /// applies; also useful for debug views.
    pub fn stencil(&self, p: Vec3, mode: Mode) -> Stencil {
        let leaf = self.locate(p);
        self.build::<MAX_STENCIL>(&leaf, p, mode)
    }

    fn build<const C: usize>(&self, leaf: &Leaf, p: Vec3, mode: Mode) -> StencilOf<C> {
        let node = &self.file.nodes()[leaf.node as usize];
        let p = p.clamp(self.min, self.max);
        StencilOf::<C>::build(&self.file, leaf.node, node, leaf.local, leaf.size, p, mode)
    }

    /// Radiance SH at `p` with `N` coefficients (bands beyond the file's are zero).
    /// Points outside the bounds use the boundary value.
    #[inline]
    pub fn sample<const N: usize>(&self, p: Vec3, mode: Mode) -> ShRgb<N> {
        // Queries write their result through a reference to the caller's value, so the
        // blend's registers are stored once, where the value lives: a returned local
        // would leave a copy whose loads straddle those stores and stall forwarding.
        let mut out = ShRgb::<N>::ZERO;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused {
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`).
            unsafe { self.sample_fused::<N>(p, mode, &mut out) };
            return out;
        }
        self.sample_impl::<N>(p, mode, &mut out);
        out
    }

    /// [`sample`](Self::sample) compiled for AVX2 + FMA + F16C + POPCNT: the descent, the
    /// weights and the blend in one function, the blend's registers never leaving it.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma,f16c,popcnt")]
    fn sample_fused<const N: usize>(&self, p: Vec3, mode: Mode, out: &mut ShRgb<N>) {
        self.sample_impl::<N>(p, mode, out)
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn sample_impl<const N: usize>(&self, p: Vec3, mode: Mode, out: &mut ShRgb<N>) {
        let leaf = self.locate(p);
        self.sample_in_into::<N>(&leaf, p, mode, out)
    }

    /// [`sample`](Self::sample) through a per-object [`Cursor`]: while `p` stays in the
    /// leaf of the cursor's last query, the descent is skipped. The result equals
    /// `sample(p, mode)` (bit for bit away from cell faces; on a face the two sides'
    /// values agree to rounding, as the modes are continuous).
    #[inline]
    pub fn sample_at_cursor<const N: usize>(
        &self,
        cursor: &mut Cursor,
        p: Vec3,
        mode: Mode,
    ) -> ShRgb<N> {
        let mut out = ShRgb::<N>::ZERO;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused {
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`).
            unsafe { self.sample_at_cursor_fused::<N>(cursor, p, mode, &mut out) };
            return out;
        }
        self.sample_at_cursor_impl::<N>(cursor, p, mode, &mut out);
        out
    }

    /// [`sample_at_cursor`](Self::sample_at_cursor) compiled for AVX2 + FMA + F16C + POPCNT.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma,f16c,popcnt")]
    fn sample_at_cursor_fused<const N: usize>(
        &self,
        cursor: &mut Cursor,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        self.sample_at_cursor_impl::<N>(cursor, p, mode, out)
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn sample_at_cursor_impl<const N: usize>(
        &self,
        cursor: &mut Cursor,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        if let Some((leaf, node, direct)) = self.cursor_leaf(cursor, p) {
            return self.sample_leaf_into::<N>(&leaf, node, direct, p, mode, out);
        }
        let leaf = self.locate(p);
        let node = &self.file.nodes()[leaf.node as usize];
        let direct = self.direct(leaf.node);
        cursor.leaf = Some(CursorLeaf {
            cell: self.leaf_cell(&leaf, node),
            direct,
            volume: self.id,
        });
        self.sample_leaf_into::<N>(&leaf, node, direct, p, mode, out)
    }

    /// What later queries need to test points against `leaf` (whose node is `node`).
    #[inline(always)]
    fn leaf_cell(&self, leaf: &Leaf, node: &Node) -> LeafCell {
        LeafCell {
            node: leaf.node,
            scale: (1u32 << node.level as u32) as f32,
            cell: ((leaf.min - self.min) / leaf.size).round(),
            min: leaf.min,
            size: leaf.size,
        }
    }

    /// `p` located in `c`, if it lies in that leaf (faces included): the same local
    /// coordinates `locate` computes, without the descent.
    #[inline(always)]
    fn within(&self, c: &LeafCell, p: Vec3) -> Option<Leaf> {
        let g = (p.clamp(self.min, self.max) - self.min) * self.inv_root_cell;
        let local = g * c.scale - c.cell;
        (local.cmpge(Vec3::ZERO).all() && local.cmple(Vec3::ONE).all()).then_some(Leaf {
            node: c.node,
            min: c.min,
            size: c.size,
            local,
        })
    }

    /// The cursor's leaf with `p`'s position in it, its node and whether it takes the
    /// direct path, if `p` is still inside.
    #[inline(always)]
    fn cursor_leaf(&self, cursor: &Cursor, p: Vec3) -> Option<(Leaf, &'a Node, bool)> {
        // The volume's identity, and a bounds check so that even a forged cursor never
        // indexes out of range.
        let c = cursor.leaf?;
        let node = self.file.nodes().get(c.cell.node as usize)?;
        if c.volume != self.id || node.first_child != NO_CHILD {
            return None;
        }
        Some((self.within(&c.cell, p)?, node, c.direct))
    }

    /// Whether queries in leaf `node` blend its corners directly ([`direct_leaves`]).
    #[inline(always)]
    fn direct(&self, node: u32) -> bool {
        self.direct_leaves
            .get(node as usize / 64)
            .is_some_and(|w| (w >> (node % 64)) & 1 == 1)
    }

    /// [`sample`](Self::sample) for a point already located in `leaf`, into `out`.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn sample_in_into<const N: usize>(&self, leaf: &Leaf, p: Vec3, mode: Mode, out: &mut ShRgb<N>) {
        let node = &self.file.nodes()[leaf.node as usize];
        self.sample_leaf_into(leaf, node, self.direct(leaf.node), p, mode, out)
    }

    /// [`sample_in_into`](Self::sample_in_into) with the leaf's node and its
    /// [`direct`](Self::direct) verdict at hand.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn sample_leaf_into<const N: usize>(
        &self,
        leaf: &Leaf,
        node: &Node,
        direct: bool,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        // Most leaves have no links and eight valid, traced corners: blend them directly
        // (the same weights the stencil would give, without building one).
        if direct && matches!(mode, Mode::Trilinear | Mode::Taylor | Mode::Tricubic) {
            let mut w = stencil::trilinear_all(leaf.local);
            if mode == Mode::Trilinear {
                let weights = PointWeights {
                    w: &w,
                    d: &stencil::NO_STEPS,
                };
                return self.corners_into::<N, _>(
                    &node.corners,
                    &weights,
                    CornerTerms::Values,
                    slice::from_mut(out),
                );
            }
            let p = p.clamp(self.min, self.max);
            let corners = stencil::corner_positions(self.file.positions(), node);
            let mut gw = stencil::taylor_weights(&w, p, &corners);
            if mode == Mode::Tricubic {
                // Files where every sample has gradients need no lookup per corner.
                let with_gradient = match self.all_gradients {
                    Some(_) => 0xff,
                    None => stencil::gradient_mask(&self.file, node),
                };
                if let Some((dv, dg)) = stencil::hermite_correction(
                    leaf.local,
                    leaf.size,
                    node.junctions,
                    with_gradient,
                    &w,
                    &gw,
                ) {
                    for k in 0..8 {
                        w[k] += dv[k];
                        gw[k] += dg[k];
                    }
                }
            }
            let weights = PointWeights { w: &w, d: &gw };
            let terms = match mode {
                Mode::Taylor => CornerTerms::Taylor,
                _ => CornerTerms::Gradients,
            };
            return self.corners_into::<N, _>(&node.corners, &weights, terms, slice::from_mut(out));
        }
        self.sample_general_into(leaf, p, mode, out);
    }

    /// Leaves with links or invalid corners, and the nearest and inverse-distance modes:
    /// through a stencil. Kept out of line so its large stack frame does not burden the
    /// fast path above.
    #[inline(never)]
    fn sample_general_into<const N: usize>(
        &self,
        leaf: &Leaf,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        let node = &self.file.nodes()[leaf.node as usize];
        if node.link_count == 0 {
            self.apply_into(&self.build::<8>(leaf, p, mode), out)
        } else {
            self.apply_into(&self.build::<MAX_STENCIL>(leaf, p, mode), out)
        }
    }

    /// Applies a stencil: `Σ w·value + Σ g·∇value` per coefficient.
    pub fn apply<const N: usize, const C: usize>(&self, st: &StencilOf<C>) -> ShRgb<N> {
        let mut out = ShRgb::<N>::ZERO;
        self.apply_into(st, &mut out);
        out
    }

    /// [`apply`](Self::apply) into `out`.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn apply_into<const N: usize, const C: usize>(&self, st: &StencilOf<C>, out: &mut ShRgb<N>) {
        let len = st.len.min(C);
        self.accumulate_into::<N, false>(
            &st.samples[..len],
            &st.weights[..len],
            st.uses_gradients.then_some(&st.gradient_weights[..len]),
            out,
        )
    }

    /// The direct path's blend of a leaf's eight valid corners: `weights`' point `j`
    /// into `out[j]`, with the `terms` given, the checks done once. The corner kernel
    /// where the CPU has it (inlined: the callers are the `*_fused` entry points or run
    /// the portable kernel), the general one otherwise.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn corners_into<const N: usize, W: CornerWeights>(
        &self,
        corners: &[u32; 8],
        weights: &W,
        terms: CornerTerms,
        out: &mut [ShRgb<N>],
    ) {
        let gradients = terms != CornerTerms::Values;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused && simd::supports(N) {
            let paired = terms == CornerTerms::Taylor;
            let gradients = gradients.then_some(self);
            let nb = self.coefficient_count;
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`), and
            // optimised builds inline this only into functions compiled with them.
            let done = unsafe {
                match (self.coefficients_f32, self.coefficients_f16) {
                    (Some(all), _) => simd::blend_corners::<N, _, W>(
                        all, nb, corners, weights, gradients, paired, out,
                    ),
                    (None, Some(all)) => simd::blend_corners::<N, _, W>(
                        simd::HalfLanes(all),
                        nb,
                        corners,
                        weights,
                        gradients,
                        paired,
                        out,
                    ),
                    _ => false,
                }
            };
            if done {
                return;
            }
        }
        for j in weights.points() {
            let Some(out) = out.get_mut(j) else { break };
            let (mut w, mut gw) = ([0.0; 8], [Vec3::ZERO; 8]);
            for c in 0..8 {
                w[c] = weights.weight(j, c);
                gw[c] = weights.step(j, c);
            }
            self.accumulate_into::<N, true>(corners, &w, gradients.then_some(&gw[..]), out)
        }
    }

    /// The kernel every query ends in: `Σ w·value + Σ g·∇value` over the samples, into
    /// `out` (every coefficient written). `INLINE`: the caller is compiled for the fused
    /// features (one of the `*_fused` entry points), so the intrinsics kernel is inlined
    /// into it; otherwise it is called out of line.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn accumulate_into<const N: usize, const INLINE: bool>(
        &self,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        out: &mut ShRgb<N>,
    ) {
        let nb = self.coefficient_count;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused && simd::supports(N) && nb >= N {
            let gradients = gradient_weights.map(|g| (self, g));
            let acc = simd::coefficients_mut(out);
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`).
            unsafe {
                if let Some(all) = self.coefficients_f32 {
                    return if INLINE {
                        simd::blend::<N, _>(all, nb, samples, weights, gradients, acc)
                    } else {
                        simd::blend_fused::<N, _>(all, nb, samples, weights, gradients, acc)
                    };
                } else if let Some(all) = self.coefficients_f16 {
                    let all = simd::HalfLanes(all);
                    return if INLINE {
                        simd::blend::<N, _>(all, nb, samples, weights, gradients, acc)
                    } else {
                        simd::blend_fused::<N, _>(all, nb, samples, weights, gradients, acc)
                    };
                }
            }
        }
        let acc = match (self.coefficients_f32, self.coefficients_f16) {
            (Some(all), _) if nb >= N => {
                self.accumulate_f32::<N, _>(all, samples, weights, gradient_weights, nb)
            }
            (None, Some(all)) if nb >= N => {
                self.accumulate_f32::<N, _>(Halves(all), samples, weights, gradient_weights, nb)
            }
            _ => self.accumulate_any::<N>(samples, weights, gradient_weights, nb),
        };
        for (o, a) in out.coeffs.iter_mut().zip(&acc) {
            *o = Vec3::from_array(*a);
        }
    }

    /// f32 (or f16) files with at least `N` coefficients: the `3N` floats as 8-float
    /// chunks (two SSE / NEON registers or one AVX register) with constant trip counts, so
    /// the accumulators stay in registers whatever the inliner decides.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn accumulate_f32<const N: usize, C: DenseCoefficients>(
        &self,
        all: C,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        nb: usize,
    ) -> [[f32; 3]; N] {
        // Chunks of 8 floats with constant trip counts: two SSE or one AVX register each.
        let mut acc = [[0.0f32; 8]; N];
        let full = 3 * N / 8;
        let tail = 3 * N - 8 * full;
        for (j, (&s, &w)) in samples.iter().zip(weights).enumerate() {
            let s = s as usize;
            // Sample indices were validated against the sample count.
            let at = s * 3 * nb;
            if w != 0.0 && at + 3 * N <= all.len() {
                for k in 0..full {
                    let c = all.chunk(at + 8 * k);
                    for l in 0..8 {
                        acc[k][l] += w * c[l];
                    }
                }
                for r in 0..tail {
                    acc[full][r] += w * all.one(at + 8 * full + r);
                }
            }
            if let Some(gw) = gradient_weights
                && let Some(g) = self.gradient(s)
            {
                // One block per axis, laid out like the coefficients.
                let d = gw[j];
                let (gx, gy, gz) = (
                    &g[..3 * N],
                    &g[3 * nb..3 * nb + 3 * N],
                    &g[6 * nb..6 * nb + 3 * N],
                );
                for k in 0..full {
                    let x: &[f32; 8] = gx[8 * k..8 * k + 8].try_into().unwrap_or(&[0.0; 8]);
                    let y: &[f32; 8] = gy[8 * k..8 * k + 8].try_into().unwrap_or(&[0.0; 8]);
                    let z: &[f32; 8] = gz[8 * k..8 * k + 8].try_into().unwrap_or(&[0.0; 8]);
                    for l in 0..8 {
                        acc[k][l] += d.x * x[l] + d.y * y[l] + d.z * z[l];
                    }
                }
                for r in 0..tail {
                    let k = 8 * full + r;
                    acc[full][r] += d.x * gx[k] + d.y * gy[k] + d.z * gz[k];
                }
            }
        }
        let mut out = [[0.0f32; 3]; N];
        let flat = out.as_flattened_mut();
        for k in 0..full {
            flat[8 * k..8 * k + 8].copy_from_slice(&acc[k]);
        }
        for r in 0..tail {
            flat[8 * full + r] = acc[full][r];
        }
        out
    }

    /// Any encoding and band count: each sample's lowest `min(N, bands²)` coefficients
    /// decoded at once into a stack buffer (one pass over its bytes, which 8-bit
    /// coefficients need anyway: they are scaled by the sample's L0), then accumulated.
    fn accumulate_any<const N: usize>(
        &self,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        nb: usize,
    ) -> [[f32; 3]; N] {
        let count = nb.min(N);
        let mut acc = [[0.0f32; 3]; N];
        let mut decoded = [[0.0f32; 3]; N];
        for (j, (&s, &w)) in samples.iter().zip(weights).enumerate() {
            let s = s as usize;
            if w != 0.0
                && self
                    .file
                    .sample_coefficients(s, &mut decoded.as_flattened_mut()[..3 * count])
            {
                for (a, c) in acc.iter_mut().zip(&decoded).take(count) {
                    for k in 0..3 {
                        a[k] += w * c[k];
                    }
                }
            }
            if let Some(gw) = gradient_weights
                && let Some(g) = self.gradient(s)
            {
                let d = gw[j];
                for (i, a) in acc.iter_mut().enumerate().take(count) {
                    for c in 0..3 {
                        let k = 3 * i + c;
                        a[c] += d.x * g[k] + d.y * g[3 * nb + k] + d.z * g[6 * nb + k];
                    }
                }
            }
        }
        acc
    }

    /// Like [`sample`](Self::sample), blending into `fallback` outside the bounds.
    pub fn sample_with_fallback<const N: usize>(
        &self,
        p: Vec3,
        mode: Mode,
        fallback: &Fallback<N>,
    ) -> ShRgb<N> {
        let inside = self.sample::<N>(p, mode);
        let outside = (p - p.clamp(self.min, self.max)).length();
        if outside <= 0.0 {
            return inside;
        }
        let t = if fallback.blend_distance > 0.0 {
            (outside / fallback.blend_distance).min(1.0)
        } else {
            1.0
        };
        inside.lerp(&fallback.sh, t)
    }

    /// Irradiance at `p` for a surface with unit normal `n`, from L2 (or fewer) bands.
    pub fn irradiance(&self, p: Vec3, n: Vec3, mode: Mode) -> Vec3 {
        self.sample::<9>(p, mode).irradiance(n)
    }

    /// Samples many points at once, given as structure-of-arrays coordinates, into
    /// `out` (all four slices the same length). The same results as
    /// [`sample`](Self::sample) per point, faster where memory is the limit: points are located a
    /// block ahead (reusing the previous leaf while the next point is still in it, as
    /// along a path) and that block's sample data is prefetched while the current block
    /// is computed, so the cache misses of random points overlap instead of adding up.
    /// A block whose eight points all lie in the previous point's leaf (most blocks along
    /// a path) is tested, weighted and blended lane by lane, the leaf's checks done once;
    /// results still equal `sample`'s bit for bit away from cell faces.
    pub fn sample_batch<const N: usize>(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        mode: Mode,
        out: &mut [ShRgb<N>],
    ) -> Result<(), RuntimeError> {
        let n = out.len();
        if x.len() != n || y.len() != n || z.len() != n {
            return Err(RuntimeError::BatchLength {
                x: x.len(),
                y: y.len(),
                z: z.len(),
                out: n,
            });
        }
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused {
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`).
            unsafe { self.sample_batch_fused::<N>(x, y, z, mode, out) };
            return Ok(());
        }
        self.sample_batch_impl::<N>(x, y, z, mode, out);
        Ok(())
    }

    /// [`sample_batch`](Self::sample_batch) compiled for AVX2 + FMA + F16C + POPCNT.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma,f16c,popcnt")]
    fn sample_batch_fused<const N: usize>(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        mode: Mode,
        out: &mut [ShRgb<N>],
    ) {
        self.sample_batch_impl::<N>(x, y, z, mode, out)
    }

    /// The batch's body; the slices have equal lengths.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn sample_batch_impl<const N: usize>(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        mode: Mode,
        out: &mut [ShRgb<N>],
    ) {
        let n = out.len();
        let mut blocks = [Located::Each([NO_LEAF; LANES]); 2];
        let mut prev: Option<LeafCell> = None;
        let gradients = matches!(mode, Mode::Taylor | Mode::Tricubic);
        let nodes = self.file.nodes();
        if n > 0 {
            blocks[0] = self.locate_block(x, y, z, 0, &mut prev, gradients);
        }
        for (b, start) in (0..n).step_by(LANES).enumerate() {
            // Located a block ahead, so that a new leaf's data is prefetched while this
            // block is computed.
            if start + LANES < n {
                // Where blocks cross leaves (random points), the root nodes of the block
                // after next are asked for too, so that locating the next block does not
                // wait on them: random batches at depth 0 took ~0.77x the time.
                if matches!(blocks[b % 2], Located::Each(_)) {
                    self.prefetch_roots(x, y, z, start + 2 * LANES);
                }
                blocks[(b + 1) % 2] =
                    self.locate_block(x, y, z, start + LANES, &mut prev, gradients);
            }
            let end = (start + LANES).min(n);
            let out = &mut out[start..end];
            // Runs of points in one direct leaf (along a path, mostly whole blocks):
            // weights lane by lane and the leaf's checks once per run.
            let lanes = matches!(mode, Mode::Trilinear | Mode::Taylor);
            match &blocks[b % 2] {
                Located::Shared { cell, local } => {
                    let node = &nodes[cell.node as usize];
                    let direct = self.direct(cell.node);
                    if lanes && direct {
                        self.lanes_into(node, local, 0..out.len(), (x, y, z, start), mode, out);
                    } else {
                        for (j, out) in out.iter_mut().enumerate() {
                            let leaf = Leaf {
                                node: cell.node,
                                min: cell.min,
                                size: cell.size,
                                local: Vec3::new(local[0][j], local[1][j], local[2][j]),
                            };
                            let i = start + j;
                            let p = Vec3::new(x[i], y[i], z[i]);
                            self.sample_leaf_into::<N>(&leaf, node, direct, p, mode, out);
                        }
                    }
                }
                Located::Each(leaves) => {
                    let leaves = &leaves[..out.len()];
                    let mut j = 0;
                    while j < leaves.len() {
                        let at = leaves[j].node;
                        let run = j + leaves[j..].iter().take_while(|l| l.node == at).count();
                        let node = &nodes[at as usize];
                        let direct = self.direct(at);
                        if lanes && direct && run - j > 1 {
                            let mut local = [[0.0; LANES]; 3];
                            for (k, leaf) in leaves.iter().enumerate().take(run).skip(j) {
                                for (a, l) in local.iter_mut().enumerate() {
                                    l[k] = leaf.local[a];
                                }
                            }
                            self.lanes_into(node, &local, j..run, (x, y, z, start), mode, out);
                        } else {
                            for k in j..run {
                                let i = start + k;
                                let p = Vec3::new(x[i], y[i], z[i]);
                                let out = &mut out[k];
                                self.sample_leaf_into::<N>(&leaves[k], node, direct, p, mode, out);
                            }
                        }
                        j = run;
                    }
                }
            }
        }
    }

    /// The direct path for points `points` of a batch block in leaf `node` (trilinear or
    /// Taylor), their local coordinates given lane by lane: weights lane by lane, then the
    /// corner kernel over the points. `batch` is the batch's coordinates and the block's
    /// start (Taylor reads the points).
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn lanes_into<const N: usize>(
        &self,
        node: &Node,
        local: &Lanes<3>,
        points: core::ops::Range<usize>,
        batch: (&[f32], &[f32], &[f32], usize),
        mode: Mode,
        out: &mut [ShRgb<N>],
    ) {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused {
            let (x, y, z, start) = batch;
            // SAFETY: as in `block_within`.
            let w = unsafe { simd::block_trilinear(local) };
            if mode == Mode::Trilinear {
                let weights = LaneWeights {
                    points,
                    w: &w,
                    d: &stencil::NO_LANE_STEPS,
                };
                return self.corners_into::<N, _>(
                    &node.corners,
                    &weights,
                    CornerTerms::Values,
                    out,
                );
            }
            // SAFETY: as in `block_within`.
            if let Some(p) = unsafe { simd::block_points(x, y, z, start, self.min, self.max) } {
                let corners = stencil::corner_positions(self.file.positions(), node);
                // SAFETY: as in `block_within`.
                let d = unsafe { simd::block_taylor(&w, &p, &corners) };
                let weights = LaneWeights {
                    points,
                    w: &w,
                    d: &d,
                };
                return self.corners_into::<N, _>(
                    &node.corners,
                    &weights,
                    CornerTerms::Taylor,
                    out,
                );
            }
        }
        let w = stencil::trilinear_lanes(local);
        if mode == Mode::Trilinear {
            let weights = LaneWeights {
                points,
                w: &w,
                d: &stencil::NO_LANE_STEPS,
            };
            self.corners_into::<N, _>(&node.corners, &weights, CornerTerms::Values, out);
        } else {
            let (x, y, z, start) = batch;
            let p = self.clamp_lanes(lanes_at(x, y, z, start));
            let corners = stencil::corner_positions(self.file.positions(), node);
            let d = stencil::taylor_lanes(&w, &p, &corners);
            let weights = LaneWeights {
                points,
                w: &w,
                d: &d,
            };
            self.corners_into::<N, _>(&node.corners, &weights, CornerTerms::Taylor, out);
        }
    }

    /// Locates the batch's points from `start` (a block of [`LANES`] or what is left):
    /// all in `prev`, the previous point's leaf, tested lane by lane (a path's usual
    /// block), or else point by point, each first against the previous point's leaf as
    /// a cursor does. A new leaf's data is prefetched.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn locate_block(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        start: usize,
        prev: &mut Option<LeafCell>,
        gradients: bool,
    ) -> Located {
        let end = (start + LANES).min(x.len());
        if end - start == LANES
            && let Some(c) = prev
            && let Some(local) = self.block_within(c, (x, y, z, start))
        {
            return Located::Shared { cell: *c, local };
        }
        let nodes = self.file.nodes();
        let mut leaves = [NO_LEAF; LANES];
        // The block's first point outside the previous leaf is located alone, so that the
        // points after it are tested against its leaf (a path enters a new leaf once per
        // block); later points outside it are located together (random points).
        let mut first_left = false;
        let mut rest = [Vec3::ZERO; LANES];
        let mut rest_at = [0usize; LANES];
        let mut rest_count = 0;
        for (j, i) in (start..end).enumerate() {
            let p = Vec3::new(x[i], y[i], z[i]);
            if let Some(leaf) = prev.and_then(|c| self.within(&c, p)) {
                leaves[j] = leaf;
            } else if !first_left {
                first_left = true;
                let leaf = self.locate(p);
                // A new leaf: its data is likely cold.
                if prev.is_none_or(|c| c.node != leaf.node) {
                    self.prefetch(leaf.node, gradients);
                }
                *prev = Some(self.leaf_cell(&leaf, &nodes[leaf.node as usize]));
                leaves[j] = leaf;
            } else {
                rest[rest_count] = p;
                rest_at[rest_count] = j;
                rest_count += 1;
            }
        }
        if rest_count > 0 {
            let found = self.locate_together(&rest[..rest_count]);
            let mut last = prev.map(|c| c.node);
            for (leaf, &j) in found.iter().zip(&rest_at).take(rest_count) {
                if last != Some(leaf.node) {
                    self.prefetch(leaf.node, gradients);
                }
                last = Some(leaf.node);
                leaves[j] = *leaf;
            }
            // The next block starts from the leaf of this one's last point.
            if rest_at[rest_count - 1] == end - start - 1 {
                let leaf = &found[rest_count - 1];
                *prev = Some(self.leaf_cell(leaf, &nodes[leaf.node as usize]));
            }
        }
        Located::Each(leaves)
    }

    /// [`within_lanes`](Self::within_lanes) for the [`LANES`] points of a batch from
    /// `start` (`batch`: the coordinates and `start`), in AVX registers where the fused
    /// kernel runs (the same values).
    #[inline(always)]
    fn block_within(
        &self,
        c: &LeafCell,
        batch: (&[f32], &[f32], &[f32], usize),
    ) -> Option<Lanes<3>> {
        let (x, y, z, start) = batch;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused {
            // SAFETY: `fused` is set only where the CPU has the features
            // (`fused_available`); this is inlined into `sample_batch_fused` (or into the
            // portable entry point, where `fused` is false).
            return unsafe {
                let p = simd::block_points(x, y, z, start, self.min, self.max)?;
                simd::block_within(&p, self.min, self.inv_root_cell, c.scale, c.cell)
            };
        }
        self.within_lanes(c, lanes_at(x, y, z, start))
    }

    /// [`within`](Self::within) for [`LANES`] points at once (`p[axis][j]`): their local
    /// coordinates in `c` when every one lies in it, computed with the same operations
    /// lane by lane (so bit for bit what `within` gives each).
    #[inline(always)]
    fn within_lanes(&self, c: &LeafCell, p: Lanes<3>) -> Option<Lanes<3>> {
        let p = self.clamp_lanes(p);
        let mut local = [[0.0; LANES]; 3];
        let mut inside = [1u32; LANES];
        for a in 0..3 {
            let g = stencil::lanes_mul(
                stencil::lanes_sub(p[a], [self.min[a]; LANES]),
                [self.inv_root_cell[a]; LANES],
            );
            local[a] =
                stencil::lanes_sub(stencil::lanes_mul(g, [c.scale; LANES]), [c.cell[a]; LANES]);
            for j in 0..LANES {
                // NaN counts as outside, as in `within`.
                let t = local[a][j];
                inside[j] &= (t >= 0.0) as u32 & (t <= 1.0) as u32;
            }
        }
        let mut all = 1;
        for i in inside {
            all &= i;
        }
        (all == 1).then_some(local)
    }

    /// `p` clamped to the bounds lane by lane, as `Vec3::clamp` does per point.
    #[inline(always)]
    fn clamp_lanes(&self, p: Lanes<3>) -> Lanes<3> {
        let mut out = [[0.0; LANES]; 3];
        for a in 0..3 {
            let (lo, hi) = (self.min[a], self.max[a]);
            for j in 0..LANES {
                out[a][j] = p[a][j].max(lo).min(hi);
            }
        }
        out
    }

    /// Asks for the root nodes of the batch's points from `start` (a block, or what is
    /// left), where [`locate`](Self::locate)'s descent starts, without reading a node.
    #[inline(always)]
    fn prefetch_roots(&self, x: &[f32], y: &[f32], z: &[f32], start: usize) {
        let end = (start + LANES).min(x.len()).min(y.len()).min(z.len());
        let nodes = self.file.nodes().as_ptr().cast::<u8>();
        let size = core::mem::size_of::<Node>();
        for i in start..end {
            let node = self.descent_start(Vec3::new(x[i], y[i], z[i])).root_node;
            prefetch_bytes(nodes.wrapping_add(node as usize * size), size);
        }
    }

    /// Asks for the cache lines a query in `node` will read (a hint: it never faults).
    /// The addresses come from the whole arrays and the corner index, without slicing
    /// per sample: a prefetch needs no bounds check, and the slicing took ~10x the
    /// instructions of the prefetches themselves (callgrind, random batches).
    #[inline]
    fn prefetch(&self, node: u32, gradients: bool) {
        let Some(n) = self.file.nodes().get(node as usize) else {
            return;
        };
        let count = self.coefficient_count;
        let values = match (self.coefficients_f32, self.coefficients_f16) {
            (Some(v), _) => Some((v.as_ptr().cast::<u8>(), 3 * count * 4)),
            (None, Some(h)) => Some((h.as_ptr().cast::<u8>(), 3 * count * 2)),
            (None, None) => None,
        };
        // A direct leaf's queries never read its corners' validity.
        let validity = (!self.direct(node)).then(|| self.file.validity().as_ptr());
        let positions = self.file.positions().as_ptr().cast::<u8>();
        let all_gradients = self.all_gradients.map(|g| g.as_ptr().cast::<u8>());
        for &s in &n.corners {
            let s = s as usize;
            if let Some((base, per)) = values {
                prefetch_bytes(base.wrapping_add(s * per), per);
            }
            if let Some(validity) = validity {
                prefetch_bytes(validity.wrapping_add(s), 1);
            }
            if gradients {
                match all_gradients {
                    Some(g) => prefetch_bytes(g.wrapping_add(s * 9 * count * 4), 9 * count * 4),
                    None => {
                        if let Some(g) = self.file.gradient(s) {
                            prefetch_slice(g);
                        }
                    }
                }
                let position = core::mem::size_of::<[f32; 3]>();
                prefetch_bytes(positions.wrapping_add(s * position), position);
            }
        }
    }
}

/// [`Volume::direct_leaves`]: a bit per node of `file`, set for the leaves whose queries
/// take the direct path: [`leaf_is_direct`], and every corner at its cell's corner to
/// rounding ([`corners_on_cell`]). The format's octree builder puts them there; a file
/// may not, and Taylor's blend on the direct path pairs the corners' gradient terms on
/// that condition (`simd::paired_points`). The octree is walked from its roots to know
/// each leaf's cell.
fn direct_leaves(file: &irv_format::Volume<'_>) -> Vec<u64> {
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
fn corners_on_cell(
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
fn leaf_is_direct(node: &Node, validity: &[u8]) -> bool {
    node.first_child == NO_CHILD
        && node.link_count == 0
        && node.corners.iter().all(|&c| {
            validity
                .get(c as usize)
                .is_some_and(|&f| stencil::usable(f, false))
        })
}

/// `v as u32` per component for `v` in `[0, 2^31)`, in one SSE2 conversion on x86-64
/// instead of three saturating ones (a quarter of `locate`'s instructions otherwise).
#[inline(always)]
fn trunc_non_negative(v: Vec3) -> [u32; 3] {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{
            _mm_cvtsi128_si32, _mm_cvttps_epi32, _mm_setr_ps, _mm_shuffle_epi32,
        };
        // SAFETY: SSE and SSE2 are part of the x86-64 baseline; these touch no memory.
        unsafe {
            let i = _mm_cvttps_epi32(_mm_setr_ps(v.x, v.y, v.z, 0.0));
            [
                _mm_cvtsi128_si32(i) as u32,
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<0b01_01_01_01>(i)) as u32,
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<0b10_10_10_10>(i)) as u32,
            ]
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    [v.x as u32, v.y as u32, v.z as u32]
}

/// Coefficients the dense kernel reads: f32 in place, or f16 converted on load. Callers
/// check `at + 8 <= len()` (`at < len()` for `one`).
trait DenseCoefficients: Copy {
    fn len(&self) -> usize;
    fn chunk(&self, at: usize) -> [f32; 8];
    fn one(&self, at: usize) -> f32;
}

impl DenseCoefficients for &[f32] {
    #[inline(always)]
    fn len(&self) -> usize {
        <[f32]>::len(self)
    }
    #[inline(always)]
    fn chunk(&self, at: usize) -> [f32; 8] {
        self[at..at + 8].try_into().unwrap_or([0.0; 8])
    }
    #[inline(always)]
    fn one(&self, at: usize) -> f32 {
        self[at]
    }
}

/// f16 coefficients, converted as they are loaded.
#[derive(Clone, Copy)]
struct Halves<'a>(&'a [u16]);

impl DenseCoefficients for Halves<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    fn chunk(&self, at: usize) -> [f32; 8] {
        let h: [u16; 8] = self.0[at..at + 8].try_into().unwrap_or([0; 8]);
        // A plain loop, not `array::map`, which is left as a call and does not vectorise.
        let mut out = [0.0f32; 8];
        for l in 0..8 {
            out[l] = irv_sh::half::f16_to_f32(h[l]);
        }
        out
    }
    #[inline(always)]
    fn one(&self, at: usize) -> f32 {
        irv_sh::half::f16_to_f32(self.0[at])
    }
}

/// Whether this CPU runs the fused kernels (AVX2, FMA, F16C and POPCNT, detected once
/// per volume).
fn fused_available() -> bool {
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

/// Prefetches every cache line of `data` into L1 (no-op off x86-64).
#[inline(always)]
fn prefetch_slice<T>(data: &[T]) {
    prefetch_bytes(data.as_ptr().cast::<u8>(), core::mem::size_of_val(data));
}

/// Prefetches the cache lines of `bytes` bytes from `start`, which need not be a valid
/// address (a prefetch never faults: the callers compute addresses of validated samples
/// without bounds checks).
#[inline(always)]
fn prefetch_bytes(start: *const u8, bytes: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let start = start.cast::<i8>();
        let mut offset = 0;
        while offset < bytes {
            // SAFETY: a prefetch is a hint that never faults and reads nothing
            // architecturally, whatever the address. SSE is part of the x86-64 baseline.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(offset)) };
            offset += 64;
        }
        if bytes > 0 {
            // The last line, when the range does not start on a line boundary.
            // SAFETY: as above.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(bytes - 1)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (start, bytes);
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
