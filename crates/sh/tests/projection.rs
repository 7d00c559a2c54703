//! Projection, convolution and packing against analytic results.

mod common;

use std::f64::consts::PI;

use common::Rng;
use irv_sh::glam::{DVec3, Vec3};
use irv_sh::project::{
    AngularImage, CubeImage, EquirectImage, angular_texel, cube_direction, equirect_texel,
    project_angular, project_cube, project_equirect, project_samples, spherical_fibonacci_f64,
    stratified,
};
use irv_sh::{AmbientCube, Convention, IrradianceConstants, ShRgb, ShRgbL2, ShRgbL4};

/// Analytic zonal coefficients about +Z of the test functions.
fn constant_coeffs(bands: usize) -> Vec<f64> {
    (0..bands * bands)
        .map(|i| if i == 0 { 2.0 * PI.sqrt() } else { 0.0 })
        .collect()
}

/// f(ω) = z: only Y_1^0, with coefficient √(4π/3).
fn linear_coeffs(bands: usize) -> Vec<f64> {
    (0..bands * bands)
        .map(|i| if i == 2 { (4.0 * PI / 3.0).sqrt() } else { 0.0 })
        .collect()
}

/// f(ω) = max(0, z): `z_l = 2π √((2l+1)/4π) ∫_0^1 t P_l(t) dt`, integrated here by a
/// 64-point Gauss–Legendre rule on [0, 1] (exact for these polynomials), independently of
/// irv's closed-form `Â_l`.
fn clamped_cosine_coeffs(bands: usize) -> Vec<f64> {
    let (x, w) = irv_sh::quadrature::gauss_legendre(64);
    let mut out = vec![0.0; bands * bands];
    for l in 0..bands {
        // Map [-1, 1] → [0, 1].
        let integral: f64 = x
            .iter()
            .zip(&w)
            .map(|(xi, wi)| {
                let t = 0.5 * (xi + 1.0);
                0.5 * wi * t * irv_sh::zonal::legendre(l, t)
            })
            .sum();
        out[l * (l + 1)] = 2.0 * PI * ((2 * l + 1) as f64 / (4.0 * PI)).sqrt() * integral;
    }
    out
}

/// A test function: name, f(ω), and its exact coefficients for a band count.
type TestFunction = (&'static str, fn(DVec3) -> f64, fn(usize) -> Vec<f64>);

fn funcs() -> [TestFunction; 3] {
    [
        ("constant", |_| 1.0, constant_coeffs),
        ("linear z", |d| d.z, linear_coeffs),
        ("clamped cosine", |d| d.z.max(0.0), clamped_cosine_coeffs),
    ]
}

fn assert_close(name: &str, got: &[Vec3], want: &[f64], tol: f64) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        for ch in 0..3 {
            let e = (g[ch] as f64 - w).abs();
            assert!(
                e <= tol,
                "{name}: coefficient {i} channel {ch}: got {}, want {w} (|err| {e:e} > {tol:e})",
                g[ch]
            );
        }
    }
}

#[test]
fn analytic_coefficients_match_the_zonal_factors() {
    // The clamped cosine's zonal coefficients are Â_l √((2l+1)/4π).
    let want = clamped_cosine_coeffs(9);
    for l in 0..9 {
        let z = irv_sh::zonal::clamped_cosine_zh(l);
        assert!(
            (want[l * (l + 1)] - z).abs() < 1e-14,
            "l={l}: {} vs {z}",
            want[l * (l + 1)]
        );
    }
}

#[test]
fn fibonacci_and_stratified_samples_recover_analytic_coefficients() {
    for (name, f, coeffs) in funcs() {
        let n = 200_000u32;
        let fib = project_samples::<16>((0..n).map(|i| {
            let d = spherical_fibonacci_f64(i, n);
            (d, DVec3::splat(f(d)), 4.0 * PI / n as f64)
        }));
        // Smooth functions converge ~1/N on Fibonacci points; the kink of the clamped
        // cosine costs ~N^-0.75: 1e-4 covers both at N = 2e5.
        assert_close(&format!("fibonacci {name}"), &fib.coeffs, &coeffs(4), 1e-4);
        let strat =
            project_samples::<16>(stratified(400, 800, 7).map(|(d, w)| (d, DVec3::splat(f(d)), w)));
        // One jittered sample per cell: error ~N^-1 for smooth f (N = 3.2e5).
        assert_close(
            &format!("stratified {name}"),
            &strat.coeffs,
            &coeffs(4),
            2e-3,
        );
    }
}

