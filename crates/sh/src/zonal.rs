//! Zonal harmonics: functions symmetric about an axis, `f(ω) = g(ω·a)`.
//!
//! A zonal function has one coefficient per band, `z_l = ∫ g(ω·Z) Y_l^0(ω) dω`; rotated to
//! axis `a` its SH coefficients are `f_lm = √(4π/(2l+1)) z_l Y_lm(a)` (the addition
//! theorem). Zonal lobes rotate by evaluating the basis once, which is why LDPRT uses them.

use core::f64::consts::PI;

use crate::basis;
use crate::convolve::clamped_cosine_zonal;

/// Writes the SH coefficients of the zonal function with coefficients `zh[l]` rotated to
/// unit axis `axis` into `out` (a square length; bands past `zh.len()` become zero).
/// Returns `false` for a non-square `out`.
pub fn zonal_to_sh(zh: &[f64], axis: glam::DVec3, out: &mut [f64]) -> bool {
    if !basis::eval_basis_f64(axis, out) {
        return false;
    }
    let mut l = 0;
    while (l + 1) * (l + 1) <= out.len() {
        let z = zh.get(l).copied().unwrap_or(0.0);
        let k = crate::math::sqrt(4.0 * PI / (2 * l + 1) as f64) * z;
        for c in &mut out[l * l..(l + 1) * (l + 1)] {
            *c *= k;
        }
        l += 1;
    }
    true
}

/// Zonal coefficient `z_l` of the clamped cosine `max(0, cos θ)`: `Â_l √((2l+1)/4π)`.
pub fn clamped_cosine_zh(l: usize) -> f64 {
    clamped_cosine_zonal(l) * crate::math::sqrt((2 * l + 1) as f64 / (4.0 * PI))
}

/// Zonal coefficient `z_l` of a constant-radiance cap of half-angle `alpha` around the
/// axis (a disc light such as the sun): `2π ∫_{cos α}^1 P̄_l(t) dt`, in closed form via
/// `∫ P_l = (P_{l+1} - P_{l-1}) / (2l+1)`.
pub fn cap_zh(l: usize, alpha: f64) -> f64 {
    let t = crate::math::cos(alpha);
    let norm = crate::math::sqrt((2 * l + 1) as f64 / (4.0 * PI));
    if l == 0 {
        return 2.0 * PI * (1.0 - t) * norm;
    }
    let p = legendre(l + 1, t);
    let q = legendre(l - 1, t);
    // ∫_t^1 P_l = [P_{l+1} - P_{l-1}]_t^1 / (2l+1), and P_k(1) = 1 for all k.
    2.0 * PI * norm * (q - p) / (2 * l + 1) as f64
}

/// Legendre polynomial `P_l(t)` by the three-term recurrence.
pub fn legendre(l: usize, t: f64) -> f64 {
    let (mut p0, mut p1) = (1.0, t);
    if l == 0 {
        return p0;
    }
    for k in 1..l {
        let kf = k as f64;
        let p2 = ((2.0 * kf + 1.0) * t * p1 - kf * p0) / (kf + 1.0);
        p0 = p1;
        p1 = p2;
    }
    p1
}
