//! The basis against an independent 150-digit mpmath reference (`data/`), and
//! orthonormality by exact quadrature.

use irv_sh::basis::{eval_basis, eval_basis_f64};
use irv_sh::glam::DVec3;

struct Row {
    l: usize,
    dir: DVec3,
    values: Vec<f64>,
}

fn reference() -> Vec<Row> {
    let text = include_str!("data/basis_reference.txt");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            let l: usize = f[1].parse().unwrap();
            // Exact binary32 values: not renormalised, the reference is evaluated at them.
            let dir = DVec3::new(
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
                f[4].parse().unwrap(),
            );
            let values: Vec<f64> = f[5..].iter().map(|v| v.parse().unwrap()).collect();
            assert_eq!(
                values.len(),
                2 * l + 1,
                "malformed reference line for l={l}"
            );
            Row { l, dir, values }
        })
        .collect()
}

/// Worst error of band `l` relative to the band's peak value `√((2l+1)/4π)` (the value of
/// `Y_l^0` at the pole), so high bands are judged on the same scale as low ones.
fn check(max_l: usize, tol: f64, f32_path: bool) -> f64 {
    let rows = reference();
    let mut worst = 0.0f64;
    let mut checked = 0;
    for row in rows.iter().filter(|r| r.l <= max_l) {
        let n = (row.l + 1) * (row.l + 1);
        let got: Vec<f64> = if f32_path {
            let mut y = vec![0.0f32; n];
            assert!(eval_basis(row.dir.as_vec3(), &mut y));
            y.iter().map(|v| *v as f64).collect()
        } else {
            let mut y = vec![0.0f64; n];
            assert!(eval_basis_f64(row.dir, &mut y));
            y
        };
        let peak = ((2 * row.l + 1) as f64 / (4.0 * std::f64::consts::PI)).sqrt();
        for (k, want) in row.values.iter().enumerate() {
            let got = got[row.l * row.l + k];
            let err = (got - want).abs() / peak;
            assert!(
                err <= tol,
                "l={} m={} dir={:?}: got {got:e}, want {want:e}, relative error {err:e} > {tol:e}",
                row.l,
                k as i64 - row.l as i64,
                row.dir
            );
            worst = worst.max(err);
            checked += 1;
        }
    }
    assert!(
        checked >= 8 * (max_l.min(40) + 1).pow(2),
        "the reference data was not read ({checked} values)"
    );
    worst
}

#[test]
fn f32_basis_matches_mpmath_to_l40() {
    // f32 rounding of the direction alone contributes ~l·6e-8; 1e-5 leaves room for
    // the recurrence's growth to l = 40 and no more.
    let worst = check(40, 1e-5, true);
    println!("f32 basis, l <= 40: worst relative error {worst:e}");
}

#[test]
fn f64_basis_matches_mpmath_to_l100() {
    let worst = check(100, 1e-12, false);
    println!("f64 basis, l <= 100: worst relative error {worst:e}");
}

#[test]
fn f32_closed_form_bands_are_near_rounding() {
    // l <= 4 uses the polynomials directly: a few ulps.
    let worst = check(4, 1e-6, true);
    println!("f32 basis, l <= 4: worst relative error {worst:e}");
}

#[test]
fn orthonormal_by_quadrature() {
    // Gauss–Legendre × uniform azimuth with 24 nodes is exact for degree < 48, so
    // ∫ Y_i Y_j over bands l <= 20 (degree <= 40) is computed exactly up to rounding.
    let bands = 21;
    let n = bands * bands;
    let rule = irv_sh::quadrature::sphere_rule(24);
    let total: f64 = rule.iter().map(|(_, w)| w).sum();
    assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-12);
    let mut gram = vec![0.0f64; n * n];
    let mut y = vec![0.0f64; n];
    for (d, w) in &rule {
        eval_basis_f64(*d, &mut y);
        for i in 0..n {
            let wi = w * y[i];
            for j in i..n {
                gram[i * n + j] += wi * y[j];
            }
        }
    }
    let mut worst = 0.0f64;
    for i in 0..n {
        for j in i..n {
            let want = if i == j { 1.0 } else { 0.0 };
            let err = (gram[i * n + j] - want).abs();
            assert!(
                err < 1e-12,
                "<Y_{i}, Y_{j}> = {} (want {want})",
                gram[i * n + j]
            );
            worst = worst.max(err);
        }
    }
    println!("orthonormality to l = 20: worst deviation {worst:e}");
}
