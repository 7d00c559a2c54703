//! The BVH the path tracer walks: built by `obvhs` (PLOC with parallel reinsertion, a
//! well-kept pure-Rust builder whose trees are as good as a binned SAH build and much
//! faster to make), flattened into plain arrays, and collapsed 8 wide ([`wide`]), with
//! subtrees of up to [`LANES`] triangles as whole leaves tested [`LANES`] at a time. The
//! CPU traverses the wide nodes here, one ray at a time or [`PACKET`] from one origin
//! ([`Bvh::closest_hits_from`]); the Vulkan backend uploads the binary nodes and the
//! same triangles unchanged (its kernels' wide traversal compiled too slowly on
//! llvmpipe).
//!
//! # Layout (`repr(C)`, little-endian, 32 + 48 bytes)
//! - [`BvhNode`]: `min: [f32; 3], count: u32, max: [f32; 3], first: u32`. `count == 0`:
//!   an inner node whose children are `nodes[first]` and `nodes[first + 1]`; otherwise a
//!   leaf holding `triangles[first .. first + count]`. The root is `nodes[0]`.
//! - [`BvhTriangle`]: `v0, material, v1, source, v2, pad`: world-space vertices, the
//!   material index and the index of the triangle in the scene's list.
//!
//! Intersection is watertight (Woop, Benthin and Wald 2013, with an f64 fallback for
//! rays through edges): a ray through a shared edge or vertex hits one of the triangles,
//! never neither. Secondary rays start at [`offset_ray_origin`] (after Wächter and Binder,
//! *Ray Tracing Gems* ch. 6), an offset in units in the last place, so there is no
//! self-intersection at any distance from the origin.

use core::mem::MaybeUninit;

use bytemuck::{Pod, Zeroable};
use irv_sh::glam::Vec3;

use crate::scene::Triangle;

mod packet;
mod simd;
mod triangle;
pub mod wide;

pub use packet::{PACKET, coherent_order};
#[cfg(target_arch = "x86_64")]
use simd::Avx;
use simd::{Portable, Tests};
use triangle::Shear;
pub use wide::WideNode;
use wide::{BoxRay, EMPTY};

/// A node (32 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct BvhNode {
    /// Bounds minimum.
    pub min: [f32; 3],
    /// Triangles in a leaf; 0 for an inner node.
    pub count: u32,
    /// Bounds maximum.
    pub max: [f32; 3],
    /// First child (inner) or first triangle (leaf).
    pub first: u32,
}

/// A triangle in BVH order (48 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct BvhTriangle {
    /// First vertex.
    pub v0: [f32; 3],
    /// Material index.
    pub material: u32,
    /// Second vertex.
    pub v1: [f32; 3],
    /// Index in the scene's triangle list.
    pub source: u32,
    /// Third vertex.
    pub v2: [f32; 3],
    /// Zero.
    pub pad: u32,
}

/// A ray's closest intersection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (not necessarily unit) direction.
    pub t: f32,
    /// Index into [`Bvh::triangles`].
    pub triangle: u32,
    /// Barycentric weights of `v1` and `v2` (that of `v0` is `1 − b1 − b2`).
    pub b1: f32,
    /// See `b1`.
    pub b2: f32,
}

/// The flattened BVH.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bvh {
    /// Nodes of the binary tree, root first.
    pub nodes: Vec<BvhNode>,
    /// The same tree 8 wide ([`wide`]), which the CPU traverses.
    pub wide: Vec<WideNode>,
    /// Triangles in leaf order: each subtree of at most [`LANES`] triangles (a leaf of
    /// the wide tree) lies within one block, from a multiple of [`LANES`], and the gaps
    /// are filled with [`PADDING`] triangles, which no leaf holds.
    pub triangles: Vec<BvhTriangle>,
    /// The triangles by [`LANES`], coordinates side by side for the SIMD test: block
    /// `i` holds triangles `LANES·i ..`.
    pub blocks: Vec<TriangleBlock>,
}

/// Triangles a [`TriangleBlock`] holds, and the multiple a leaf starts at.
pub const LANES: usize = 8;
/// The `source` of a triangle that only fills a gap between leaves.
pub const PADDING: u32 = u32::MAX;

