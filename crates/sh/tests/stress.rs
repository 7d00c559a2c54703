//! Numerical stress cases (issue 9): rotations compounded 10^5 times, and projection of
//! extreme HDR maps. Each case states what it checks and the bound it holds; the bounds
//! are derived from the arithmetic, not fitted to what the code happens to give.
//! (Evaluation at high band counts against mpmath is `basis_reference.rs`: f32 to
//! l = 40, f64 to l = 100.)

mod common;

use common::Rng;
use irv_sh::glam::{DMat3, DVec3, Vec3};
use irv_sh::project::{EquirectImage, project_equirect_bands};
use irv_sh::{ShRgbL2, ShRotationL2, ShRotator, basis, convolve, window};

const F32_EPS: f64 = f32::EPSILON as f64 / 2.0; // unit roundoff, 6e-8

/// `Σ c·Y(d)` in f64.
fn eval_f64(coeffs: &[Vec3], d: DVec3) -> DVec3 {
    let mut y = vec![0.0f64; coeffs.len()];
    assert!(basis::eval_basis_f64(d, &mut y));
    coeffs
        .iter()
        .zip(&y)
        .fold(DVec3::ZERO, |a, (c, y)| a + c.as_dvec3() * *y)
}

/// Largest `|g(d) − f(R⁻¹ d)|` over random directions, relative to `‖f‖₂` (which bounds
/// `|f(d)|` up to `√(bands²/4π)`).
fn rotation_error(f0: &[Vec3], g: &[Vec3], total: DMat3, rng: &mut Rng) -> f64 {
    let norm = f0
        .iter()
        .map(|c| c.as_dvec3().length_squared())
        .sum::<f64>()
        .sqrt();
    let inv = total.inverse();
    (0..2000)
        .map(|_| {
            let d = rng.dir();
            // The reference evaluates the original at the composed rotation's preimage:
            // it does not use the rotation code at all.
            let want = eval_f64(f0, (inv * d).normalize());
            (eval_f64(g, d) - want).abs().max_element()
        })
        .fold(0.0, f64::max)
        / norm
}

#[test]
fn rotations_compounded_a_hundred_thousand_times_stay_bounded() {
    // Checks: applying 10^5 random rotations one after another to an L6 expansion (the
    // general band-matrix rotator, the direct per-call rotator, the L2 matrix and the
    // one-pass L2 rotation) gives the expansion of the composed rotation: evaluated at
    // random d it equals the original at R⁻¹d, R the product of the f32 matrices applied
    // (composed in f64, so the reference shares no code with the rotator).
    //
    // Bound: each step rounds every coefficient of band l with an error of about
    // √(2l+1)·u·‖f_l‖ of random sign (a (2l+1)-term dot product, u = 2^-24); orthogonal
    // band matrices do not amplify it, so after n steps the coefficients are off by a
    // random walk of ≈ √n·√(2l+1)·u·‖f‖, and a direction's value by at most that times
    // ‖Y(d)‖ = √(B²/4π) (Cauchy–Schwarz and the addition theorem). With 4x headroom,
    // L6 (B = 7) and n = 10^5: 4·√(10^5)·√13·u·√(49/4π) ≈ 5.4e-4 of ‖f‖. A systematic
    // bias of 1e-8 per step (what f32-built matrices had) grows as n·1e-8 = 1e-3 of ‖f‖
    // per band, ≈ 2e-3 at a direction: it fails.
    const STEPS: usize = 100_000;
    let bands = 7;
    let n = bands * bands;
    let mut rng = Rng(90);
    let f0 = rng.coeffs(n);
    let bound = |l: usize| {
        let b = (l + 1) as f64;
        4.0 * (STEPS as f64).sqrt()
            * ((2 * l + 1) as f64).sqrt()
            * F32_EPS
            * (b * b / (4.0 * std::f64::consts::PI)).sqrt()
    };

    let mut general = f0.clone();
    let mut direct = f0.clone();
    let mut l2_matrix = ShRgbL2::new(f0[..9].try_into().unwrap());
    let mut l2_one_pass = l2_matrix;
    let mut rot = ShRotator::new(bands).unwrap();
    let mut total = DMat3::IDENTITY;
    for _ in 0..STEPS {
        let r = rng.rotation();
        total = r.as_dmat3() * total;
        rot.set_rotation(r);
        rot.rotate_in_place(&mut general).unwrap();
        rot.rotate_direct(r, &mut direct).unwrap();
        l2_matrix = ShRotationL2::new(r).rotate(&l2_matrix);
        l2_one_pass = irv_sh::rotate::rotate_l2(r, &l2_one_pass);
    }
    let cases: [(&str, &[Vec3], &[Vec3], usize); 4] = [
        ("band matrices, L6", &f0, &general, 6),
        ("direct, L6", &f0, &direct, 6),
        ("ShRotationL2", &f0[..9], &l2_matrix.coeffs, 2),
        ("rotate_l2", &f0[..9], &l2_one_pass.coeffs, 2),
    ];
    for (name, f, g, l) in cases {
        let e = rotation_error(f, g, total, &mut rng);
        println!(
            "{name}: after 10^5 rotations, max |g(d) - f(R^-1 d)| = {e:.2e} of |f| (bound {:.2e})",
            bound(l)
        );
        assert!(e < bound(l), "{name}: drift {e:e} exceeds {:e}", bound(l));
    }
}

