//! [`GpuProbeTracer`]: the probe integrator on the device: the scene uploaded once, then
//! the path-tracing and projection kernels in dispatches sized from timestamps.

use std::sync::Arc;
use std::time::Duration;

use ash::vk;
use bytemuck::{Pod, Zeroable};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::error::DeviceError;

use super::device::Gpu;
use super::dispatch::{DISPATCH_TIMEOUT, Kernel};
use super::memory::Buffer;
use super::timer::Timer;

/// SPIR-V of `shaders/bake_probe.wgsl`.
pub(crate) const BAKE_PROBE_SPV: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/bake_probe.spv"));
/// SPIR-V of `shaders/bake_project.wgsl`.
pub(crate) const BAKE_PROJECT_SPV: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/bake_project.spv"));

/// vec4s per probe in the projection's output: 25 coefficients and two of statistics.
pub(crate) const PROJECTED_PER_PROBE: usize = 27;

/// Bindings of the probe kernel: the uniform and fourteen storage buffers.
pub(crate) const PROBE_BINDINGS: u32 = 15;

/// Aim for dispatches of this length (the watchdog limit on desktops is ~2 s; the issue
/// asks for ≤ 100 ms).
pub(crate) const TARGET_DISPATCH: Duration = Duration::from_millis(50);

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct ProjectParams {
    pub(crate) probe_count: u32,
    pub(crate) rays: u32,
    pub(crate) coeffs: u32,
    pub(crate) clamp: f32,
    pub(crate) first_probe: u32,
    pub(crate) pad: [u32; 3],
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct ProbeParams {
    pub(crate) ray_count: u32,
    pub(crate) first_ray: u32,
    pub(crate) bounces: u32,
    pub(crate) rr_from: u32,
    pub(crate) seed32: u32,
    pub(crate) light_count: u32,
    pub(crate) emitter_count: u32,
    pub(crate) sky_kind: u32,
    pub(crate) sky_width: u32,
    pub(crate) sky_height: u32,
    pub(crate) sky_offset: u32,
    pub(crate) sky_table: u32,
    pub(crate) sky_color: [f32; 3],
    pub(crate) probe_lights: u32,
    pub(crate) probe_rays: u32,
    pub(crate) sky_at_probe: u32,
    pub(crate) cache: u32,
    pub(crate) pad: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuMaterial {
    pub(crate) base: [f32; 4],
    pub(crate) emissive: [f32; 3],
    pub(crate) flags: u32,
    pub(crate) cutoff: f32,
    pub(crate) base_tex: i32,
    pub(crate) emissive_tex: i32,
    pub(crate) pad: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuTexInfo {
    pub(crate) offset: u32,
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) wrap: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuLight {
    pub(crate) kind: u32,
    pub(crate) range: f32,
    pub(crate) cos_inner: f32,
    pub(crate) cos_outer: f32,
    pub(crate) position: [f32; 3],
    pub(crate) p0: f32,
    pub(crate) direction: [f32; 3],
    pub(crate) p1: f32,
    pub(crate) intensity: [f32; 3],
    pub(crate) p2: f32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuEmitter {
    pub(crate) triangle: u32,
    pub(crate) cdf: f32,
    pub(crate) pick: f32,
    pub(crate) pad: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuPrimary {
    pub(crate) origin: [f32; 3],
    pub(crate) probe: u32,
    pub(crate) dir: [f32; 3],
    pub(crate) ray: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuRayResult {
    pub(crate) radiance: [f32; 3],
    pub(crate) back_t: f32,
    pub(crate) traced: u32,
    pub(crate) pad: [u32; 3],
}

/// The probe integrator on the device: the scene uploaded once, probes traced in
/// dispatches sized from timestamps to take about 50 ms each.
pub struct GpuProbeTracer<'t> {
    pub(crate) gpu: Arc<Gpu>,
    pub(crate) tracer: &'t crate::trace::integrator::Tracer<'t>,
    pub(crate) kernel: Kernel,
    /// The per-probe SH projection and reduction.
    pub(crate) project: Kernel,
    /// Bindings 1..=10: nodes, triangles, uvs, materials, texels, textures, lights,
    /// emitters, entry_of, sky cells.
    pub(crate) scene: Vec<Buffer>,
    /// Bindings 13 and 14: the radiance cache's spans and records (one dummy entry
    /// each without a cache).
    pub(crate) cache: Vec<Buffer>,
    pub(crate) params: ProbeParams,
    /// Rays per dispatch, adapted from the timestamps.
    pub(crate) batch: std::cell::Cell<usize>,
}

impl GpuProbeTracer<'_> {
    /// The device it runs on.
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }
}

impl core::fmt::Debug for GpuProbeTracer<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("GpuProbeTracer")
            .field("device", &self.gpu.info)
            .finish_non_exhaustive()
    }
}

/// What tracing a set of probes cost on the device.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuStats {
    /// Device time of the path-tracing dispatches, where timestamps exist.
    pub gpu_time: Option<Duration>,
    /// Device time of the projection and reduction dispatches.
    pub project_time: Option<Duration>,
    /// Dispatches.
    pub dispatches: usize,
    /// Rays traced (shadow rays included), as the device counted them.
    pub rays: u64,
}