/// [`LANES`] triangles' vertices: `v[vertex][axis][lane]` (288 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(32))]
pub struct TriangleBlock {
    /// Vertex, axis, lane.
    pub v: [[[f32; LANES]; 3]; 3],
}

const STACK: usize = 64;
/// Entries of the wide traversal's stack: up to `WIDTH − 1` a level.
const WIDE_STACK: usize = 256;

impl Bvh {
    /// Builds over `triangles` (any count, including none).
    pub fn build(triangles: &[Triangle]) -> Self {
        if triangles.is_empty() {
            return Self::default();
        }
        let tris: Vec<obvhs::triangle::Triangle> = triangles
            .iter()
            .map(|t| {
                // obvhs speaks glam 0.33; its Triangle is three padded Vec3A (Pod).
                let [a, b, c] = t.p;
                bytemuck::cast::<[f32; 12], obvhs::triangle::Triangle>([
                    a.x, a.y, a.z, 0.0, b.x, b.y, b.z, 0.0, c.x, c.y, c.z, 0.0,
                ])
            })
            .collect();
        let bvh = obvhs::bvh2::builder::build_bvh2_from_tris(
            &tris,
            // The fast preset: after the wide collapse its trees trace as fast as the
            // medium preset's, and build sooner (docs/BENCHMARKS.md).
            obvhs::BvhBuildParams::fast_build(),
            &mut std::time::Duration::default(),
        );
        let mut nodes: Vec<BvhNode> = bvh
            .nodes
            .iter()
            .map(|n| BvhNode {
                min: n.aabb.min.to_array(),
                count: n.prim_count,
                max: n.aabb.max.to_array(),
                first: n.first_index,
            })
            .collect();
        let (laid, wide_leaves) = lay_out(&mut nodes, &bvh.primitive_indices, triangles);
        let blocks = laid
            .chunks(LANES)
            .map(|c| {
                let mut b = TriangleBlock::zeroed();
                for (lane, t) in c.iter().enumerate() {
                    for (vertex, p) in [t.v0, t.v1, t.v2].into_iter().enumerate() {
                        for axis in 0..3 {
                            b.v[vertex][axis][lane] = p[axis];
                        }
                    }
                }
                b
            })
            .collect();
        Self {
            wide: wide::collapse(&nodes, &wide_leaves),
            nodes,
            triangles: laid,
            blocks,
        }
    }

    /// The nearest hit with `0 < t <= t_max`. Of two hits within [`COINCIDENT`] of each
    /// other (coincident surfaces: two rooms' back-to-back walls), the one facing the
    /// ray wins, so a ray never sees the far room's wall from behind through its own.
    pub fn closest_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx::detect() {
            // SAFETY: the CPU has AVX.
            return unsafe { self.closest_hit_avx(avx, origin, dir, t_max) };
        }
        self.closest_hit_with(Portable, origin, dir, t_max)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn closest_hit_avx(&self, avx: Avx<0>, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        self.closest_hit_with(avx, origin, dir, t_max)
    }

    #[inline(always)]
    fn closest_hit_with(
        &self,
        tests: impl Tests,
        origin: Vec3,
        dir: Vec3,
        t_max: f32,
    ) -> Option<Hit> {
        let mut nearest = Nearest::new(t_max);
        // Made at the first leaf: most rays of a small scene meet none.
        let mut shear = None;
        self.traverse(tests, origin, dir, t_max, |first, count| {
            let shear = shear.get_or_insert_with(|| Shear::new(origin, dir));
            self.leaf_nearest(tests, shear, dir, first, count, &mut nearest);
            (false, nearest.limit())
        });
        nearest.hit
    }

    /// Offers `nearest` the hits in the leaf `first .. first + count`.
    #[inline(always)]
    fn leaf_nearest(
        &self,
        tests: impl Tests,
        shear: &Shear,
        dir: Vec3,
        first: u32,
        count: u32,
        nearest: &mut Nearest,
    ) {
        self.leaf_hits(tests, shear, first, count, nearest.limit(), |i, h| {
            if let Some(h) = h(nearest.limit()) {
                let tri = &self.triangles[i as usize];
                nearest.offer(h, i, faces_ray(tri, dir), |t| {
                    self.triangles[t as usize].source
                });
            }
            false
        });
    }

