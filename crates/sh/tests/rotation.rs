//! Rotation: orthogonal band matrices, agreement with evaluation at rotated directions,
//! compounded rotations, and the closed forms of bands 1 and 2.

mod common;

use common::{Rng, eval};
use irv_sh::glam::{Mat3, Vec3};
use irv_sh::{ShRgbL2, ShRotationL2, ShRotator};

fn max_orthogonality_error(m: &[f32], dim: usize) -> f64 {
    let mut worst = 0.0f64;
    for i in 0..dim {
        for j in 0..dim {
            let dot: f64 = (0..dim)
                .map(|k| m[i * dim + k] as f64 * m[j * dim + k] as f64)
                .sum();
            let want = if i == j { 1.0 } else { 0.0 };
            worst = worst.max((dot - want).abs());
        }
    }
    worst
}

#[test]
fn band_matrices_are_orthogonal_to_l24() {
    let mut rng = Rng(1);
    let mut rot = ShRotator::new(25).unwrap();
    let mut worst = 0.0f64;
    for _ in 0..5 {
        rot.set_rotation(rng.rotation());
        for l in 0..25 {
            let e = max_orthogonality_error(rot.band_matrix(l), 2 * l + 1);
            // The anchors quote ~3e-6 at l = 24 for Ivanic–Ruedenberg in f32.
            assert!(e < 2e-5, "band {l}: M Mᵀ deviates from I by {e:e}");
            worst = worst.max(e);
        }
    }
    println!("orthogonality of band matrices to l = 24: worst {worst:e}");
}

#[test]
fn rotate_then_evaluate_equals_evaluate_at_rotated_direction() {
    // g = rotate(f, R) must satisfy g(R ω) = f(ω) for every band count.
    let mut rng = Rng(2);
    for bands in [1usize, 2, 3, 4, 6, 9, 12] {
        let n = bands * bands;
        let mut rot = ShRotator::new(bands).unwrap();
        for _ in 0..10 {
            let r = rng.rotation();
            rot.set_rotation(r);
            let f = rng.coeffs(n);
            let mut g = vec![Vec3::ZERO; n];
            rot.rotate(&f, &mut g).unwrap();
            for _ in 0..10 {
                let w = rng.dir().as_vec3();
                let want = eval(&f, w);
                let got = eval(&g, r * w);
                let scale = (n as f32).sqrt();
                assert!(
                    (got - want).abs().max_element() < 2e-5 * scale * bands as f32,
                    "bands={bands}: g(Rω) = {got} but f(ω) = {want}"
                );
            }
        }
    }
}

#[test]
fn fast_l2_path_equals_general_rotator() {
    let mut rng = Rng(3);
    let mut rot = ShRotator::new(3).unwrap();
    for _ in 0..50 {
        let r = rng.rotation();
        rot.set_rotation(r);
        let f = rng.coeffs(9);
        let mut want = vec![Vec3::ZERO; 9];
        rot.rotate(&f, &mut want).unwrap();
        let sh = ShRgbL2::new(f.clone().try_into().unwrap());
        let got = ShRotationL2::new(r).rotate(&sh);
        for i in 0..9 {
            assert!(
                (got[i] - want[i]).abs().max_element() < 1e-6,
                "coefficient {i}"
            );
        }
    }
}

#[test]
fn compounded_rotations_keep_the_norm() {
    // 10^4 random rotations applied in sequence: each band's energy is invariant, so any
    // drift is accumulated rounding. Rounding the band matrices to f32 changes a band's
    // norm by ~(2l+1)·6e-8 per step with random sign: a walk of √(10^4) steps, ≤ 1.6e-5
    // for l = 6. A systematic bias of 1e-8 per step (what f32-built matrices had: 9e-5
    // in band 2) exceeds the 3e-5 bound.
    let mut rng = Rng(4);
    let bands = 7;
    let n = bands * bands;
    let mut rot = ShRotator::new(bands).unwrap();
    let f0 = rng.coeffs(n);
    let band_norm = |c: &[Vec3], l: usize| -> f64 {
        c[l * l..(l + 1) * (l + 1)]
            .iter()
            .map(|v| v.length_squared() as f64)
            .sum::<f64>()
            .sqrt()
    };
    let mut f = f0.clone();
    let mut l2 = ShRgbL2::new(f0[..9].try_into().unwrap());
    for _ in 0..10_000 {
        let r = rng.rotation();
        rot.set_rotation(r);
        rot.rotate_in_place(&mut f).unwrap();
        l2 = ShRotationL2::new(r).rotate(&l2);
    }
    for l in 0..bands {
        let (a, b) = (band_norm(&f0, l), band_norm(&f, l));
        let drift = (b - a).abs() / a;
        println!("band {l}: relative norm drift after 10^4 rotations {drift:e}");
        assert!(drift < 3e-5, "band {l}: norm {a} became {b}");
    }
    for l in 0..3 {
        let drift = (band_norm(&l2.coeffs, l) - band_norm(&f0, l)).abs() / band_norm(&f0, l);
        assert!(drift < 3e-5, "L2 fast path, band {l}: drift {drift:e}");
    }
}