impl<'t> GpuProbeTracer<'t> {
    /// Uploads `bvh` (built over `tracer`'s scene), the materials, textures, lights,
    /// light-sampling tables and the tracer's radiance cache.
    pub fn new(
        gpu: Arc<Gpu>,
        tracer: &'t crate::trace::integrator::Tracer<'t>,
        bvh: &Bvh,
    ) -> Result<Self, BakeError> {
        use crate::scene::{Alpha, Light, Wrap};
        let gpu_arc = gpu;
        let gpu = &*gpu_arc;
        use crate::scene::sky::Sky;
        let scene = tracer.scene();
        // SAFETY: a plain query.
        let limits = unsafe { gpu.instance.get_physical_device_properties(gpu.physical) }.limits;
        if limits.max_per_stage_descriptor_storage_buffers < PROBE_BINDINGS - 1 {
            return Err(BakeError::from(DeviceError::Vulkan {
                stage: "checking limits",
                message: format!(
                    "the probe kernel needs {} storage buffers per stage; {} has {}",
                    PROBE_BINDINGS - 1,
                    gpu.info.name,
                    limits.max_per_stage_descriptor_storage_buffers
                ),
            }));
        }
        let mut uv = Vec::with_capacity(scene.triangles.len() * 2);
        for t in &scene.triangles {
            uv.push([t.uv[0].x, t.uv[0].y, t.uv[1].x, t.uv[1].y]);
            uv.push([t.uv[2].x, t.uv[2].y, 0.0, 0.0]);
        }
        let materials: Vec<GpuMaterial> = scene
            .materials
            .iter()
            .map(|m| GpuMaterial {
                base: m.base_color.to_array(),
                emissive: m.emissive.to_array(),
                flags: m.double_sided as u32 | (matches!(m.alpha, Alpha::Mask(_)) as u32) << 1,
                cutoff: match m.alpha {
                    Alpha::Mask(c) => c,
                    _ => 0.0,
                },
                base_tex: m.base_color_texture.map_or(-1, |t| t.texture as i32),
                emissive_tex: m.emissive_texture.map_or(-1, |t| t.texture as i32),
                pad: 0,
            })
            .collect();
        let mut texels: Vec<[f32; 4]> = Vec::new();
        let wrap = |w: Wrap| match w {
            Wrap::Repeat => 0u32,
            Wrap::Clamp => 1,
            Wrap::Mirror => 2,
        };
        let mut textures = Vec::with_capacity(scene.textures.len());
        for t in &scene.textures {
            textures.push(GpuTexInfo {
                offset: texels.len() as u32,
                width: t.width,
                height: t.height,
                wrap: wrap(t.wrap_s) | wrap(t.wrap_t) << 8,
            });
            texels.extend(t.texels.iter().map(|c| c.to_array()));
        }
        let sky_offset = texels.len() as u32;
        let (sky_kind, sky_width, sky_height, sky_color) = match tracer.sky() {
            Sky::Constant(c) => (0u32, 0u32, 0u32, *c),
            Sky::Map(map) => {
                use irv_sh::env::EnvMap;
                match &**map {
                    EnvMap::Equirect {
                        width,
                        height,
                        texels: t,
                    } => {
                        texels.extend(t.iter().map(|c| c.extend(0.0).to_array()));
                        (1, *width as u32, *height as u32, Vec3::ZERO)
                    }
                    EnvMap::Cube { size, faces } => {
                        for f in faces.iter() {
                            texels.extend(f.iter().map(|c| c.extend(0.0).to_array()));
                        }
                        (2, *size as u32, *size as u32, Vec3::ZERO)
                    }
                    EnvMap::Angular { size, texels: t } => {
                        texels.extend(t.iter().map(|c| c.extend(0.0).to_array()));
                        (3, *size as u32, *size as u32, Vec3::ZERO)
                    }
                    #[allow(unreachable_patterns)]
                    _ => {
                        return Err(BakeError::from(DeviceError::Vulkan {
                            stage: "uploading the sky",
                            message: "an environment layout the Vulkan backend does not know"
                                .into(),
                        }));
                    }
                }
            }
        };
        let lights: Vec<GpuLight> = scene
            .lights
            .iter()
            .map(|l| {
                let mut g = GpuLight::zeroed();
                match *l {
                    Light::Point {
                        position,
                        intensity,
                        range,
                    } => {
                        g.kind = 0;
                        g.position = position.to_array();
                        g.intensity = intensity.to_array();
                        g.range = range.unwrap_or(0.0);
                    }
                    Light::Spot {
                        position,
                        direction,
                        intensity,
                        range,
                        inner_cone,
                        outer_cone,
                    } => {
                        g.kind = 1;
                        g.position = position.to_array();
                        g.direction = direction.to_array();
                        g.intensity = intensity.to_array();
                        g.range = range.unwrap_or(0.0);
                        g.cos_inner = inner_cone.cos();
                        g.cos_outer = outer_cone.cos();
                    }
                    Light::Directional {
                        direction,
                        illuminance,
                    } => {
                        g.kind = 2;
                        g.direction = direction.to_array();
                        g.intensity = illuminance.to_array();
                    }
                }
                g
            })
            .collect();
        let tables = tracer.light_tables();
        let emitters: Vec<GpuEmitter> = (0..tables.emitter_triangle.len())
            .map(|i| GpuEmitter {
                triangle: tables.emitter_triangle[i],
                cdf: tables.emitter_cdf[i],
                pick: tables.emitter_pick[i],
                pad: 0,
            })
            .collect();
        // Per scene triangle its emitter entry, then its index in the BVH's order.
        let mut entry_of = tables.entry_of.to_vec();
        let mut bvh_index = vec![0u32; scene.triangles.len()];
        for (i, t) in bvh.triangles.iter().enumerate() {
            if let Some(slot) = bvh_index.get_mut(t.source as usize) {
                *slot = i as u32;
            }
        }
        entry_of.extend(bvh_index);
        let sky_cells: Vec<[f32; 2]> = match tables.sky {
            Some((cdf, pdf)) => cdf.iter().zip(pdf).map(|(c, p)| [*c, *p]).collect(),
            None => vec![[1.0, 0.0]],
        };
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let mut buffers = Vec::new();
        let uploads: [&[u8]; 10] = [
            bytemuck::cast_slice(&bvh.nodes),
            bytemuck::cast_slice(&bvh.triangles),
            bytemuck::cast_slice(&uv),
            bytemuck::cast_slice(&materials),
            bytemuck::cast_slice(&texels),
            bytemuck::cast_slice(&textures),
            bytemuck::cast_slice(&lights),
            bytemuck::cast_slice(&emitters),
            bytemuck::cast_slice(&entry_of),
            bytemuck::cast_slice(&sky_cells),
        ];
        for bytes in uploads {
            buffers.push(gpu.upload(bytes, storage)?);
        }
        let no_spans = [[u32::MAX, 0u32]];
        // Per record two vec4s: irradiance and usability, then the side it holds on.
        let (spans, records): (&[[u32; 2]], Vec<[f32; 4]>) = match tracer.cache() {
            Some(c) if !c.spans().is_empty() && !c.records().is_empty() => (
                c.spans(),
                c.records()
                    .iter()
                    .zip(c.sides())
                    .flat_map(|(r, s)| [*r, *s])
                    .collect(),
            ),
            _ => (&no_spans[..], vec![[0.0f32; 4]; 2]),
        };
        let cache = vec![
            gpu.upload(bytemuck::cast_slice(spans), storage)?,
            gpu.upload(bytemuck::cast_slice(&records), storage)?,
        ];
        let kernel = Kernel::new(gpu, BAKE_PROBE_SPV, PROBE_BINDINGS)?;
        let project = match Kernel::new(gpu, BAKE_PROJECT_SPV, 4) {
            Ok(k) => k,
            Err(e) => {
                kernel.destroy(gpu);
                return Err(e);
            }
        };
        let path = tracer.path();
        let params = ProbeParams {
            ray_count: 0,
            first_ray: 0,
            bounces: path.bounces,
            rr_from: path.russian_roulette_from,
            seed32: crate::trace::integrator::seed32(tracer.seed()),
            light_count: lights.len() as u32,
            emitter_count: emitters.len() as u32,
            sky_kind,
            sky_width,
            sky_height,
            sky_offset,
            sky_table: tables.sky.is_some() as u32,
            sky_color: sky_color.to_array(),
            probe_lights: 0,
            probe_rays: 0,
            sky_at_probe: tracer.samples_sky_at_probe() as u32,
            cache: tracer.cache().is_some() as u32,
            pad: 0,
        };
        Ok(Self {
            gpu: gpu_arc.clone(),
            tracer,
            kernel,
            project,
            scene: buffers,
            cache,
            params,
            // Small first: a CPU device (lavapipe) may be a thousand times slower than a
            // GPU; the timestamps grow it from there.
            batch: std::cell::Cell::new(1024),
        })
    }