    /// Calls `each` on the triangles of the leaf `first .. first + count` that the block
    /// test keeps against `t_max`, in order, with the one-triangle test's answer for a
    /// `t_max` at most that one, until it returns true (whether it did).
    #[inline(always)]
    fn leaf_hits(
        &self,
        tests: impl Tests,
        shear: &Shear,
        first: u32,
        count: u32,
        t_max: f32,
        mut each: impl FnMut(u32, &dyn Fn(f32) -> Option<(f32, f32, f32)>) -> bool,
    ) -> bool {
        let end = first + count;
        let mut start = first;
        while start < end {
            // A leaf may start inside a block: test the lanes up to its end and skip
            // those before its start.
            let (block, skip) = (start as usize / LANES, start as usize % LANES);
            let lanes = (end as usize - block * LANES).min(LANES);
            let test = tests.block(shear, &self.blocks[block], lanes, t_max);
            let mut mask = (test.kept | test.edge) >> skip << skip;
            while mask != 0 {
                let k = mask.trailing_zeros();
                mask &= mask - 1;
                let i = (block * LANES) as u32 + k;
                let stop = if test.kept & (1 << k) != 0 {
                    each(i, &|t_max| test.hit(k as usize, t_max))
                } else {
                    each(i, &|t_max| {
                        shear.intersect(&self.triangles[i as usize], t_max)
                    })
                };
                if stop {
                    return true;
                }
            }
            start = ((block + 1) * LANES) as u32;
        }
        false
    }