#[test]
fn band1_is_the_rotation_in_yzx_order() {
    let mut rng = Rng(5);
    let r = rng.rotation();
    let rot = ShRotationL2::new(r);
    let perm = [1usize, 2, 0];
    for i in 0..3 {
        for j in 0..3 {
            assert_eq!(rot.band1[i * 3 + j], r.col(perm[j])[perm[i]]);
        }
    }
}

#[test]
fn rotation_about_z_has_the_closed_form_for_every_band() {
    // About z by α, Y_l^{±m} mix as a 2D rotation by mα: the (cos, sin) pair of order m
    // turns like (x + iy)^m. This fixes band 2 (and every band) in closed form.
    let alpha = 0.7f32;
    let bands = 9;
    let mut rot = ShRotator::new(bands).unwrap();
    rot.set_rotation(Mat3::from_rotation_z(alpha));
    for l in 0..bands {
        let dim = 2 * l + 1;
        let m = rot.band_matrix(l);
        let at = |mm: i32, nn: i32| m[(mm + l as i32) as usize * dim + (nn + l as i32) as usize];
        for k in 1..=l as i32 {
            let (s, c) = ((k as f32) * alpha).sin_cos();
            // g = M f; Re/Im pair: (c_k, s_k) → (c c_k - s s_k, s c_k + c s_k).
            assert!(
                (at(k, k) - c).abs() < 1e-5,
                "l={l} k={k}: {} vs cos {c}",
                at(k, k)
            );
            assert!((at(-k, -k) - c).abs() < 1e-5);
            assert!(
                (at(k, -k) + s).abs() < 1e-5,
                "l={l} k={k}: {} vs -sin {s}",
                at(k, -k)
            );
            assert!((at(-k, k) - s).abs() < 1e-5);
        }
        assert!((at(0, 0) - 1.0).abs() < 1e-5);
    }
}

#[test]
fn band2_closed_form_for_quarter_turn_about_x() {
    // Rx(90°): (x, y, z) → (x, -z, y). With g(Rω) = f(ω), g(ω) = f(Rᵀω) and
    // Rᵀ(x, y, z) = (x, z, -y). Substituting into the L2 polynomials:
    // xy → -xz... so g's coefficients follow from f's by this table, derived by hand:
    //   Y4 = c·xy  → f(Rᵀω) term c·x·z       = Y7
    //   Y5 = c·yz  → c·z·(-y)                = -Y5
    //   Y6 = c'(3z²-1) → c'(3y²-1)           = -Y6/2 - (√3/2) Y8
    //   Y7 = c·xz  → c·x·(-y)                = -Y4
    //   Y8 = c''(x²-y²) → c''(x²-z²)          = -(√3/2) Y6 + Y8/2
    let r = Mat3::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let rot = ShRotationL2::new(r);
    let s3 = 3f32.sqrt() / 2.0;
    // Matrix M with g = M f: column j is the image of basis function j.
    #[rustfmt::skip]
    let want: [[f32; 5]; 5] = [
        //        f4    f5    f6    f7    f8
        /* g4 */ [0.0,  0.0,  0.0, -1.0,  0.0],
        /* g5 */ [0.0, -1.0,  0.0,  0.0,  0.0],
        /* g6 */ [0.0,  0.0, -0.5,  0.0,  -s3],
        /* g7 */ [1.0,  0.0,  0.0,  0.0,  0.0],
        /* g8 */ [0.0,  0.0,  -s3,  0.0,  0.5],
    ];
    for i in 0..5 {
        for j in 0..5 {
            let got = rot.band2[i * 5 + j];
            assert!(
                (got - want[i][j]).abs() < 1e-6,
                "M[{i}][{j}] = {got}, want {}",
                want[i][j]
            );
        }
    }
}

