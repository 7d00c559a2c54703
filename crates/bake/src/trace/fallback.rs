//! The policy for a device that fails mid-bake: recreate it and retry the batch once;
//! if that fails too, finish on the CPU. Batches the device finished are kept.
//!
//! The device is driven in batches of its [`TraceBackend::max_batch`], so a failure
//! loses at most one, and progress and cancellation are checked between them.

use std::time::{Duration, Instant};

use crate::BakeError;
use crate::control::{BakeControl, Progress};
use crate::trace::cpu::CpuBackend;
use crate::trace::{BackendStats, Batch, TraceBackend, Traced};

/// Opens a fresh device backend (the first one, and each replacement).
type Open<'t> = dyn Fn() -> Result<Box<dyn TraceBackend + 't>, BakeError> + 't;

/// A device backend with a CPU backend behind it.
pub struct Fallback<'t> {
    device: Option<Box<dyn TraceBackend + 't>>,
    open: Box<Open<'t>>,
    cpu: CpuBackend<'t>,
    /// The name of the device that traced (some of) the probes.
    used: Option<String>,
    /// The costs of devices that were lost, and the time spent opening replacements.
    retired: BackendStats,
}

impl<'t> Fallback<'t> {
    /// Opens the device; where that fails, gives back the error and the CPU backend.
    #[allow(clippy::result_large_err)]
    pub fn start(
        open: impl Fn() -> Result<Box<dyn TraceBackend + 't>, BakeError> + 't,
        cpu: CpuBackend<'t>,
    ) -> Result<Self, (BakeError, CpuBackend<'t>)> {
        match open() {
            Ok(device) => Ok(Fallback {
                device: Some(device),
                open: Box::new(open),
                cpu,
                used: None,
                retired: BackendStats {
                    trace_time: Some(Duration::ZERO),
                    project_time: Some(Duration::ZERO),
                    setup_time: Duration::ZERO,
                },
            }),
            Err(e) => Err((e, cpu)),
        }
    }

    fn retire_device(&mut self) {
        if let Some(stats) = self.device.take().and_then(|d| d.stats()) {
            self.retired = self.retired + stats;
        }
    }
}

impl TraceBackend for Fallback<'_> {
    fn name(&self) -> String {
        match &self.used {
            Some(name) if self.device.is_some() => name.clone(),
            Some(name) => format!("{name}, then cpu"),
            None => self.cpu.name(),
        }
    }

    fn max_bands(&self) -> u8 {
        self.device
            .as_ref()
            .map_or(self.cpu.max_bands(), |d| d.max_bands())
    }

    fn max_batch(&self, rays: u32) -> usize {
        self.device
            .as_ref()
            .map_or(self.cpu.max_batch(rays), |d| d.max_batch(rays))
    }

    fn trace(
        &mut self,
        batch: Batch<'_>,
        control: BakeControl<'_>,
        warnings: &mut Vec<String>,
    ) -> Result<Vec<Traced>, BakeError> {
        let stage = batch.stage;
        if self.device.is_none() {
            return self.cpu.trace(batch, control, warnings);
        }
        let n = batch.len();
        let mut out: Vec<Traced> = Vec::with_capacity(n);
        let mut traced_rays = 0u64;
        let start = Instant::now();
        // The device's own progress stays quiet: this loop reports per batch.
        let quiet = BakeControl {
            progress: None,
            ..control
        };
        while out.len() < n {
            if control.cancelled() {
                return Err(BakeError::Cancelled);
            }
            let done = out.len();
            let Some(device) = &mut self.device else {
                break;
            };
            let part = batch.slice(done..(done + device.max_batch(batch.rays).max(1)).min(n));
            self.used = Some(device.name());
            let mut result = device.trace(part, quiet, warnings);
            if let Err(e) = &result {
                // A lost device stays lost: recreate it and retry the batch once.
                warnings.push(format!(
                    "{stage}: the Vulkan device failed ({e}) after {done} of {n} probes; recreated it and retried"
                ));
                self.retire_device();
                let setup = Instant::now();
                let reopened = (self.open)();
                if reopened.is_err() {
                    // A device that opens counts its own set-up time.
                    self.retired.setup_time += setup.elapsed();
                }
                result = reopened.and_then(|mut d| {
                    let r = d.trace(part, quiet, warnings);
                    self.device = Some(d);
                    r
                });
            }
            match result {
                Ok(traced) => {
                    traced_rays += traced.iter().map(|t| t.rays).sum::<u64>();
                    out.extend(traced);
                }
                Err(e) => {
                    self.retire_device();
                    warnings.push(format!(
                        "{stage}: the Vulkan device failed again ({e}); the remaining {} probes were baked on the CPU",
                        n - done
                    ));
                    out.extend(self.cpu.trace(batch.slice(done..n), control, warnings)?);
                    break;
                }
            }
            control.report(Progress {
                stage,
                done: out.len(),
                total: n,
                rays: traced_rays,
                elapsed: start.elapsed(),
            });
        }
        if out.len() < n {
            out.extend(
                self.cpu
                    .trace(batch.slice(out.len()..n), control, warnings)?,
            );
        }
        Ok(out)
    }

    fn stats(&self) -> Option<BackendStats> {
        self.used.as_ref()?;
        Some(match self.device.as_ref().and_then(|d| d.stats()) {
            Some(current) => self.retired + current,
            None => self.retired,
        })
    }
}