#[test]
fn equirect_cube_and_angular_maps_recover_analytic_coefficients() {
    for (name, f, coeffs) in funcs() {
        let (w, h) = (1024usize, 512usize);
        let texels: Vec<Vec3> = (0..w * h)
            .map(|k| Vec3::splat(f(equirect_texel(w, h, k % w, k / w).0) as f32))
            .collect();
        let sh = project_equirect::<16>(&EquirectImage {
            width: w,
            height: h,
            texels: &texels,
        })
        .unwrap();
        // Midpoint rule per texel: O(texel²) ≈ 4e-5 for smooth f; the kink along a row
        // boundary adds O(texel) ≈ 3e-3 × (kink's share), measured 1e-4.
        assert_close(&format!("equirect {name}"), &sh.coeffs, &coeffs(4), 5e-4);

        let s = 256usize;
        let faces: Vec<Vec<Vec3>> = (0..6)
            .map(|face| {
                (0..s * s)
                    .map(|k| {
                        let (i, j) = (k % s, k / s);
                        let st = |v: usize| -1.0 + (2.0 * v as f64 + 1.0) / s as f64;
                        Vec3::splat(f(cube_direction(face, st(i), st(j)).normalize()) as f32)
                    })
                    .collect()
            })
            .collect();
        let cube = CubeImage {
            size: s,
            faces: std::array::from_fn(|k| faces[k].as_slice()),
        };
        let sh = project_cube::<16>(&cube).unwrap();
        assert_close(&format!("cube {name}"), &sh.coeffs, &coeffs(4), 5e-4);

        let a = 1024usize;
        let texels: Vec<Vec3> = (0..a * a)
            .map(|k| match angular_texel(a, k % a, k / a) {
                Some((d, _)) => Vec3::splat(f(d) as f32),
                None => Vec3::ZERO,
            })
            .collect();
        let sh = project_angular::<16>(&AngularImage {
            size: a,
            texels: &texels,
        })
        .unwrap();
        // Texel-centre solid angles near the rim (where dω/dA → 0 but the disc edge cuts
        // texels) limit the angular map to ~1e-3.
        assert_close(&format!("angular {name}"), &sh.coeffs, &coeffs(4), 3e-3);
    }
}

#[test]
fn map_layouts_put_known_directions_where_documented() {
    // Equirect centre looks along -Z, three quarters across is +X, the top row is +Y.
    let (d, _) = equirect_texel(4096, 2048, 2047, 1023);
    assert!(d.distance(DVec3::new(0.0, 0.0, -1.0)) < 2e-3, "{d}");
    let (d, _) = equirect_texel(4096, 2048, 3071, 1023);
    assert!(d.distance(DVec3::X) < 2e-3, "{d}");
    assert!(equirect_texel(4096, 2048, 0, 0).0.y > 0.999);
    // Cube face +Z centre is +Z; face +X, top-left corner is (1, 1, 1) (s = t = -1).
    assert_eq!(cube_direction(4, 0.0, 0.0), DVec3::Z);
    assert_eq!(cube_direction(0, -1.0, -1.0), DVec3::new(1.0, 1.0, 1.0));
    // Angular centre is -Z; the right edge midpoint is 90° to the right, +X.
    let (d, _) = angular_texel(1001, 500, 500).unwrap();
    assert!(d.distance(-DVec3::Z) < 1e-9);
    let (d, _) = angular_texel(1000, 749, 499).unwrap();
    assert!(d.distance(DVec3::X) < 1e-2, "{d}");
}

#[test]
fn texel_solid_angles_sum_to_the_sphere() {
    let (w, h) = (37usize, 19usize);
    let eq: f64 = (0..w * h)
        .map(|k| equirect_texel(w, h, k % w, k / w).1)
        .sum();
    assert!((eq - 4.0 * PI).abs() < 1e-12, "{eq}");
    let s = 13usize;
    let step = 2.0 / s as f64;
    let mut cube = 0.0;
    for i in 0..s {
        for j in 0..s {
            let (a0, b0) = (-1.0 + step * i as f64, -1.0 + step * j as f64);
            cube += 6.0 * irv_sh::project::cube_rect_solid_angle(a0, a0 + step, b0, b0 + step);
        }
    }
    assert!((cube - 4.0 * PI).abs() < 1e-12, "{cube}");
}