#[test]
fn direct_rotation_matches_the_band_matrices() {
    // Random rotations and the gimbal cases the Euler extraction must survive.
    let mut rng = Rng(21);
    let tiny = Mat3::from_rotation_y(1e-6) * Mat3::from_rotation_z(0.4);
    let mut cases: Vec<Mat3> = (0..40).map(|_| rng.rotation()).collect();
    cases.extend([
        Mat3::IDENTITY,
        Mat3::from_rotation_z(1.3),
        tiny,
        Mat3::from_rotation_y(std::f32::consts::PI),
        Mat3::from_rotation_y(std::f32::consts::PI) * Mat3::from_rotation_z(-2.0),
        Mat3::from_rotation_y(std::f32::consts::PI - 1e-6) * Mat3::from_rotation_z(0.7),
        Mat3::from_rotation_x(std::f32::consts::FRAC_PI_2),
        Mat3::from_rotation_y(1e-3) * Mat3::from_rotation_z(2.9),
    ]);
    let bands = 9;
    let mut rot = ShRotator::new(bands).unwrap();
    for r in cases {
        let f = rng.coeffs(bands * bands);
        rot.set_rotation(r);
        let mut want = f.clone();
        rot.rotate_in_place(&mut want).unwrap();
        let mut got = f.clone();
        rot.rotate_direct(r, &mut got).unwrap();
        for (i, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!(
                (*a - *b).abs().max_element() < 2e-5,
                "rotation {r}: coefficient {i}: {a} vs {b}"
            );
        }
    }
}

#[test]
fn compounded_direct_rotations_keep_the_norm() {
    let mut rng = Rng(22);
    let bands = 7;
    let rot = ShRotator::new(bands).unwrap();
    let f0 = rng.coeffs(bands * bands);
    let mut f = f0.clone();
    for _ in 0..10_000 {
        rot.rotate_direct(rng.rotation(), &mut f).unwrap();
    }
    for l in 0..bands {
        let norm = |c: &[Vec3]| {
            c[l * l..(l + 1) * (l + 1)]
                .iter()
                .map(|v| v.length_squared() as f64)
                .sum::<f64>()
                .sqrt()
        };
        let drift = (norm(&f) - norm(&f0)).abs() / norm(&f0);
        println!("direct, band {l}: relative norm drift after 10^4 rotations {drift:e}");
        assert!(drift < 3e-5, "band {l}: drift {drift:e}");
    }
}

#[test]
fn one_pass_l2_rotation_matches_and_keeps_the_norm() {
    let mut rng = Rng(23);
    for _ in 0..100 {
        let r = rng.rotation();
        let sh = ShRgbL2::new(rng.coeffs(9).try_into().unwrap());
        let want = ShRotationL2::new(r).rotate(&sh);
        let got = irv_sh::rotate::rotate_l2(r, &sh);
        for i in 0..9 {
            assert!(
                (got[i] - want[i]).abs().max_element() < 2e-6,
                "coefficient {i}: {} vs {}",
                got[i],
                want[i]
            );
        }
    }
    let f0 = ShRgbL2::new(rng.coeffs(9).try_into().unwrap());
    let mut f = f0;
    for _ in 0..10_000 {
        f = irv_sh::rotate::rotate_l2(rng.rotation(), &f);
    }
    for l in 0..3 {
        let norm = |c: &ShRgbL2| {
            c.band(l)
                .iter()
                .map(|v| v.length_squared() as f64)
                .sum::<f64>()
                .sqrt()
        };
        let drift = (norm(&f) - norm(&f0)).abs() / norm(&f0);
        println!("rotate_l2, band {l}: relative norm drift after 10^4 rotations {drift:e}");
        assert!(drift < 3e-5, "band {l}: drift {drift:e}");
    }
}
