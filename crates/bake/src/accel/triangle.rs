//! The watertight ray–triangle test (Woop, Benthin and Wald 2013): per ray, the shear
//! that maps the ray onto its major axis ([`Shear`]), then per triangle the test in f32
//! with an f64 decision on edges. A block of eight triangles is tested at once (AVX,
//! [`Shear::block_avx`]) in the one-triangle test's operations and order, so a lane's
//! values are that test's bits; lanes on an edge go to the one-triangle test, so the
//! hits are that test's, whatever the CPU.

use irv_sh::glam::Vec3;

use super::{BvhTriangle, LANES, TriangleBlock};

/// The watertight test's operations after the shear, eight lanes at once, from the
/// sheared vertices (`__m256` lanes), `sz`, the lanes' `t_max` and the lanes in use:
/// the [`BlockTest`] of those lanes. A macro, so that each AVX function inlines it.
#[cfg(target_arch = "x86_64")]
macro_rules! sheared_lanes {
    ($ax:ident, $ay:ident, $az:ident, $bx:ident, $by:ident, $bz:ident,
     $cx:ident, $cy:ident, $cz:ident, $sz:ident, $t_max:expr, $all:expr) => {{
        use std::arch::x86_64::*;
        let u = _mm256_sub_ps(_mm256_mul_ps($cx, $by), _mm256_mul_ps($cy, $bx));
        let v = _mm256_sub_ps(_mm256_mul_ps($ax, $cy), _mm256_mul_ps($ay, $cx));
        let w = _mm256_sub_ps(_mm256_mul_ps($bx, $ay), _mm256_mul_ps($by, $ax));
        let zero = _mm256_setzero_ps();
        let or3 = |a: __m256, b: __m256, c: __m256| _mm256_or_ps(_mm256_or_ps(a, b), c);
        let on_edge = or3(
            _mm256_cmp_ps::<_CMP_EQ_OQ>(u, zero),
            _mm256_cmp_ps::<_CMP_EQ_OQ>(v, zero),
            _mm256_cmp_ps::<_CMP_EQ_OQ>(w, zero),
        );
        let outside = _mm256_and_ps(
            or3(
                _mm256_cmp_ps::<_CMP_LT_OQ>(u, zero),
                _mm256_cmp_ps::<_CMP_LT_OQ>(v, zero),
                _mm256_cmp_ps::<_CMP_LT_OQ>(w, zero),
            ),
            or3(
                _mm256_cmp_ps::<_CMP_GT_OQ>(u, zero),
                _mm256_cmp_ps::<_CMP_GT_OQ>(v, zero),
                _mm256_cmp_ps::<_CMP_GT_OQ>(w, zero),
            ),
        );
        let det = _mm256_add_ps(_mm256_add_ps(u, v), w);
        let t_scaled = _mm256_add_ps(
            _mm256_add_ps(
                _mm256_mul_ps(u, _mm256_mul_ps($sz, $az)),
                _mm256_mul_ps(v, _mm256_mul_ps($sz, $bz)),
            ),
            _mm256_mul_ps(w, _mm256_mul_ps($sz, $cz)),
        );
        let limit = _mm256_mul_ps($t_max, det);
        let behind_or_beyond_pos = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(det, zero),
            _mm256_or_ps(
                _mm256_cmp_ps::<_CMP_LE_OQ>(t_scaled, zero),
                _mm256_cmp_ps::<_CMP_GT_OQ>(t_scaled, limit),
            ),
        );
        let behind_or_beyond_neg = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_LT_OQ>(det, zero),
            _mm256_or_ps(
                _mm256_cmp_ps::<_CMP_GE_OQ>(t_scaled, zero),
                _mm256_cmp_ps::<_CMP_LT_OQ>(t_scaled, limit),
            ),
        );
        let rejected = _mm256_or_ps(
            _mm256_or_ps(outside, _mm256_cmp_ps::<_CMP_EQ_OQ>(det, zero)),
            _mm256_or_ps(behind_or_beyond_pos, behind_or_beyond_neg),
        );
        let edge = _mm256_movemask_ps(on_edge) as u32 & $all;
        let kept = !(_mm256_movemask_ps(rejected) as u32) & !edge & $all;
        let mut out = BlockTest {
            kept,
            edge,
            v: [0.0; LANES],
            w: [0.0; LANES],
            t_scaled: [0.0; LANES],
            det: [0.0; LANES],
        };
        if kept != 0 {
            // SAFETY: each array holds 8 floats.
            unsafe {
                _mm256_storeu_ps(out.v.as_mut_ptr(), v);
                _mm256_storeu_ps(out.w.as_mut_ptr(), w);
                _mm256_storeu_ps(out.t_scaled.as_mut_ptr(), t_scaled);
                _mm256_storeu_ps(out.det.as_mut_ptr(), det);
            }
        }
        out
    }};
}

