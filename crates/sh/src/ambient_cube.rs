//! Valve's ambient cube: six irradiance colours, one per axis direction.
//!
//! Half-Life 2 shades a normal `n` by `n.x² C[±X] + n.y² C[±Y] + n.z² C[±Z]`, the sign of
//! each component picking the face; Bevy's irradiance volumes store exactly these six
//! colours per voxel because, unlike 8-bit normalised SH, they filter correctly in
//! hardware. `from_radiance` samples the SH irradiance at the six axes, and `to_radiance`
//! builds the L2 expansion whose irradiance equals the cube's at the six axes and matches
//! its even (`n_a²`) part everywhere, so cube → SH → cube is exact. [`AmbientCube::fit`]
//! is the least-squares cube instead: the one whose blend is nearest the SH irradiance
//! over the whole sphere, which is what an exporter wants (the axes alone overweight six
//! directions); [`AmbientCube::fit_error`] says how near.

use glam::Vec3;

use crate::coeffs::{ShRgb, ShRgbL2};

/// Six irradiance colours in the order +X, -X, +Y, -Y, +Z, -Z.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[repr(C)]
pub struct AmbientCube {
    /// Irradiance facing +X, -X, +Y, -Y, +Z, -Z.
    pub faces: [Vec3; 6],
}

impl AmbientCube {
    /// Irradiance of a radiance expansion at the six axis normals.
    pub fn from_radiance<const N: usize>(radiance: &ShRgb<N>) -> Self {
        let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        Self {
            faces: axes.map(|a| radiance.irradiance(a)),
        }
    }

    /// Valve's evaluation for unit normal `n`.
    pub fn eval(&self, n: Vec3) -> Vec3 {
        let sq = n * n;
        let pick = |v: f32, pos: usize| {
            if v >= 0.0 {
                self.faces[pos]
            } else {
                self.faces[pos + 1]
            }
        };
        pick(n.x, 0) * sq.x + pick(n.y, 2) * sq.y + pick(n.z, 4) * sq.z
    }

    /// The cube whose [`eval`](Self::eval) is nearest the irradiance of `radiance` in the
    /// least-squares sense over the sphere (uniform weight), from the irradiance's bands
    /// `l <= 2` (the clamped cosine removes band 3 and leaves band 4 at a 24th of band 0's
    /// gain; [`fit_error`](Self::fit_error) counts every band).
    ///
    /// The blend's six functions `n_a² [±n_a > 0]` have a closed-form Gram matrix (each
    /// squared: 2π/5; faces of different axes: π/15; opposite faces: 0) and closed-form
    /// products with `Y_0^0`, `Y_1^m` and `Y_2^0`, `Y_2^2` (the other band-2 functions
    /// integrate to 0 against them), so the normal equations split per axis into an odd
    /// part `D_a` and an even part `S_a`, solved exactly: `C[±a] = S_a ± D_a`.
    pub fn fit<const N: usize>(radiance: &ShRgb<N>) -> Self {
        use core::f32::consts::PI;
        const C0: f32 = 0.282_094_8;
        const C1: f32 = 0.488_602_5;
        const C3: f32 = 0.315_391_57;
        const C4: f32 = 0.546_274_2;
        // Irradiance coefficients (radiance times the clamped cosine's band gains).
        let e = |i: usize| {
            let gain = match i {
                0 => PI,
                1..=3 => 2.0 * PI / 3.0,
                _ => PI / 4.0,
            };
            radiance.coeffs.get(i).copied().unwrap_or(Vec3::ZERO) * gain
        };
        // Odd parts: (6π/15) D_a = ∫ n_a³ over the hemisphere (π/2) times Y_1's factor.
        let odd = [e(3), e(1), e(2)].map(|c| c * (C1 * (PI / 2.0) * 15.0 / (6.0 * PI)));
        // Even parts: (4π/15) S_a + (2π/15) Σ_b S_b = R_a, the mean of the two faces'
        // right-hand sides: Y_0^0 gives 2π/3, Y_2^0 (3z²-1) gives -4π/15 on x and y and
        // 8π/15 on z, Y_2^2 (x²-y²) gives 4π/15 on x, -4π/15 on y.
        let q = 4.0 * PI / 15.0;
        let base = e(0) * (C0 * 2.0 * PI / 3.0);
        let r = [
            base - e(6) * (C3 * q) + e(8) * (C4 * q),
            base - e(6) * (C3 * q) - e(8) * (C4 * q),
            base + e(6) * (C3 * 2.0 * q),
        ];
        let total = (r[0] + r[1] + r[2]) * (1.5 / PI);
        let even = r.map(|ra| (ra - total * (2.0 * PI / 15.0)) * (15.0 / (4.0 * PI)));
        Self {
            faces: [
                even[0] + odd[0],
                even[0] - odd[0],
                even[1] + odd[1],
                even[1] - odd[1],
                even[2] + odd[2],
                even[2] - odd[2],
            ],
        }
    }

    /// How far this cube's blend is from the irradiance of `radiance` (every band): the
    /// root-mean-square difference over the sphere divided by the root-mean-square
    /// irradiance, in luminance (Rec. 709); 0 where both are zero. Integrated by a
    /// 16 × 32 product rule ([`quadrature::sphere_rule`](crate::quadrature::sphere_rule)).
    #[cfg(feature = "alloc")]
    pub fn fit_error<const N: usize>(&self, radiance: &ShRgb<N>) -> f32 {
        let luma = |c: Vec3| 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
        let (mut diff, mut norm) = (0.0f64, 0.0f64);
        for (d, w) in crate::quadrature::sphere_rule(16) {
            let n = d.as_vec3();
            let e = luma(radiance.irradiance(n)) as f64;
            let f = luma(self.eval(n)) as f64;
            diff += w * (f - e) * (f - e);
            norm += w * e * e;
        }
        if norm > 0.0 {
            crate::math::sqrt(diff / norm) as f32
        } else if diff > 0.0 {
            f32::INFINITY
        } else {
            0.0
        }
    }

    /// The L2 radiance expansion described in the module docs.
    pub fn to_radiance(&self) -> ShRgbL2 {
        use core::f32::consts::PI;
        const C0: f32 = 0.282_094_8;
        const C1: f32 = 0.488_602_5;
        const C3: f32 = 0.315_391_57;
        const C4: f32 = 0.546_274_2;
        let f = &self.faces;
        // Even part S_a n_a² and odd part D_a n_a per axis.
        let s = [
            (f[0] + f[1]) * 0.5,
            (f[2] + f[3]) * 0.5,
            (f[4] + f[5]) * 0.5,
        ];
        let d = [
            (f[0] - f[1]) * 0.5,
            (f[2] - f[3]) * 0.5,
            (f[4] - f[5]) * 0.5,
        ];
        // x² = 1/3 + (x²-y²)/2 - (3z²-1)/6, y² = 1/3 - (x²-y²)/2 - (3z²-1)/6,
        // z² = 1/3 + (3z²-1)/3: irradiance coefficients, then ÷ Â_l for radiance.
        let mut e = ShRgbL2::ZERO;
        e[0] = (s[0] + s[1] + s[2]) / (3.0 * C0);
        e[1] = d[1] / C1;
        e[2] = d[2] / C1;
        e[3] = d[0] / C1;
        e[6] = (s[2] * 2.0 - s[0] - s[1]) / (6.0 * C3);
        e[8] = (s[0] - s[1]) / (2.0 * C4);
        let a = [PI, 2.0 * PI / 3.0, PI / 4.0];
        e.scale_bands(&[1.0 / a[0], 1.0 / a[1], 1.0 / a[2]])
    }
}
