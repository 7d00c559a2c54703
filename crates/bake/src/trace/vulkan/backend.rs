//! [`GpuProbeTracer`] as a [`TraceBackend`].

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::BakeControl;
use crate::trace::integrator::Tracer;
use crate::trace::{BackendStats, Batch, TraceBackend, Traced, check_batch};

use super::{GPU_MAX_BANDS, Gpu, GpuProbeTracer, VulkanOptions};

/// The probe integrator on a Vulkan device, with the costs it has run up.
#[derive(Debug)]
pub struct VulkanBackend<'t> {
    device: GpuProbeTracer<'t>,
    stats: BackendStats,
}

impl<'t> VulkanBackend<'t> {
    /// Opens the device `options` choose and uploads the scene `tracer` and `bvh` trace.
    pub fn open(
        options: &VulkanOptions,
        tracer: &'t Tracer<'t>,
        bvh: &Bvh,
    ) -> Result<Self, BakeError> {
        let setup = Instant::now();
        let gpu = Arc::new(Gpu::new(options)?);
        let device = GpuProbeTracer::new(gpu, tracer, bvh)?;
        Ok(Self {
            device,
            stats: BackendStats {
                trace_time: Some(Duration::ZERO),
                project_time: Some(Duration::ZERO),
                setup_time: setup.elapsed(),
            },
        })
    }
}

impl TraceBackend for VulkanBackend<'_> {
    fn name(&self) -> String {
        format!("vulkan ({})", self.device.gpu().info().name)
    }

    fn max_bands(&self) -> u8 {
        GPU_MAX_BANDS
    }

    /// Enough rays to fill several dispatches, few enough that progress and Ctrl-C stay
    /// responsive.
    fn max_batch(&self, rays: u32) -> usize {
        ((1usize << 20) / rays.max(1) as usize).clamp(1, 4096)
    }

    fn trace(
        &mut self,
        batch: Batch<'_>,
        _control: BakeControl<'_>,
        _warnings: &mut Vec<String>,
    ) -> Result<Vec<Traced>, BakeError> {
        check_batch(&batch)?;
        if batch.bands > GPU_MAX_BANDS {
            return Err(BakeError::settings(format!(
                "the Vulkan backend projects at most {GPU_MAX_BANDS} bands, not {}",
                batch.bands
            )));
        }
        fn go<const N: usize>(
            device: &GpuProbeTracer<'_>,
            batch: &Batch<'_>,
        ) -> Result<(Vec<Traced>, super::GpuStats), BakeError> {
            let (results, stats) =
                device.trace_probes::<N>(batch.positions, batch.ids, batch.rays)?;
            Ok((results.into_iter().map(Traced::from).collect(), stats))
        }
        let (traced, stats) = match batch.bands {
            1 => go::<1>(&self.device, &batch)?,
            2 => go::<4>(&self.device, &batch)?,
            3 => go::<9>(&self.device, &batch)?,
            4 => go::<16>(&self.device, &batch)?,
            _ => go::<25>(&self.device, &batch)?,
        };
        self.stats = self.stats
            + BackendStats {
                trace_time: stats.gpu_time,
                project_time: stats.project_time,
                setup_time: Duration::ZERO,
            };
        Ok(traced)
    }

    fn stats(&self) -> Option<BackendStats> {
        Some(self.stats)
    }
}
