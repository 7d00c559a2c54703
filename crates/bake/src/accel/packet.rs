//! Packets: up to [`PACKET`] rays from one origin (a probe's rays) traversed together.
//! A node's eight boxes are tested against all the packet's rays at once, the box minus
//! the shared origin taken once per box (the shared-origin slab test); a leaf is tested
//! per ray, with that ray's own block test. Each ray gets the hit
//! [`Bvh::closest_hit`] gives it alone, bit for bit: the visits differ, but the box
//! tests are the single-ray ones lane by lane and [`Nearest`] does not depend on the
//! order hits are found in.

use core::mem::MaybeUninit;

use irv_sh::glam::{Vec2, Vec3};

#[cfg(target_arch = "x86_64")]
use super::simd::Avx;
use super::simd::{Portable, Tests};
use super::triangle::PacketShear;
use super::wide::{self, BoxRay, EMPTY, WIDTH, WideNode};
use super::{Bvh, Hit, Nearest, WIDE_STACK, faces_ray};

/// Rays in a packet.
pub const PACKET: usize = 8;
/// Rays in a subtree at or below which the packet traces them one by one: a node test
/// costs a packet a pass per child, whatever its rays, so a packet pays only while all
/// its rays are in (measured on the bundled scenes and the shared Cornell box).
const ONE_BY_ONE: u32 = PACKET as u32 - 1;

/// A packet's rays as the box tests take them: per axis, each lane's inverse direction.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PacketRays {
    pub(crate) origin: Vec3,
    pub(crate) inv: [[f32; PACKET]; 3],
}

/// Per child: the lanes (of `active`) that enter it before their `t_max`, and the
/// nearest of their entry distances.
pub(crate) fn packet_children_portable(
    rays: &PacketRays,
    node: &WideNode,
    t_max: &[f32; PACKET],
    active: u32,
) -> ([u32; WIDTH], [f32; WIDTH]) {
    let mut lanes = [0u32; WIDTH];
    let mut near = [f32::INFINITY; WIDTH];
    let mut left = active;
    while left != 0 {
        let l = left.trailing_zeros() as usize;
        left &= left - 1;
        let ray = BoxRay {
            origin: rays.origin,
            inv: Vec3::new(rays.inv[0][l], rays.inv[1][l], rays.inv[2][l]),
        };
        let (mut mask, t) = wide::children_portable(&ray, node, t_max[l]);
        while mask != 0 {
            let k = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            lanes[k] |= 1 << l;
            near[k] = near[k].min(t[k]);
        }
    }
    (lanes, near)
}

/// [`packet_children_portable`] with the lanes of a child tested at once: the
/// operations of [`wide::children_avx`] in its order, lane by lane a ray's.
///
/// # Safety
/// The CPU must have AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
pub(crate) fn packet_children_avx<const SITE: u8>(
    rays: &PacketRays,
    node: &WideNode,
    t_max: &[f32; PACKET],
    active: u32,
) -> ([u32; WIDTH], [f32; WIDTH]) {
    use std::arch::x86_64::*;
    // SAFETY: each row holds 8 floats.
    let load = |row: &[f32; PACKET]| unsafe { _mm256_loadu_ps(row.as_ptr()) };
    let inv = [load(&rays.inv[0]), load(&rays.inv[1]), load(&rays.inv[2])];
    let t_max = load(t_max);
    let far_slack = _mm256_set1_ps(1.000_000_2);
    let inf = _mm256_set1_ps(f32::INFINITY);
    let mut lanes = [0u32; WIDTH];
    let mut near_out = [f32::INFINITY; WIDTH];
    for k in 0..WIDTH {
        if node.count[k] == EMPTY {
            continue;
        }
        let mut mn = [_mm256_setzero_ps(); 3];
        let mut mx = [_mm256_setzero_ps(); 3];
        for a in 0..3 {
            // The shared origin: each box plane's offset once for all lanes.
            let lo = _mm256_set1_ps(node.lo[a][k] - rays.origin[a]);
            let hi = _mm256_set1_ps(node.hi[a][k] - rays.origin[a]);
            let t0 = _mm256_mul_ps(lo, inv[a]);
            let t1 = _mm256_mul_ps(hi, inv[a]);
            mn[a] = _mm256_min_ps(t0, t1);
            mx[a] = _mm256_max_ps(t0, t1);
        }
        let near = _mm256_max_ps(
            _mm256_max_ps(_mm256_max_ps(mn[0], mn[1]), mn[2]),
            _mm256_setzero_ps(),
        );
        let far = _mm256_min_ps(_mm256_min_ps(_mm256_min_ps(mx[0], mx[1]), mx[2]), t_max);
        let ok = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_LE_OQ>(near, _mm256_mul_ps(far, far_slack)),
            _mm256_cmp_ps::<_CMP_LT_OQ>(near, inf),
        );
        let mask = _mm256_movemask_ps(ok) as u32 & active;
        if mask == 0 {
            continue;
        }
        lanes[k] = mask;
        // The nearest entry among the lanes that enter (an order, not a test).
        let mut t = [0.0f32; PACKET];
        // SAFETY: `t` holds 8 floats.
        unsafe { _mm256_storeu_ps(t.as_mut_ptr(), near) };
        let mut left = mask;
        while left != 0 {
            let l = left.trailing_zeros() as usize;
            left &= left - 1;
            near_out[k] = near_out[k].min(t[l]);
        }
    }
    (lanes, near_out)
}

