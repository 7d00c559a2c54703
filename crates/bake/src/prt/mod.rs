//! Precomputed radiance transfer (Sloan, Kautz and Snyder 2002): per-vertex transfer
//! vectors of a mesh in its own object space, by tracing the mesh against itself.
//!
//! A vector `T` maps the distant lighting's radiance SH `L` (object space) to the
//! vertex's outgoing radiance, `Σ_i T[i][c] · L_i[c]` per channel, albedo included:
//! - unshadowed: `T_i = ρ/π · Â_l · Y_i(n)`, exact (no rays): irradiance shading;
//! - shadowed: `ρ/π ∫ V(ω) Y_i(ω) max(n·ω, 0) dω`, estimated with cosine-distributed rays
//!   as the unshadowed vector minus `ρ/N Σ_blocked Y_i(ω_k)` (a control variate: exact
//!   where nothing is in the way, so a convex object's shadowed transfer is its
//!   unshadowed one to rounding, and the noise is only that of the blocked part);
//! - interreflected: shadowed plus `bounces` bounces, bounce `b` at `x` being
//!   `ρ(x)/N Σ_k T^{b-1}(y_k)` over the rays that hit the object's front faces at `y_k`,
//!   `T^{b-1}(y)` interpolated from the hit triangle's vertices (Sloan et al., §5).
//!   Back faces (the inside of an open mesh) block light and reflect none.
//!
//! Every vertex draws the same rays in every pass (a counter-based hash of the seed and
//! the vertex), so results do not depend on the thread count.

use irv_format::transfer::TransferVertex;
use irv_format::{TransferData, TransferKind, TransferMesh, TransferMetadata};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::{Bvh, offset_ray_origin};
use crate::control::{BakeControl, parallel_map};
use crate::scene::{ObjectMesh, Triangle};
use crate::trace::integrator::hash64;

/// Band counts a transfer bake takes (L0 to L5).
pub const MAX_TRANSFER_BANDS: u32 = 6;

/// How transfer is baked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransferSettings {
    /// SH bands (1..=6; 3 = L2).
    pub bands: u32,
    /// What the vectors account for.
    pub kind: TransferKind,
    /// Bounces of interreflection (1..=16; used by [`TransferKind::Interreflected`] only).
    pub bounces: u32,
    /// Rays per vertex (ignored for unshadowed transfer, which is exact).
    pub rays: u32,
    /// Seed of the ray directions.
    pub seed: u64,
}

impl Default for TransferSettings {
    /// L2, interreflected with two bounces, 512 rays per vertex: Sloan et al.'s setting
    /// for diffuse objects, and past two bounces a white bowl gains under 2 %.
    fn default() -> Self {
        Self {
            bands: 3,
            kind: TransferKind::Interreflected,
            bounces: 2,
            rays: 512,
            seed: 0,
        }
    }
}

impl TransferSettings {
    fn check(&self) -> Result<(), BakeError> {
        let bad = |what: String| Err(BakeError::settings(what));
        if !(1..=MAX_TRANSFER_BANDS).contains(&self.bands) {
            return bad(format!(
                "transfer bands must be 1..={MAX_TRANSFER_BANDS} (L0-L5), got {}",
                self.bands
            ));
        }
        if self.kind != TransferKind::Unshadowed && !(1..=1 << 20).contains(&self.rays) {
            return bad(format!(
                "rays per vertex must be 1..=1048576, got {}",
                self.rays
            ));
        }
        if self.kind == TransferKind::Interreflected && !(1..=16).contains(&self.bounces) {
            return bad(format!("bounces must be 1..=16, got {}", self.bounces));
        }
        Ok(())
    }
}

/// What a transfer bake did.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferBake {
    /// The file, ready for `irv_format::transfer_to_bytes`.
    pub data: TransferData,
    /// Vertices of all meshes.
    pub vertices: usize,
    /// Rays traced, all passes.
    pub rays_traced: u64,
    /// Fraction of the first pass's rays the object blocked (0 for unshadowed).
    pub blocked_fraction: f64,
}

