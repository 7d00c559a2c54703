//! Radiance arriving at a probe, projected to SH (issue 5's integrator, first part: what
//! the probe sees directly, `bounces = 0`).
//!
//! Directions are a spherical Fibonacci set, rotated per probe by a rotation drawn from a
//! counter-based hash of (seed, probe), so neighbouring probes do not share their
//! sampling pattern and a probe's result does not depend on which thread baked it.
//! Each direction carries the weight 4π / N; the radiance it finds (emission of the
//! first surface hit, seen from its emitting side, or the [`Sky`]) is projected onto the SH
//! basis and summed in f64 in direction order.

use irv_sh::glam::{DVec3, Mat3, Quat, Vec2, Vec3};
use irv_sh::{ShRgb, basis, project};

use crate::bvh::{Bvh, offset_ray_origin};
use crate::scene::{Alpha, Scene};
use crate::sky::Sky;

/// What a probe bake needs beyond the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeSettings {
    /// Directions per probe.
    pub rays: u32,
    /// What rays that escape the scene see.
    pub sky: Sky,
    /// Seed of the per-probe rotations.
    pub seed: u64,
}

impl Default for ProbeSettings {
    fn default() -> Self {
        Self {
            rays: 1024,
            sky: Sky::default(),
            seed: 0,
        }
    }
}

/// SplitMix64 finaliser: a counter-based hash (same input, same output, any thread).
pub fn hash64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniformly distributed rotation for `(seed, probe)` (Shoemake's method).
pub fn probe_rotation(seed: u64, probe: u64) -> Mat3 {
    let h = |k: u64| {
        (hash64(seed ^ hash64(probe.wrapping_mul(3).wrapping_add(k))) >> 11) as f64
            / (1u64 << 53) as f64
    };
    let (u1, u2, u3) = (h(0), h(1), h(2));
    let tau = core::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = Quat::from_xyzw(
        (a * (tau * u2).sin()) as f32,
        (a * (tau * u2).cos()) as f32,
        (b * (tau * u3).sin()) as f32,
        (b * (tau * u3).cos()) as f32,
    );
    Mat3::from_quat(q.normalize())
}

/// Radiance SH (`N` coefficients, irv convention) at `position`, from what the probe
/// sees directly: emission of the first surface along each direction, or the sky.
pub fn direct_radiance<const N: usize>(
    scene: &Scene,
    bvh: &Bvh,
    position: Vec3,
    probe: u64,
    settings: &ProbeSettings,
) -> ShRgb<N> {
    trace_probe(scene, bvh, position, probe, settings).sh
}

/// A traced probe: its radiance SH and how many of its rays hit a back face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeResult<const N: usize> {
    /// Radiance SH.
    pub sh: ShRgb<N>,
    /// Fraction of rays whose first surface was the back of a single-sided one: near 1
    /// inside closed geometry, where the probe must not be used.
    pub back_face_fraction: f32,
}

/// [`direct_radiance`] plus the back-face statistics validity needs.
pub fn trace_probe<const N: usize>(
    scene: &Scene,
    bvh: &Bvh,
    position: Vec3,
    probe: u64,
    settings: &ProbeSettings,
) -> ProbeResult<N> {
    let n = settings.rays.max(1);
    let rot = probe_rotation(settings.seed, probe);
    let weight = 4.0 * core::f64::consts::PI / n as f64;
    let mut acc = [DVec3::ZERO; N];
    let mut back = 0u32;
    for i in 0..n {
        let dir = rot * project::spherical_fibonacci(i, n);
        let (radiance, back_face) = first_hit_emission(scene, bvh, position, dir, &settings.sky);
        back += back_face as u32;
        if radiance == Vec3::ZERO {
            continue;
        }
        let y: [f32; N] = basis::eval_basis_fixed(dir);
        for k in 0..N {
            acc[k] += radiance.as_dvec3() * (y[k] as f64 * weight);
        }
    }
    let mut sh = ShRgb::<N>::ZERO;
    for k in 0..N {
        sh.coeffs[k] = acc[k].as_vec3();
    }
    ProbeResult {
        sh,
        back_face_fraction: back as f32 / n as f32,
    }
}

/// Emission seen along a ray (alpha-masked surfaces let it through), and whether the
/// surface found was the back of a single-sided one.
fn first_hit_emission(
    scene: &Scene,
    bvh: &Bvh,
    origin: Vec3,
    dir: Vec3,
    sky: &Sky,
) -> (Vec3, bool) {
    let mut o = origin;
    // A bounded number of alpha-masked surfaces passed through.
    for _ in 0..16 {
        let Some(hit) = bvh.closest_hit(o, dir, f32::INFINITY) else {
            return (sky.radiance(dir), false);
        };
        let bt = &bvh.triangles[hit.triangle as usize];
        let tri = &scene.triangles[bt.source as usize];
        let m = &scene.materials[tri.material as usize];
        let b0 = 1.0 - hit.b1 - hit.b2;
        let uv: Vec2 = tri.uv[0] * b0 + tri.uv[1] * hit.b1 + tri.uv[2] * hit.b2;
        let texel = |t: Option<crate::scene::TextureRef>| {
            t.and_then(|t| scene.textures.get(t.texture as usize))
                .map_or(irv_sh::glam::Vec4::ONE, |tex| tex.sample(uv))
        };
        let p = o + dir * hit.t;
        let ng = (tri.p[1] - tri.p[0]).cross(tri.p[2] - tri.p[0]);
        if let Alpha::Mask(cutoff) = m.alpha
            && m.base_color.w * texel(m.base_color_texture).w < cutoff
        {
            // Continue on the far side of the cut-out surface.
            o = offset_ray_origin(p, if ng.dot(dir) > 0.0 { ng } else { -ng }.normalize());
            continue;
        }
        let front = ng.dot(dir) < 0.0;
        if !front && !m.double_sided {
            return (Vec3::ZERO, true);
        }
        return (m.emissive * texel(m.emissive_texture).truncate(), false);
    }
    (Vec3::ZERO, false)
}
