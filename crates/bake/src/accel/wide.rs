//! The 8-wide BVH the CPU traverses: the binary tree collapsed so that each node holds
//! up to eight children's boxes side by side, tested at once (AVX where the CPU has it,
//! a portable loop that gives the same bits elsewhere).
//!
//! # Layout (`repr(C)`, 256 bytes, 32-byte aligned)
//! [`WideNode`]: `lo: [[f32; 8]; 3]` and `hi: [[f32; 8]; 3]`, the children's box minima
//! and maxima by axis, then `first: [u32; 8]` and `count: [u32; 8]`. Per child: `count
//! == 0`: an inner child, `nodes[first]`; [`EMPTY`]: no child; otherwise a leaf of
//! triangles `first .. first + count`, a binary subtree's, within one block of the
//! layout (the same triangles the binary tree names, so a hit names the same triangle
//! in either tree). The root is `nodes[0]`.
//!
//! A child's box is tested exactly as the binary traversal tests one (the same
//! operations in the same order, NaN of `0 · ∞` ignored the same way), so the wide
//! tree's box tests never drop a leaf the binary tree's would visit.

use bytemuck::{Pod, Zeroable};
use irv_sh::glam::Vec3;

use super::{BvhNode, slab_box};

/// Children per node.
pub const WIDTH: usize = 8;
/// `count` of a slot without a child.
pub const EMPTY: u32 = u32::MAX;

/// A node of the wide tree (256 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(32))]
pub struct WideNode {
    /// Children's box minima, by axis.
    pub lo: [[f32; WIDTH]; 3],
    /// Children's box maxima, by axis.
    pub hi: [[f32; WIDTH]; 3],
    /// Inner child: its node; leaf child: its first triangle.
    pub first: [u32; WIDTH],
    /// Leaf child: its triangles; 0: inner child; [`EMPTY`]: no child.
    pub count: [u32; WIDTH],
}

impl WideNode {
    pub(crate) const NONE: Self = Self {
        lo: [[f32::INFINITY; WIDTH]; 3],
        hi: [[f32::INFINITY; WIDTH]; 3],
        first: [0; WIDTH],
        count: [EMPTY; WIDTH],
    };

    fn set(&mut self, slot: usize, child: &BvhNode, first: u32, count: u32) {
        for a in 0..3 {
            self.lo[a][slot] = child.min[a];
            self.hi[a][slot] = child.max[a];
        }
        self.first[slot] = first;
        self.count[slot] = count;
    }
}

fn half_area(n: &BvhNode) -> f32 {
    let d = Vec3::from_array(n.max) - Vec3::from_array(n.min);
    d.x * d.y + d.y * d.z + d.z * d.x
}

/// Collapses a binary tree (root first) into a wide one: each wide node takes its
/// binary node's two children and keeps opening the inner child of largest surface
/// area until it holds [`WIDTH`] children or only leaves; slots still free then open
/// subtrees that are leaves of the wide tree, largest first, so that their parts'
/// boxes are tested too. `leaves[n]` is the triangle range of binary node `n` where it
/// lies in a subtree that is a leaf of the wide tree, and `(_, 0)` above those.
pub fn collapse(nodes: &[BvhNode], leaves: &[(u32, u32)]) -> Vec<WideNode> {
    let Some(root) = nodes.first() else {
        return Vec::new();
    };
    let mut wide = vec![WideNode::NONE];
    let inner = |n: u32| leaves[n as usize].1 == 0;
    if !inner(0) {
        let (first, count) = leaves[0];
        wide[0].set(0, root, first, count);
        return wide;
    }
    let mut pending = vec![(0u32, 0usize)];
    while let Some((binary, at)) = pending.pop() {
        let b = &nodes[binary as usize];
        let mut kids = [0u32; WIDTH];
        let mut len = 2;
        kids[0] = b.first;
        kids[1] = b.first + 1;
        let largest = |kids: &[u32], keep: &dyn Fn(u32) -> bool| {
            (0..kids.len()).filter(|&i| keep(kids[i])).max_by(|&i, &j| {
                half_area(&nodes[kids[i] as usize]).total_cmp(&half_area(&nodes[kids[j] as usize]))
            })
        };
        while len < WIDTH {
            let open = largest(&kids[..len], &inner)
                .or_else(|| largest(&kids[..len], &|k| nodes[k as usize].count == 0));
            let Some(i) = open else { break };
            let first = nodes[kids[i] as usize].first;
            kids[i] = first;
            kids[len] = first + 1;
            len += 1;
        }
        let mut node = WideNode::NONE;
        for (slot, &k) in kids[..len].iter().enumerate() {
            let child = &nodes[k as usize];
            if inner(k) {
                let index = wide.len();
                wide.push(WideNode::NONE);
                pending.push((k, index));
                node.set(slot, child, index as u32, 0);
            } else {
                let (first, count) = leaves[k as usize];
                node.set(slot, child, first, count);
            }
        }
        wide[at] = node;
    }
    wide
}