/// Bakes transfer for every mesh, each traced against itself only.
pub fn bake_transfer(
    meshes: &[ObjectMesh],
    settings: &TransferSettings,
    control: BakeControl<'_>,
) -> Result<TransferBake, BakeError> {
    settings.check()?;
    let mut out = Vec::with_capacity(meshes.len());
    let (mut vertices, mut rays_traced, mut blocked) = (0usize, 0u64, 0u64);
    for mesh in meshes {
        let baked = bake_mesh(mesh, settings, control)?;
        vertices += mesh.positions.len();
        rays_traced += baked.rays;
        blocked += baked.blocked;
        out.push(baked.mesh);
    }
    let first_pass = vertices as u64 * settings.rays as u64;
    let traces = settings.kind != TransferKind::Unshadowed;
    let mut metadata = TransferMetadata {
        generator: format!("irv {}", env!("CARGO_PKG_VERSION")),
        source_hash: format!("{:016x}", meshes_hash(meshes)),
        ..TransferMetadata::default()
    };
    let settings_json = [
        ("bands", serde_json::json!(settings.bands)),
        ("kind", serde_json::json!(settings.kind.name())),
        ("bounces", serde_json::json!(bounces(settings))),
        (
            "rays",
            serde_json::json!(if traces { settings.rays } else { 0 }),
        ),
        ("seed", serde_json::json!(settings.seed)),
    ];
    metadata.settings = settings_json
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect();
    Ok(TransferBake {
        data: TransferData {
            bands: settings.bands as u8,
            kind: settings.kind,
            bounces: bounces(settings) as u8,
            rays: if traces { settings.rays } else { 0 },
            meshes: out,
            metadata,
        },
        vertices,
        rays_traced,
        blocked_fraction: if traces && first_pass > 0 {
            blocked as f64 / first_pass as f64
        } else {
            0.0
        },
    })
}

fn bounces(s: &TransferSettings) -> u32 {
    if s.kind == TransferKind::Interreflected {
        s.bounces
    } else {
        0
    }
}

struct BakedMesh {
    mesh: TransferMesh,
    rays: u64,
    blocked: u64,
}

/// The mesh as the BVH and the bounce passes see it.
struct Traceable<'a> {
    mesh: &'a ObjectMesh,
    bvh: Bvh,
    /// Offsets scale with the object's size (see [`offset_ray_origin`]).
    extent: f32,
}

impl Traceable<'_> {
    /// The ray origin of vertex `v` (just off the surface) and its `rays` directions,
    /// the same in every pass.
    fn rays(&self, v: usize, rays: u32, seed: u64) -> (Vec3, impl Iterator<Item = Vec3>) {
        let (p, n) = (self.mesh.positions[v], self.mesh.normals[v]);
        let origin = offset_ray_origin(p, n, self.extent);
        let (t1, t2) = orthonormal_basis(n);
        let (t1, t2, nd) = (t1.as_dvec3(), t2.as_dvec3(), n.as_dvec3());
        let h = hash64(seed ^ hash64(v as u64));
        // Cranley–Patterson shift of a Fibonacci lattice, per vertex.
        let shift = (
            (h >> 40) as f64 / (1u64 << 24) as f64,
            ((h >> 16) & 0xff_ffff) as f64 / (1u64 << 24) as f64,
        );
        const GOLDEN: f64 = 0.618_033_988_749_894_9;
        let directions = (0..rays).map(move |k| {
            let u = ((k as f64 + 0.5) / rays as f64 + shift.0).fract();
            let w = (k as f64 * GOLDEN + shift.1).fract();
            // Cosine-distributed (Malley): uniform on the disk, lifted to the hemisphere.
            let r = u.sqrt();
            let (sin, cos) = (core::f64::consts::TAU * w).sin_cos();
            (t1 * (r * cos) + t2 * (r * sin) + nd * (1.0 - u).max(0.0).sqrt())
                .as_vec3()
                .normalize()
        });
        (origin, directions)
    }

    /// Where a ray first meets the object: `(triangle, b1, b2)` of a front-face hit,
    /// `None` for rays that escape or meet a back face (which reflects nothing).
    fn front_hit(&self, origin: Vec3, d: Vec3) -> Option<(usize, f32, f32)> {
        let h = self.bvh.closest_hit(origin, d, f32::INFINITY)?;
        let t = &self.bvh.triangles[h.triangle as usize];
        let [a, b, c] = [t.v0, t.v1, t.v2].map(Vec3::from_array);
        ((b - a).cross(c - a).dot(d) < 0.0).then_some((t.source as usize, h.b1, h.b2))
    }
}