    /// Whether any triangle overlaps the closed box `[min, max]` (exact separating-axis
    /// test per triangle; the octree bake's "cell contains geometry").
    pub fn overlaps_box(&self, min: Vec3, max: Vec3) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let mut stack = [0u32; STACK];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if Vec3::from_array(node.min).cmpgt(max).any()
                || Vec3::from_array(node.max).cmplt(min).any()
            {
                continue;
            }
            if node.count > 0 {
                let tris = &self.triangles[node.first as usize..(node.first + node.count) as usize];
                if tris.iter().any(|t| {
                    triangle_overlaps_box(
                        [t.v0, t.v1, t.v2].map(Vec3::from_array),
                        (min + max) * 0.5,
                        (max - min) * 0.5,
                    )
                }) {
                    return true;
                }
                continue;
            }
            // A full stack (a tree deeper than 64) answers conservatively.
            if sp + 2 > STACK {
                return true;
            }
            stack[sp] = node.first;
            stack[sp + 1] = node.first + 1;
            sp += 2;
        }
        false
    }

    /// Whether anything lies on the ray with `0 < t < t_max` (shadow rays).
    pub fn any_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx::detect() {
            // SAFETY: the CPU has AVX.
            return unsafe { self.any_hit_avx(avx, origin, dir, t_max) };
        }
        self.any_hit_with(Portable, origin, dir, t_max)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn any_hit_avx(&self, avx: Avx<1>, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        self.any_hit_with(avx, origin, dir, t_max)
    }

    #[inline(always)]
    fn any_hit_with(&self, tests: impl Tests, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        let mut hit = false;
        let mut shear = None;
        self.traverse(tests, origin, dir, t_max, |first, count| {
            let shear = shear.get_or_insert_with(|| Shear::new(origin, dir));
            hit = self.leaf_hits(tests, shear, first, count, t_max, |_, h| {
                h(t_max).is_some_and(|h| h.0 < t_max)
            });
            (hit, t_max)
        });
        hit
    }

    /// Stack traversal of the wide tree, nearer children first, from `t_max`; `leaf`
    /// gets a leaf's first triangle and its count, and returns (stop, new t_max).
    #[inline(always)]
    fn traverse(
        &self,
        tests: impl Tests,
        origin: Vec3,
        dir: Vec3,
        t_max: f32,
        leaf: impl FnMut(u32, u32) -> (bool, f32),
    ) {
        if self.wide.is_empty() {
            return;
        }
        self.traverse_from(tests, 0, origin, dir, t_max, leaf);
    }

    /// [`Self::traverse`] of the subtree under wide node `root`.
    #[inline(always)]
    fn traverse_from(
        &self,
        tests: impl Tests,
        root: u32,
        origin: Vec3,
        dir: Vec3,
        mut t_max: f32,
        mut leaf: impl FnMut(u32, u32) -> (bool, f32),
    ) {
        let ray = BoxRay::new(origin, dir);
        // (first, count as in `WideNode`, entry distance) of children still to visit.
        // Uninitialised: zeroing it would cost a small scene's ray as much as its
        // traversal.
        let mut stack = [MaybeUninit::<(u32, u32, f32)>::uninit(); WIDE_STACK];
        let mut sp = 0;
        // The child being visited, kept out of the stack.
        let (mut first, mut count) = (root, 0u32);
        loop {
            if count > 0 {
                let (stop, t) = leaf(first, count);
                t_max = t;
                if stop {
                    return;
                }
            } else {
                let node = &self.wide[first as usize];
                let (mask, near) = tests.children(&ray, node, t_max);
                if mask != 0 {
                    if mask & (mask - 1) == 0 {
                        // One child entered: visit it next, nothing to order.
                        let k = mask.trailing_zeros() as usize;
                        (first, count) = (node.first[k], node.count[k]);
                        continue;
                    }
                    // The nearest is visited next and the rest stacked. A full stack (a
                    // degenerate tree) drops the farthest rather than overflowing.
                    let (order, len) = wide::by_entry(mask, &near);
                    let skip = (len - 1).saturating_sub(WIDE_STACK - sp);
                    for &k in &order[skip..len - 1] {
                        debug_assert_ne!(node.count[k], EMPTY);
                        stack[sp].write((node.first[k], node.count[k], near[k]));
                        sp += 1;
                    }
                    let k = order[len - 1];
                    (first, count) = (node.first[k], node.count[k]);
                    continue;
                }
            }
            // Pop the nearest child left that a nearer hit has not ruled out (with the
            // box test's own slack, as it would have been tested now).
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                // SAFETY: entries below `sp` are written before `sp` passes them.
                let (f, c, t_entry) = unsafe { stack[sp].assume_init() };
                if t_entry <= t_max * 1.000_000_2 {
                    (first, count) = (f, c);
                    break;
                }
            }
        }
    }
}

/// A ray's nearest hit so far, and the rule that picks between two hits, which makes
/// the result independent of the order the hits are found in.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Nearest {
    pub(crate) hit: Option<Hit>,
    t: f32,
    faces: bool,
}

impl Nearest {
    pub(crate) fn new(t_max: f32) -> Self {
        Self {
            hit: None,
            t: t_max,
            faces: false,
        }
    }

    /// How far the tests look for a hit to offer: `t_max` until there is one; then a
    /// hair beyond the best (a hit at its distance may round either way in the
    /// tests' range check, and [`Self::offer`] decides exactly), and while the best
    /// faces away, beyond [`COINCIDENT`], for a coincident front face.
    #[inline]
    pub(crate) fn limit(&self) -> f32 {
        match (self.hit, self.faces) {
            (None, _) => self.t,
            (Some(_), true) => self.t * (1.0 + COINCIDENT / 4.0),
            (Some(_), false) => self.t * (1.0 + 2.0 * COINCIDENT),
        }
    }

    /// Takes `(t, b1, b2)` on triangle `i` (facing the ray or not) if it beats the best:
    /// within [`COINCIDENT`] of it a front face beats a back face, and otherwise the
    /// nearer wins, the smaller scene triangle (`source`) on an exact tie.
    #[inline]
    pub(crate) fn offer(
        &mut self,
        h: (f32, f32, f32),
        i: u32,
        faces: bool,
        source: impl Fn(u32) -> u32,
    ) {
        let take = match self.hit {
            None => true,
            Some(best) if (h.0 - self.t).abs() <= COINCIDENT * self.t => {
                if faces != self.faces {
                    faces
                } else {
                    h.0 < self.t || (h.0 == self.t && source(i) < source(best.triangle))
                }
            }
            Some(_) => h.0 < self.t,
        };
        if take {
            self.t = h.0;
            self.faces = faces;
            self.hit = Some(Hit {
                t: h.0,
                triangle: i,
                b1: h.1,
                b2: h.2,
            });
        }
    }
}

