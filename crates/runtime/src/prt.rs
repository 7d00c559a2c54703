//! Precomputed radiance transfer for moving objects (Sloan, Kautz and Snyder 2002): a
//! rigid object's own self-shadowing and bounce light under the volume's lighting.
//!
//! Per frame and object: sample the volume once at the object ([`crate::Volume::object_lighting`]
//! gives the SH and its gradient), rotate it into the object's space by the inverse of
//! the object's rotation ([`PrtLighting::new`], the `irv-sh` rotation), then shade each
//! vertex of the `.irvt` file with one dot product per channel ([`PrtObject::shade`]):
//! `radiance_c(v) = Σ_i T_v[i][c] · L_i[c]`. With the gradient, the lighting is first
//! extrapolated to the vertex, `L(v) = L + Σ_b (v − c)_b · ∂_b L` (four dot products).
//!
//! # Supported objects
//! Rigid objects, and articulated ones as rigid parts: give each part its own mesh in the
//! glTF file and its own rotation here (transfer is then computed per part, so parts do
//! not shadow each other). Skinned meshes are not supported: transfer is precomputed for
//! one pose, and a deforming mesh's self-shadowing changes with the pose. Uniform scale
//! is fine (transfer does not depend on size); non-uniform scale is not.
//!
//! # GPU layout
//! What a vertex shader needs, for `B` bands (`N = B²` coefficients):
//! - **vertex attributes**: the transfer vector, `3N` floats in the file's order
//!   (coefficient-major, RGB interleaved), as `ceil(3N/4)` `vec4` attributes (L2: 27 floats
//!   in 7 `vec4`, the last one's `w` zero) beside position and normal;
//! - **uniform block** [`PrtConstants`] (L2): `N` `vec4` of object-space lighting
//!   (`xyz` = RGB of coefficient `i`), then `3N` `vec4` of its derivatives along the
//!   object's x, y and z axes, then the centre (object space) with `w` = 1 when the
//!   gradient is used, 0 otherwise: `4N + 1` `vec4`, 592 bytes at L2.
//!
//! Per vertex: `L_i = sh[i] + w · Σ_b (v − centre)_b · gradient[b][i]`, then
//! `radiance = Σ_i T_i ⊙ L_i` (`⊙` per channel).

use irv_sh::glam::{Mat3, Quat, Vec3, Vec4};
use irv_sh::{ShRgb, ShRotator};

use crate::{ObjectLighting, RuntimeError};

/// A validated transfer file, read in place.
#[derive(Clone, Debug)]
pub struct PrtObject<'a> {
    file: irv_format::Transfer<'a>,
}

impl<'a> PrtObject<'a> {
    /// Validates a `.irvt` file (16-byte aligned, see `irv_format::AlignedBytes`).
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, RuntimeError> {
        irv_format::Transfer::from_bytes(bytes)
            .map(Self::new)
            .map_err(RuntimeError::Format)
    }

    /// Wraps an already validated file.
    pub fn new(file: irv_format::Transfer<'a>) -> Self {
        Self { file }
    }

    /// The underlying file view.
    pub fn file(&self) -> &irv_format::Transfer<'a> {
        &self.file
    }

    /// Number of meshes.
    pub fn mesh_count(&self) -> usize {
        self.file.mesh_count()
    }

    /// Outgoing radiance of every vertex of mesh `mesh` under `lighting` into `out`
    /// (one per vertex). Coefficients beyond the file's bands or `N` are zero: an L2
    /// lighting shades an L4 file's lowest nine coefficients. Allocates nothing.
    pub fn shade<const N: usize>(
        &self,
        mesh: usize,
        lighting: &PrtLighting<N>,
        out: &mut [Vec3],
    ) -> Result<(), RuntimeError> {
        let view = self.file.mesh(mesh).ok_or(RuntimeError::MeshIndex {
            mesh,
            count: self.mesh_count(),
        })?;
        if out.len() != view.vertices.len() {
            return Err(RuntimeError::OutputLength {
                expected: view.vertices.len(),
                found: out.len(),
            });
        }
        let per = (self.file.bands() as usize).pow(2) * 3;
        let n = N.min(per / 3);
        for ((o, vertex), t) in out
            .iter_mut()
            .zip(view.vertices)
            .zip(view.vectors.chunks_exact(per))
        {
            *o = if lighting.uses_gradient {
                let d = Vec3::from_array(vertex.position) - lighting.centre;
                shade_extrapolated(&t[..3 * n], lighting, d)
            } else {
                dot(&t[..3 * n], &lighting.sh)
            };
        }
        Ok(())
    }
}