#[test]
fn irradiance_of_uniform_environment_is_pi_l() {
    let l = Vec3::new(0.5, 1.0, 2.0);
    let sh = ShRgbL4::constant(l);
    let mut rng = Rng(11);
    for _ in 0..100 {
        let n = rng.dir().as_vec3();
        let e = sh.irradiance(n);
        assert!(
            (e - l * std::f32::consts::PI).abs().max_element() < 1e-5,
            "{e}"
        );
    }
}

#[test]
fn irradiance_matches_brute_force_cosine_integration() {
    // A band-limited radiance (so SH irradiance is exact): compare with direct
    // ∫ L max(0, n·ω) dω over a fine quadrature. The kink of max(0, ·) limits the
    // quadrature to ~1e-4 relative, independent of irv's convolution.
    let mut rng = Rng(12);
    let mut radiance = ShRgbL2::ZERO;
    radiance[0] = Vec3::splat(4.0);
    for i in 1..9 {
        radiance[i] = Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32) - 0.5;
    }
    let rule = irv_sh::quadrature::sphere_rule(400);
    for _ in 0..10 {
        let n = rng.dir();
        let brute = rule.iter().fold(DVec3::ZERO, |acc, (d, w)| {
            acc + radiance.eval(d.as_vec3()).as_dvec3() * (n.dot(*d).max(0.0) * w)
        });
        let got = radiance.irradiance(n.as_vec3()).as_dvec3();
        let rel = ((got - brute).abs() / brute.abs()).max_element();
        assert!(
            rel < 1e-3,
            "n={n}: irv {got}, brute force {brute}, relative {rel:e}"
        );
    }
}

#[test]
fn directx_constants_agree_with_direct_formula() {
    let mut rng = Rng(13);
    for _ in 0..20 {
        let sh = ShRgbL2::new(rng.coeffs(9).try_into().unwrap());
        let k = IrradianceConstants::from_radiance(&sh);
        for _ in 0..20 {
            let n = rng.dir().as_vec3();
            let (a, b) = (k.eval(n), sh.irradiance(n));
            assert!((a - b).abs().max_element() < 1e-5, "{a} vs {b}");
        }
    }
}

#[test]
fn conventions_round_trip_and_match_their_definitions() {
    let mut rng = Rng(14);
    let c: [Vec3; 25] = rng.coeffs(25).try_into().unwrap();
    let sh = ShRgb::new(c);
    for conv in Convention::ALL {
        let there = sh.to_convention(conv);
        let back = ShRgb::from_convention(there, conv);
        assert_eq!(back, sh, "{conv:?}");
        assert_eq!(Convention::from_name(conv.name()), Some(conv));
    }
    // DirectXMath: Y_1^1 = -0.4886 x (Condon–Shortley): evaluating DirectX coefficients with
    // DirectX's basis must give the same function. Build DX's basis by its own formulas.
    let dx = sh.to_convention(Convention::DirectX);
    let d = Vec3::new(0.48, -0.6, 0.64);
    let (x, y, z) = (d.x, d.y, d.z);
    let dx_basis = [
        0.282_094_8,
        -0.488_602_5 * y,
        0.488_602_5 * z,
        -0.488_602_5 * x,
        1.092_548_4 * x * y,
        -1.092_548_4 * y * z,
        0.315_391_57 * (3.0 * z * z - 1.0),
        -1.092_548_4 * x * z,
        0.546_274_2 * (x * x - y * y),
    ];
    let via_dx: Vec3 = (0..9).map(|i| dx[i] * dx_basis[i]).sum();
    let via_irv = sh.resize::<9>().eval(d);
    assert!((via_dx - via_irv).abs().max_element() < 1e-5);
    // Ramamoorthi–Hanrahan: their frame mirrors z, so their function at (x, y, -z) is ours.
    let rh = sh
        .resize::<9>()
        .to_convention(Convention::RamamoorthiHanrahan);
    let rh_eval = ShRgbL2::new(rh).eval(Vec3::new(x, y, -z));
    assert!((rh_eval - via_irv).abs().max_element() < 1e-5);
}