/// Lays the triangles out for the wide tree's leaves: a binary subtree of at most
/// [`LANES`] triangles is one leaf of the wide tree (one block test costs about what
/// one node's box tests do, so a small subtree is cheaper tested whole), its binary
/// leaves' triangles side by side from a multiple of [`LANES`], the gaps filled with
/// [`PADDING`]. Rewrites the binary leaves' `first` to the layout; returns the
/// triangles and, per binary node in such a subtree, the range of its triangles
/// (`(_, 0)` for a node above them).
fn lay_out(
    nodes: &mut [BvhNode],
    order: &[u32],
    triangles: &[Triangle],
) -> (Vec<BvhTriangle>, Vec<(u32, u32)>) {
    // Triangles under each node, children after their parent in `nodes`.
    let mut under = vec![0u32; nodes.len()];
    let mut stack = vec![(0usize, false)];
    while let Some((n, children_done)) = stack.pop() {
        let node = nodes[n];
        if node.count > 0 {
            under[n] = node.count;
        } else if children_done {
            let c = node.first as usize;
            under[n] = under[c] + under[c + 1];
        } else {
            stack.push((n, true));
            stack.push((node.first as usize, false));
            stack.push((node.first as usize + 1, false));
        }
    }
    let gap = BvhTriangle {
        source: PADDING,
        ..BvhTriangle::zeroed()
    };
    let mut laid = Vec::with_capacity(order.len() + order.len() / 4);
    let mut wide_leaves = vec![(0u32, 0u32); nodes.len()];
    let mut tops = vec![0usize];
    let mut inside = Vec::new();
    while let Some(top) = tops.pop() {
        if nodes[top].count == 0 && under[top] as usize > LANES {
            tops.push(nodes[top].first as usize);
            tops.push(nodes[top].first as usize + 1);
            continue;
        }
        inside.push(top);
        while let Some(n) = inside.pop() {
            // Left subtree first, so every node's triangles are contiguous.
            wide_leaves[n] = (laid.len() as u32, under[n]);
            let node = &mut nodes[n];
            if node.count == 0 {
                inside.push(node.first as usize + 1);
                inside.push(node.first as usize);
                continue;
            }
            let leaf = &order[node.first as usize..][..node.count as usize];
            node.first = laid.len() as u32;
            laid.extend(leaf.iter().map(|&i| {
                let t = &triangles[i as usize];
                BvhTriangle {
                    v0: t.p[0].to_array(),
                    material: t.material,
                    v1: t.p[1].to_array(),
                    source: i,
                    v2: t.p[2].to_array(),
                    pad: 0,
                }
            }));
        }
        laid.resize(laid.len().next_multiple_of(LANES), gap);
    }
    (laid, wide_leaves)
}

/// Entry distance into the box `[min, max]`, or infinity for a miss.
#[inline]
pub(crate) fn slab_box(min: Vec3, max: Vec3, origin: Vec3, inv: Vec3, t_max: f32) -> f32 {
    let t0 = (min - origin) * inv;
    let t1 = (max - origin) * inv;
    // The NaN of 0 · ∞ (a ray in a box's plane) passes glam's `min`/`max` as their
    // second operand and is dropped by `f32::max`/`f32::min` (`wide` repeats this).
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element().min(t_max);
    if near <= far * 1.000_000_2 {
        near
    } else {
        f32::INFINITY
    }
}

/// Watertight ray–triangle test: `(t, b1, b2)` for `0 < t <= t_max`.
#[inline]
pub fn intersect(
    origin: Vec3,
    dir: Vec3,
    tri: &BvhTriangle,
    t_max: f32,
) -> Option<(f32, f32, f32)> {
    Shear::new(origin, dir).intersect(tri, t_max)
}