/// The children of `mask` (a bit each) by entry distance `near`, farthest first, so
/// that stacked in this order the nearer pop first; and how many.
#[inline(always)]
pub(crate) fn by_entry(mut mask: u32, near: &[f32; WIDTH]) -> ([usize; WIDTH], usize) {
    let mut order = [0usize; WIDTH];
    let mut len = 0;
    while mask != 0 {
        let k = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        let mut at = len;
        while at > 0 && near[order[at - 1]] < near[k] {
            order[at] = order[at - 1];
            at -= 1;
        }
        order[at] = k;
        len += 1;
    }
    (order, len)
}

/// A ray as the box tests take it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoxRay {
    pub(crate) origin: Vec3,
    pub(crate) inv: Vec3,
}

impl BoxRay {
    #[inline]
    pub(crate) fn new(origin: Vec3, dir: Vec3) -> Self {
        Self {
            origin,
            inv: dir.recip(),
        }
    }
}

/// The children of `node` the ray enters before `t_max` (a bit each) and their entry
/// distances, one at a time.
#[inline]
pub(crate) fn children_portable(ray: &BoxRay, node: &WideNode, t_max: f32) -> (u32, [f32; WIDTH]) {
    let (origin, inv) = (ray.origin, ray.inv);
    let mut mask = 0;
    let mut near = [f32::INFINITY; WIDTH];
    for k in 0..WIDTH {
        if node.count[k] == EMPTY {
            continue;
        }
        let min = Vec3::new(node.lo[0][k], node.lo[1][k], node.lo[2][k]);
        let max = Vec3::new(node.hi[0][k], node.hi[1][k], node.hi[2][k]);
        let t = slab_box(min, max, origin, inv, t_max);
        if t.is_finite() {
            mask |= 1 << k;
            near[k] = t;
        }
    }
    (mask, near)
}