#[test]
fn ambient_cube_round_trips_and_samples_the_axes() {
    let mut rng = Rng(15);
    let faces: [Vec3; 6] = rng
        .coeffs(6)
        .iter()
        .map(|c| *c + 2.0)
        .collect::<Vec<_>>()
        .try_into()
        .unwrap();
    let cube = AmbientCube { faces };
    let back = AmbientCube::from_radiance(&cube.to_radiance());
    for k in 0..6 {
        assert!(
            (back.faces[k] - faces[k]).abs().max_element() < 1e-5,
            "face {k}"
        );
    }
    // The SH irradiance and Valve's evaluation agree at the axes and, for the even part,
    // everywhere the cube is symmetric (A = B per axis).
    let sym = AmbientCube {
        faces: [faces[0], faces[0], faces[2], faces[2], faces[4], faces[4]],
    };
    let sh = sym.to_radiance();
    for _ in 0..50 {
        let n = rng.dir().as_vec3();
        assert!((sh.irradiance(n) - sym.eval(n)).abs().max_element() < 1e-4);
    }
}

#[test]
fn half_packing_saturates_and_reports_error() {
    let src = [
        1.0f32,
        1e-3,
        70_000.0,
        f32::INFINITY,
        f32::NAN,
        -3.3,
        6e-8,
        65504.0,
    ];
    let mut dst = [0u16; 8];
    let r = irv_sh::half::pack_f16_slice(&src, &mut dst);
    assert_eq!(r.saturated, 2);
    assert_eq!(r.nan, 1);
    assert!(r.max_rel_error <= 2f32.powi(-11), "{r:?}");
    for h in dst {
        assert!(irv_sh::half::f16_to_f32(h).is_finite());
    }
}

#[test]
fn ambient_cube_fit_is_the_least_squares_cube_over_the_sphere() {
    // The normal equations by brute force: a fine product rule over the six blend
    // functions n_a² [±n_a > 0], solved by Gaussian elimination in f64.
    let rule = irv_sh::quadrature::sphere_rule(96);
    let basis = |n: DVec3| -> [f64; 6] {
        let mut b = [0.0; 6];
        for a in 0..3 {
            let v = n[a];
            b[2 * a + usize::from(v < 0.0)] = v * v;
        }
        b
    };
    let mut rng = Rng(29);
    for _ in 0..5 {
        let mut radiance = ShRgbL4::ZERO;
        for (i, c) in rng.coeffs(25).into_iter().enumerate() {
            radiance[i] = c * if i == 0 { 1.0 } else { 0.3 };
        }
        radiance[0] += Vec3::splat(3.0);
        let fit = AmbientCube::fit(&radiance);
        for channel in 0..3 {
            let mut g = [[0.0f64; 7]; 6];
            for (d, w) in &rule {
                let b = basis(*d);
                // Only the bands the fit uses: l <= 2 of the irradiance.
                let e2 = radiance.resize::<9>().irradiance(d.as_vec3())[channel] as f64;
                for i in 0..6 {
                    for j in 0..6 {
                        g[i][j] += w * b[i] * b[j];
                    }
                    g[i][6] += w * b[i] * e2;
                }
            }
            for col in 0..6 {
                let pivot = (col..6)
                    .max_by(|&a, &b| g[a][col].abs().total_cmp(&g[b][col].abs()))
                    .unwrap();
                g.swap(col, pivot);
                for row in 0..6 {
                    if row != col {
                        let f = g[row][col] / g[col][col];
                        for k in col..7 {
                            g[row][k] -= f * g[col][k];
                        }
                    }
                }
            }
            for k in 0..6 {
                let brute = g[k][6] / g[k][k];
                let closed = fit.faces[k][channel] as f64;
                assert!(
                    (brute - closed).abs() < 2e-3 * brute.abs().max(1.0),
                    "face {k} channel {channel}: brute force {brute}, closed form {closed}"
                );
            }
        }
        // Nearer the irradiance than the cube that samples the axes.
        let sampled = AmbientCube::from_radiance(&radiance);
        assert!(
            fit.fit_error(&radiance) <= sampled.fit_error(&radiance) + 1e-4,
            "fit {} against sampled {}",
            fit.fit_error(&radiance),
            sampled.fit_error(&radiance)
        );
    }
    // A cube the blend represents exactly (symmetric faces: the even part only) is fitted
    // back exactly, with no error.
    let sym = AmbientCube {
        faces: [
            Vec3::splat(2.0),
            Vec3::splat(2.0),
            Vec3::new(5.0, 4.0, 3.0),
            Vec3::new(5.0, 4.0, 3.0),
            Vec3::splat(1.0),
            Vec3::splat(1.0),
        ],
    };
    let back = AmbientCube::fit(&sym.to_radiance());
    for k in 0..6 {
        assert!(
            (back.faces[k] - sym.faces[k]).abs().max_element() < 1e-4,
            "face {k}"
        );
    }
    assert!(back.fit_error(&sym.to_radiance()) < 1e-4);
}
