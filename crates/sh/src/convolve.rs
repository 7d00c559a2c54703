//! Convolution with the clamped cosine, irradiance, and the DirectX-SDK shader constants.
//!
//! Irradiance at a surface with normal `n` is `E(n) = ∫ L(ω) max(0, n·ω) dω`. The clamped
//! cosine is zonal, so by the Funk–Hecke theorem `E_lm = Â_l L_lm` with
//! `Â_0 = π`, `Â_1 = 2π/3`, `Â_l = 0` for odd `l > 1` and, for even `l >= 2`,
//! `Â_l = 2π (-1)^(l/2-1) / ((l+2)(l-1)) · C(l, l/2) / 2^l`
//! (Ramamoorthi and Hanrahan 2001: π, 2π/3, π/4, 0, -π/24, ...).

use glam::{Vec3, Vec4};

use crate::coeffs::ShRgbL2;

/// `Â_l`, the band-`l` factor of the clamped-cosine convolution, in f64.
pub fn clamped_cosine_zonal(l: usize) -> f64 {
    use core::f64::consts::PI;
    match l {
        0 => PI,
        1 => 2.0 * PI / 3.0,
        _ if l % 2 == 1 => 0.0,
        _ => {
            // C(l, l/2) / 2^l by the recurrence t_{k+2} = t_k (k+1)(k+2) / (4 (k/2+1)^2),
            // which never forms a factorial.
            let mut t = 1.0f64;
            let mut k = 0usize;
            while k < l {
                let h = (k / 2 + 1) as f64;
                t *= ((k + 1) * (k + 2)) as f64 / (4.0 * h * h);
                k += 2;
            }
            let sign = if (l / 2) % 2 == 1 { 1.0 } else { -1.0 };
            2.0 * PI * sign / (((l + 2) * (l - 1)) as f64) * t
        }
    }
}

/// `Â_l` for `l <= 8` in f32.
const ZONAL_F32: [f32; 9] = {
    use core::f32::consts::{FRAC_PI_4, PI};
    [
        PI,
        2.0 * PI / 3.0,
        FRAC_PI_4,
        0.0,
        -PI / 24.0,
        0.0,
        PI / 64.0,
        0.0,
        -PI / 128.0,
    ]
};

/// [`clamped_cosine_zonal`] in f32, exact table for `l <= 8`.
#[inline]
pub fn clamped_cosine_zonal_f32(l: usize) -> f32 {
    match ZONAL_F32.get(l) {
        Some(v) => *v,
        None => clamped_cosine_zonal(l) as f32,
    }
}

/// `Â_l` per coefficient index `i = l(l+1)+m`, for `l <= 8`: lets irradiance be one
/// multiply per coefficient with no per-band branching.
pub(crate) static ZONAL_BY_INDEX: [f32; 81] = {
    let mut out = [0.0f32; 81];
    let mut l = 0;
    while l < 9 {
        let mut i = l * l;
        while i < (l + 1) * (l + 1) {
            out[i] = ZONAL_F32[l];
            i += 1;
        }
        l += 1;
    }
    out
};

/// Multiplies band `l` of `coeffs` (any square length) by `Â_l`: radiance → irradiance.
pub fn convolve_clamped_cosine(coeffs: &mut [Vec3]) {
    let mut l = 0;
    while (l + 1) * (l + 1) <= coeffs.len() {
        let a = clamped_cosine_zonal_f32(l);
        for c in &mut coeffs[l * l..(l + 1) * (l + 1)] {
            *c *= a;
        }
        l += 1;
    }
}