/// Texel directions and solid angles of a `w × h` equirect map, computed here (the
/// module docs' layout: row 0 at +y, column 0 at azimuth −π, centre column looking −z).
fn texel(w: usize, h: usize, i: usize, j: usize) -> (DVec3, f64) {
    use std::f64::consts::PI;
    let (t0, t1) = (PI * j as f64 / h as f64, PI * (j + 1) as f64 / h as f64);
    let theta = 0.5 * (t0 + t1);
    let phi = 2.0 * PI * ((i as f64 + 0.5) / w as f64 - 0.5);
    let d = DVec3::new(
        theta.sin() * phi.sin(),
        theta.cos(),
        -theta.sin() * phi.cos(),
    );
    (d, 2.0 * PI / w as f64 * (t0.cos() - t1.cos()))
}

/// The zonal kernel that L2 irradiance applies to each direction of incoming radiance,
/// `k(x) = Σ_{l≤2} w_l Â_l (2l+1)/4π P_l(x)`, `x = n·ω`: the exact one is `max(x, 0)`.
fn l2_kernel(x: f64, window: [f64; 3]) -> f64 {
    let p = [1.0, x, 0.5 * (3.0 * x * x - 1.0)];
    (0..3)
        .map(|l| {
            window[l] * convolve::clamped_cosine_zonal(l) * (2 * l + 1) as f64
                / (4.0 * std::f64::consts::PI)
                * p[l]
        })
        .sum()
}

/// Checks one map: the projection against an f64 sum written here, the windowed L2
/// irradiance for negativity and against brute-force cosine integration of the texels.
fn check_hdr_map(name: &str, w: usize, h: usize, texels: &[Vec3]) -> f64 {
    let img = EquirectImage {
        width: w,
        height: h,
        texels,
    };
    let sh = project_equirect_bands(&img, 3).unwrap();
    let c = sh.coeffs();
    assert!(c.iter().all(|v| v.is_finite()), "{name}: {c:?}");
    // (1) Projection: the library accumulates in f64 too, so the only loss allowed is the
    // final rounding to f32 plus f64 summation error over w·h terms: ≤ 4u·|c0| per
    // coefficient (|c_lm| ≤ √(2l+1)·c0 for non-negative radiance, so c0 is the scale).
    let mut want = [DVec3::ZERO; 9];
    let mut y = [0.0f64; 9];
    let mut flux = DVec3::ZERO;
    for j in 0..h {
        for i in 0..w {
            let (d, omega) = texel(w, h, i, j);
            let v = texels[j * w + i].as_dvec3() * omega;
            assert!(basis::eval_basis_f64(d, &mut y));
            for k in 0..9 {
                want[k] += v * y[k];
            }
            flux += v;
        }
    }
    let scale = want[0].max_element();
    for k in 0..9 {
        let e = (c[k].as_dvec3() - want[k]).abs().max_element();
        assert!(
            e <= 4.0 * F32_EPS * scale,
            "{name}: coefficient {k}: {} vs {} (error {e:e}, scale {scale:e})",
            c[k],
            want[k]
        );
    }
    // (2) Windowing: the automatic Hann window leaves L2 irradiance non-negative at 10^5
    // random directions the window search never visited (it searched a Fibonacci set).
    let mut windowed = c.to_vec();
    let report = window::auto_window(&windowed).unwrap();
    report.window.apply(&mut windowed);
    assert!(report.min_after >= 0.0, "{name}: {report:?}");
    let factors: [f64; 3] = std::array::from_fn(|l| report.window.factor(l) as f64);
    let mut irr = windowed.clone();
    convolve::convolve_clamped_cosine(&mut irr);
    let mut rng = Rng(7);
    let mean = irr[0].as_dvec3() * 0.282_094_791_773_878_14; // Y00
    for _ in 0..100_000 {
        let n = rng.dir();
        let e = eval_f64(&irr, n);
        // The window search bisects the width until its minimum is just above zero, so
        // a point it did not visit may be below by the search's resolution: 1e-6 of the
        // mean irradiance.
        assert!(
            (e + mean * 1e-6).min_element() >= 0.0,
            "{name}: windowed irradiance {e} at {n}"
        );
    }
    // (3) Accuracy: E_sh(n) − E(n) = ∫ L(ω) (k(n·ω) − max(n·ω, 0)) dω, so
    // |E_sh − E| ≤ sup_x |k(x) − max(x, 0)| · ∫ L dω (the flux). The sup is computed
    // here for the window chosen (0.094 without a window: L2's truncation of the
    // clamped cosine); the brute-force E sums every texel in f64.
    let sup = (0..=20_000)
        .map(|i| {
            let x = -1.0 + 2.0 * i as f64 / 20_000.0;
            (l2_kernel(x, factors) - x.max(0.0)).abs()
        })
        .fold(0.0, f64::max);
    let dirs: Vec<(DVec3, f64)> = (0..h)
        .flat_map(|j| (0..w).map(move |i| texel(w, h, i, j)))
        .collect();
    let mut worst = 0.0f64;
    for _ in 0..48 {
        let n = rng.dir();
        let truth = dirs
            .iter()
            .zip(texels)
            .fold(DVec3::ZERO, |a, ((d, omega), t)| {
                a + t.as_dvec3() * (*omega * d.dot(n).max(0.0))
            });
        let got = eval_f64(&irr, n);
        for ch in 0..3 {
            let bound = sup * flux[ch] * (1.0 + 1e-4);
            let e = (got[ch] - truth[ch]).abs();
            worst = worst.max(e / flux[ch]);
            assert!(
                e <= bound,
                "{name}: irradiance at {n}, channel {ch}: {} vs {} (error {e:e} > {bound:e})",
                got[ch],
                truth[ch]
            );
        }
    }
    println!(
        "{name}: window {:?}, kernel sup {sup:.4}, worst irradiance error {worst:.4} of the flux",
        report.window
    );
    sup
}