/// Relative distance within which two hits count as one place ([`Bvh::closest_hit`]):
/// 2^-20, a few roundings of `t` computed from two triangulations of the same plane.
pub const COINCIDENT: f32 = 1.0 / 1_048_576.0;

/// Whether the ray meets the triangle's front (counter-clockwise) face.
fn faces_ray(tri: &BvhTriangle, dir: Vec3) -> bool {
    let [a, b, c] = [tri.v0, tri.v1, tri.v2].map(Vec3::from_array);
    (b - a).cross(c - a).dot(dir) < 0.0
}

/// ULPs a secondary ray's origin moves off its surface ([`offset_ray_origin`]):
/// Wächter and Binder's 256. Hit points are interpolated from the vertices, which alone
/// would allow far less, but smaller offsets darken the stress suite's 1 mm furnace of
/// 10 µm triangles (docs/STRESS.md). The cost is reach: the offset grows with the
/// distance from the origin.
pub const OFFSET_ULPS: f32 = 256.0;

/// `OFFSET_ULPS · 2^-23`: the offset as a fraction of `2^floor(log2 |x|)`.
pub(crate) const OFFSET_SCALE: f32 = OFFSET_ULPS / 8_388_608.0;

/// A secondary ray's origin: `p` moved off its surface along `n` (the geometric normal
/// on the side the ray leaves towards) by [`OFFSET_ULPS`] units in the last place of the
/// larger of `|p|` per axis and `extent`, the hit triangle's reach around `p` (its
/// largest vertex distance from `p`, max norm). After Wächter and Binder (*Ray Tracing
/// Gems* ch. 6), whose offset scales with `|p|` alone and below 1/32 becomes a fixed
/// 1.5e-5: that is too little on a kilometre-sized triangle through a coordinate plane
/// (the watertight test's rounding grows with the vertices' distance from the origin, so
/// rays re-hit their own wall) and far too much in a millimetre-sized scene. Works at any
/// distance from the origin and at any scale.
pub fn offset_ray_origin(p: Vec3, n: Vec3, extent: f32) -> Vec3 {
    let mut out = p;
    for a in 0..3 {
        let m = p[a].abs().max(extent).max(f32::MIN_POSITIVE);
        // 2^floor(log2 m) · OFFSET_SCALE = OFFSET_ULPS ULPs of m.
        let step = f32::from_bits(m.to_bits() & 0x7f80_0000) * OFFSET_SCALE;
        out[a] = p[a] + n[a] * step;
    }
    out
}

/// The `extent` that [`offset_ray_origin`] takes for a point `p` on triangle `v`.
pub fn triangle_extent(v: &[Vec3; 3], p: Vec3) -> f32 {
    v.iter()
        .map(|q| (*q - p).abs().max_element())
        .fold(0.0, f32::max)
}

/// Triangle–box overlap by the separating axis theorem (Akenine-Möller 2001): the box's
/// three axes, the triangle's normal and the nine edge cross products. Touching counts
/// as overlapping.
pub fn triangle_overlaps_box(v: [Vec3; 3], centre: Vec3, half: Vec3) -> bool {
    let v = v.map(|p| p - centre);
    // Box axes: the triangle's bounds against the box.
    for a in 0..3 {
        let (lo, hi) = (
            v[0][a].min(v[1][a]).min(v[2][a]),
            v[0][a].max(v[1][a]).max(v[2][a]),
        );
        if lo > half[a] || hi < -half[a] {
            return false;
        }
    }
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let separated = |axis: Vec3| {
        if axis.length_squared() <= f32::MIN_POSITIVE {
            return false;
        }
        let p = v.map(|q| q.dot(axis));
        let r = half.dot(axis.abs());
        p[0].min(p[1]).min(p[2]) > r || p[0].max(p[1]).max(p[2]) < -r
    };
    if separated(e[0].cross(e[1])) {
        return false;
    }
    for edge in e {
        for a in [Vec3::X, Vec3::Y, Vec3::Z] {
            if separated(a.cross(edge)) {
                return false;
            }
        }
    }
    true
}
