//! Valve's ambient cube: six irradiance colours, one per axis direction.
//!
//! Half-Life 2 shades a normal `n` by `n.x² C[±X] + n.y² C[±Y] + n.z² C[±Z]`, the sign of
//! each component picking the face; Bevy's irradiance volumes store exactly these six
//! colours per voxel because, unlike 8-bit normalised SH, they filter correctly in
//! hardware. The conversions here are *interpolating*: `from_radiance` samples the SH
//! irradiance at the six axes, and `to_radiance` builds the L2 expansion whose irradiance
//! equals the cube's at the six axes and matches its even (`n_a²`) part everywhere, so
//! cube → SH → cube is exact.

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
