//! [`Volume::sample_batch`]: blocks of eight points located ahead (against the previous
//! leaf, lane by lane, or descending together), their weights computed lane by lane, and
//! runs of points in one direct leaf blended with one set-up; results bit for bit
//! [`Volume::sample`]'s.

use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::kernel::Avx2;
use crate::kernel::{Kernel, Portable};
use crate::locate::{Leaf, LeafCell, NO_LEAF};
use crate::stencil::{LANES, Lanes};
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
        if let Some(avx2) = self.avx2() {
            // SAFETY: an `Avx2` exists only where the CPU has the features enabled.
            unsafe { self.sample_batch_fused::<N>(avx2, x, y, z, mode, out) };
            return Ok(());
        }
        self.sample_batch_impl::<_, N>(Portable, x, y, z, mode, out);
        Ok(())
    }

    /// [`sample_batch`](Self::sample_batch) compiled for AVX2 + FMA + F16C + POPCNT.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma,f16c,popcnt")]
    pub(crate) fn sample_batch_fused<const N: usize>(
        &self,
        avx2: Avx2,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        mode: Mode,
        out: &mut [ShRgb<N>],
    ) {
        self.sample_batch_impl::<_, N>(avx2, x, y, z, mode, out)
    }

    /// The batch's body; the slices have equal lengths.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn sample_batch_impl<K: Kernel, const N: usize>(
        &self,
        kernel: K,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        mode: Mode,
        out: &mut [ShRgb<N>],
    ) {
        let n = out.len();
        let mut blocks = [Located::Each([NO_LEAF; LANES]); 2];
        let mut prev: Option<LeafCell> = None;
        let gradients = mode.uses_gradients();
        let nodes = self.file.nodes();
        if n > 0 {
            blocks[0] = self.locate_block(kernel, x, y, z, 0, &mut prev, gradients);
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
                    self.locate_block(kernel, x, y, z, start + LANES, &mut prev, gradients);
            }
            let end = (start + LANES).min(n);
            let out = &mut out[start..end];
            // Runs of points in one direct leaf (along a path, mostly whole blocks):
            // weights lane by lane and the leaf's checks once per run.
            let lanes = mode.blends_lanes();
            let block = (x, y, z, start);
            match &blocks[b % 2] {
                Located::Shared { cell, local } => {
                    let node = &nodes[cell.node as usize];
                    let direct = self.direct(cell.node);
                    let points = 0..out.len();
                    let lanes = lanes && node.visibility_entry().is_none();
                    if !(lanes
                        && direct
                        && mode.direct_lanes(self, kernel, node, local, points, block, out))
                    {
                        for (j, out) in out.iter_mut().enumerate() {
                            let leaf = Leaf {
                                node: cell.node,
                                min: cell.min,
                                size: cell.size,
                                local: Vec3::new(local[0][j], local[1][j], local[2][j]),
                            };
                            let i = start + j;
                            let p = Vec3::new(x[i], y[i], z[i]);
                            self.sample_leaf_into(kernel, &leaf, node, direct, p, mode, out);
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
                        let lanes = lanes && node.visibility_entry().is_none();
                        let blended = lanes && direct && run - j > 1 && {
                            let mut local = [[0.0; LANES]; 3];
                            for (k, leaf) in leaves.iter().enumerate().take(run).skip(j) {
                                for (a, l) in local.iter_mut().enumerate() {
                                    l[k] = leaf.local[a];
                                }
                            }
                            mode.direct_lanes(self, kernel, node, &local, j..run, block, out)
                        };
                        if !blended {
                            for k in j..run {
                                let i = start + k;
                                let p = Vec3::new(x[i], y[i], z[i]);
                                let (leaf, out) = (&leaves[k], &mut out[k]);
                                self.sample_leaf_into(kernel, leaf, node, direct, p, mode, out);
                            }
                        }
                        j = run;
                    }
                }
            }
        }
    }

    /// Locates the batch's points from `start` (a block of [`LANES`] or what is left):
    /// all in `prev`, the previous point's leaf, tested lane by lane (a path's usual
    /// block), or else point by point, each first against the previous point's leaf as
    /// a cursor does. A new leaf's data is prefetched.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn locate_block<K: Kernel>(
        &self,
        kernel: K,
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
            && let Some(local) = kernel.block_within(self, c, (x, y, z, start))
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
}
