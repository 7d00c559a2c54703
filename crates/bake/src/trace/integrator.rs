//! The path tracer behind every probe: unidirectional paths from the probe with next-event
//! estimation and multiple importance sampling.
//!
//! A probe's radiance SH is `Σ_i (4π/N) L(ω_i) Y(ω_i)` over its `N` low-discrepancy
//! directions `ω_i`, plus the punctual lights it sees, projected exactly (a point light
//! of `I` cd at distance `d` adds the delta `I/d²` lux in its direction; the sun its
//! illuminance). `L(ω_i)` is estimated by one path:
//!
//! * the first surface's emission (or the sky) is counted in full: the direction is the
//!   quadrature's, not a random one;
//! * at each of up to `bounces` diffuse vertices: next-event estimation towards every
//!   punctual light (one shadow ray each), one emissive triangle chosen by power and a
//!   point on it, and one sky direction drawn from a luminance table; then a
//!   cosine-weighted continuation whose emission or sky hit is weighted against the light
//!   samples by the power heuristic (MIS);
//! * Russian roulette from vertex [`PathSettings::russian_roulette_from`] on, survival
//!   by throughput.
//!
//! Random numbers come from a counter-based hash of (seed, probe, ray, vertex, purpose),
//! so a probe's result never depends on which thread traced it or in which order.

use irv_sh::glam::{DVec3, Vec2, Vec3, Vec4};
use irv_sh::{ShRgb, basis, project};

use crate::BakeError;
use crate::accel::{Bvh, Hit, offset_ray_origin, triangle_extent};
use crate::scene::sky::Sky;
use crate::scene::{Alpha, Light, Scene};
use crate::trace::cache::RadianceCache;
use crate::trace::estimator::{
    Emitters, LightTables, NOISE_GROUPS, NoiseGroups, Rng, SkyTable, irradiance_noise, luminance,
};
pub use crate::trace::estimator::{hash32, hash64, probe_rotation, seed32};
pub use crate::trace::lights::{DirectLight, LightSettings};
use irv_sh::env::EnvMap;

use core::f32::consts::PI;
use std::sync::{Arc, RwLock};

/// How peaked a sky must be (the sky table's brightest cell over the uniform density)
/// for probes to draw sky samples of their own.
pub const SKY_PEAK_AT_PROBE: f32 = 8.0;

/// How paths are traced.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
// Flattened into `[probes]`, which rejects unknown keys (serde cannot do that here too).
#[serde(default)]
pub struct PathSettings {
    /// Diffuse reflections after the first surface a probe ray finds (0: only what the
    /// probe sees directly).
    pub bounces: u32,
    /// First vertex at which Russian roulette may end a path (1 = the first surface).
    pub russian_roulette_from: u32,
    /// Largest radiance (cd/m², per channel) one probe ray may contribute; brighter
    /// rays are scaled down and the energy removed is reported. `None`: unbiased.
    pub firefly_clamp: Option<f32>,
}

impl Default for PathSettings {
    fn default() -> Self {
        Self {
            bounces: 3,
            russian_roulette_from: 3,
            firefly_clamp: None,
        }
    }
}

/// A probe's traced radiance and the statistics the bake reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeResult<const N: usize> {
    /// Radiance SH (irv convention).
    pub sh: ShRgb<N>,
    /// Fraction of rays whose first surface was seen from its back (by winding, single-
    /// or double-sided): near 1 inside closed geometry, where the probe must not be used.
    pub back_face_fraction: f32,
    /// Energy the firefly clamp removed (Σ over rays of the luminance cut, × 4π/N).
    pub clamped_energy: f64,
    /// Energy found before clamping (same measure).
    pub total_energy: f64,
    /// Rays traced, shadow rays included.
    pub rays_traced: u64,
    /// The nearest back face the probe's rays found: its distance and the ray's unit
    /// direction (moving the probe that far along it, and a little more, leaves the
    /// geometry it is in).
    pub nearest_back_face: Option<(f32, Vec3)>,
    /// The estimate's own standard error: of its RMS irradiance over the sphere (lux,
    /// luminance, bands 0–2), from the spread of interleaved groups of its rays and
    /// light samples, an upper estimate. Noise of the radiance cache the rays read is
    /// not in it.
    pub noise: f32,
}

/// Traces probes in one scene (the emitter and sky tables are built once).
#[derive(Debug)]
pub struct Tracer<'a> {
    scene: &'a Scene,
    bvh: &'a Bvh,
    sky: &'a Sky,
    path: PathSettings,
    seed: u64,
    emitters: Emitters,
    sky_table: Option<SkyTable>,
    /// Light samples each probe draws itself per ray ([`Tracer::with_probe_lights`]).
    probe_lights: f32,
    /// What probe rays read where they hit ([`Tracer::with_cache`]).
    cache: Option<RadianceCache>,
    /// Lights whose direct light probes leave to the renderer ([`Tracer::with_lights`]).
    lights: LightSettings,
    /// The spherical Fibonacci sets of the ray counts probes asked for (the bake's, an
    /// octree's error tests'), each made once: a probe only rotates its set.
    fibonacci: RwLock<Vec<Arc<[Vec3]>>>,
}

