//! The watertight ray–triangle test (Woop, Benthin and Wald 2013): per ray, the shear
//! that maps the ray onto its major axis ([`Shear`]), then per triangle the test in f32
//! with an f64 decision on edges. A block of eight triangles is tested at once (AVX,
//! [`Shear::block_avx`]) in the one-triangle test's operations and order, so a lane's
//! values are that test's bits; lanes on an edge go to the one-triangle test, so the
//! hits are that test's, whatever the CPU.

use irv_sh::glam::Vec3;

use super::{BvhTriangle, LANES, TriangleBlock};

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
        BlockTest {
            kept: 0,
            edge: (1u32 << lanes) - 1,
            v: [0.0; LANES],
            w: [0.0; LANES],
            t_scaled: [0.0; LANES],
            det: [0.0; LANES],
        }
    }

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
    pub(crate) fn block_avx(&self, block: &TriangleBlock, lanes: usize, t_max: f32) -> BlockTest {
        use std::arch::x86_64::*;
        let [kx, ky, kz] = self.k;
        let [sx, sy, sz] = self.s.map(|x| _mm256_set1_ps(x));
        let o = [0, 1, 2].map(|a| _mm256_set1_ps(self.origin[a]));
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
        let u = _mm256_sub_ps(_mm256_mul_ps(cx, by), _mm256_mul_ps(cy, bx));
        let v = _mm256_sub_ps(_mm256_mul_ps(ax, cy), _mm256_mul_ps(ay, cx));
        let w = _mm256_sub_ps(_mm256_mul_ps(bx, ay), _mm256_mul_ps(by, ax));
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
                _mm256_mul_ps(u, _mm256_mul_ps(sz, az)),
                _mm256_mul_ps(v, _mm256_mul_ps(sz, bz)),
            ),
            _mm256_mul_ps(w, _mm256_mul_ps(sz, cz)),
        );
        let limit = _mm256_mul_ps(_mm256_set1_ps(t_max), det);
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
        let all = (1u32 << lanes) - 1;
        let edge = _mm256_movemask_ps(on_edge) as u32 & all;
        let kept = !(_mm256_movemask_ps(rejected) as u32) & !edge & all;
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
            let test = unsafe { shear.block_avx(&block, lanes, t_max) };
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