/// The seven `float4` constants of the DirectX SDK's per-vertex SH irradiance shader.
///
/// ```hlsl
/// float3 x1 = float3(dot(cAr, n1), dot(cAg, n1), dot(cAb, n1));   // n1 = float4(n, 1)
/// float4 vB = n.xyzz * n.yzzx;
/// float3 x2 = float3(dot(cBr, vB), dot(cBg, vB), dot(cBb, vB));
/// float3 x3 = cC.rgb * (n.x * n.x - n.y * n.y);
/// float3 irradiance = x1 + x2 + x3;
/// ```
///
/// Built from radiance coefficients in irv's convention with normals in the same frame.
/// The result is irradiance `E(n)`; multiply by `albedo / π` for the exitant radiance of
/// a Lambertian surface. `cC.w` is 0.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct IrradianceConstants {
    /// Red: `(x, y, z, constant)` terms.
    pub c_ar: Vec4,
    /// Green: `(x, y, z, constant)` terms.
    pub c_ag: Vec4,
    /// Blue: `(x, y, z, constant)` terms.
    pub c_ab: Vec4,
    /// Red: `(xy, yz, zz, zx)` terms.
    pub c_br: Vec4,
    /// Green: `(xy, yz, zz, zx)` terms.
    pub c_bg: Vec4,
    /// Blue: `(xy, yz, zz, zx)` terms.
    pub c_bb: Vec4,
    /// `x² - y²` term per channel (rgb), w = 0.
    pub c_c: Vec4,
}

impl IrradianceConstants {
    /// Folds the L2 basis constants and the clamped-cosine factors into the seven vectors.
    pub fn from_radiance(radiance: &ShRgbL2) -> Self {
        let e = radiance.convolve_clamped_cosine().coeffs;
        const C0: f32 = 0.282_094_8;
        const C1: f32 = 0.488_602_5;
        const C2: f32 = 1.092_548_4;
        const C3: f32 = 0.315_391_57;
        const C4: f32 = 0.546_274_2;
        let a = |ch: usize| {
            let g = |i: usize| e[i][ch];
            Vec4::new(C1 * g(3), C1 * g(1), C1 * g(2), C0 * g(0) - C3 * g(6))
        };
        let b = |ch: usize| {
            let g = |i: usize| e[i][ch];
            Vec4::new(C2 * g(4), C2 * g(5), 3.0 * C3 * g(6), C2 * g(7))
        };
        Self {
            c_ar: a(0),
            c_ag: a(1),
            c_ab: a(2),
            c_br: b(0),
            c_bg: b(1),
            c_bb: b(2),
            c_c: (e[8] * C4).extend(0.0),
        }
    }

    /// The shader above, on the CPU.
    #[inline]
    pub fn eval(&self, n: Vec3) -> Vec3 {
        let n1 = n.extend(1.0);
        let vb = Vec4::new(n.x * n.y, n.y * n.z, n.z * n.z, n.z * n.x);
        let x1 = Vec3::new(self.c_ar.dot(n1), self.c_ag.dot(n1), self.c_ab.dot(n1));
        let x2 = Vec3::new(self.c_br.dot(vb), self.c_bg.dot(vb), self.c_bb.dot(vb));
        let x3 = self.c_c.truncate() * (n.x * n.x - n.y * n.y);
        x1 + x2 + x3
    }

    /// The seven vectors in shader order (`cAr, cAg, cAb, cBr, cBg, cBb, cC`), e.g. for a
    /// uniform buffer of 112 bytes.
    pub fn to_array(&self) -> [[f32; 4]; 7] {
        [
            self.c_ar.to_array(),
            self.c_ag.to_array(),
            self.c_ab.to_array(),
            self.c_br.to_array(),
            self.c_bg.to_array(),
            self.c_bb.to_array(),
            self.c_c.to_array(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zonal_factors_match_ramamoorthi_hanrahan() {
        use core::f64::consts::PI;
        let want = [
            PI,
            2.0 * PI / 3.0,
            PI / 4.0,
            0.0,
            -PI / 24.0,
            0.0,
            PI / 64.0,
        ];
        for (l, w) in want.iter().enumerate() {
            assert!((clamped_cosine_zonal(l) - w).abs() < 1e-15, "l={l}");
        }
        for l in 0..9 {
            assert!((clamped_cosine_zonal_f32(l) as f64 - clamped_cosine_zonal(l)).abs() < 1e-7);
        }
    }
}
