//! Gauss–Legendre quadrature on the sphere, for exact projection of polynomials and for
//! brute-force reference integrals.

use alloc::vec::Vec;

use glam::DVec3;

/// Nodes and weights of the `n`-point Gauss–Legendre rule on `[-1, 1]`, found by Newton
/// iteration on `P_n` from Chebyshev starting points (exact for degree `< 2n`).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    use core::f64::consts::PI;
    let mut nodes = Vec::with_capacity(n);
    let mut weights = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = crate::math::cos(PI * (i as f64 + 0.75) / (n as f64 + 0.5));
        let mut dp = 1.0;
        for _ in 0..100 {
            let (p, d) = legendre_and_derivative(n, x);
            dp = d;
            let dx = p / d;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let (_, d) = legendre_and_derivative(n, x);
        dp = if d != 0.0 { d } else { dp };
        nodes.push(x);
        weights.push(2.0 / ((1.0 - x * x) * dp * dp));
    }
    (nodes, weights)
}

fn legendre_and_derivative(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 1..n {
        let kf = k as f64;
        let p2 = ((2.0 * kf + 1.0) * x * p1 - kf * p0) / (kf + 1.0);
        p0 = p1;
        p1 = p2;
    }
    let d = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, d)
}

/// A product rule on the sphere: `n_theta` Gauss–Legendre nodes in `z` times `2 n_theta`
/// equally spaced azimuths. Integrates every polynomial of degree `< 2 n_theta` exactly.
/// Returns `(direction, weight)` pairs whose weights sum to 4π.
pub fn sphere_rule(n_theta: usize) -> Vec<(DVec3, f64)> {
    use core::f64::consts::PI;
    let (zs, ws) = gauss_legendre(n_theta);
    let n_phi = 2 * n_theta;
    let mut out = Vec::with_capacity(n_theta * n_phi);
    for (z, w) in zs.iter().zip(&ws) {
        let r = crate::math::sqrt((1.0 - z * z).max(0.0));
        for k in 0..n_phi {
            let phi = 2.0 * PI * (k as f64 + 0.5) / n_phi as f64;
            out.push((
                DVec3::new(r * crate::math::cos(phi), r * crate::math::sin(phi), *z),
                w * 2.0 * PI / n_phi as f64,
            ));
        }
    }
    out
}