/// `Σ_i T_i ⊙ L_i` over the first `t.len() / 3` coefficients.
#[inline]
fn dot<const N: usize>(t: &[f32], l: &ShRgb<N>) -> Vec3 {
    let mut acc = Vec3::ZERO;
    for (ti, li) in t.chunks_exact(3).zip(&l.coeffs) {
        acc += Vec3::new(ti[0], ti[1], ti[2]) * *li;
    }
    acc
}

#[inline]
fn shade_extrapolated<const N: usize>(t: &[f32], l: &PrtLighting<N>, d: Vec3) -> Vec3 {
    // Four independent dot products (T·L, T·∂x L, T·∂y L, T·∂z L), combined once: the
    // same sum as extrapolating each coefficient first, in shorter dependency chains.
    let (mut a, mut x, mut y, mut z) = (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
    let [gx, gy, gz] = &l.gradient;
    for (i, ti) in t.chunks_exact(3).enumerate() {
        let ti = Vec3::new(ti[0], ti[1], ti[2]);
        a += ti * l.sh.coeffs[i];
        x += ti * gx.coeffs[i];
        y += ti * gy.coeffs[i];
        z += ti * gz.coeffs[i];
    }
    a + x * d.x + y * d.y + z * d.z
}

/// Distant lighting in an object's space: what [`PrtObject::shade`] dots with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrtLighting<const N: usize> {
    /// Radiance SH in object-space directions at `centre`.
    pub sh: ShRgb<N>,
    /// Its derivatives along the object's x, y and z axes (per object-space metre).
    pub gradient: [ShRgb<N>; 3],
    /// Where `sh` holds, in object space.
    pub centre: Vec3,
    /// Whether vertices extrapolate with `gradient`.
    pub uses_gradient: bool,
}

impl<const N: usize> PrtLighting<N> {
    /// Object-space lighting for an object placed by `rotation` then `translation`
    /// (object to world: `x_w = rotation · x_o + translation`) from the world-space
    /// lighting `world` sampled at its centroid. `rotator` must hold at least `N`'s
    /// bands; it is only read (one per thread, made once). `with_gradient` extrapolates
    /// per vertex with the volume's gradient (zero where the volume has none).
    pub fn new(
        world: &ObjectLighting<N>,
        rotation: Quat,
        translation: Vec3,
        with_gradient: bool,
        rotator: &ShRotator,
    ) -> Result<Self, RuntimeError> {
        if rotator.bands() * rotator.bands() < N {
            return Err(RuntimeError::RotatorBands {
                rotator: rotator.bands(),
                needed: N.isqrt(),
            });
        }
        if !rotation.is_finite() || !translation.is_finite() {
            return Err(RuntimeError::NonFiniteTransform);
        }
        let r = Mat3::from_quat(rotation.normalize());
        // Object directions ω_o see the world's lighting from R ω_o: rotate by R⁻¹
        // (irv-sh rotates so that g(Rω) = f(ω)).
        let inverse = r.transpose();
        let rotate = |sh: &ShRgb<N>| {
            let mut out = *sh;
            // N is a square of at most the rotator's bands, checked above.
            let _ = rotator.rotate_direct(inverse, &mut out.coeffs);
            out
        };
        let sh = rotate(&world.sh);
        // World derivatives G_a, rotated; along object axis b: H_b = Σ_a R_ab G'_a.
        let mut gradient = [ShRgb::<N>::ZERO; 3];
        if with_gradient {
            let g = world.gradient.each_ref().map(rotate);
            for b in 0..3 {
                for a in 0..3 {
                    gradient[b] += g[a] * r.col(b)[a];
                }
            }
        }
        Ok(Self {
            sh,
            gradient,
            centre: inverse * (world.centroid - translation),
            uses_gradient: with_gradient,
        })
    }
}

/// [`PrtLighting`] at L2 as the uniform block of the module docs' GPU layout (37 `vec4`,
/// 592 bytes, `repr(C)`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct PrtConstants {
    /// Coefficient `i`'s RGB in `xyz`, `w` = 0.
    pub sh: [[f32; 4]; 9],
    /// Derivatives along the object's x, y, z axes, laid out like `sh`.
    pub gradient: [[[f32; 4]; 9]; 3],
    /// Centre in object space; `w` = 1 when vertices extrapolate, 0 otherwise.
    pub centre: [f32; 4],
}

impl PrtLighting<9> {
    /// The uniform block a vertex shader reads.
    pub fn constants(&self) -> PrtConstants {
        let pack = |sh: &ShRgb<9>| sh.coeffs.map(|c| c.extend(0.0).to_array());
        PrtConstants {
            sh: pack(&self.sh),
            gradient: self.gradient.each_ref().map(pack),
            centre: Vec4::from((self.centre, self.uses_gradient as u32 as f32)).to_array(),
        }
    }
}
