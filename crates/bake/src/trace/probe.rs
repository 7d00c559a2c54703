//! One probe: its settings and convenience entry points over [`Tracer`].
//!
//! Directions are a spherical Fibonacci set, rotated per probe by a rotation drawn from a
//! counter-based hash of (seed, probe), so neighbouring probes do not share their
//! sampling pattern and a probe's result does not depend on which thread baked it. Each
//! direction carries the weight 4π / N; the radiance a path finds along it (see
//! [`crate::trace::integrator`]) is projected onto the SH basis and summed in f64 in direction
//! order.

use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::BakeControl;
use crate::scene::Scene;
use crate::scene::sky::Sky;
pub use crate::trace::cache::{CacheSettings, CacheStats, RadianceCache};
pub use crate::trace::integrator::{
    DirectLight, LightSettings, PathSettings, ProbeResult, Tracer, hash64, probe_rotation,
};

/// What a probe bake needs beyond the scene; `[probes]` in a bake config (the sky is
/// `[sky]`, loaded by `BakeConfig::sky`).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProbeSettings {
    /// Directions per probe.
    pub rays: u32,
    /// Light samples each probe draws itself per ray, towards emitters and a peaked
    /// sky, weighted against its rays ([`Tracer::with_probe_lights`]); 0: rays only.
    pub light_samples_per_ray: f32,
    /// Probes whose own noise is above this (their standard error over their mean
    /// irradiance plus 5 % of the volume's mean: the bake summary's "probe noise") are
    /// traced again with [`noisy_probe_rays`](Self::noisy_probe_rays). `None`: every
    /// probe keeps `rays`.
    pub noise_target: Option<f32>,
    /// Rays a probe over `noise_target` is traced again with; `None`: 4 × `rays`.
    pub noisy_probe_rays: Option<u32>,
    /// What rays that escape the scene see.
    #[serde(skip)]
    pub sky: Sky,
    /// Seed of the per-probe rotations and of every path's random numbers.
    pub seed: u64,
    /// The surface radiance cache probe rays read (`[cache]`, filled in by
    /// `BakeConfig::grid_settings`).
    #[serde(skip)]
    pub cache: CacheSettings,
    /// Bounces, Russian roulette and the firefly clamp (keys of `[probes]` itself).
    #[serde(flatten)]
    pub path: PathSettings,
    /// Which lights' direct light the probes leave to the renderer (`[lights]`, filled
    /// in by `BakeConfig::grid_settings`).
    #[serde(skip)]
    pub lights: LightSettings,
}

impl Default for ProbeSettings {
    fn default() -> Self {
        Self {
            rays: 2048,
            light_samples_per_ray: 0.25,
            noise_target: None,
            noisy_probe_rays: None,
            sky: Sky::default(),
            seed: 0,
            cache: CacheSettings::default(),
            path: PathSettings::default(),
            lights: LightSettings::default(),
        }
    }
}

impl ProbeSettings {
    /// The rays of a probe traced again for [`noise_target`](Self::noise_target).
    pub fn noisy_probe_rays(&self) -> u32 {
        self.noisy_probe_rays.unwrap_or(self.rays.saturating_mul(4))
    }

    /// The unbiased path tracer for `scene` with these settings' sky, seed and paths:
    /// rays only, what `irv reference` runs and every estimator is measured against.
    pub fn tracer<'a>(&'a self, scene: &'a Scene, bvh: &'a Bvh) -> Tracer<'a> {
        Tracer::new(scene, bvh, &self.sky, self.path, self.seed)
    }

    /// The estimator a bake traces its probes with: [`tracer`](Self::tracer) with the
    /// probe's own light samples, the direct light of [`lights`](Self::lights) at run
    /// time left out, and, where [`CacheSettings::enabled`], the radiance
    /// cache solved for a bake of `spacing` (its records `texel × spacing` apart).
    pub fn bake_tracer<'a>(
        &'a self,
        scene: &'a Scene,
        bvh: &'a Bvh,
        spacing: f32,
        control: BakeControl<'_>,
    ) -> Result<Tracer<'a>, BakeError> {
        let cache = self.solve_cache(scene, bvh, spacing, control)?;
        self.bake_tracer_with(scene, bvh, cache)
    }

    /// The radiance cache [`bake_tracer`](Self::bake_tracer) solves (`None` where it has
    /// none: disabled, or no bounces).
    pub fn solve_cache(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        spacing: f32,
        control: BakeControl<'_>,
    ) -> Result<Option<RadianceCache>, BakeError> {
        if !self.cache.enabled {
            return Ok(None);
        }
        let tracer = self
            .tracer(scene, bvh)
            .with_probe_lights(self.light_samples_per_ray);
        tracer.check_inputs()?;
        RadianceCache::solve(&tracer, self.cache.texel * spacing, &self.cache, control)
    }

    /// [`bake_tracer`](Self::bake_tracer) with a cache solved before (by
    /// [`solve_cache`](Self::solve_cache) with the same settings and scene, perhaps in
    /// another process).
    pub fn bake_tracer_with<'a>(
        &'a self,
        scene: &'a Scene,
        bvh: &'a Bvh,
        cache: Option<RadianceCache>,
    ) -> Result<Tracer<'a>, BakeError> {
        let tracer = self
            .tracer(scene, bvh)
            .with_probe_lights(self.light_samples_per_ray)
            .with_lights(self.lights);
        if !self.cache.enabled {
            return Ok(tracer);
        }
        tracer.check_inputs()?;
        Ok(tracer.with_cache(cache))
    }
}

/// Radiance SH (`N` coefficients, irv convention) at `position`. Builds a [`Tracer`]
/// per call: for many probes build one and call [`Tracer::trace_probe`].
pub fn probe_radiance<const N: usize>(
    scene: &Scene,
    bvh: &Bvh,
    position: Vec3,
    probe: u64,
    settings: &ProbeSettings,
) -> ShRgb<N> {
    trace_probe(scene, bvh, position, probe, settings).sh
}

/// [`probe_radiance`] with the back-face and clamp statistics.
pub fn trace_probe<const N: usize>(
    scene: &Scene,
    bvh: &Bvh,
    position: Vec3,
    probe: u64,
    settings: &ProbeSettings,
) -> ProbeResult<N> {
    settings
        .tracer(scene, bvh)
        .trace_probe(position, probe, settings.rays)
}
