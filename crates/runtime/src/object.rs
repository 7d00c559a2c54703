//! Lighting for moving objects, as the talk's demo (*Ruby: Dangerous Curves*) lit its
//! characters: interpolate the volume once at the object's centroid on the CPU, together
//! with the gradient there, and let the vertex shader extrapolate to each vertex with a
//! first-order Taylor step, `L(v) = L(c) + ∇L · (v − c)`.

use irv_sh::glam::{Vec3, Vec4};
use irv_sh::{IrradianceConstants, ShRgb, ShRgbL2};

use crate::{Mode, Volume};

/// Radiance SH at an object's centroid and its spatial gradient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectLighting<const N: usize> {
    /// Where the volume was sampled.
    pub centroid: Vec3,
    /// Radiance SH at the centroid.
    pub sh: ShRgb<N>,
    /// `∂sh/∂x`, `∂sh/∂y`, `∂sh/∂z` (per metre).
    pub gradient: [ShRgb<N>; 3],
}

impl<const N: usize> ObjectLighting<N> {
    /// The first-order extrapolation to `p` (what the vertex shader computes).
    pub fn extrapolate(&self, p: Vec3) -> ShRgb<N> {
        let d = p - self.centroid;
        let mut out = self.sh;
        for a in 0..3 {
            out += self.gradient[a] * d[a];
        }
        out
    }
}

impl ObjectLighting<9> {
    /// The shader constants: the seven L2 irradiance vectors at the centroid and their
    /// gradients. See [`ObjectConstants`] for the layout.
    pub fn constants(&self) -> ObjectConstants {
        let seven = |c: IrradianceConstants| {
            [c.c_ar, c.c_ag, c.c_ab, c.c_br, c.c_bg, c.c_bb, c.c_c].map(|v| v.to_array())
        };
        let sh: ShRgbL2 = self.sh;
        ObjectConstants {
            centroid: self.centroid.extend(0.0).to_array(),
            irradiance: seven(IrradianceConstants::from_radiance(&sh)),
            // The constants are linear in the coefficients: the gradient of the constants
            // is the constants of the gradient.
            gradient: self
                .gradient
                .map(|g| seven(IrradianceConstants::from_radiance(&g))),
        }
    }
}

/// What a vertex shader needs to light an object per vertex from the volume: 29 `vec4`s
/// (464 bytes, `repr(C)`, no padding), in this order:
///
/// | vec4 | content |
/// |---|---|
/// | 0 | centroid `xyz`, `w` = 0 |
/// | 1..=7 | `cAr cAg cAb cBr cBg cBb cC` at the centroid ([`IrradianceConstants`]) |
/// | 8..=14 | the same seven, differentiated along x (per metre) |
/// | 15..=21 | along y |
/// | 22..=28 | along z |
///
/// Per vertex at `v` with normal `n`: `C_i(v) = irradiance[i] + Σ_a (v − centroid)_a ·
/// gradient[a][i]`, then the DirectX SDK's seven-constant evaluation
/// (`irv_sh::IrradianceConstants`); `shaders/irv_sample.wgsl` has it as
/// `irv_object_irradiance`. The talk counts 108 floats per L2 sample with gradients; this
/// is 116 with the alignment padding GPUs want.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct ObjectConstants {
    /// Centroid, `w` = 0.
    pub centroid: [f32; 4],
    /// The seven irradiance constants at the centroid.
    pub irradiance: [[f32; 4]; 7],
    /// Their derivatives along x, y and z.
    pub gradient: [[[f32; 4]; 7]; 3],
}

const _: () = assert!(core::mem::size_of::<ObjectConstants>() == 29 * 16);

impl ObjectConstants {
    /// The 116 floats in upload order.
    pub fn to_floats(&self) -> [f32; 116] {
        let mut out = [0.0; 116];
        out[..4].copy_from_slice(&self.centroid);
        for (i, c) in self.irradiance.iter().enumerate() {
            out[4 + 4 * i..8 + 4 * i].copy_from_slice(c);
        }
        for (a, g) in self.gradient.iter().enumerate() {
            for (i, c) in g.iter().enumerate() {
                let o = 32 + 28 * a + 4 * i;
                out[o..o + 4].copy_from_slice(c);
            }
        }
        out
    }

    /// Irradiance at vertex `v` with unit normal `n`, exactly as the vertex shader
    /// computes it (for tests and CPU fallbacks).
    pub fn irradiance(&self, v: Vec3, n: Vec3) -> Vec3 {
        let d = v - Vec3::from_slice(&self.centroid[..3]);
        let c = |i: usize| {
            let mut x = Vec4::from_array(self.irradiance[i]);
            for a in 0..3 {
                x += Vec4::from_array(self.gradient[a][i]) * d[a];
            }
            x
        };
        let n1 = n.extend(1.0);
        let x1 = Vec3::new(c(0).dot(n1), c(1).dot(n1), c(2).dot(n1));
        let vb = Vec4::new(n.x * n.y, n.y * n.z, n.z * n.z, n.z * n.x);
        let x2 = Vec3::new(c(3).dot(vb), c(4).dot(vb), c(5).dot(vb));
        let x3 = c(6).truncate() * (n.x * n.x - n.y * n.y);
        x1 + x2 + x3
    }
}

impl Volume<'_> {
    /// Lighting for an object centred at `centroid`: the sample there (in `mode`) and its
    /// gradient, by central differences of the same interpolant over a quarter of the
    /// leaf's smallest side (one-sided at the bounds). Seven queries; for an object, once
    /// a frame. Exact for fields linear in position.
    pub fn object_lighting<const N: usize>(&self, centroid: Vec3, mode: Mode) -> ObjectLighting<N> {
        let (min, max) = self.bounds();
        let c = centroid.clamp(min, max);
        let leaf = self.locate(c);
        let h = 0.25 * leaf.size.min_element();
        let sh = self.sample::<N>(c, mode);
        let mut gradient = [ShRgb::<N>::ZERO; 3];
        for (a, g) in gradient.iter_mut().enumerate() {
            let mut lo = c;
            let mut hi = c;
            lo[a] = (c[a] - h).max(min[a]);
            hi[a] = (c[a] + h).min(max[a]);
            let span = hi[a] - lo[a];
            if span > 0.0 {
                *g = (self.sample::<N>(hi, mode) - self.sample::<N>(lo, mode)) * (1.0 / span);
            }
        }
        ObjectLighting {
            centroid: c,
            sh,
            gradient,
        }
    }
}