impl Bvh {
    /// The nearest hits of rays from `origin` along each of `dirs` with `0 < t <=
    /// t_max`, into `out` (as many as the shorter holds): what [`Bvh::closest_hit`] gives
    /// each ray, traced [`PACKET`] at a time. Rays of a packet that point the same way
    /// share the most work, so order `dirs` by direction ([`coherent_order`]).
    pub fn closest_hits_from(
        &self,
        origin: Vec3,
        dirs: &[Vec3],
        t_max: f32,
        out: &mut [Option<Hit>],
    ) {
        for (dirs, out) in dirs.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
            let n = dirs.len().min(out.len());
            let mut packet = [Vec3::X; PACKET];
            packet[..n].copy_from_slice(&dirs[..n]);
            let active = (1u32 << n) - 1;
            let hits = self.packet(origin, &packet, active, t_max);
            out[..n].copy_from_slice(&hits[..n]);
        }
    }

    fn packet(
        &self,
        origin: Vec3,
        dirs: &[Vec3; PACKET],
        active: u32,
        t_max: f32,
    ) -> [Option<Hit>; PACKET] {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx::detect() {
            // SAFETY: the CPU has AVX.
            return unsafe { self.packet_avx(avx, origin, dirs, active, t_max) };
        }
        self.packet_with(Portable, origin, dirs, active, t_max)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn packet_avx(
        &self,
        avx: Avx<2>,
        origin: Vec3,
        dirs: &[Vec3; PACKET],
        active: u32,
        t_max: f32,
    ) -> [Option<Hit>; PACKET] {
        self.packet_with(avx, origin, dirs, active, t_max)
    }

    /// The packet traversal: nearer children first by their nearest lane; a child is
    /// stacked with the lanes that entered it, and a popped child keeps only the lanes
    /// whose best hit is still beyond its nearest entry.
    #[inline(always)]
    fn packet_with(
        &self,
        tests: impl Tests,
        origin: Vec3,
        dirs: &[Vec3; PACKET],
        active: u32,
        t_max: f32,
    ) -> [Option<Hit>; PACKET] {
        let mut nearest = [Nearest::new(t_max); PACKET];
        if self.wide.is_empty() || active == 0 {
            return nearest.map(|n| n.hit);
        }
        let mut inv = [[0.0f32; PACKET]; 3];
        for (l, d) in dirs.iter().enumerate() {
            let r = d.recip();
            for a in 0..3 {
                inv[a][l] = r[a];
            }
        }
        let rays = PacketRays { origin, inv };
        let mut shears: Option<PacketShear> = None;
        let limits = |nearest: &[Nearest; PACKET]| {
            let mut t = [0.0; PACKET];
            for (t, n) in t.iter_mut().zip(nearest) {
                *t = n.limit();
            }
            t
        };
        // (first, count as in `WideNode`, lanes, nearest entry). Uninitialised, as in
        // the single-ray traversal.
        let mut stack = [MaybeUninit::<(u32, u32, u32, f32)>::uninit(); WIDE_STACK];
        let mut sp = 0;
        let (mut first, mut count, mut lanes) = (0u32, 0u32, active);
        loop {
            if count > 0 {
                let shears = shears.get_or_insert_with(|| PacketShear::new(origin, dirs));
                if count < lanes.count_ones() {
                    // Fewer triangles than rays: each triangle against the rays at once.
                    for i in first..first + count {
                        let tri = &self.triangles[i as usize];
                        let test = tests.packet_triangle(shears, tri, lanes, &limits(&nearest));
                        let mut left = test.kept | test.edge;
                        while left != 0 {
                            let l = left.trailing_zeros() as usize;
                            left &= left - 1;
                            let near = &mut nearest[l];
                            let h = if test.kept & (1 << l) != 0 {
                                test.hit(l, near.limit())
                            } else {
                                shears.rays[l].intersect(tri, near.limit())
                            };
                            if let Some(h) = h {
                                let faces = faces_ray(tri, dirs[l]);
                                near.offer(h, i, faces, |t| self.triangles[t as usize].source);
                            }
                        }
                    }
                } else {
                    let mut left = lanes;
                    while left != 0 {
                        let l = left.trailing_zeros() as usize;
                        left &= left - 1;
                        let shear = &shears.rays[l];
                        self.leaf_nearest(tests, shear, dirs[l], first, count, &mut nearest[l]);
                    }
                }
            } else if lanes.count_ones() <= ONE_BY_ONE {
                // Few rays left in this subtree: a node test costs a packet eight
                // children's passes, a ray one; trace them one by one from here.
                let shears = shears.get_or_insert_with(|| PacketShear::new(origin, dirs));
                let mut left = lanes;
                while left != 0 {
                    let l = left.trailing_zeros() as usize;
                    left &= left - 1;
                    let near = &mut nearest[l];
                    let (dir, shear) = (dirs[l], &shears.rays[l]);
                    self.traverse_from(tests, first, origin, dir, near.limit(), |f, c| {
                        self.leaf_nearest(tests, shear, dir, f, c, near);
                        (false, near.limit())
                    });
                }
            } else {
                let node = &self.wide[first as usize];
                let (entered, near) = tests.packet_children(&rays, node, &limits(&nearest), lanes);
                let mask = (0..WIDTH).fold(0, |m, k| m | ((entered[k] != 0) as u32) << k);
                let (order, len) = wide::by_entry(mask, &near);
                if len > 0 {
                    let skip = (len - 1).saturating_sub(WIDE_STACK - sp);
                    for &k in &order[skip..len - 1] {
                        stack[sp].write((node.first[k], node.count[k], entered[k], near[k]));
                        sp += 1;
                    }
                    let k = order[len - 1];
                    (first, count, lanes) = (node.first[k], node.count[k], entered[k]);
                    continue;
                }
            }
            loop {
                if sp == 0 {
                    return nearest.map(|n| n.hit);
                }
                sp -= 1;
                // SAFETY: entries below `sp` are written before `sp` passes them.
                let (f, c, m, t_entry) = unsafe { stack[sp].assume_init() };
                let mut keep = 0;
                let mut left = m;
                while left != 0 {
                    let l = left.trailing_zeros();
                    left &= left - 1;
                    if t_entry <= nearest[l as usize].limit() * 1.000_000_2 {
                        keep |= 1 << l;
                    }
                }
                if keep != 0 {
                    (first, count, lanes) = (f, c, keep);
                    break;
                }
            }
        }
    }
}

