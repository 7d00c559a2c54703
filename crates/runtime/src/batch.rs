//! [`Volume::sample_batch`]: blocks of eight points located ahead (against the previous
//! leaf, lane by lane, or descending together), their weights computed lane by lane, and
//! runs of points in one direct leaf blended with one set-up; results bit for bit
//! [`Volume::sample`]'s.

use irv_format::layout::Node;
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::cursor::LeafCell;
use crate::locate::{Leaf, NO_LEAF};
use crate::query::CornerTerms;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::simd;
use crate::stencil::{self, LANES, LaneWeights, Lanes};
use crate::volume::Volume;
use crate::{Mode, RuntimeError};

/// Where a batch block's points lie.
#[derive(Clone, Copy)]
pub(crate) enum Located {
    /// All in one leaf (a path's usual block): the leaf, and the points' local
    /// coordinates lane by lane.
    Shared { cell: LeafCell, local: Lanes<3> },
    /// Each point's own leaf: a block that crosses leaves, the batch's first, or its
    /// short last one (of which only the first points are set).
    Each([Leaf; LANES]),
}

/// Points `start..start + LANES` of a batch as lanes; lanes past the end are zero.
#[inline(always)]
pub(crate) fn lanes_at(x: &[f32], y: &[f32], z: &[f32], start: usize) -> Lanes<3> {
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

impl<'a> Volume<'a> {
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
    pub(crate) fn sample_batch_fused<const N: usize>(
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
    pub(crate) fn sample_batch_impl<const N: usize>(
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
                // wait on them (docs/BENCHMARKS.md has what it saves).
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
    pub(crate) fn lanes_into<const N: usize>(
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
    pub(crate) fn locate_block(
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
    pub(crate) fn block_within(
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
    pub(crate) fn within_lanes(&self, c: &LeafCell, p: Lanes<3>) -> Option<Lanes<3>> {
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
    pub(crate) fn clamp_lanes(&self, p: Lanes<3>) -> Lanes<3> {
        let mut out = [[0.0; LANES]; 3];
        for a in 0..3 {
            let (lo, hi) = (self.min[a], self.max[a]);
            for j in 0..LANES {
                out[a][j] = p[a][j].max(lo).min(hi);
            }
        }
        out
    }
}