    /// Traces probe `ids[k]` at `positions[k]` with `rays` rays each; the same results
    /// as [`Tracer::trace_probe`](crate::trace::integrator::Tracer::trace_probe) up to float
    /// rounding (fused multiply-adds, transcendental functions).
    pub fn trace_probes<const N: usize>(
        &self,
        positions: &[Vec3],
        ids: &[u64],
        rays: u32,
    ) -> Result<(Vec<crate::trace::integrator::ProbeResult<N>>, GpuStats), BakeError> {
        let gpu = &*self.gpu;
        let rays = rays.max(1);
        if positions.len() != ids.len() {
            return Err(BakeError::settings(format!(
                "{} positions for {} probe ids",
                positions.len(),
                ids.len()
            )));
        }
        let mut primary = Vec::with_capacity(positions.len() * rays as usize);
        for (p, &id) in positions.iter().zip(ids) {
            for (i, d) in self.tracer.probe_directions(id, rays).enumerate() {
                primary.push(GpuPrimary {
                    origin: p.to_array(),
                    probe: id as u32,
                    dir: d.to_array(),
                    ray: i as u32,
                });
            }
        }
        let n = primary.len();
        let mut stats = GpuStats {
            gpu_time: Some(Duration::ZERO),
            project_time: Some(Duration::ZERO),
            ..Default::default()
        };
        if n == 0 {
            return Ok((Vec::new(), stats));
        }
        let timer = Timer::new(gpu)?;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let result = (|| -> Result<_, BakeError> {
            let prim_b = &gpu.upload(bytemuck::cast_slice(&primary), storage)?;
            let out_bytes = (n * size_of::<GpuRayResult>()) as u64;
            let out_b = &gpu.buffer(
                out_bytes,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                false,
            )?;
            let params_b = &gpu.buffer(
                size_of::<ProbeParams>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                true,
            )?;
            let mut bind: Vec<&Buffer> = vec![params_b];
            bind.extend(self.scene.iter());
            bind.push(prim_b);
            bind.push(out_b);
            bind.extend(self.cache.iter());
            self.kernel.bind(gpu, &bind);
            let mut first = 0;
            while first < n {
                let count = (n - first).min(self.batch.get());
                let p = ProbeParams {
                    ray_count: count as u32,
                    first_ray: first as u32,
                    probe_rays: rays,
                    probe_lights: self.tracer.probe_lights(rays),
                    ..self.params
                };
                gpu.write_host(params_b, bytemuck::bytes_of(&p))?;
                gpu.check_lost()?;
                // Dispatches aim at 50 ms; far past that the device is hung or lost.
                let took = self.kernel.dispatch(
                    gpu,
                    &timer,
                    (count as u32).div_ceil(64),
                    DISPATCH_TIMEOUT,
                )?;
                stats.dispatches += 1;
                stats.gpu_time = match (stats.gpu_time, took) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
                // Size the next dispatch to take about TARGET_DISPATCH.
                if let Some(t) = took.filter(|t| !t.is_zero()) {
                    let scale = TARGET_DISPATCH.as_secs_f64() / t.as_secs_f64();
                    let next = (count as f64 * scale.clamp(0.25, 4.0)) as usize;
                    self.batch.set(next.clamp(1024, 1 << 22));
                }
                first += count;
            }
            // Projection and reduction on the device: one workgroup per probe.
            let probes = positions.len();
            let proj_bytes = (probes * PROJECTED_PER_PROBE * 16) as u64;
            let proj_b = &gpu.buffer(
                proj_bytes,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                false,
            )?;
            let proj_read = &gpu.buffer(proj_bytes, vk::BufferUsageFlags::TRANSFER_DST, true)?;
            let proj_params = &gpu.buffer(
                size_of::<ProjectParams>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                true,
            )?;
            self.project
                .bind(gpu, &[proj_params, prim_b, out_b, proj_b]);
            // At most 65 535 workgroups per dispatch (the Vulkan minimum limit).
            for first_probe in (0..probes).step_by(65_535) {
                let count = (probes - first_probe).min(65_535);
                let pp = ProjectParams {
                    probe_count: probes as u32,
                    rays,
                    coeffs: N.min(25) as u32,
                    clamp: self.tracer.path().firefly_clamp.unwrap_or(0.0),
                    first_probe: first_probe as u32,
                    pad: [0; 3],
                };
                gpu.write_host(proj_params, bytemuck::bytes_of(&pp))?;
                let took = self
                    .project
                    .dispatch(gpu, &timer, count as u32, DISPATCH_TIMEOUT)?;
                stats.project_time = match (stats.project_time, took) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
            }
            let mut out = vec![[0.0f32; 4]; probes * PROJECTED_PER_PROBE];
            gpu.download(proj_b, proj_read, bytemuck::cast_slice_mut(&mut out))?;
            Ok(out)
        })();
        timer.destroy(gpu);
        let out = result?;
        let per = rays as usize;
        let mut total_rays = 0u64;
        let results = positions
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let rows = &out[k * PROJECTED_PER_PROBE..(k + 1) * PROJECTED_PER_PROBE];
                let sums: Vec<Vec3> = rows[..N.min(25)]
                    .iter()
                    .map(|c| Vec3::new(c[0], c[1], c[2]))
                    .collect();
                let [back, t, ray, traced] = rows[25];
                let [clamped, total, spread, _] = rows[26];
                total_rays += traced as u64;
                let nearest = (t >= 0.0).then(|| (t, primary[k * per + ray as usize].dir.into()));
                self.tracer.finish_probe::<N>(
                    *p,
                    ids[k],
                    rays,
                    &sums,
                    back as u32,
                    nearest,
                    traced as u64,
                    clamped as f64,
                    total as f64,
                    spread as f64,
                )
            })
            .collect();
        stats.rays = total_rays;
        Ok((results, stats))
    }
}

impl Drop for GpuProbeTracer<'_> {
    fn drop(&mut self) {
        // SAFETY: every submission was waited for.
        unsafe {
            let _ = self.gpu.device.device_wait_idle();
        }
        self.kernel.destroy(&self.gpu);
        self.project.destroy(&self.gpu);
        // Before the fields drop: `gpu` (the last `Arc` may destroy the device) comes
        // first among them.
        self.scene.clear();
        self.cache.clear();
    }
}
