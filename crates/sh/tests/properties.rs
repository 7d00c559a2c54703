//! Property tests on random directions, rotations and coefficient vectors.

mod common;

use common::Rng;
use irv_sh::basis::eval_basis_f64;
use irv_sh::glam::{DVec3, Vec3};
use irv_sh::half::{F16_MAX, F16_MIN_NORMAL, f16_to_f32, f32_to_f16_saturating};
use irv_sh::{Convention, ShRotator, Window};
use proptest::prelude::*;

fn direction() -> impl Strategy<Value = DVec3> {
    (-1.0f64..1.0, 0.0f64..std::f64::consts::TAU).prop_map(|(z, phi)| {
        let r = (1.0 - z * z).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// Unsöld's addition theorem: Σ_m Y_lm(ω)² = (2l+1)/4π for every direction and band,
    /// a check that needs no reference values.
    #[test]
    fn band_energy_is_direction_independent(d in direction()) {
        let bands = 41;
        let mut y = vec![0.0f64; bands * bands];
        eval_basis_f64(d, &mut y);
        for l in 0..bands {
            let s: f64 = y[l * l..(l + 1) * (l + 1)].iter().map(|v| v * v).sum();
            let want = (2 * l + 1) as f64 / (4.0 * std::f64::consts::PI);
            prop_assert!((s - want).abs() < 1e-12 * want.max(1.0), "l={} sum {} want {}", l, s, want);
        }
    }

    /// Rotating by R and then by Rᵀ restores the coefficients; every band keeps its norm.
    #[test]
    fn rotation_is_invertible_and_norm_preserving(seed in any::<u64>()) {
        let mut rng = Rng(seed);
        let bands = 6;
        let f = rng.coeffs(bands * bands);
        let r = rng.rotation();
        let mut rot = ShRotator::new(bands).unwrap();
        rot.set_rotation(r);
        let mut g = f.clone();
        rot.rotate_in_place(&mut g).unwrap();
        for l in 0..bands {
            let band = |c: &[Vec3]| c[l * l..(l + 1) * (l + 1)].iter().map(|v| v.length_squared()).sum::<f32>();
            prop_assert!((band(&f) - band(&g)).abs() <= 1e-5 * band(&f).max(1.0));
        }
        rot.set_rotation(r.transpose());
        rot.rotate_in_place(&mut g).unwrap();
        for (a, b) in f.iter().zip(&g) {
            prop_assert!((*a - *b).abs().max_element() < 1e-5);
        }
    }

    /// Conventions are sign flips: applying one twice is the identity, and the magnitude
    /// of every coefficient is unchanged.
    #[test]
    fn conventions_are_involutions(seed in any::<u64>()) {
        let mut rng = Rng(seed);
        let c = rng.coeffs(49);
        for conv in Convention::ALL {
            let mut x = c.clone();
            conv.from_irv(&mut x);
            for (a, b) in x.iter().zip(&c) {
                prop_assert_eq!(a.abs(), b.abs());
            }
            conv.to_irv(&mut x);
            prop_assert_eq!(&x, &c);
        }
    }

    /// Half packing never produces Inf or NaN and keeps 2^-11 relative error in range.
    #[test]
    fn half_packing_is_bounded(x in any::<f32>()) {
        let h = f32_to_f16_saturating(x);
        let back = f16_to_f32(h);
        prop_assert!(back.is_finite());
        if x.is_finite() && x.abs() <= F16_MAX && x.abs() >= F16_MIN_NORMAL {
            prop_assert!((back - x).abs() <= x.abs() * 2f32.powi(-11), "{} -> {}", x, back);
        }
        if x.is_finite() && x.abs() > F16_MAX {
            prop_assert_eq!(back.abs(), F16_MAX);
        }
    }

    /// Windows are in [0, 1], keep band 0, and Hann never increases with the band.
    #[test]
    fn windows_are_damping(width in 0.5f32..40.0) {
        for w in [Window::Hann { width }, Window::Lanczos { width }] {
            prop_assert_eq!(w.factor(0), 1.0);
            for l in 0..48 {
                let f = w.factor(l);
                prop_assert!((-0.22..=1.0).contains(&f), "{:?} l={} factor {}", w, l, f);
            }
        }
        let h = Window::Hann { width };
        for l in 1..48 {
            prop_assert!(h.factor(l) <= h.factor(l - 1));
        }
    }
}

#[test]
fn auto_window_removes_negative_irradiance_from_a_sun() {
    // A 0.5° sun 10^7 times brighter than the sky (radiance 1e5 against 0.01), as L4
    // radiance: the truncated expansion rings below zero on the far side of the sphere.
    let bands = 5;
    let mut c = vec![Vec3::ZERO; bands * bands];
    let axis = DVec3::new(0.3, 0.8, -0.52).normalize();
    let mut zh = vec![0.0f64; bands];
    for (l, z) in zh.iter_mut().enumerate() {
        *z = irv_sh::zonal::cap_zh(l, 0.25f64.to_radians()) * 1e5;
    }
    let mut sh = vec![0.0f64; bands * bands];
    irv_sh::zonal::zonal_to_sh(&zh, axis, &mut sh);
    for (ci, s) in c.iter_mut().zip(&sh) {
        *ci = Vec3::splat(*s as f32);
    }
    c[0] += Vec3::splat(0.01 * 3.544_907_7); // sky of radiance 0.01
    let report = irv_sh::window::auto_window(&c).unwrap();
    assert!(
        report.min_before < 0.0,
        "the test lighting must ring: {report:?}"
    );
    assert!(report.min_after >= 0.0, "{report:?}");
    report.window.apply(&mut c);
    // Check positivity on points the search never visited.
    let mut rng = Rng(99);
    let scale = c[0].x * std::f32::consts::PI;
    for _ in 0..100_000 {
        let n = rng.dir().as_vec3();
        let mut y = vec![0.0f32; c.len()];
        irv_sh::basis::eval_basis(n, &mut y);
        let mut e = Vec3::ZERO;
        for l in 0..bands {
            let a = irv_sh::convolve::clamped_cosine_zonal(l) as f32;
            for i in l * l..(l + 1) * (l + 1) {
                e += c[i] * y[i] * a;
            }
        }
        assert!(
            e.min_element() >= -1e-6 * scale,
            "irradiance {e} at {n} after {:?}",
            report.window
        );
    }
    println!("{report:?}");
}