/// What the watertight test derives from the ray alone, once per ray: the axes of its
/// largest direction component and the shear that maps it onto that axis.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Shear {
    origin: Vec3,
    k: [usize; 3],
    s: [f32; 3],
}

impl Shear {
    #[inline]
    pub(crate) fn new(origin: Vec3, dir: Vec3) -> Self {
        let kz = dir.abs().max_position();
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if dir[kz] < 0.0 {
            core::mem::swap(&mut kx, &mut ky);
        }
        Self {
            origin,
            k: [kx, ky, kz],
            s: [dir[kx] / dir[kz], dir[ky] / dir[kz], 1.0 / dir[kz]],
        }
    }

    /// `(t, b1, b2)` for `0 < t <= t_max`, as [`intersect`](super::intersect).
    #[inline]
    pub(crate) fn intersect(&self, tri: &BvhTriangle, t_max: f32) -> Option<(f32, f32, f32)> {
        let origin = self.origin;
        let [kx, ky, kz] = self.k;
        let [sx, sy, sz] = self.s;
        let a = Vec3::from_array(tri.v0) - origin;
        let b = Vec3::from_array(tri.v1) - origin;
        let c = Vec3::from_array(tri.v2) - origin;
        let (ax, ay) = (a[kx] - sx * a[kz], a[ky] - sy * a[kz]);
        let (bx, by) = (b[kx] - sx * b[kz], b[ky] - sy * b[kz]);
        let (cx, cy) = (c[kx] - sx * c[kz], c[ky] - sy * c[kz]);
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            // On an edge in f32: decide in f64 so neighbours agree.
            let d =
                |p: f32, q: f32, r: f32, s: f32| (p as f64 * q as f64 - r as f64 * s as f64) as f32;
            u = d(cx, by, cy, bx);
            v = d(ax, cy, ay, cx);
            w = d(bx, ay, by, ax);
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let t_scaled = u * (sz * a[kz]) + v * (sz * b[kz]) + w * (sz * c[kz]);
        finish(v, w, t_scaled, det, t_max)
    }

    /// The block test where the CPU has no AVX: every lane left to the one-triangle
    /// test.
    #[inline]
    pub(crate) fn block_portable(lanes: usize) -> BlockTest {
        BlockTest::undecided((1u32 << lanes) - 1)
    }
}

impl BlockTest {
    /// Every lane of `lanes` left to the one-triangle test.
    #[inline]
    pub(crate) fn undecided(lanes: u32) -> Self {
        Self {
            kept: 0,
            edge: lanes,
            v: [0.0; LANES],
            w: [0.0; LANES],
            t_scaled: [0.0; LANES],
            det: [0.0; LANES],
        }
    }
}

impl Shear {
    /// [`Self::intersect`] on the first `lanes` triangles of `block` at once, up to
    /// its t-range test against `t_max`: its operations in its order, so the values
    /// of a kept lane are its bits. A lane with `u`, `v` or `w` exactly zero (decided
    /// in f64) goes to `edge`; a lane with a NaN, which no comparison rejects, is kept
    /// as the one-triangle test keeps it.
    ///
    /// # Safety
    /// The CPU must have AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    pub(crate) fn block_avx<const SITE: u8>(
        &self,
        block: &TriangleBlock,
        lanes: usize,
        t_max: f32,
    ) -> BlockTest {
        use std::arch::x86_64::*;
        let [kx, ky, kz] = self.k;
        // Arrays written out: `array::map` is not inlined into a function compiled for
        // AVX, and its closure would be a call per block.
        let [sx, sy, sz] = [
            _mm256_set1_ps(self.s[0]),
            _mm256_set1_ps(self.s[1]),
            _mm256_set1_ps(self.s[2]),
        ];
        let o = [
            _mm256_set1_ps(self.origin.x),
            _mm256_set1_ps(self.origin.y),
            _mm256_set1_ps(self.origin.z),
        ];
        // SAFETY: `TriangleBlock` is 32-byte aligned and each row is 8 floats at a
        // multiple of 32 bytes.
        let load = |vertex: usize, axis: usize| unsafe {
            _mm256_sub_ps(_mm256_load_ps(block.v[vertex][axis].as_ptr()), o[axis])
        };
        let sheared = |vertex: usize| {
            let z = load(vertex, kz);
            (
                _mm256_sub_ps(load(vertex, kx), _mm256_mul_ps(sx, z)),
                _mm256_sub_ps(load(vertex, ky), _mm256_mul_ps(sy, z)),
                z,
            )
        };
        let (ax, ay, az) = sheared(0);
        let (bx, by, bz) = sheared(1);
        let (cx, cy, cz) = sheared(2);
        sheared_lanes!(
            ax,
            ay,
            az,
            bx,
            by,
            bz,
            cx,
            cy,
            cz,
            sz,
            _mm256_set1_ps(t_max),
            (1u32 << lanes) - 1
        )
    }
}