#[test]
fn extreme_hdr_projects_accurately_and_windows_non_negative() {
    // Checks the projection of maps spanning twelve decades and of a 10^5-nit sun: the
    // coefficients equal an independent f64 sum (≤ 4u of c0), the auto-windowed L2
    // irradiance is non-negative, and it is within the kernel bound of the brute-force
    // irradiance (see `check_hdr_map`).
    let (w, h) = (512, 256);
    let mut rng = Rng(11);
    // (a) Every texel log-uniform in [1e-6, 1e6], per channel.
    let random: Vec<Vec3> = (0..w * h)
        .map(|_| {
            let mut v = || 10f64.powf(-6.0 + 12.0 * rng.f64()) as f32;
            Vec3::new(v(), v(), v())
        })
        .collect();
    let sup = check_hdr_map("log-uniform 1e-6..1e6", w, h, &random);
    assert!(sup < 0.095, "no window needed: L2's own truncation, 0.094");
    // (b) A dim sky (1e-6 at the nadir rising to 1e-2 at the zenith) with a 10^5-nit
    // sun, 0.53° across, 35° above the horizon: the sun holds ~99.9 % of the flux and
    // rings below zero in L2 unless windowed. The window's kernel must be within 0.02 of
    // the best non-negative one for a directional light (searched below); the mildest
    // non-negative Hann window (width 2) would be 0.5 off.
    let (w, h) = (2048, 1024);
    let sun = DVec3::new(0.3, 35f64.to_radians().sin(), -0.6);
    let sun = DVec3::new(sun.x, 0.0, sun.z).normalize() * 35f64.to_radians().cos()
        + DVec3::Y * 35f64.to_radians().sin();
    let cos_radius = (0.265f64).to_radians().cos();
    let mut in_sun = 0;
    let sky: Vec<Vec3> = (0..w * h)
        .map(|k| {
            let (d, _) = texel(w, h, k % w, k / w);
            if d.dot(sun) >= cos_radius {
                in_sun += 1;
                Vec3::splat(1e5)
            } else {
                Vec3::splat(10f64.powf(-4.0 + 2.0 * d.y) as f32)
            }
        })
        .collect();
    assert!(in_sun >= 5, "the sun must cover texels: {in_sun}");
    let sup = check_hdr_map("1e5-nit sun", w, h, &sky);
    // The best any pair of factors can do for a directional light: a brute-force search
    // over (w1, w2) on a 101 × 101 grid for the kernel closest to max(x, 0) that is
    // non-negative (a delta's irradiance is the kernel itself).
    let xs: Vec<f64> = (0..=2000).map(|i| -1.0 + i as f64 / 1000.0).collect();
    let mut best = f64::INFINITY;
    for i in 0..=100 {
        for j in 0..=100 {
            let w = [1.0, i as f64 / 100.0, j as f64 / 100.0];
            let k: Vec<f64> = xs.iter().map(|&x| l2_kernel(x, w)).collect();
            if k.iter().all(|&v| v >= 0.0) {
                let e = xs
                    .iter()
                    .zip(&k)
                    .map(|(x, k)| (k - x.max(0.0)).abs())
                    .fold(0.0, f64::max);
                best = best.min(e);
            }
        }
    }
    println!("best non-negative L2 kernel for a delta: sup {best:.4}");
    assert!(
        sup <= best + 0.02,
        "the window costs {sup} of the flux where {best} is possible"
    );
}
