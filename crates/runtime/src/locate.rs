//! Descent: the leaf holding a point, found on a fixed-point lattice (one bit per axis
//! and level), one point at a time or a block of points a level at a time.

use irv_format::layout::{NO_CHILD, Node};
use irv_sh::glam::Vec3;

use crate::stencil::{self, LANES, Lanes};
use crate::volume::{LATTICE, LATTICE_BITS, Volume};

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

/// Where [`Volume::locate`]'s descent starts: the point in root cells, its root cell, its
/// lattice position in that cell and the root's node.
#[derive(Clone, Copy, Default)]
pub(crate) struct DescentStart {
    pub(crate) g: Vec3,
    pub(crate) root: [u32; 3],
    pub(crate) q: [u32; 3],
    pub(crate) root_node: u32,
}

/// Placeholder for a batch block's unset leaves.
pub(crate) const NO_LEAF: Leaf = Leaf {
    node: 0,
    min: Vec3::ZERO,
    size: Vec3::ZERO,
    local: Vec3::ZERO,
};

/// A leaf as `locate` found it, kept to test later points against it without a descent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LeafCell {
    pub(crate) node: u32,
    /// `2^level` and the cell's lattice coordinates at its level, as `locate` computes
    /// them, so the local coordinates come out bit for bit the same.
    pub(crate) scale: f32,
    pub(crate) cell: Vec3,
    pub(crate) min: Vec3,
    pub(crate) size: Vec3,
}

/// Points `start..start + LANES` of a batch: its `x`, `y` and `z` slices and `start`.
pub(crate) type Block<'b> = (&'b [f32], &'b [f32], &'b [f32], usize);

/// A [`Block`]'s points as lanes; lanes past the end are zero.
#[inline(always)]
pub(crate) fn lanes_at(block: Block<'_>) -> Lanes<3> {
    let (x, y, z, start) = block;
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

/// `v as u32` per component for `v` in `[0, 2^31)`, in one SSE2 conversion on x86-64
/// instead of three saturating ones (a quarter of `locate`'s instructions otherwise).
#[inline(always)]
pub(crate) fn trunc_non_negative(v: Vec3) -> [u32; 3] {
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

impl<'a> Volume<'a> {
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
    pub(crate) fn descent_start(&self, p: Vec3) -> DescentStart {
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
    pub(crate) fn child(
        &self,
        nodes: &[Node],
        from: &DescentStart,
        node: u32,
        level: u32,
    ) -> Option<u32> {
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
    pub(crate) fn leaf_at(&self, from: &DescentStart, node: u32, level: u32) -> Leaf {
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
    pub(crate) fn locate_together(&self, points: &[Vec3]) -> [Leaf; LANES] {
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

    /// What later queries need to test points against `leaf` (whose node is `node`).
    #[inline(always)]
    pub(crate) fn leaf_cell(&self, leaf: &Leaf, node: &Node) -> LeafCell {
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
    pub(crate) fn within(&self, c: &LeafCell, p: Vec3) -> Option<Leaf> {
        let g = (p.clamp(self.min, self.max) - self.min) * self.inv_root_cell;
        let local = g * c.scale - c.cell;
        (local.cmpge(Vec3::ZERO).all() && local.cmple(Vec3::ONE).all()).then_some(Leaf {
            node: c.node,
            min: c.min,
            size: c.size,
            local,
        })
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