/// The shears of up to [`LANES`] rays from one origin, lane by lane, for testing one
/// triangle against all of them ([`PacketShear::triangle_avx`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PacketShear {
    pub(crate) rays: [Shear; LANES],
    s: [[f32; LANES]; 3],
    /// Per sheared axis, the lanes whose source axis is 0, and those whose is 1 (all
    /// ones or zero, lane by lane).
    axis_0: [[u32; LANES]; 3],
    axis_1: [[u32; LANES]; 3],
}

impl PacketShear {
    pub(crate) fn new(origin: Vec3, dirs: &[Vec3; LANES]) -> Self {
        let rays = dirs.map(|d| Shear::new(origin, d));
        let mut out = Self {
            rays,
            s: [[0.0; LANES]; 3],
            axis_0: [[0; LANES]; 3],
            axis_1: [[0; LANES]; 3],
        };
        for (l, r) in rays.iter().enumerate() {
            for a in 0..3 {
                out.s[a][l] = r.s[a];
                out.axis_0[a][l] = if r.k[a] == 0 { u32::MAX } else { 0 };
                out.axis_1[a][l] = if r.k[a] == 1 { u32::MAX } else { 0 };
            }
        }
        out
    }

    /// [`Shear::intersect`] of `tri` against the rays of `lanes` at once, each up to its
    /// t-range test against its `t_max`, lane by lane that test's bits (as
    /// [`Shear::block_avx`], with rays for lanes).
    ///
    /// # Safety
    /// The CPU must have AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    pub(crate) fn triangle_avx<const SITE: u8>(
        &self,
        tri: &BvhTriangle,
        lanes: u32,
        t_max: &[f32; LANES],
    ) -> BlockTest {
        use std::arch::x86_64::*;
        // SAFETY: each row holds 8 values of 4 bytes.
        let load = |row: &[f32; LANES]| unsafe { _mm256_loadu_ps(row.as_ptr()) };
        // SAFETY: as above.
        let mask = |row: &[u32; LANES]| unsafe { _mm256_loadu_ps(row.as_ptr().cast()) };
        let [sx, sy, sz] = [load(&self.s[0]), load(&self.s[1]), load(&self.s[2])];
        let is_0 = [
            mask(&self.axis_0[0]),
            mask(&self.axis_0[1]),
            mask(&self.axis_0[2]),
        ];
        let is_1 = [
            mask(&self.axis_1[0]),
            mask(&self.axis_1[1]),
            mask(&self.axis_1[2]),
        ];
        let origin = self.rays[0].origin;
        // Each lane's coordinate `a` of the sheared frame: its ray's source axis.
        let pick = |a: usize, p: Vec3| {
            _mm256_blendv_ps(
                _mm256_blendv_ps(_mm256_set1_ps(p.z), _mm256_set1_ps(p.y), is_1[a]),
                _mm256_set1_ps(p.x),
                is_0[a],
            )
        };
        let sheared = |v: [f32; 3]| {
            let p = Vec3::from_array(v) - origin;
            let z = pick(2, p);
            (
                _mm256_sub_ps(pick(0, p), _mm256_mul_ps(sx, z)),
                _mm256_sub_ps(pick(1, p), _mm256_mul_ps(sy, z)),
                z,
            )
        };
        let (ax, ay, az) = sheared(tri.v0);
        let (bx, by, bz) = sheared(tri.v1);
        let (cx, cy, cz) = sheared(tri.v2);
        sheared_lanes!(ax, ay, az, bx, by, bz, cx, cy, cz, sz, load(t_max), lanes)
    }
}

