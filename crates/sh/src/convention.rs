//! Coefficient conventions of other tools, so their numbers can be read and written.
//!
//! irv's own basis: orthonormal, no Condon–Shortley phase, index `l(l+1)+m`, Cartesian
//! polynomials in the glTF frame (right-handed, +Y up). Each other convention below is a
//! sign per coefficient relative to it (every conversion is its own inverse).

use glam::Vec3;

/// A coefficient convention.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum Convention {
    /// irv: see the crate docs.
    #[default]
    Irv,
    /// DirectXMath `XMSH*` and D3DX `D3DXSH*`: the same orthonormal polynomials and index
    /// order, with the Condon–Shortley phase, so `Y_DX = (-1)^m Y_irv`. Direction vectors
    /// are taken as given: coefficients from `XMSHProjectCubeMap` of a cube map match
    /// irv's projection of the same cube map converted to this convention (both use the
    /// shared D3D/Vulkan face-direction table). Direct3D worlds are left-handed: to bring
    /// a D3D asset (such as the DirectX SDK's light-probe cube maps) into irv's
    /// right-handed frame, also apply [`reflect`](crate::rotate::reflect) with
    /// [`Axis::Z`](crate::rotate::Axis::Z); the Grace Cathedral test does exactly this.
    DirectX,
    /// Ramamoorthi and Hanrahan, *An Efficient Representation for Irradiance Environment
    /// Maps* (2001): the same polynomials (their `Y_lm` table, no phase), but their light
    /// probe frame has +z towards the centre of Debevec's angular map, which irv (with
    /// Debevec) calls -Z. So `L_RH = (-1)^(l+m) L_irv`, which is how their published
    /// tables (Grace Cathedral, ...) are read.
    RamamoorthiHanrahan,
}

impl Convention {
    /// Every convention, for tests and CLIs.
    pub const ALL: [Convention; 3] = [
        Convention::Irv,
        Convention::DirectX,
        Convention::RamamoorthiHanrahan,
    ];

    /// The sign of coefficient `(l, m)` in this convention relative to irv's.
    #[inline]
    pub const fn sign(self, l: usize, m: i32) -> f32 {
        let odd = match self {
            Convention::Irv => false,
            Convention::DirectX => m.unsigned_abs() % 2 == 1,
            Convention::RamamoorthiHanrahan => (l as i64 + m as i64).rem_euclid(2) == 1,
        };
        if odd { -1.0 } else { 1.0 }
    }

    /// Converts coefficients given in this convention to irv's, in place.
    pub fn to_irv(self, coeffs: &mut [Vec3]) {
        self.apply_signs(coeffs);
    }

    /// Converts irv coefficients to this convention, in place.
    pub fn from_irv(self, coeffs: &mut [Vec3]) {
        self.apply_signs(coeffs);
    }

    fn apply_signs(self, coeffs: &mut [Vec3]) {
        if self == Convention::Irv {
            return;
        }
        let mut l = 0usize;
        for (i, c) in coeffs.iter_mut().enumerate() {
            while (l + 1) * (l + 1) <= i {
                l += 1;
            }
            let m = i as i32 - (l * (l + 1)) as i32;
            *c *= self.sign(l, m);
        }
    }

    /// The name used on command lines and in JSON: `irv`, `directx`, `ramamoorthi`.
    pub const fn name(self) -> &'static str {
        match self {
            Convention::Irv => "irv",
            Convention::DirectX => "directx",
            Convention::RamamoorthiHanrahan => "ramamoorthi",
        }
    }

    /// Parses [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}
