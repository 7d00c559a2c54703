//! [`GpuTracer`]: the BVH traversal kernel on its own, closest hits for a batch of rays
//! (what the tests compare with the CPU's queries).

use std::time::Duration;

use ash::vk;
use bytemuck::{Pod, Zeroable};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::{Bvh, Hit};

use super::device::Gpu;
use super::dispatch::{DISPATCH_TIMEOUT, Kernel};
use super::memory::Buffer;
use super::timer::Timer;

/// SPIR-V of `shaders/bake_trace.wgsl` (compiled by naga in `build.rs`).
pub(crate) const BAKE_TRACE_SPV: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/bake_trace.spv"));

/// Rays per dispatch: small enough that a dispatch stays far below desktop watchdogs
/// (~2 s) even on slow devices.
pub(crate) const RAYS_PER_DISPATCH: usize = 1 << 16;

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuRay {
    pub(crate) origin: [f32; 3],
    pub(crate) t_max: f32,
    pub(crate) dir: [f32; 3],
    pub(crate) pad: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct GpuHit {
    pub(crate) t: f32,
    pub(crate) triangle: u32,
    pub(crate) b1: f32,
    pub(crate) b2: f32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct TraceParams {
    pub(crate) ray_count: u32,
    pub(crate) first_ray: u32,
    pub(crate) node_count: u32,
    pub(crate) triangle_count: u32,
}

/// Closest hits from the device, with what they cost there.
#[derive(Clone, Debug, PartialEq)]
pub struct GpuHits {
    /// One per ray, as [`Bvh::closest_hit`] answers it.
    pub hits: Vec<Option<Hit>>,
    /// Device time of the dispatches (timestamp queries), where the queue has them.
    pub gpu_time: Option<Duration>,
    /// Dispatches the rays were split into.
    pub dispatches: usize,
}

/// A BVH uploaded to the device, with the traversal kernel.
pub struct GpuTracer<'g> {
    pub(crate) gpu: &'g Gpu,
    pub(crate) kernel: Kernel,
    pub(crate) nodes: Buffer,
    pub(crate) triangles: Buffer,
    pub(crate) node_count: u32,
    pub(crate) triangle_count: u32,
}

impl core::fmt::Debug for GpuTracer<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("GpuTracer")
            .field("device", &self.gpu.info)
            .field("nodes", &self.node_count)
            .field("triangles", &self.triangle_count)
            .finish()
    }
}

impl<'g> GpuTracer<'g> {
    /// Uploads `bvh` (its arrays unchanged) and builds the kernel.
    pub fn new(gpu: &'g Gpu, bvh: &Bvh) -> Result<Self, BakeError> {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let nodes = gpu.upload(bytemuck::cast_slice(&bvh.nodes), storage)?;
        let triangles = gpu.upload(bytemuck::cast_slice(&bvh.triangles), storage)?;
        let kernel = Kernel::new(gpu, BAKE_TRACE_SPV, 5)?;
        Ok(Self {
            gpu,
            kernel,
            nodes,
            triangles,
            node_count: bvh.nodes.len() as u32,
            triangle_count: bvh.triangles.len() as u32,
        })
    }

    /// The closest hit of each ray `(origin, dir, t_max)`.
    pub fn closest_hits(&self, rays: &[(Vec3, Vec3, f32)]) -> Result<GpuHits, BakeError> {
        let gpu = self.gpu;
        let n = rays.len();
        if n == 0 {
            return Ok(GpuHits {
                hits: Vec::new(),
                gpu_time: Some(Duration::ZERO),
                dispatches: 0,
            });
        }
        let timer = Timer::new(gpu)?;
        let packed: Vec<GpuRay> = rays
            .iter()
            .map(|(o, d, t)| GpuRay {
                origin: o.to_array(),
                t_max: if t.is_finite() { *t } else { f32::MAX },
                dir: d.to_array(),
                pad: 0,
            })
            .collect();
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let ray_buf = gpu.upload(bytemuck::cast_slice(&packed), storage)?;
        let result = (|| {
            let rays_b = &ray_buf;
            let hit_bytes = (n * size_of::<GpuHit>()) as u64;
            let hits_b = &gpu.buffer(
                hit_bytes,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                false,
            )?;
            let readback = &gpu.buffer(hit_bytes, vk::BufferUsageFlags::TRANSFER_DST, true)?;
            let params = &gpu.buffer(
                size_of::<TraceParams>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                true,
            )?;
            self.kernel
                .bind(gpu, &[params, &self.nodes, &self.triangles, rays_b, hits_b]);
            let mut gpu_time = Some(Duration::ZERO);
            let mut dispatches = 0;
            for first in (0..n).step_by(RAYS_PER_DISPATCH) {
                let count = (n - first).min(RAYS_PER_DISPATCH);
                let p = TraceParams {
                    ray_count: count as u32,
                    first_ray: first as u32,
                    node_count: self.node_count,
                    triangle_count: self.triangle_count,
                };
                gpu.write_host(params, bytemuck::bytes_of(&p))?;
                let took = self.kernel.dispatch(
                    gpu,
                    &timer,
                    (count as u32).div_ceil(64),
                    DISPATCH_TIMEOUT,
                )?;
                dispatches += 1;
                gpu_time = match (gpu_time, took) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
            }
            let mut hits = vec![GpuHit::zeroed(); n];
            gpu.download(hits_b, readback, bytemuck::cast_slice_mut(&mut hits))?;
            let hits = hits
                .into_iter()
                .map(|h| {
                    (h.t >= 0.0).then_some(Hit {
                        t: h.t,
                        triangle: h.triangle,
                        b1: h.b1,
                        b2: h.b2,
                    })
                })
                .collect();
            Ok(GpuHits {
                hits,
                gpu_time,
                dispatches,
            })
        })();
        timer.destroy(gpu);
        result
    }
}

impl Drop for GpuTracer<'_> {
    fn drop(&mut self) {
        // SAFETY: every submission was waited for.
        unsafe {
            let _ = self.gpu.device.device_wait_idle();
        }
        self.kernel.destroy(self.gpu);
        // The buffers drop with the fields; the device (borrowed) outlives them.
    }
}
