//! Helpers shared by the integration tests.
#![allow(dead_code, unreachable_pub)]

use std::path::PathBuf;

use irv_sh::glam::{DMat3, DQuat, DVec3, Mat3, Vec3};

/// `../shared/` beside the repository: real data for tests. Missing data is a failure,
/// never a skip.
pub fn shared_dir() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared");
    assert!(
        p.join("envmaps").is_dir(),
        "the shared test data is missing: expected {} (CI checks it out beside the repository)",
        p.display()
    );
    p
}

/// A small deterministic generator (SplitMix64) so tests need no `rand`.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform on the unit sphere.
    pub fn dir(&mut self) -> DVec3 {
        let z = 1.0 - 2.0 * self.f64();
        let phi = 2.0 * std::f64::consts::PI * self.f64();
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    }

    /// A uniformly random rotation (Shoemake's quaternion method), built in f64 and
    /// rounded once, so it is orthonormal to f32 precision (glam's f32 `from_quat` is
    /// biased by ~1e-8 per call, which 10^4 compounded rotations would amplify).
    pub fn rotation(&mut self) -> Mat3 {
        let (u1, u2, u3) = (self.f64(), self.f64(), self.f64());
        let tau = 2.0 * std::f64::consts::PI;
        let q = DQuat::from_xyzw(
            (1.0 - u1).sqrt() * (tau * u2).sin(),
            (1.0 - u1).sqrt() * (tau * u2).cos(),
            u1.sqrt() * (tau * u3).sin(),
            u1.sqrt() * (tau * u3).cos(),
        )
        .normalize();
        DMat3::from_quat(q).as_mat3()
    }

    /// Coefficients uniform in [-1, 1) per channel.
    pub fn coeffs(&mut self, n: usize) -> Vec<Vec3> {
        (0..n)
            .map(|_| {
                Vec3::new(
                    (2.0 * self.f64() - 1.0) as f32,
                    (2.0 * self.f64() - 1.0) as f32,
                    (2.0 * self.f64() - 1.0) as f32,
                )
            })
            .collect()
    }
}

/// Evaluates an expansion of any size at `d`.
pub fn eval(coeffs: &[Vec3], d: Vec3) -> Vec3 {
    let mut y = vec![0.0f32; coeffs.len()];
    assert!(irv_sh::basis::eval_basis(d, &mut y));
    coeffs
        .iter()
        .zip(&y)
        .fold(Vec3::ZERO, |a, (c, y)| a + *c * *y)
}
