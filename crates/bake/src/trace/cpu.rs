//! The integrator on the CPU threads: the reference every other backend is tested
//! against, and what finishes a bake when a device fails.

use crate::BakeError;
use crate::control::{BakeControl, parallel_map};
use crate::trace::integrator::Tracer;
use crate::trace::{Batch, MAX_BANDS, TraceBackend, Traced, check_batch};

/// Traces probes with [`Tracer::trace_probe`] on [`BakeControl::threads`] threads.
#[derive(Clone, Copy, Debug)]
pub struct CpuBackend<'t> {
    tracer: &'t Tracer<'t>,
}

impl<'t> CpuBackend<'t> {
    /// Traces for `tracer`, once its inputs are checked ([`Tracer::check_inputs`]).
    pub fn new(tracer: &'t Tracer<'t>) -> Result<Self, BakeError> {
        tracer.check_inputs()?;
        Ok(Self { tracer })
    }
}

impl TraceBackend for CpuBackend<'_> {
    fn name(&self) -> String {
        "cpu".to_owned()
    }

    fn max_bands(&self) -> u8 {
        MAX_BANDS
    }

    fn max_batch(&self, _rays: u32) -> usize {
        usize::MAX
    }

    fn trace(
        &mut self,
        batch: Batch<'_>,
        control: BakeControl<'_>,
        _warnings: &mut Vec<String>,
    ) -> Result<Vec<Traced>, BakeError> {
        check_batch(&batch)?;
        let tracer = self.tracer;
        parallel_map(batch.len(), control, batch.stage, |k| {
            let t = trace_one(
                tracer,
                batch.bands,
                batch.positions[k],
                batch.ids[k],
                batch.rays,
            );
            let rays = t.rays;
            (t, rays)
        })
    }
}

/// One probe at `p` with id `probe`, `bands` bands (1..=[`MAX_BANDS`]).
fn trace_one(
    tracer: &Tracer<'_>,
    bands: u8,
    p: irv_sh::glam::Vec3,
    probe: u64,
    rays: u32,
) -> Traced {
    match bands {
        1 => tracer.trace_probe::<1>(p, probe, rays).into(),
        2 => tracer.trace_probe::<4>(p, probe, rays).into(),
        3 => tracer.trace_probe::<9>(p, probe, rays).into(),
        4 => tracer.trace_probe::<16>(p, probe, rays).into(),
        5 => tracer.trace_probe::<25>(p, probe, rays).into(),
        6 => tracer.trace_probe::<36>(p, probe, rays).into(),
        _ => tracer.trace_probe::<49>(p, probe, rays).into(),
    }
}