/// Two unit tangents completing `n` to a right-handed frame (Duff et al. 2017).
fn orthonormal_basis(n: Vec3) -> (Vec3, Vec3) {
    let s = 1.0f32.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        Vec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

fn bake_mesh(
    mesh: &ObjectMesh,
    s: &TransferSettings,
    control: BakeControl<'_>,
) -> Result<BakedMesh, BakeError> {
    let nb = (s.bands * s.bands) as usize;
    let per = nb * 3;
    let n = mesh.positions.len();
    let triangles: Vec<Triangle> = mesh
        .indices
        .chunks_exact(3)
        .map(|t| Triangle {
            p: [0, 1, 2].map(|k| mesh.positions[t[k] as usize]),
            uv: Default::default(),
            material: 0,
        })
        .collect();
    let mut lo = Vec3::INFINITY;
    let mut hi = Vec3::NEG_INFINITY;
    for p in &mesh.positions {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let object = Traceable {
        mesh,
        bvh: Bvh::build(&triangles),
        extent: (hi - lo).max_element().max(0.0),
    };
    let zonal: Vec<f64> = (0..s.bands as usize)
        .map(irv_sh::convolve::clamped_cosine_zonal)
        .collect();
    let band_of = |i: usize| (i as f64).sqrt() as usize;

    // Pass 0: unshadowed, or shadowed by the control variate.
    let traces = s.kind != TransferKind::Unshadowed;
    let direct = parallel_map(n, control, "transfer visibility", |v| {
        let rho = mesh.albedo[v].as_dvec3();
        let mut y = [0.0f32; 36];
        irv_sh::basis::eval_basis(mesh.normals[v], &mut y[..nb]);
        let mut scalar: Vec<f64> = (0..nb)
            .map(|i| zonal[band_of(i)] * y[i] as f64 / core::f64::consts::PI)
            .collect();
        let mut blocked = 0u64;
        if traces {
            let mut lost = vec![0.0f64; nb];
            // Visibility only: any hit will do.
            let (origin, directions) = object.rays(v, s.rays, s.seed);
            for d in directions {
                if object.bvh.any_hit(origin, d, f32::INFINITY) {
                    blocked += 1;
                    irv_sh::basis::eval_basis(d, &mut y[..nb]);
                    for i in 0..nb {
                        lost[i] += y[i] as f64;
                    }
                }
            }
            for i in 0..nb {
                scalar[i] -= lost[i] / s.rays as f64;
            }
        }
        let vector: Vec<f64> = (0..per).map(|k| scalar[k / 3] * rho[k % 3]).collect();
        ((vector, blocked), if traces { s.rays as u64 } else { 0 })
    })?;
    let blocked: u64 = direct.iter().map(|d| d.1).sum();
    let mut total: Vec<f64> = direct.into_iter().flat_map(|d| d.0).collect();
    let mut rays = if traces { n as u64 * s.rays as u64 } else { 0 };

    // Bounces: each from the previous bounce's transfer at the hit points.
    let mut previous = total.clone();
    for _ in 0..bounces(s) {
        let bounce = parallel_map(n, control, "transfer interreflection", |v| {
            let rho = mesh.albedo[v].as_dvec3();
            let mut sum = vec![0.0f64; per];
            let (origin, directions) = object.rays(v, s.rays, s.seed);
            for d in directions {
                let Some((t, b1, b2)) = object.front_hit(origin, d) else {
                    continue;
                };
                let tri = &mesh.indices[3 * t..3 * t + 3];
                let w = [1.0 - b1 as f64 - b2 as f64, b1 as f64, b2 as f64];
                for (corner, &vertex) in tri.iter().enumerate() {
                    let src = &previous[vertex as usize * per..(vertex as usize + 1) * per];
                    for k in 0..per {
                        sum[k] += w[corner] * src[k];
                    }
                }
            }
            let out: Vec<f64> = (0..per)
                .map(|k| rho[k % 3] * sum[k] / s.rays as f64)
                .collect();
            (out, s.rays as u64)
        })?;
        previous = bounce.into_iter().flatten().collect();
        for (t, b) in total.iter_mut().zip(&previous) {
            *t += b;
        }
        rays += n as u64 * s.rays as u64;
    }

    let vectors: Vec<f32> = total.iter().map(|&x| x as f32).collect();
    if let Some(bad) = vectors.iter().position(|x| !x.is_finite()) {
        return Err(BakeError::NonFinite {
            item: format!("mesh {}, transfer of vertex {}", mesh.name, bad / per),
        });
    }
    Ok(BakedMesh {
        mesh: TransferMesh {
            name: mesh.name.clone(),
            vertices: mesh
                .positions
                .iter()
                .zip(&mesh.normals)
                .map(|(p, n)| TransferVertex {
                    position: p.to_array(),
                    normal: n.to_array(),
                })
                .collect(),
            indices: mesh.indices.clone(),
            vectors,
        },
        rays,
        blocked,
    })
}

/// A hash of the geometry and albedo transfer depends on, so a stale file can be told.
fn meshes_hash(meshes: &[ObjectMesh]) -> u64 {
    let mut h = 0u64;
    let mut mix = |x: u32| h = hash64(h ^ x as u64);
    for m in meshes {
        for v in m.positions.iter().chain(&m.normals).chain(&m.albedo) {
            v.to_array().iter().for_each(|x| mix(x.to_bits()));
        }
        m.indices.iter().for_each(|&i| mix(i));
    }
    h
}