/// What one gather ray of a [`RadianceCache`] record found.
pub(crate) struct Gather {
    /// Its estimate of the record's direct irradiance: next-event estimation plus the
    /// emitter or sky it hit, weighted by MIS.
    pub(crate) direct: Vec3,
    /// Whether it met a back face (by winding).
    pub(crate) back_face: bool,
    /// The lit surface it hit: the cache span (`2·triangle + side`), barycentrics and
    /// albedo there.
    pub(crate) hit: Option<(u32, Vec2, Vec3)>,
}

/// An orthonormal basis around unit `n` (Duff et al. 2017).
fn basis_around(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

fn cosine_hemisphere(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = basis_around(n);
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

/// What a probe ray found first ([`Tracer::probe_hit`]); each carries the distance to
/// a back face it met, if it did.
enum ProbeHit {
    /// The sky or a black back face: the ray's radiance, nothing to continue from.
    Done(Vec3, Option<f32>),
    /// A surface that reflects, and its emission weighted against the light samples.
    Surface(SurfaceHit, Option<f32>, Vec3),
}

/// What a ray found at a surface.
struct SurfaceHit {
    p: Vec3,
    /// Geometric normal, unit, facing the incoming ray.
    n: Vec3,
    /// Emitted radiance towards the ray (zero from the back of a single-sided surface).
    emission: Vec3,
    /// Lambertian albedo, each channel in [0, 1].
    albedo: Vec3,
    /// The back of a single-sided surface: black, and the path ends.
    back_face: bool,
    /// The side the triangle's winding calls the back, single- or double-sided: what
    /// validity counts, so that a probe inside a closed solid is found however its
    /// material is flagged (a double-sided back is still shaded as a front).
    facing_away: bool,
    /// The hit scene triangle.
    triangle: u32,
    /// Barycentrics of its second and third vertex at `p`.
    b: Vec2,
    /// Distance along the unit direction.
    t: f32,
    /// The hit triangle's reach around `p`, for [`offset_ray_origin`].
    extent: f32,
}

impl<'a> Tracer<'a> {
    /// Prepares to trace `scene` (whose BVH is `bvh`) under `sky`.
    pub fn new(
        scene: &'a Scene,
        bvh: &'a Bvh,
        sky: &'a Sky,
        path: PathSettings,
        seed: u64,
    ) -> Self {
        Self {
            scene,
            bvh,
            sky,
            path,
            seed,
            emitters: Emitters::build(scene),
            sky_table: SkyTable::build(sky),
            probe_lights: 0.0,
            cache: None,
            lights: LightSettings {
                directional: DirectLight::Baked,
            },
            fibonacci: RwLock::new(Vec::new()),
        }
    }

    /// The same tracer, its probe rays reading `cache` (solved for this tracer by
    /// [`RadianceCache::solve`]) where they hit a surface instead of tracing on: `Le +
    /// ρ/π · E` there. `None`: paths.
    pub fn with_cache(mut self, cache: Option<RadianceCache>) -> Self {
        self.cache = cache;
        self
    }

    /// The radiance cache probe rays read, if any.
    pub fn cache(&self) -> Option<&RadianceCache> {
        self.cache.as_ref()
    }

    /// The same tracer, its probes leaving the direct light of the lights `lights` puts
    /// at run time to the renderer (what [`Tracer::new`] makes counts every light, as
    /// `irv reference` does). Only the delta a probe sees is left out: paths and cache
    /// records still see every light.
    pub fn with_lights(mut self, lights: LightSettings) -> Self {
        self.lights = lights;
        self
    }

    /// The scene's lights whose direct light the probes leave to the renderer.
    pub fn runtime_lights(&self) -> impl Iterator<Item = &Light> {
        self.scene
            .lights
            .iter()
            .filter(|l| self.lights.at_runtime(l))
    }

    /// The radiance SH of the direct light the probes leave to the renderer, as a probe
    /// at `p` would have held it (each light's delta, projected exactly, where nothing
    /// lies between): what a renderer with exact shadows adds back, and what a volume
    /// baked this way is compared with `irv reference` after.
    pub fn runtime_light_sh<const N: usize>(&self, p: Vec3) -> ShRgb<N> {
        let mut acc = [DVec3::ZERO; N];
        for light in self.runtime_lights() {
            self.add_delta(light, p, &mut acc);
        }
        let mut sh = ShRgb::<N>::ZERO;
        for k in 0..N {
            sh.coeffs[k] = acc[k].as_vec3();
        }
        sh
    }

    /// The same tracer, each probe of `N` rays also drawing `⌈per_ray · N⌉` points on
    /// emitters (by power) and, where the sky is peaked
    /// ([`Tracer::samples_sky_at_probe`]), as many sky directions, weighted against its
    /// rays by the power heuristic: a lamp or a sun in a sky map the probe sees directly
    /// gets its share from many samples instead of the few rays that happen to hit it. A
    /// count in proportion to the rays keeps the weights, and so the noise's balance,
    /// the same at every ray count. 0 (what [`Tracer::new`] makes): rays only, the
    /// estimator of `irv reference`.
    pub fn with_probe_lights(mut self, per_ray: f32) -> Self {
        self.probe_lights = if per_ray.is_finite() {
            per_ray.max(0.0)
        } else {
            0.0
        };
        self
    }

    /// Light samples a probe of `rays` rays draws itself (0: none).
    pub fn probe_lights(&self, rays: u32) -> u32 {
        (self.probe_lights as f64 * rays.max(1) as f64)
            .ceil()
            .min(u32::MAX as f64) as u32
    }

    /// Whether probes draw sky samples of their own: the sky's table is peaked enough
    /// (its brightest cell at least [`SKY_PEAK_AT_PROBE`] times the uniform density) that
    /// samples by luminance beat the probe's evenly spread rays.
    pub fn samples_sky_at_probe(&self) -> bool {
        self.probe_lights > 0.0
            && self
                .sky_table
                .as_ref()
                .is_some_and(|t| t.peak >= SKY_PEAK_AT_PROBE)
    }

    /// The weight of a probe ray, one of `rays` evenly spread directions, that found
    /// light which the probe's own light samples draw with solid-angle density
    /// `pdf_light` (power heuristic over the sample counts; 1 without light samples).
    fn probe_ray_weight(&self, rays: u32, pdf_light: f32) -> f32 {
        let m = self.probe_lights(rays);
        if m == 0 || pdf_light <= 0.0 {
            return 1.0;
        }
        let uniform = rays.max(1) as f32 / (4.0 * PI);
        power_heuristic(uniform, m as f32 * pdf_light)
    }

    /// Checks what the glTF importer and the config checks also guarantee, for scenes and
    /// skies built in code: every triangle, material, texel, light and sky radiance
    /// finite (one NaN would spread through every probe that sees it). The bakes call it
    /// before tracing; the error names the first bad item.
    pub fn check_inputs(&self) -> Result<(), BakeError> {
        let bad = |item: String| Err(BakeError::NonFinite { item });
        let s = self.scene;
        if let Some(i) = s.triangles.iter().position(|t| {
            !t.p.iter().all(|p| p.is_finite()) || !t.uv.iter().all(|uv| uv.is_finite())
        }) {
            return bad(format!("triangle {i}'s position or texture coordinate"));
        }
        if let Some(m) = s
            .materials
            .iter()
            .find(|m| !m.base_color.is_finite() || !m.emissive.is_finite())
        {
            return bad(format!("material {} colour or emission", m.name));
        }
        if let Some(i) = s
            .textures
            .iter()
            .position(|t| !t.texels.iter().all(|x| x.is_finite()))
        {
            return bad(format!("a texel of texture {i}"));
        }
        if let Some(i) = s.lights.iter().position(|l| !l.is_finite()) {
            return bad(format!("light {i}"));
        }
        let sky_ok = match self.sky {
            Sky::Constant(c) => c.is_finite(),
            Sky::Map(map) => match map.as_ref() {
                EnvMap::Equirect { texels, .. } | EnvMap::Angular { texels, .. } => {
                    texels.iter().all(|t| t.is_finite())
                }
                EnvMap::Cube { faces, .. } => faces.iter().flatten().all(|t| t.is_finite()),
                _ => true,
            },
        };
        if !sky_ok {
            return bad("the sky's radiance".into());
        }
        if self.path.firefly_clamp.is_some_and(f32::is_nan) {
            return bad("the firefly clamp".into());
        }
        Ok(())
    }

    /// The scene traced.
    pub fn scene(&self) -> &Scene {
        self.scene
    }

    /// The sky.
    pub fn sky(&self) -> &Sky {
        self.sky
    }

    /// The path settings.
    pub fn path(&self) -> PathSettings {
        self.path
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The light-sampling tables, for the Vulkan backend to upload unchanged: per
    /// emitter entry its scene triangle, cumulative and own selection probability; per
    /// scene triangle its entry or `u32::MAX`; the sky's per-cell cumulative and own
    /// probabilities (32 rows of 64 equal-area cells) where the sky is not black.
    pub(crate) fn light_tables(&self) -> LightTables<'_> {
        LightTables {
            emitter_triangle: &self.emitters.triangle,
            emitter_cdf: &self.emitters.cdf,
            emitter_pick: &self.emitters.pick,
            entry_of: &self.emitters.entry_of,
            sky: self
                .sky_table
                .as_ref()
                .map(|t| (t.cdf.as_slice(), t.pdf_cell.as_slice())),
        }
    }

    /// Radiance SH at `position` from `rays` directions, the spherical Fibonacci set
    /// rotated by [`probe_rotation`]`(seed, probe)`.
    pub fn trace_probe<const N: usize>(
        &self,
        position: Vec3,
        probe: u64,
        rays: u32,
    ) -> ProbeResult<N> {
        match &self.cache {
            Some(cache) => self.project_probe(position, probe, rays, |dir, _| {
                self.cached_radiance(cache, position, dir, rays)
            }),
            None => self.project_probe(position, probe, rays, |dir, i| {
                self.radiance(position, dir, probe, i, rays)
            }),
        }
    }

    /// The directions a probe's rays take: [`probe_rotation`] applied to the spherical
    /// Fibonacci set (what both backends trace).
    pub fn probe_directions(&self, probe: u64, rays: u32) -> impl Iterator<Item = Vec3> {
        let n = rays.max(1);
        let rot = probe_rotation(self.seed, probe);
        let set = self.fibonacci_set(n);
        (0..n as usize).map(move |i| rot * set[i])
    }

    /// The unrotated spherical Fibonacci set of `n` directions, made on first use.
    fn fibonacci_set(&self, n: u32) -> Arc<[Vec3]> {
        let find = |sets: &[Arc<[Vec3]>]| sets.iter().find(|s| s.len() == n as usize).cloned();
        // A poisoned lock only means another thread panicked; the sets stay valid.
        if let Some(set) = find(&self.fibonacci.read().unwrap_or_else(|e| e.into_inner())) {
            return set;
        }
        let mut sets = self.fibonacci.write().unwrap_or_else(|e| e.into_inner());
        if let Some(set) = find(&sets) {
            return set;
        }
        let set: Arc<[Vec3]> = (0..n).map(|i| project::spherical_fibonacci(i, n)).collect();
        sets.push(set.clone());
        set
    }

    /// [`trace_probe`](Self::trace_probe) with the per-ray radiance supplied by `ray(dir,
    /// i)`: ray `i`'s radiance, the distance to the back face it hit first (if any) and
    /// the rays it traced. The firefly clamp, the projection in f64 in ray order and the
    /// punctual lights seen by the probe; the Vulkan backend does the same on the device
    /// (`shaders/bake_project.wgsl`) and finishes with [`finish_probe`](Self::finish_probe).
    pub fn project_probe<const N: usize>(
        &self,
        position: Vec3,
        probe: u64,
        rays: u32,
        mut ray: impl FnMut(Vec3, u32) -> (Vec3, Option<f32>, u64),
    ) -> ProbeResult<N> {
        let n = rays.max(1);
        let weight = 4.0 * core::f64::consts::PI / n as f64;
        let mut acc = [DVec3::ZERO; N];
        let mut back = 0u32;
        let mut nearest_back: Option<(f32, Vec3)> = None;
        let mut traced = 0u64;
        let (mut clamped, mut total) = (0.0f64, 0.0f64);
        let mut groups = NoiseGroups::default();
        for (i, dir) in self.probe_directions(probe, n).enumerate() {
            let (mut radiance, back_face, count) = ray(dir, i as u32);
            traced += count;
            if let Some(t) = back_face {
                back += 1;
                if nearest_back.is_none_or(|(best, _)| t < best) {
                    nearest_back = Some((t, dir));
                }
            }
            if radiance == Vec3::ZERO || !radiance.is_finite() {
                continue;
            }
            let lum = luminance(radiance) as f64;
            total += lum * weight;
            if let Some(limit) = self.path.firefly_clamp {
                let peak = radiance.max_element();
                if peak > limit {
                    radiance *= limit / peak;
                    clamped += (lum - luminance(radiance) as f64) * weight;
                }
            }
            let y: [f32; N] = basis::eval_basis_fixed(dir);
            for k in 0..N {
                acc[k] += radiance.as_dvec3() * (y[k] as f64 * weight);
            }
            groups.add(i, &y, luminance(radiance) as f64 * weight);
        }
        traced += self.add_punctual(position, &mut acc);
        let (light_rays, light_variance) = self.add_probe_lights(position, probe, n, &mut acc);
        traced += light_rays;
        let mut sh = ShRgb::<N>::ZERO;
        for k in 0..N {
            sh.coeffs[k] = acc[k].as_vec3();
        }
        ProbeResult {
            sh,
            back_face_fraction: back as f32 / n as f32,
            clamped_energy: clamped,
            total_energy: total,
            rays_traced: traced,
            nearest_back_face: nearest_back,
            noise: irradiance_noise(groups.variance() + light_variance),
        }
    }

    /// Adds the punctual lights the probe at `position` sees (deltas, projected exactly);
    /// returns the shadow rays traced.
    fn add_punctual<const N: usize>(&self, position: Vec3, acc: &mut [DVec3; N]) -> u64 {
        let mut traced = 0;
        for light in &self.scene.lights {
            if !self.lights.at_runtime(light) {
                self.add_delta(light, position, acc);
                traced += 1;
            }
        }
        traced
    }

    /// Adds `light`'s delta as seen from `p`, if it is unoccluded.
    fn add_delta<const N: usize>(&self, light: &Light, p: Vec3, acc: &mut [DVec3; N]) {
        if let Some((to_light, e)) = self.punctual_irradiance(light, p, None) {
            let y: [f32; N] = basis::eval_basis_fixed(to_light);
            for k in 0..N {
                acc[k] += e.as_dvec3() * y[k] as f64;
            }
        }
    }

    /// Adds the probe's own light samples ([`with_probe_lights`](Self::with_probe_lights))
    /// at `position` for a probe of `rays` rays; returns the shadow rays traced and the
    /// samples' variance ([`NoiseGroups::variance`]; independent of the rays'). Sample
    /// `j` draws its numbers from vertex 0 of ray `j` (paths start at vertex 1).
    fn add_probe_lights<const N: usize>(
        &self,
        position: Vec3,
        probe: u64,
        rays: u32,
        acc: &mut [DVec3; N],
    ) -> (u64, f64) {
        let m = self.probe_lights(rays);
        if m == 0 {
            return (0, 0.0);
        }
        let uniform = rays.max(1) as f32 / (4.0 * PI);
        let sky = self.samples_sky_at_probe();
        let mut traced = 0u64;
        let mut groups = NoiseGroups::default();
        let mut add = |j: u32, dir: Vec3, radiance: Vec3, pdf: f32| {
            let mp = m as f32 * pdf;
            let w = power_heuristic(mp, uniform) / mp;
            let y: [f32; N] = basis::eval_basis_fixed(dir);
            let l = (radiance * w).as_dvec3();
            if l.is_finite() {
                for k in 0..N {
                    acc[k] += l * y[k] as f64;
                }
                groups.add(j as usize, &y, luminance(radiance * w) as f64);
            }
        };
        for j in 0..m {
            let mut rng = Rng::new(seed32(self.seed), probe as u32, j, 0);
            let (u0, u1, u2) = (rng.uniform(), rng.uniform(), rng.uniform());
            if let Some((dir, le, pdf)) =
                self.emitter_sample(position, None, u0, u1, u2, &mut traced)
            {
                add(j, dir, le, pdf);
            }
            if sky && let Some(table) = &self.sky_table {
                let (dir, pdf) = table.sample(rng.uniform(), rng.uniform(), rng.uniform());
                if pdf > 0.0 {
                    traced += 1;
                    if !self.bvh.any_hit(position, dir, f32::INFINITY) {
                        add(j, dir, self.sky.radiance(dir), pdf);
                    }
                }
            }
        }
        (traced, groups.variance())
    }

    /// A probe whose rays were projected elsewhere (the Vulkan backend's reduction):
    /// `sums[k]` is `Σ L(ω_i) Y_k(ω_i)` over the `rays` directions (clamped), the
    /// energies `Σ luminance`, `ray_spread` the groups' spread of those sums
    /// (`Σ_k Â_k² Σ_g (K·s_gk − S_k)²` in luminance); the 4π/N weight, the punctual lights
    /// and the probe's own light samples are added here, as
    /// [`project_probe`](Self::project_probe) does.
    #[allow(clippy::too_many_arguments)]
    pub fn finish_probe<const N: usize>(
        &self,
        position: Vec3,
        probe: u64,
        rays: u32,
        sums: &[Vec3],
        back_faces: u32,
        nearest_back_face: Option<(f32, Vec3)>,
        traced: u64,
        clamped_luminance: f64,
        total_luminance: f64,
        ray_spread: f64,
    ) -> ProbeResult<N> {
        let n = rays.max(1);
        let weight = 4.0 * core::f64::consts::PI / n as f64;
        let mut acc = [DVec3::ZERO; N];
        for (a, s) in acc.iter_mut().zip(sums) {
            *a = s.as_dvec3() * weight;
        }
        let traced = traced + self.add_punctual(position, &mut acc);
        let (light_rays, light_variance) = self.add_probe_lights(position, probe, n, &mut acc);
        let traced = traced + light_rays;
        let groups = NOISE_GROUPS as f64;
        let ray_variance = ray_spread * weight * weight / (groups * (groups - 1.0));
        let mut sh = ShRgb::<N>::ZERO;
        for k in 0..N {
            sh.coeffs[k] = acc[k].as_vec3();
        }
        ProbeResult {
            sh,
            back_face_fraction: back_faces as f32 / n as f32,
            clamped_energy: clamped_luminance * weight,
            total_energy: total_luminance * weight,
            rays_traced: traced,
            nearest_back_face,
            noise: irradiance_noise(ray_variance + light_variance),
        }
    }

    /// Radiance arriving at `origin` from `dir` along one path (ray `ray` of probe
    /// `probe`, which key its random numbers; one of the probe's `rays`), the distance to
    /// the first surface when the ray met its back (by winding, whether or not it is
    /// double-sided), and the rays traced for it. Light the probe's own samples also
    /// find is weighted against them.
    pub fn radiance(
        &self,
        origin: Vec3,
        dir: Vec3,
        probe: u64,
        ray: u32,
        rays: u32,
    ) -> (Vec3, Option<f32>, u64) {
        let mut traced = 0u64;
        let (first, back_distance, mut total) = match self.probe_hit(origin, dir, rays, &mut traced)
        {
            ProbeHit::Done(radiance, back_distance) => return (radiance, back_distance, traced),
            ProbeHit::Surface(first, back_distance, emission) => (first, back_distance, emission),
        };
        let mut throughput = Vec3::ONE;
        let mut at = first;
        for vertex in 1..=self.path.bounces {
            let mut rng = Rng::new(seed32(self.seed), probe as u32, ray, vertex);
            throughput *= at.albedo;
            if throughput == Vec3::ZERO {
                break;
            }
            if vertex >= self.path.russian_roulette_from {
                let survive = throughput.max_element().min(0.95);
                if rng.uniform() >= survive {
                    break;
                }
                throughput /= survive;
            }
            let o = offset_ray_origin(at.p, at.n, at.extent);
            // Next-event estimation: f = albedo / π, applied through `throughput`.
            total += throughput * self.light_samples(o, at.n, &mut rng, &mut traced) / PI;
            // Continue by cosine sampling (pdf cos/π: the albedo is the whole weight).
            let next_dir = cosine_hemisphere(at.n, rng.uniform(), rng.uniform());
            let pdf_bsdf = next_dir.dot(at.n).max(0.0) / PI;
            match self.hit(o, next_dir, &mut traced) {
                None => {
                    let w = self
                        .sky_pdf(next_dir)
                        .map_or(1.0, |pdf_sky| power_heuristic(pdf_bsdf, pdf_sky));
                    total += throughput * self.sky.radiance(next_dir) * w;
                    break;
                }
                Some(h) if h.back_face => break,
                Some(h) => {
                    if h.emission != Vec3::ZERO {
                        let pdf_light = self.emitter_pdf(h.triangle, h.t, next_dir, h.n);
                        total += throughput * h.emission * power_heuristic(pdf_bsdf, pdf_light);
                    }
                    at = h;
                }
            }
        }
        (finite_or_zero(total), back_distance, traced)
    }

    /// [`radiance`](Self::radiance) read from `cache` at the first surface: its
    /// emission (weighted against the probe's light samples) and `ρ/π · E` there.
    pub fn cached_radiance(
        &self,
        cache: &RadianceCache,
        origin: Vec3,
        dir: Vec3,
        rays: u32,
    ) -> (Vec3, Option<f32>, u64) {
        let mut traced = 0u64;
        let (first, back_distance, mut total) = match self.probe_hit(origin, dir, rays, &mut traced)
        {
            ProbeHit::Done(radiance, back_distance) => return (radiance, back_distance, traced),
            ProbeHit::Surface(first, back_distance, emission) => (first, back_distance, emission),
        };
        let span = 2 * first.triangle + first.facing_away as u32;
        total += first.albedo / PI * cache.irradiance(span, first.b);
        (finite_or_zero(total), back_distance, traced)
    }

    /// What a probe ray (one of the probe's `rays`) from `origin` along `dir` finds
    /// first, the sky and emission weighted against the probe's light samples.
    fn probe_hit(&self, origin: Vec3, dir: Vec3, rays: u32, traced: &mut u64) -> ProbeHit {
        let Some(first) = self.hit(origin, dir, traced) else {
            let w = if self.samples_sky_at_probe() {
                self.probe_ray_weight(rays, self.sky_pdf(dir).unwrap_or(0.0))
            } else {
                1.0
            };
            return ProbeHit::Done(self.sky.radiance(dir) * w, None);
        };
        let back_distance = first.facing_away.then_some(first.t);
        if first.back_face {
            return ProbeHit::Done(Vec3::ZERO, back_distance);
        }
        let mut emission = first.emission;
        if emission != Vec3::ZERO {
            let pdf = self.emitter_pdf(first.triangle, first.t, dir, first.n);
            emission *= self.probe_ray_weight(rays, pdf);
        }
        ProbeHit::Surface(first, back_distance, emission)
    }

    /// The first opaque surface within `t_max` along unit `dir` from `origin`: its point
    /// and geometric normal (cut-outs passed through, as every ray does).
    pub(crate) fn blocker(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<(Vec3, Vec3)> {
        let mut traced = 0;
        self.hit(origin, dir, &mut traced)
            .filter(|h| h.t <= t_max)
            .map(|h| (h.p, h.n))
    }

    /// One gather ray of a cache record at `o` (already off its surface) with normal
    /// `n`: next-event estimation there and a cosine-distributed ray from `(u1, u2)`.
    pub(crate) fn gather(
        &self,
        o: Vec3,
        n: Vec3,
        u1: f32,
        u2: f32,
        rng: &mut Rng,
        traced: &mut u64,
    ) -> Gather {
        let mut direct = self.light_samples(o, n, rng, traced);
        let dir = cosine_hemisphere(n, u1, u2);
        let pdf_bsdf = dir.dot(n).max(0.0) / PI;
        // A cosine-distributed ray estimates irradiance as π × the radiance it finds.
        match self.hit(o, dir, traced) {
            None => {
                let w = self
                    .sky_pdf(dir)
                    .map_or(1.0, |pdf_sky| power_heuristic(pdf_bsdf, pdf_sky));
                direct += PI * w * self.sky.radiance(dir);
                Gather {
                    direct: finite_or_zero(direct),
                    back_face: false,
                    hit: None,
                }
            }
            Some(h) if h.back_face => Gather {
                direct: finite_or_zero(direct),
                back_face: true,
                hit: None,
            },
            Some(h) => {
                if h.emission != Vec3::ZERO {
                    let pdf_light = self.emitter_pdf(h.triangle, h.t, dir, h.n);
                    direct += PI * power_heuristic(pdf_bsdf, pdf_light) * h.emission;
                }
                Gather {
                    direct: finite_or_zero(direct),
                    back_face: h.facing_away,
                    hit: Some((2 * h.triangle + h.facing_away as u32, h.b, h.albedo)),
                }
            }
        }
    }

    /// `Σ Le · cos / pdf · w` over the light samples at a surface point `o` with normal
    /// `n`: the punctual lights, one emitter point, one sky direction.
    fn light_samples(&self, o: Vec3, n: Vec3, rng: &mut Rng, traced: &mut u64) -> Vec3 {
        let mut sum = Vec3::ZERO;
        for light in &self.scene.lights {
            *traced += 1;
            if let Some((_, e)) = self.punctual_irradiance(light, o, Some(n)) {
                // Irradiance already includes the cosine; × π cancels the caller's 1/π
                // for a delta light: L_out = albedo/π · E.
                sum += e;
            }
        }
        let (u0, u1, u2) = (rng.uniform(), rng.uniform(), rng.uniform());
        if let Some((w, le, pdf_light)) = self.emitter_sample(o, Some(n), u0, u1, u2, traced) {
            let cos_x = w.dot(n);
            let pdf_bsdf = cos_x / PI;
            sum += le * (cos_x / pdf_light * power_heuristic(pdf_light, pdf_bsdf));
        }
        if let Some(table) = &self.sky_table {
            let (w, pdf_sky) = table.sample(rng.uniform(), rng.uniform(), rng.uniform());
            let cos_x = w.dot(n);
            if cos_x > 0.0 && pdf_sky > 0.0 {
                *traced += 1;
                if !self.bvh.any_hit(o, w, f32::INFINITY) {
                    let pdf_bsdf = cos_x / PI;
                    sum += self.sky.radiance(w)
                        * (cos_x / pdf_sky * power_heuristic(pdf_sky, pdf_bsdf));
                }
            }
        }
        sum
    }

    /// One point on an emitter drawn by power (`u0`) and uniformly on its triangle
    /// (`u1`, `u2`), seen from `o` (on a surface of normal `n`: only in front of it):
    /// the unit direction to it, its radiance and the solid-angle density of drawing
    /// it, if it faces `o` and nothing is between.
    fn emitter_sample(
        &self,
        o: Vec3,
        n: Option<Vec3>,
        u0: f32,
        u1: f32,
        u2: f32,
        traced: &mut u64,
    ) -> Option<(Vec3, Vec3, f32)> {
        let (entry, pick) = self.emitters.choose(u0)?;
        let tri = &self.scene.triangles[self.emitters.triangle[entry] as usize];
        let su = u1.sqrt();
        let (b1, b2) = (su * (1.0 - u2), su * u2);
        let q = tri.p[0] * (1.0 - b1 - b2) + tri.p[1] * b1 + tri.p[2] * b2;
        let to = q - o;
        let d2 = to.length_squared();
        let cross = (tri.p[1] - tri.p[0]).cross(tri.p[2] - tri.p[0]);
        let area = 0.5 * cross.length();
        if d2.is_nan() || area.is_nan() || d2 <= 0.0 || area <= 0.0 {
            return None;
        }
        let w = to / d2.sqrt();
        let ng = cross / (2.0 * area);
        let m = &self.scene.materials[tri.material as usize];
        let cos_l = -w.dot(ng);
        let facing = cos_l > 0.0 || m.double_sided;
        if !facing || n.is_some_and(|n| w.dot(n) <= 0.0) {
            return None;
        }
        *traced += 1;
        // The shadow ray ends just off the emitter on this side, as bounce rays start
        // off their surface, and tests the whole way there: a relative margin would skip
        // any wall close to the emitter.
        let side = if cos_l > 0.0 { ng } else { -ng };
        let end = offset_ray_origin(q, side, triangle_extent(&tri.p, q));
        let d_end = (end - o).length();
        if d_end.is_nan() || d_end <= 0.0 || self.bvh.any_hit(o, (end - o) / d_end, d_end) {
            return None;
        }
        let uv = tri.uv[0] * (1.0 - b1 - b2) + tri.uv[1] * b1 + tri.uv[2] * b2;
        let le = m.emissive * self.texel(m.emissive_texture, uv).truncate();
        Some((w, le, pick / area * d2 / cos_l.abs().max(1e-8)))
    }

    /// Direction to `light` from `p` and the irradiance it gives there (on a surface of
    /// normal `n`, cosine included; at a probe, `None`: the full delta), if unoccluded.
    fn punctual_irradiance(&self, light: &Light, p: Vec3, n: Option<Vec3>) -> Option<(Vec3, Vec3)> {
        let (dir, dist, e) = match *light {
            Light::Directional {
                direction,
                illuminance,
            } => (-direction, f32::INFINITY, illuminance),
            Light::Point {
                position,
                intensity,
                range,
            } => {
                let to = position - p;
                let d2 = to.length_squared();
                let d = d2.sqrt();
                (to / d, d, intensity * (range_falloff(d, range) / d2))
            }
            Light::Spot {
                position,
                direction,
                intensity,
                range,
                inner_cone,
                outer_cone,
            } => {
                let to = position - p;
                let d2 = to.length_squared();
                let d = d2.sqrt();
                let w = to / d;
                // KHR_lights_punctual's recommended angular falloff.
                let (ci, co) = (inner_cone.cos(), outer_cone.cos());
                let scale = 1.0 / (ci - co).max(0.001);
                let t = ((-w).dot(direction) * scale - co * scale).clamp(0.0, 1.0);
                (w, d, intensity * (t * t * range_falloff(d, range) / d2))
            }
        };
        let cos = n.map_or(1.0, |n| dir.dot(n));
        if cos.is_nan() || cos <= 0.0 || e == Vec3::ZERO || !e.is_finite() || !dir.is_finite() {
            return None;
        }
        // The whole way to the light: nothing lies at a punctual light to be missed.
        if self.bvh.any_hit(p, dir, dist) {
            return None;
        }
        Some((dir, e * cos))
    }

    /// Solid-angle density with which [`light_samples`](Self::light_samples) would have
    /// chosen the point `t` along `dir` on scene triangle `triangle` (normal `n` facing
    /// the ray).
    fn emitter_pdf(&self, triangle: u32, t: f32, dir: Vec3, n: Vec3) -> f32 {
        let Some(&entry) = self.emitters.entry_of.get(triangle as usize) else {
            return 0.0;
        };
        if entry == u32::MAX {
            return 0.0;
        }
        let tri = &self.scene.triangles[triangle as usize];
        let area = 0.5 * (tri.p[1] - tri.p[0]).cross(tri.p[2] - tri.p[0]).length();
        let cos_l = (-dir).dot(n).abs().max(1e-8);
        self.emitters.pick[entry as usize] / area * t * t / cos_l
    }

    fn sky_pdf(&self, dir: Vec3) -> Option<f32> {
        self.sky_table.as_ref().map(|t| t.pdf(dir))
    }

    fn texel(&self, t: Option<crate::scene::TextureRef>, uv: Vec2) -> Vec4 {
        t.and_then(|t| self.scene.textures.get(t.texture as usize))
            .map_or(Vec4::ONE, |tex| tex.sample(uv))
    }

    /// The first opaque surface along `dir` (alpha-masked cut-outs are passed through).
    fn hit(&self, origin: Vec3, dir: Vec3, traced: &mut u64) -> Option<SurfaceHit> {
        let mut o = origin;
        let mut travelled = 0.0;
        // A bounded number of alpha-masked surfaces passed through.
        for _ in 0..16 {
            *traced += 1;
            let hit: Hit = self.bvh.closest_hit(o, dir, f32::INFINITY)?;
            let bt = &self.bvh.triangles[hit.triangle as usize];
            let tri = &self.scene.triangles[bt.source as usize];
            let m = &self.scene.materials[tri.material as usize];
            let b0 = 1.0 - hit.b1 - hit.b2;
            let uv: Vec2 = tri.uv[0] * b0 + tri.uv[1] * hit.b1 + tri.uv[2] * hit.b2;
            // From the barycentrics, not `o + t·dir`: on a large triangle `t` carries an
            // error proportional to the triangle's size, which would put the point below
            // the surface; the interpolated point lies on it to rounding.
            let p = tri.p[0] * b0 + tri.p[1] * hit.b1 + tri.p[2] * hit.b2;
            let ng = (tri.p[1] - tri.p[0])
                .cross(tri.p[2] - tri.p[0])
                .normalize_or_zero();
            let front = ng.dot(dir) < 0.0;
            let n = if front { ng } else { -ng };
            let base = m.base_color * self.texel(m.base_color_texture, uv);
            if let Alpha::Mask(cutoff) = m.alpha
                && base.w < cutoff
            {
                // Continue on the far side of the cut-out surface.
                travelled += hit.t;
                o = offset_ray_origin(p, -n, triangle_extent(&tri.p, p));
                continue;
            }
            let back_face = !front && !m.double_sided;
            let emission = if back_face {
                Vec3::ZERO
            } else {
                m.emissive * self.texel(m.emissive_texture, uv).truncate()
            };
            return Some(SurfaceHit {
                p,
                n,
                emission,
                albedo: base.truncate().clamp(Vec3::ZERO, Vec3::ONE),
                back_face,
                facing_away: !front,
                triangle: bt.source,
                b: Vec2::new(hit.b1, hit.b2),
                t: travelled + hit.t,
                extent: triangle_extent(&tri.p, p),
            });
        }
        None
    }
}

fn finite_or_zero(v: Vec3) -> Vec3 {
    if v.is_finite() { v } else { Vec3::ZERO }
}

/// KHR_lights_punctual's recommended window towards the range: `clamp(1 − (d/r)⁴, 0, 1)`
/// (the 1/d² is applied by the caller).
fn range_falloff(d: f32, range: Option<f32>) -> f32 {
    match range {
        Some(r) if r > 0.0 => (1.0 - (d / r).powi(4)).clamp(0.0, 1.0),
        _ => 1.0,
    }
}