/// [`Shear::intersect`]'s t-range test against `t_max` and its result, from its
/// values `v`, `w`, `t_scaled` and `det` (non-zero).
#[inline]
pub(crate) fn finish(
    v: f32,
    w: f32,
    t_scaled: f32,
    det: f32,
    t_max: f32,
) -> Option<(f32, f32, f32)> {
    if (det > 0.0 && (t_scaled <= 0.0 || t_scaled > t_max * det))
        || (det < 0.0 && (t_scaled >= 0.0 || t_scaled < t_max * det))
    {
        return None;
    }
    let rcp = 1.0 / det;
    Some((t_scaled * rcp, v * rcp, w * rcp))
}

/// A block's lanes after the block test.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BlockTest {
    /// Lanes that pass every test but the t-range one against a nearer `t_max`: their
    /// values below are the one-triangle test's, [`BlockTest::hit`] finishes them.
    pub(crate) kept: u32,
    /// Lanes the one-triangle test decides (on an edge, or no AVX).
    pub(crate) edge: u32,
    v: [f32; LANES],
    w: [f32; LANES],
    t_scaled: [f32; LANES],
    det: [f32; LANES],
}

impl BlockTest {
    /// `(t, b1, b2)` of kept lane `k` for `0 < t <= t_max`, as the one-triangle test.
    #[inline]
    pub(crate) fn hit(&self, k: usize, t_max: f32) -> Option<(f32, f32, f32)> {
        finish(self.v[k], self.w[k], self.t_scaled[k], self.det[k], t_max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytemuck::Zeroable;

    /// The block test's verdicts and values against the one-triangle test's, lane by
    /// lane (the portable block leaves every lane to that test, so only AVX is checked).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_block_test_gives_the_one_triangle_tests_bits() {
        if !std::arch::is_x86_feature_detected!("avx") {
            return;
        }
        let mut state = 11u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        // Coordinates on a coarse grid put rays through edges and vertices (u, v or
        // w exactly zero) as often as not.
        let mut coarse = || (next() * 4.0).floor() - 1.5;
        let (mut kept_hits, mut edges, mut dropped) = (0, 0, 0);
        let bits = |h: Option<(f32, f32, f32)>| h.map(|(t, b1, b2)| [t, b1, b2].map(f32::to_bits));
        for _ in 0..20_000 {
            let mut block = TriangleBlock::zeroed();
            let mut tris = [BvhTriangle::zeroed(); LANES];
            for (lane, t) in tris.iter_mut().enumerate() {
                let v = [0; 3].map(|_| [coarse(), coarse(), coarse()]);
                (t.v0, t.v1, t.v2) = (v[0], v[1], v[2]);
                for (vertex, p) in v.iter().enumerate() {
                    for axis in 0..3 {
                        block.v[vertex][axis][lane] = p[axis];
                    }
                }
            }
            let origin = Vec3::new(coarse(), coarse(), coarse()) * 2.0;
            let dir = Vec3::new(coarse(), coarse(), coarse() + 0.25);
            let t_max = if coarse() < 0.0 { f32::INFINITY } else { 2.0 };
            let nearer = t_max.min(4.0) * (coarse() + 1.5) * 0.25;
            let shear = Shear::new(origin, dir);
            let lanes = 1 + (coarse() + 1.5) as usize * 2;
            // SAFETY: the CPU has AVX (checked above).
            let test = unsafe { shear.block_avx::<0>(&block, lanes, t_max) };
            assert_eq!((test.kept | test.edge) >> lanes, 0, "only {lanes} lanes");
            assert_eq!(test.kept & test.edge, 0);
            for (k, t) in tris.iter().enumerate().take(lanes) {
                let one = shear.intersect(t, t_max);
                if test.kept & (1 << k) != 0 {
                    kept_hits += 1;
                    assert!(one.is_some(), "{origin} {dir} lane {k}");
                    assert_eq!(bits(test.hit(k, t_max)), bits(one));
                    assert_eq!(bits(test.hit(k, nearer)), bits(shear.intersect(t, nearer)));
                } else if test.edge & (1 << k) != 0 {
                    edges += 1;
                } else {
                    assert_eq!(one, None, "{origin} {dir} lane {k} dropped");
                    dropped += 1;
                }
            }
        }
        assert!(kept_hits > 500 && edges > 500, "{kept_hits} {edges}");
        assert!(dropped > 10 * kept_hits, "the block test drops {dropped}");
    }
}
