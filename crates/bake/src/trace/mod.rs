//! Tracing: how a probe at a point becomes radiance SH, on whatever machine traces it.
//!
//! [`TraceBackend`] is the one interface between *where samples go* (`place/`, `fixup/`)
//! and *how they are traced*. Every backend computes what [`integrator`] defines (the
//! path tracer: per-probe directions, counter-based random numbers, light and sky
//! tables, next-event estimation) and returns it flattened as [`Traced`]:
//!
//! - [`cpu`]: the integrator on the CPU threads ([`crate::control`]'s parallel loop).
//! - [`vulkan`]: the same integrator in Vulkan compute.
//! - [`fallback`]: wraps a device backend with the policy for a lost device: retry the
//!   batch once on a new device, then finish on the CPU.
//!
//! A new backend is a file here plus one arm in [`select`].
//!
//! Rule: a probe's result depends only on its position, its id, the band count and the
//! ray count, never on the batch it came in or the backend's batch size, so any
//! backend may split a batch as it likes.

pub mod cache;
pub mod cpu;
pub mod estimator;
pub mod fallback;
pub mod integrator;
pub mod lights;
pub mod probe;
pub mod vulkan;

use std::time::Duration;

use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::BakeControl;
use integrator::{ProbeResult, Tracer};

/// Most SH bands a bake stores: L6 (irradiance needs L2; higher bands serve glossy
/// lookups, PRT and the sweep's band rows).
pub const MAX_BANDS: u8 = 7;

/// Which backend traces the probes.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Backend {
    /// The CPU path tracer on [`BakeControl::threads`] threads.
    #[default]
    Cpu,
    /// Vulkan compute on the device these options choose. If the device is lost (or a
    /// dispatch times out), it is recreated and the batch retried once; if that fails
    /// too, the remaining probes are baked on the CPU with a warning. Finished batches
    /// are kept.
    Vulkan(vulkan::VulkanOptions),
}

/// Probes to trace: probe `ids[k]` at `positions[k]` (the id chooses its directions and
/// random numbers), each with `bands` SH bands from `rays` primary rays.
#[derive(Clone, Copy, Debug)]
pub struct Batch<'a> {
    /// Where the probes are.
    pub positions: &'a [Vec3],
    /// Their ids, one per position.
    pub ids: &'a [u64],
    /// SH bands, 1..=[`MAX_BANDS`].
    pub bands: u8,
    /// Primary rays per probe.
    pub rays: u32,
    /// What progress reports call this pass.
    pub stage: &'static str,
}

impl<'a> Batch<'a> {
    /// Probes in the batch.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there is nothing to trace.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The probes in `range`, otherwise the same batch.
    pub fn slice(&self, range: core::ops::Range<usize>) -> Batch<'a> {
        Batch {
            positions: &self.positions[range.clone()],
            ids: &self.ids[range],
            ..*self
        }
    }
}

/// One traced probe, flattened: `bands²` RGB coefficients, coefficient-major, and what
/// validity and the bake report need.
#[derive(Clone, Debug, Default)]
pub struct Traced {
    /// Radiance SH, `[c0.r, c0.g, c0.b, c1.r, ...]`.
    pub coeffs: Vec<f32>,
    /// Share of the primary rays that hit a back face.
    pub back_face_fraction: f32,
    /// Distance to and direction of the nearest back face a primary ray hit.
    pub nearest_back_face: Option<(f32, Vec3)>,
    /// Rays traced, shadow rays included.
    pub rays: u64,
    /// Energy the firefly clamp removed.
    pub clamped: f64,
    /// Energy before clamping.
    pub energy: f64,
    /// The estimate's standard error ([`ProbeResult::noise`]).
    pub noise: f32,
}

impl<const N: usize> From<ProbeResult<N>> for Traced {
    fn from(r: ProbeResult<N>) -> Self {
        Traced {
            coeffs: r.sh.coeffs.iter().flat_map(|c| c.to_array()).collect(),
            back_face_fraction: r.back_face_fraction,
            nearest_back_face: r.nearest_back_face,
            rays: r.rays_traced,
            clamped: r.clamped_energy,
            energy: r.total_energy,
            noise: r.noise,
        }
    }
}

/// What tracing cost on a device, for backends that run on one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BackendStats {
    /// Device time of the path-tracing dispatches (timestamp queries), where every
    /// dispatch had timestamps.
    pub trace_time: Option<Duration>,
    /// Device time of the projection and reduction dispatches, likewise.
    pub project_time: Option<Duration>,
    /// Host time opening devices, building their pipelines and uploading the scene.
    pub setup_time: Duration,
}

/// Both costs together (device times only where both have them).
impl core::ops::Add for BackendStats {
    type Output = BackendStats;

    fn add(self, other: BackendStats) -> BackendStats {
        let sum = |a: Option<Duration>, b: Option<Duration>| a.zip(b).map(|(a, b)| a + b);
        BackendStats {
            trace_time: sum(self.trace_time, other.trace_time),
            project_time: sum(self.project_time, other.project_time),
            setup_time: self.setup_time + other.setup_time,
        }
    }
}

/// A machine that traces probes.
pub trait TraceBackend {
    /// What traces, for reports: "cpu", "vulkan (DEVICE)", "vulkan (DEVICE), then cpu".
    fn name(&self) -> String;