/// [`children_portable`], eight at a time, with the same bits.
///
/// # Safety
/// The CPU must have AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
pub(crate) fn children_avx<const SITE: u8>(
    ray: &BoxRay,
    node: &WideNode,
    t_max: f32,
) -> (u32, [f32; WIDTH]) {
    use std::arch::x86_64::*;
    let (origin, inv) = (ray.origin, ray.inv);
    // The operations of `slab_box` in its order, lane by lane: glam's `min`/`max` are
    // `a < b ? a : b` / `a > b ? a : b`, which is what `min_ps`/`max_ps` compute NaN
    // included, and the final `f32::max(0)` / `f32::min(t_max)` drop a NaN, as
    // `max_ps`/`min_ps` do when the NaN is their first operand.
    let mut mn = [_mm256_setzero_ps(); 3];
    let mut mx = [_mm256_setzero_ps(); 3];
    for a in 0..3 {
        let o = _mm256_set1_ps(origin[a]);
        let r = _mm256_set1_ps(inv[a]);
        // SAFETY: `WideNode` is 32-byte aligned and each row is 8 floats at a multiple
        // of 32 bytes.
        let (lo, hi) = unsafe {
            (
                _mm256_load_ps(node.lo[a].as_ptr()),
                _mm256_load_ps(node.hi[a].as_ptr()),
            )
        };
        let t0 = _mm256_mul_ps(_mm256_sub_ps(lo, o), r);
        let t1 = _mm256_mul_ps(_mm256_sub_ps(hi, o), r);
        mn[a] = _mm256_min_ps(t0, t1);
        mx[a] = _mm256_max_ps(t0, t1);
    }
    let near = _mm256_max_ps(
        _mm256_max_ps(_mm256_max_ps(mn[0], mn[1]), mn[2]),
        _mm256_setzero_ps(),
    );
    let far = _mm256_min_ps(
        _mm256_min_ps(_mm256_min_ps(mx[0], mx[1]), mx[2]),
        _mm256_set1_ps(t_max),
    );
    // A box entered at infinity is missed, as `slab_box`'s callers take it.
    let ok = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_LE_OQ>(near, _mm256_mul_ps(far, _mm256_set1_ps(1.000_000_2))),
        _mm256_cmp_ps::<_CMP_LT_OQ>(near, _mm256_set1_ps(f32::INFINITY)),
    );
    // `EMPTY`'s bits are a NaN, and no other count's are.
    // SAFETY: as above, for `count`.
    let count = unsafe { _mm256_load_ps(node.count.as_ptr().cast()) };
    let empty = _mm256_cmp_ps::<_CMP_UNORD_Q>(count, count);
    let mask = _mm256_movemask_ps(_mm256_andnot_ps(empty, ok)) as u32;
    let mut out = [0.0f32; WIDTH];
    // SAFETY: `out` holds 8 floats.
    unsafe { _mm256_storeu_ps(out.as_mut_ptr(), near) };
    (mask, out)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The accel tests' random numbers.
    pub(crate) struct Lcg(pub(crate) u64);
    impl Lcg {
        pub(crate) fn f32(&mut self) -> f32 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
        /// A coordinate from a small set, so that rays start on box planes and run
        /// inside them as often as not.
        pub(crate) fn coarse(&mut self) -> f32 {
            (self.f32() * 5.0).floor() - 2.0
        }
        pub(crate) fn vec(&mut self) -> Vec3 {
            Vec3::new(self.f32(), self.f32(), self.f32())
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn both_box_tests_give_the_same_bits() {
        if !std::arch::is_x86_feature_detected!("avx") {
            return;
        }
        let mut rng = Lcg(3);
        let mut hits = 0;
        for _ in 0..20_000 {
            let mut node = WideNode::NONE;
            let slots = 1 + (rng.f32() * WIDTH as f32) as usize;
            for slot in 0..slots.min(WIDTH) {
                let a = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse());
                let b = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse());
                let child = BvhNode {
                    min: a.min(b).to_array(),
                    count: 1,
                    max: a.max(b).to_array(),
                    first: 0,
                };
                node.set(slot, &child, 0, 1);
            }
            let origin = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse());
            // Directions with exact zeros (rays in a box's plane: 0 · ∞) and signed zeros.
            let mut dir = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse());
            if dir == Vec3::ZERO {
                dir = Vec3::new(-0.0, 1.0, 0.0);
            }
            let t_max = if rng.f32() < 0.5 {
                f32::INFINITY
            } else {
                rng.f32() * 4.0
            };
            let ray = BoxRay::new(origin, dir);
            // SAFETY: the CPU has AVX (checked above).
            let (m, near) = unsafe { children_avx::<0>(&ray, &node, t_max) };
            let (pm, pnear) = children_portable(&ray, &node, t_max);
            assert_eq!(m, pm, "{origin} {dir} {t_max}");
            for k in 0..WIDTH {
                if m & (1 << k) != 0 {
                    assert_eq!(near[k].to_bits(), pnear[k].to_bits());
                    hits += 1;
                }
            }
        }
        assert!(hits > 10_000, "{hits}");
    }

    #[test]
    fn collapsing_keeps_every_leaf_once() {
        // A chain of binary nodes, each with a leaf beside it, and a balanced part.
        let mut nodes = vec![BvhNode {
            min: [0.0; 3],
            count: 0,
            max: [1.0; 3],
            first: 1,
        }];
        let mut leaves = 0;
        for depth in 0..20u32 {
            let s = 1.0 / (depth + 2) as f32;
            let next = nodes.len() as u32 + 2;
            nodes.push(BvhNode {
                min: [0.0; 3],
                count: 1,
                max: [s; 3],
                first: depth,
            });
            leaves += 1;
            nodes.push(BvhNode {
                min: [0.0; 3],
                count: if depth == 19 { 2 } else { 0 },
                max: [s * 0.5; 3],
                first: if depth == 19 { 100 } else { next },
            });
        }
        leaves += 1;
        let ranges: Vec<(u32, u32)> = nodes.iter().map(|n| (n.first, n.count)).collect();
        let wide = collapse(&nodes, &ranges);
        let mut seen = Vec::new();
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            for k in 0..WIDTH {
                match wide[n].count[k] {
                    EMPTY => {}
                    0 => stack.push(wide[n].first[k] as usize),
                    c => seen.push((wide[n].first[k], c)),
                }
            }
        }
        seen.sort();
        let mut expected: Vec<(u32, u32)> = (0..19).map(|d| (d, 1)).collect();
        expected.push((19, 1));
        expected.push((100, 2));
        expected.sort();
        assert_eq!(seen.len(), leaves);
        assert_eq!(seen, expected);
        assert!(wide.len() <= 4, "{} nodes for a chain of 20", wide.len());
    }
}