/// An order of `dirs` that puts directions close on the sphere close in the list: by
/// the Morton code of their octahedral coordinates. Packets of consecutive rays in this
/// order share the most traversal.
pub fn coherent_order(dirs: &[Vec3]) -> Vec<u32> {
    let key = |d: Vec3| {
        let d = d / d.abs().element_sum().max(f32::MIN_POSITIVE);
        let mut p = Vec2::new(d.x, d.y);
        if d.z < 0.0 {
            p = (Vec2::ONE - Vec2::new(p.y, p.x).abs()) * p.signum();
        }
        // [-1, 1]² to 16 bits an axis, interleaved.
        let q = (p * 0.5 + 0.5).clamp(Vec2::ZERO, Vec2::ONE) * 65535.0;
        let spread = |mut x: u32| {
            x &= 0xffff;
            x = (x | (x << 8)) & 0x00ff_00ff;
            x = (x | (x << 4)) & 0x0f0f_0f0f;
            x = (x | (x << 2)) & 0x3333_3333;
            (x | (x << 1)) & 0x5555_5555
        };
        spread(q.x as u32) | (spread(q.y as u32) << 1)
    };
    let mut keyed: Vec<(u32, u32)> = (0..dirs.len() as u32)
        .map(|i| (key(dirs[i as usize]), i))
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::wide::tests::Lcg;
    use crate::scene::Triangle;

    #[test]
    fn the_portable_packet_gives_each_ray_its_own_hit() {
        let mut rng = Lcg(9);
        let tris: Vec<Triangle> = (0..2000)
            .map(|_| {
                let c = rng.vec() * 8.0;
                Triangle {
                    p: [c, c + rng.vec() - 0.5, c + rng.vec() - 0.5],
                    uv: [Vec2::ZERO; 3],
                    material: 0,
                }
            })
            .collect();
        let bvh = Bvh::build(&tris);
        let mut hits = 0;
        for _ in 0..200 {
            let o = rng.vec() * 8.0;
            let mut dirs = [Vec3::X; PACKET];
            for d in &mut dirs {
                *d = (rng.vec() - 0.5).normalize_or(Vec3::Y);
            }
            // All lanes, so that the packet tests run before it goes one by one.
            let active = 0xff;
            let got = bvh.packet_with(Portable, o, &dirs, active, f32::INFINITY);
            for l in 0..PACKET {
                let one = (active >> l & 1 == 1)
                    .then(|| bvh.closest_hit(o, dirs[l], f32::INFINITY))
                    .flatten();
                assert_eq!(got[l], one, "lane {l} from {o} along {}", dirs[l]);
                hits += one.is_some() as u32;
            }
        }
        assert!(hits > 400, "{hits}");
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn both_packet_box_tests_agree() {
        if !std::arch::is_x86_feature_detected!("avx") {
            return;
        }
        let mut rng = Lcg(4);
        let mut entered = 0;
        for _ in 0..5000 {
            let mut node = WideNode::NONE;
            for k in 0..WIDTH {
                let a = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse());
                let b = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse());
                for axis in 0..3 {
                    node.lo[axis][k] = a[axis].min(b[axis]);
                    node.hi[axis][k] = a[axis].max(b[axis]);
                }
                node.count[k] = if rng.f32() < 0.2 { EMPTY } else { 1 };
            }
            let origin = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse());
            let mut inv = [[0.0; PACKET]; 3];
            let mut t_max = [f32::INFINITY; PACKET];
            for l in 0..PACKET {
                // Exact zeros in directions: rays in a box's plane.
                let d = Vec3::new(rng.coarse(), rng.coarse(), rng.coarse()).recip();
                for a in 0..3 {
                    inv[a][l] = d[a];
                }
                if rng.f32() < 0.5 {
                    t_max[l] = rng.f32() * 3.0;
                }
            }
            let rays = PacketRays { origin, inv };
            let active = (rng.f32() * 255.0) as u32 | 1;
            let portable = packet_children_portable(&rays, &node, &t_max, active);
            // SAFETY: the CPU has AVX (checked above).
            let avx = unsafe { packet_children_avx::<0>(&rays, &node, &t_max, active) };
            assert_eq!(portable.0, avx.0);
            for k in 0..WIDTH {
                if portable.0[k] != 0 {
                    entered += 1;
                    assert_eq!(portable.1[k].to_bits(), avx.1[k].to_bits());
                }
            }
        }
        assert!(entered > 10_000, "{entered}");
    }
}