    /// Most SH bands it projects.
    fn max_bands(&self) -> u8;

    /// Most probes of `rays` rays one [`trace`](Self::trace) call should get, so that
    /// progress and cancellation stay responsive and a failure loses little.
    fn max_batch(&self, rays: u32) -> usize;

    /// Traces every probe of the batch; results in the batch's order. Things the user
    /// should know (a device that failed and what took over) go to `warnings`.
    fn trace(
        &mut self,
        batch: Batch<'_>,
        control: BakeControl<'_>,
        warnings: &mut Vec<String>,
    ) -> Result<Vec<Traced>, BakeError>;

    /// What tracing cost on a device so far; `None` where no device traced.
    fn stats(&self) -> Option<BackendStats> {
        None
    }
}

/// The backend `choice` names, tracing for `tracer` over `bvh` with up to `bands`
/// bands. A device that cannot start, or that cannot project `bands` bands, is a
/// warning, and the CPU traces. Fails only on the tracer's inputs
/// ([`Tracer::check_inputs`]).
pub fn select<'t>(
    choice: &Backend,
    tracer: &'t Tracer<'t>,
    bvh: &'t Bvh,
    bands: u8,
    warnings: &mut Vec<String>,
) -> Result<Box<dyn TraceBackend + 't>, BakeError> {
    let cpu = cpu::CpuBackend::new(tracer)?;
    Ok(match choice {
        Backend::Cpu => Box::new(cpu),
        Backend::Vulkan(_) if bands > vulkan::GPU_MAX_BANDS => {
            warnings.push(format!(
                "the Vulkan backend projects at most {} bands (L{}); baking {bands} on the CPU",
                vulkan::GPU_MAX_BANDS,
                vulkan::GPU_MAX_BANDS - 1
            ));
            Box::new(cpu)
        }
        Backend::Vulkan(options) => {
            let options = options.clone();
            let open = move || {
                vulkan::VulkanBackend::open(&options, tracer, bvh)
                    .map(|d| Box::new(d) as Box<dyn TraceBackend + 't>)
            };
            match fallback::Fallback::start(open, cpu) {
                Ok(f) => Box::new(f),
                Err((e, cpu)) => {
                    warnings.push(format!(
                        "the Vulkan backend could not start ({e}); baking on the CPU"
                    ));
                    Box::new(cpu)
                }
            }
        }
    })
}

/// Checks a batch's band count against [`MAX_BANDS`] and its lengths against each
/// other.
pub(crate) fn check_batch(batch: &Batch<'_>) -> Result<(), BakeError> {
    if !(1..=MAX_BANDS).contains(&batch.bands) {
        return Err(BakeError::settings(format!(
            "bands {} outside 1..={MAX_BANDS}",
            batch.bands
        )));
    }
    if batch.positions.len() != batch.ids.len() {
        return Err(BakeError::settings(format!(
            "{} probe positions but {} ids",
            batch.positions.len(),
            batch.ids.len()
        )));
    }
    Ok(())
}

/// One bake's tracing: the selected backend and what all of its batches share (bands,
/// rays, run control), with the warnings collected so far.
pub struct Session<'a, 't> {
    backend: Box<dyn TraceBackend + 't>,
    control: BakeControl<'a>,
    bands: u8,
    rays: u32,
    warnings: Vec<String>,
}

/// What a [`Session`] reports when it is done.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionReport {
    /// What traced ([`TraceBackend::name`]).
    pub backend: String,
    /// What tracing cost on a device, when one traced.
    pub stats: Option<BackendStats>,
    /// The warnings given to [`Session::start`] and those tracing added.
    pub warnings: Vec<String>,
}

impl<'a, 't> Session<'a, 't> {
    /// Selects the backend `choice` names ([`select`], which says when it fails) for
    /// probes of `bands` bands and `rays` rays; `warnings` are the bake's so far.
    pub fn start(
        choice: &Backend,
        tracer: &'t Tracer<'t>,
        bvh: &'t Bvh,
        control: BakeControl<'a>,
        bands: u8,
        rays: u32,
        mut warnings: Vec<String>,
    ) -> Result<Self, BakeError> {
        let backend = select(choice, tracer, bvh, bands, &mut warnings)?;
        Ok(Self {
            backend,
            control,
            bands,
            rays,
            warnings,
        })
    }

    /// Traces probe `ids[k]` at `positions[k]`; `stage` names the pass in progress
    /// reports.
    pub fn trace(
        &mut self,
        positions: &[Vec3],
        ids: &[u64],
        stage: &'static str,
    ) -> Result<Vec<Traced>, BakeError> {
        let batch = Batch {
            positions,
            ids,
            bands: self.bands,
            rays: self.rays,
            stage,
        };
        self.backend.trace(batch, self.control, &mut self.warnings)
    }

    /// Rays per probe from here on; returns the count before.
    pub fn set_rays(&mut self, rays: u32) -> u32 {
        core::mem::replace(&mut self.rays, rays)
    }

    /// What traced, what it cost and what the user should know.
    pub fn finish(self) -> SessionReport {
        SessionReport {
            backend: self.backend.name(),
            stats: self.backend.stats(),
            warnings: self.warnings,
        }
    }
}
