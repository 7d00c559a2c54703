//! A uniform grid of probes over a box, written as an `irv-format` volume.
//!
//! Probes are traced in parallel in fixed chunks; each probe's result depends only on its
//! index and position (counter-based random numbers), and results are stored by index,
//! so the file is bit-identical for any thread count. Probes inside geometry are then
//! relocated out of it (virtual offset) and/or filled from valid neighbours (dilation),
//! as [`InvalidProbes`] says; their flags go into the file.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use irv_format::layout::validity;
use irv_format::{Coefficients, Encoding, Metadata, VolumeData, build_octree};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::bvh::Bvh;
use crate::integrator::{ProbeResult, Tracer, hash64};
use crate::probe::ProbeSettings;
use crate::scene::{Aabb, Scene};

/// Most probes one grid may hold (a 256³ grid); more is almost certainly a unit mistake.
pub const MAX_PROBES: u64 = 1 << 24;

/// Probes per work chunk: small enough to balance two threads, large enough that the
/// shared counter is not contended.
const CHUNK: usize = 8;

/// What to do with probes inside geometry (most of their rays hit back faces).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InvalidProbes {
    /// Mark them invalid; the runtime interpolates around them.
    Keep,
    /// Move each out through the nearest back face it saw (at most
    /// [`GridSettings::max_relocation`] × spacing) and bake it there (flag `RELOCATED`).
    Relocate,
    /// Fill each from the mean of its valid grid neighbours, repeatedly (flag `DILATED`).
    Dilate,
    /// Relocate; fill those that cannot be relocated by dilation.
    #[default]
    RelocateThenDilate,
}

/// Most SH bands a bake stores: L6 (irradiance needs L2; higher bands serve glossy
/// lookups, PRT and the sweep's band rows).
pub const MAX_BANDS: u8 = 7;

/// Most bands the Vulkan projection kernel accumulates (25 coefficients, L4).
pub const GPU_MAX_BANDS: u8 = 5;

/// How to lay out and bake a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct GridSettings {
    /// Distance between neighbouring probes (metres).
    pub spacing: f32,
    /// SH bands per probe, 1..=[`MAX_BANDS`] (the Vulkan backend projects up to
    /// [`GPU_MAX_BANDS`]; more bake on the CPU).
    pub bands: u8,
    /// Per-probe settings.
    pub probe: ProbeSettings,
    /// A probe whose rays hit back faces more often than this is inside geometry.
    pub max_back_face_fraction: f32,
    /// What to do with such probes.
    pub invalid: InvalidProbes,
    /// Furthest a probe may be relocated, in units of the spacing.
    pub max_relocation: f32,
    /// Dilation passes: a probe is filled only if a valid probe lies within this many
    /// grid steps.
    pub dilation_passes: u32,
    /// Bake per-coefficient SH gradients by central differences at ± this fraction of
    /// the spacing along each axis (six more probes each, traced with the probe's own
    /// rotation and random numbers so that Monte Carlo noise largely cancels in the
    /// difference), one-sided where a surface lies between the probe and one of them,
    /// for the runtime's Taylor and tricubic modes. `None`: no gradients.
    pub gradient_step: Option<f32>,
    /// How the file stores the coefficients: f32, or f16 / 8-bit at about half / a
    /// third of the sample bytes (`docs/BENCHMARKS.md`, the sweep, says what each costs).
    pub encoding: Encoding,
}

impl Default for GridSettings {
    fn default() -> Self {
        Self {
            spacing: 0.5,
            bands: 3,
            probe: ProbeSettings::default(),
            max_back_face_fraction: 0.25,
            invalid: InvalidProbes::default(),
            max_relocation: 0.5,
            dilation_passes: 2,
            gradient_step: None,
            encoding: Encoding::F32,
        }
    }
}

/// How a long bake runs: threads, progress, cancellation.
#[derive(Clone, Copy, Default)]
pub struct BakeControl<'a> {
    /// Worker threads; 0 = one per available core. The result does not depend on it.
    pub threads: usize,
    /// Called from the calling thread about ten times a second while probes are traced.
    pub progress: Option<&'a dyn Fn(Progress)>,
    /// Set (e.g. by a Ctrl-C handler) to stop early with [`BakeError::Cancelled`].
    pub cancel: Option<&'a AtomicBool>,
    /// Trace on the Vulkan device these options choose instead of the CPU. If the
    /// device is lost (or a dispatch times out), it is recreated and the batch retried
    /// once; if that fails too, the remaining probes are baked on the CPU with a warning.
    /// Finished batches are kept.
    pub gpu: Option<&'a crate::vulkan::VulkanOptions>,
}

impl core::fmt::Debug for BakeControl<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("BakeControl")
            .field("threads", &self.threads)
            .field("progress", &self.progress.is_some())
            .field("cancel", &self.cancel)
            .field("gpu", &self.gpu)
            .finish()
    }
}

/// Where a bake stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Which pass: "probes" or "relocation".
    pub stage: &'static str,
    /// Probes finished.
    pub done: usize,
    /// Probes in this pass.
    pub total: usize,
    /// Rays traced so far in this pass (shadow rays included).
    pub rays: u64,
    /// Time in this pass.
    pub elapsed: Duration,
}

/// What a grid bake did.
#[derive(Clone, Debug, PartialEq)]
pub struct GridBake {
    /// The volume, ready for `irv_format::to_bytes`.
    pub volume: VolumeData,
    /// Probes baked.
    pub probes: usize,
    /// Probes inside geometry that stayed invalid.
    pub invalid: usize,
    /// Probes moved out of geometry and baked there.
    pub relocated: usize,
    /// Probes filled from their neighbours.
    pub dilated: usize,
    /// Rays traced, shadow rays included.
    pub rays: u64,
    /// Share of the traced energy the firefly clamp removed (0 without a clamp).
    pub clamped_fraction: f64,
    /// Time tracing probes.
    pub trace_time: Duration,
    /// Time relocating and dilating.
    pub fix_time: Duration,
    /// Time tracing the gradients' extra probes.
    pub gradient_time: Duration,
    /// What traced the probes: "cpu" or "vulkan (DEVICE)".
    pub backend: String,
    /// Device time of the Vulkan path-tracing dispatches (timestamp queries), when the
    /// probes were traced there.
    pub gpu_time: Option<Duration>,
    /// Device time of the Vulkan projection and reduction dispatches.
    pub gpu_project_time: Option<Duration>,
    /// Host time opening the Vulkan device, building its pipelines and uploading the
    /// scene (BVH, materials, textures, light tables), when it traced.
    pub gpu_setup_time: Option<Duration>,
    /// Per band count `b` in `1..=bands`: the mean relative irradiance error of keeping
    /// only bands `< b` ([`crate::octree::band_truncation_errors`], floor 0.05).
    pub band_errors: Vec<f32>,
    /// Things the user should know (a device that failed and what took over).
    pub warnings: Vec<String>,
}

/// The checks every bake makes of its grid settings and box (the gradient step is a
/// fraction of the spacing, or of the finest cell at a sample in an octree).
pub(crate) fn check_settings(settings: &GridSettings, bounds: Aabb) -> Result<(), BakeError> {
    let bad = |what: String| Err(BakeError::Settings { what });
    if !(settings.spacing.is_finite() && settings.spacing > 0.0) {
        return bad(format!(
            "spacing {} must be a positive length",
            settings.spacing
        ));
    }
    if !(1..=MAX_BANDS).contains(&settings.bands) {
        return bad(format!("bands {} outside 1..={MAX_BANDS}", settings.bands));
    }
    if let Some(h) = settings.gradient_step
        && !(h.is_finite() && h > 0.0 && h <= 1.0)
    {
        return bad(format!(
            "gradient step {h} must be a fraction of the spacing in (0, 1]"
        ));
    }
    if settings.probe.rays == 0 {
        return bad("rays per probe must be at least 1".into());
    }
    if bounds.is_empty() || !bounds.min.is_finite() || !bounds.max.is_finite() {
        return bad("the bake box is empty or not finite".into());
    }
    Ok(())
}

/// Whether a gradient's probe at `p + dir·reach` sees the same space as `p`: nothing lies
/// between them. One behind a wall (a thin one, or the box's own) lies in other light,
/// and a central difference across it is a garbage gradient.
pub(crate) fn usable_side(bvh: &Bvh, p: Vec3, dir: Vec3, reach: f32) -> bool {
    !bvh.any_hit(p, dir, reach)
}

/// Appends one axis of a gradient from the probes at `+reach` and `−reach` (those that
/// [`usable_side`] kept) and the sample's own value `me`: central where both sides are
/// usable, one-sided where one is, zero where neither is.
pub(crate) fn difference(
    out: &mut Vec<f32>,
    plus: Option<&[f32]>,
    minus: Option<&[f32]>,
    me: &[f32],
    reach: f32,
) {
    match (plus, minus) {
        (Some(a), Some(b)) => out.extend(a.iter().zip(b).map(|(a, b)| (a - b) / (2.0 * reach))),
        (Some(a), None) => out.extend(a.iter().zip(me).map(|(a, m)| (a - m) / reach)),
        (None, Some(b)) => out.extend(me.iter().zip(b).map(|(m, b)| (m - b) / reach)),
        (None, None) => out.extend(me.iter().map(|_| 0.0)),
    }
}

/// A warning where the bake box lies so far from the origin that f32 positions lose
/// detail the grid resolves: secondary rays start `bvh::OFFSET_ULPS` (256) ULPs of the
/// coordinate off their surface (`bvh::offset_ray_origin`), 2 m at 100 km. Above 1/8 of the spacing, geometry
/// closer together than that offset is traced wrongly (light leaks between surfaces).
pub(crate) fn far_from_origin(bounds: Aabb, spacing: f32) -> Option<String> {
    let far = bounds.min.abs().max(bounds.max.abs()).max_element();
    let offset = f32::from_bits(far.to_bits() & 0x7f80_0000) * crate::bvh::OFFSET_SCALE;
    (offset > spacing / 8.0).then(|| {
        format!(
            "the bake box reaches {far:.0} m from the origin, where f32 ray offsets are {offset:.2} m \
             (more than 1/8 of the {spacing} m spacing): surfaces closer than that may leak light; \
             move the scene nearer the origin (and the volume with it at run time)"
        )
    })
}

/// Bakes probes at the corners of a grid of `spacing` covering `bounds` (the box grows to
/// a whole number of cells).
pub fn bake_grid(
    scene: &Scene,
    bvh: &Bvh,
    bounds: Aabb,
    settings: &GridSettings,
    control: BakeControl<'_>,
) -> Result<GridBake, BakeError> {
    let bad = |what: String| BakeError::Settings { what };
    check_settings(settings, bounds)?;
    let extent = bounds.max - bounds.min;
    let cells = (extent / settings.spacing).ceil().max(Vec3::ONE);
    // Saturating: a unit mistake can make each axis billions of cells.
    let probes = (cells + 1.0)
        .to_array()
        .iter()
        .fold(1u64, |n, &c| n.saturating_mul(c as u64));
    if probes > MAX_PROBES {
        return Err(bad(format!(
            "{probes} probes at spacing {} m over a {extent} m box (limit {MAX_PROBES}); raise the spacing",
            settings.spacing
        )));
    }
    let dims = cells.to_array().map(|c| c as u32);
    let max = bounds.min + cells * settings.spacing;
    let tree = build_octree(bounds.min.to_array(), max.to_array(), dims, 0, |_, _, _| {
        false
    })
    .map_err(|e| bad(format!("grid layout: {e}")))?;
    let positions: Vec<Vec3> = tree
        .positions
        .iter()
        .map(|p| Vec3::from_array(*p))
        .collect();
    let tracer = settings.probe.tracer(scene, bvh);
    tracer.check_inputs()?;
    let rays = settings.probe.rays;
    let mut warnings: Vec<String> = far_from_origin(bounds, settings.spacing)
        .into_iter()
        .collect();
    let mut run = Run::start(&tracer, bvh, control, settings.bands, rays, &mut warnings);

    let start = Instant::now();
    let ids: Vec<u64> = (0..positions.len() as u64).collect();
    let traced = run.trace(&positions, &ids, "probes")?;
    let trace_time = start.elapsed();

    let start = Instant::now();
    let nb = (settings.bands as usize).pow(2);
    let mut values: Vec<f32> = Vec::with_capacity(positions.len() * nb * 3);
    let mut flags = Vec::with_capacity(positions.len());
    let (mut total_rays, mut clamped, mut energy) = (0u64, 0.0f64, 0.0f64);
    for (s, t) in traced.iter().enumerate() {
        check_finite(&t.coeffs, s, positions[s])?;
        values.extend(&t.coeffs);
        total_rays += t.rays;
        clamped += t.clamped;
        energy += t.energy;
        flags.push(if t.back_face_fraction > settings.max_back_face_fraction {
            validity::INSIDE_GEOMETRY
        } else {
            validity::VALID
        });
    }

    // Relocation: bake each invalid probe again, moved through the nearest back face.
    let mut relocated = 0;
    if matches!(
        settings.invalid,
        InvalidProbes::Relocate | InvalidProbes::RelocateThenDilate
    ) {
        let limit = settings.max_relocation * settings.spacing;
        // A little past the face, so the moved probe does not sit on it.
        let push = 0.05 * settings.spacing;
        let moves: Vec<(usize, Vec3)> = flags
            .iter()
            .enumerate()
            .filter(|(_, f)| **f == validity::INSIDE_GEOMETRY)
            .filter_map(|(s, _)| {
                let (t, dir) = traced[s].nearest_back_face?;
                (t + push <= limit).then(|| (s, positions[s] + dir * (t + push)))
            })
            .collect();
        let moved_positions: Vec<Vec3> = moves.iter().map(|m| m.1).collect();
        let moved_ids: Vec<u64> = moves.iter().map(|m| m.0 as u64).collect();
        let again = run.trace(&moved_positions, &moved_ids, "relocation")?;
        for ((s, p), t) in moves.iter().zip(&again) {
            total_rays += t.rays;
            if t.back_face_fraction <= settings.max_back_face_fraction {
                check_finite(&t.coeffs, *s, *p)?;
                values[s * nb * 3..(s + 1) * nb * 3].copy_from_slice(&t.coeffs);
                flags[*s] = validity::VALID | validity::RELOCATED;
                relocated += 1;
            }
        }
    }

    // Dilation: fill from the mean of valid face neighbours, pass by pass.
    let mut dilated = 0;
    if matches!(
        settings.invalid,
        InvalidProbes::Dilate | InvalidProbes::RelocateThenDilate
    ) {
        let grid = |p: Vec3| -> [u32; 3] {
            ((p - bounds.min) / settings.spacing)
                .round()
                .to_array()
                .map(|c| c as u32)
        };
        let side = dims.map(|d| d + 1);
        let mut index = vec![u32::MAX; positions.len()];
        for (s, p) in positions.iter().enumerate() {
            let g = grid(*p);
            index[(g[0] + side[0] * (g[1] + side[1] * g[2])) as usize] = s as u32;
        }
        for _ in 0..settings.dilation_passes {
            let mut fills = Vec::new();
            for (s, f) in flags.iter().enumerate() {
                if *f & validity::VALID != 0 {
                    continue;
                }
                let g = grid(positions[s]);
                let mut sum = vec![0.0f64; nb * 3];
                let mut count = 0;
                for (axis, step) in [(0, -1i64), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)] {
                    let mut q = g.map(|c| c as i64);
                    q[axis] += step;
                    if q[axis] < 0 || q[axis] >= side[axis] as i64 {
                        continue;
                    }
                    let n = index[(q[0] + side[0] as i64 * (q[1] + side[1] as i64 * q[2])) as usize]
                        as usize;
                    if flags[n] & validity::VALID != 0 {
                        for (a, v) in sum.iter_mut().zip(&values[n * nb * 3..(n + 1) * nb * 3]) {
                            *a += *v as f64;
                        }
                        count += 1;
                    }
                }
                if count > 0 {
                    fills.push((
                        s,
                        sum.iter()
                            .map(|a| (a / count as f64) as f32)
                            .collect::<Vec<_>>(),
                    ));
                }
            }
            if fills.is_empty() {
                break;
            }
            // Applied after the pass, so the result does not depend on the visiting order.
            for (s, v) in fills {
                values[s * nb * 3..(s + 1) * nb * 3].copy_from_slice(&v);
                flags[s] = validity::VALID | validity::DILATED;
                dilated += 1;
            }
        }
    }
    let invalid = flags.iter().filter(|f| **f & validity::VALID == 0).count();
    let fix_time = start.elapsed();

    // Gradients at the probes that were traced where they stand (not relocated or
    // dilated: their values do not belong to their grid position's neighbourhood).
    let start = Instant::now();
    let gradients = match settings.gradient_step {
        None => None,
        Some(step) => {
            let h = step * settings.spacing;
            let chosen: Vec<u32> = (0..positions.len() as u32)
                .filter(|&s| flags[s as usize] == validity::VALID)
                .collect();
            let mut at = Vec::with_capacity(chosen.len() * 6);
            let mut at_ids = Vec::with_capacity(chosen.len() * 6);
            for &s in &chosen {
                for axis in 0..3 {
                    for sign in [1.0f32, -1.0] {
                        let mut d = Vec3::ZERO;
                        d[axis] = sign * h;
                        at.push(positions[s as usize] + d);
                        // The probe's own id: the same directions and random numbers.
                        at_ids.push(s as u64);
                    }
                }
            }
            let traced = run.trace(&at, &at_ids, "gradients")?;
            let mut grads = Vec::with_capacity(chosen.len() * nb * 9);
            for (k, &s) in chosen.iter().enumerate() {
                let p = positions[s as usize];
                let me = &values[s as usize * 3 * nb..(s as usize + 1) * 3 * nb];
                for axis in 0..3 {
                    let (plus, minus) = (&traced[6 * k + 2 * axis], &traced[6 * k + 2 * axis + 1]);
                    total_rays += plus.rays + minus.rays;
                    let mut d = Vec3::ZERO;
                    d[axis] = 1.0;
                    let plus = usable_side(bvh, p, d, h).then_some(&plus.coeffs[..]);
                    let minus = usable_side(bvh, p, -d, h).then_some(&minus.coeffs[..]);
                    difference(&mut grads, plus, minus, me, h);
                }
                check_finite(&grads[grads.len() - 9 * nb..], s as usize, p)?;
            }
            Some(irv_format::Gradients {
                samples: chosen,
                values: grads,
            })
        }
    };
    let gradient_time = start.elapsed();
    let report = run.finish();

    let band_errors = crate::octree::band_truncation_errors(
        &values,
        &flags,
        settings.bands,
        crate::octree::OctreeSettings::default().error_floor,
    );
    let coefficients =
        encode_coefficients(&values, settings.bands, settings.encoding, &mut warnings);
    let mut meta = BTreeMap::new();
    let path = &settings.probe.path;
    meta.insert("bounces".to_owned(), serde_json::json!(path.bounces));
    meta.insert("rays_per_probe".to_owned(), serde_json::json!(rays));
    meta.insert("seed".to_owned(), serde_json::json!(settings.probe.seed));
    meta.insert("spacing".to_owned(), serde_json::json!(settings.spacing));
    if let Some(c) = path.firefly_clamp {
        meta.insert("firefly_clamp".to_owned(), serde_json::json!(c));
    }
    if let Some(h) = settings.gradient_step {
        meta.insert("gradient_step".to_owned(), serde_json::json!(h));
    }
    Ok(GridBake {
        volume: VolumeData {
            bounds_min: bounds.min.to_array(),
            bounds_max: max.to_array(),
            root_dims: dims,
            min_level: 0,
            max_level: 0,
            bands: settings.bands,
            nodes: tree.nodes,
            links: tree.links,
            positions: tree.positions,
            coefficients,
            gradients,
            validity: flags,
            metadata: Metadata {
                generator: format!("irv-bake {}", env!("CARGO_PKG_VERSION")),
                scene_hash: format!("{:016x}", scene_hash(scene)),
                settings: meta,
                ..Default::default()
            },
            path: None,
        },
        probes: positions.len(),
        invalid,
        relocated,
        dilated,
        rays: total_rays,
        clamped_fraction: if energy > 0.0 { clamped / energy } else { 0.0 },
        trace_time,
        fix_time,
        gradient_time,
        backend: report.backend,
        gpu_time: report.gpu_time,
        gpu_project_time: report.gpu_project_time,
        gpu_setup_time: report.gpu_setup_time,
        band_errors,
        warnings,
    })
}

/// Probes per Vulkan call: enough rays to fill several dispatches, few enough that
/// progress and Ctrl-C stay responsive.
fn gpu_chunk(rays: u32) -> usize {
    ((1usize << 20) / rays.max(1) as usize).clamp(1, 4096)
}

pub(crate) fn open_device<'t>(
    options: &crate::vulkan::VulkanOptions,
    tracer: &'t Tracer<'t>,
    bvh: &Bvh,
) -> Result<crate::vulkan::GpuProbeTracer<'t>, BakeError> {
    let gpu = std::sync::Arc::new(crate::vulkan::Gpu::new(options)?);
    crate::vulkan::GpuProbeTracer::new(gpu, tracer, bvh)
}

/// What a [`Run`] reports when it is done.
pub(crate) struct RunReport {
    pub(crate) backend: String,
    pub(crate) gpu_time: Option<Duration>,
    pub(crate) gpu_project_time: Option<Duration>,
    pub(crate) gpu_setup_time: Option<Duration>,
}

impl<'a, 't> Run<'a, 't> {
    /// Opens the device `control.gpu` names, if any; a device that cannot start is a
    /// warning, and the CPU traces.
    pub(crate) fn start(
        tracer: &'t Tracer<'t>,
        bvh: &'a Bvh,
        control: BakeControl<'a>,
        bands: u8,
        rays: u32,
        warnings: &'a mut Vec<String>,
    ) -> Self {
        let setup = Instant::now();
        let device = match control.gpu {
            Some(_) if bands > GPU_MAX_BANDS => {
                warnings.push(format!(
                    "the Vulkan backend projects at most {GPU_MAX_BANDS} bands (L{}); baking {bands} on the CPU",
                    GPU_MAX_BANDS - 1
                ));
                None
            }
            Some(options) => match open_device(options, tracer, bvh) {
                Ok(t) => Some(t),
                Err(e) => {
                    warnings.push(format!(
                        "the Vulkan backend could not start ({e}); baking on the CPU"
                    ));
                    None
                }
            },
            None => None,
        };
        Run {
            tracer,
            bvh,
            device,
            control,
            bands,
            rays,
            warnings,
            gpu_time: Some(Duration::ZERO),
            gpu_project_time: Some(Duration::ZERO),
            gpu_setup_time: setup.elapsed(),
            device_name: None,
        }
    }

    pub(crate) fn finish(self) -> RunReport {
        let used = self.device_name.is_some();
        RunReport {
            backend: match &self.device_name {
                Some(name) if self.device.is_some() => format!("vulkan ({name})"),
                Some(name) => format!("vulkan ({name}), then cpu"),
                None => "cpu".to_owned(),
            },
            gpu_time: self.gpu_time.filter(|_| used),
            gpu_project_time: self.gpu_project_time.filter(|_| used),
            gpu_setup_time: Some(self.gpu_setup_time).filter(|_| used),
        }
    }
}

/// One stage's tracing, on the device when there is one, else on the CPU threads.
pub(crate) struct Run<'a, 't> {
    pub(crate) tracer: &'t Tracer<'t>,
    pub(crate) bvh: &'a Bvh,
    pub(crate) device: Option<crate::vulkan::GpuProbeTracer<'t>>,
    pub(crate) control: BakeControl<'a>,
    pub(crate) bands: u8,
    pub(crate) rays: u32,
    pub(crate) warnings: &'a mut Vec<String>,
    pub(crate) gpu_time: Option<Duration>,
    pub(crate) gpu_project_time: Option<Duration>,
    /// Host time opening devices, building their pipelines and uploading the scene.
    pub(crate) gpu_setup_time: Duration,
    /// The device that traced (some of) the probes.
    pub(crate) device_name: Option<String>,
}

impl Run<'_, '_> {
    pub(crate) fn trace(
        &mut self,
        positions: &[Vec3],
        ids: &[u64],
        stage: &'static str,
    ) -> Result<Vec<Traced>, BakeError> {
        let (tracer, bands, rays) = (self.tracer, self.bands, self.rays);
        let cpu = |positions: &[Vec3], first: usize, control| {
            parallel_probes(positions, control, stage, |k, p| {
                trace(tracer, bands, p, ids[first + k], rays)
            })
        };
        if self.device.is_none() {
            return cpu(positions, 0, self.control);
        }
        let n = positions.len();
        let mut out: Vec<Traced> = Vec::with_capacity(n);
        let mut traced_rays = 0u64;
        let start = Instant::now();
        let chunk = gpu_chunk(rays);
        while out.len() < n {
            if self
                .control
                .cancel
                .is_some_and(|c| c.load(Ordering::Relaxed))
            {
                return Err(BakeError::Cancelled);
            }
            let done = out.len();
            let range = done..(done + chunk).min(n);
            let (ps, is) = (&positions[range.clone()], &ids[range]);
            let Some(device) = &self.device else {
                break;
            };
            self.device_name = Some(device.gpu().info().name.clone());
            let mut result = gpu_trace(device, bands, ps, is, rays);
            if let Err(e) = &result {
                // A lost device stays lost: recreate it and retry the batch once.
                self.warnings.push(format!(
                    "{stage}: the Vulkan device failed ({e}) after {done} of {n} probes; recreated it and retried"
                ));
                self.device = None;
                if let Some(options) = self.control.gpu {
                    let setup = Instant::now();
                    let reopened = open_device(options, self.tracer, self.bvh);
                    self.gpu_setup_time += setup.elapsed();
                    result = reopened.and_then(|d| {
                        let r = gpu_trace(&d, bands, ps, is, rays);
                        self.device = Some(d);
                        r
                    });
                }
            }
            match result {
                Ok((batch, stats)) => {
                    traced_rays += stats.rays;
                    let add =
                        |a: Option<Duration>, b: Option<Duration>| a.zip(b).map(|(a, b)| a + b);
                    self.gpu_time = add(self.gpu_time, stats.gpu_time);
                    self.gpu_project_time = add(self.gpu_project_time, stats.project_time);
                    out.extend(batch);
                }
                Err(e) => {
                    self.device = None;
                    self.warnings.push(format!(
                        "{stage}: the Vulkan device failed again ({e}); the remaining {} probes were baked on the CPU",
                        n - done
                    ));
                    out.extend(cpu(&positions[done..], done, self.control)?);
                    break;
                }
            }
            if let Some(report) = self.control.progress {
                report(Progress {
                    stage,
                    done: out.len(),
                    total: n,
                    rays: traced_rays,
                    elapsed: start.elapsed(),
                });
            }
        }
        if out.len() < n {
            out.extend(cpu(&positions[out.len()..], out.len(), self.control)?);
        }
        Ok(out)
    }
}

fn gpu_trace(
    device: &crate::vulkan::GpuProbeTracer<'_>,
    bands: u8,
    positions: &[Vec3],
    ids: &[u64],
    rays: u32,
) -> Result<(Vec<Traced>, crate::vulkan::GpuStats), BakeError> {
    fn go<const N: usize>(
        device: &crate::vulkan::GpuProbeTracer<'_>,
        positions: &[Vec3],
        ids: &[u64],
        rays: u32,
    ) -> Result<(Vec<Traced>, crate::vulkan::GpuStats), BakeError> {
        let (results, stats) = device.trace_probes::<N>(positions, ids, rays)?;
        Ok((results.into_iter().map(flat).collect(), stats))
    }
    match bands {
        1 => go::<1>(device, positions, ids, rays),
        2 => go::<4>(device, positions, ids, rays),
        3 => go::<9>(device, positions, ids, rays),
        4 => go::<16>(device, positions, ids, rays),
        _ => go::<25>(device, positions, ids, rays),
    }
}

/// Encodes the baked coefficients, warning where f16 saturated some of them.
pub(crate) fn encode_coefficients(
    values: &[f32],
    bands: u8,
    encoding: Encoding,
    warnings: &mut Vec<String>,
) -> Coefficients {
    let (coefficients, report) = Coefficients::encode(values, bands as u32, encoding);
    if report.saturated > 0 {
        warnings.push(format!(
            "{} of {} coefficients exceed the {encoding:?} range (±65504) and were clamped; \
             use encoding = \"f32\" for this scene",
            report.saturated,
            values.len()
        ));
    }
    coefficients
}

/// Radiance SH at arbitrary points, no volume: `bands²` RGB coefficients per point
/// (flattened, coefficient-major), point `i` traced as probe `i`. What `irv reference`
/// prints: the ground truth interpolation is measured against.
pub fn trace_points(
    tracer: &Tracer<'_>,
    points: &[Vec3],
    bands: u8,
    rays: u32,
    control: BakeControl<'_>,
) -> Result<Vec<Vec<f32>>, BakeError> {
    if !(1..=MAX_BANDS).contains(&bands) {
        return Err(BakeError::Settings {
            what: format!("bands {bands} outside 1..={MAX_BANDS}"),
        });
    }
    tracer.check_inputs()?;
    if let Some((i, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        return Err(BakeError::NonFinite {
            item: format!("point {i} ({p})"),
        });
    }
    let traced = parallel_probes(points, control, "points", |s, p| {
        trace(tracer, bands, p, s as u64, rays.max(1))
    })?;
    traced
        .into_iter()
        .enumerate()
        .map(|(s, t)| check_finite(&t.coeffs, s, points[s]).map(|()| t.coeffs))
        .collect()
}

/// One traced probe, flattened.
#[derive(Clone, Debug, Default)]
pub(crate) struct Traced {
    pub(crate) coeffs: Vec<f32>,
    pub(crate) back_face_fraction: f32,
    pub(crate) nearest_back_face: Option<(f32, Vec3)>,
    pub(crate) rays: u64,
    pub(crate) clamped: f64,
    pub(crate) energy: f64,
}

fn flat<const N: usize>(r: ProbeResult<N>) -> Traced {
    Traced {
        coeffs: r.sh.coeffs.iter().flat_map(|c| c.to_array()).collect(),
        back_face_fraction: r.back_face_fraction,
        nearest_back_face: r.nearest_back_face,
        rays: r.rays_traced,
        clamped: r.clamped_energy,
        energy: r.total_energy,
    }
}

pub(crate) fn trace(tracer: &Tracer<'_>, bands: u8, p: Vec3, probe: u64, rays: u32) -> Traced {
    match bands {
        1 => flat(tracer.trace_probe::<1>(p, probe, rays)),
        2 => flat(tracer.trace_probe::<4>(p, probe, rays)),
        3 => flat(tracer.trace_probe::<9>(p, probe, rays)),
        4 => flat(tracer.trace_probe::<16>(p, probe, rays)),
        5 => flat(tracer.trace_probe::<25>(p, probe, rays)),
        6 => flat(tracer.trace_probe::<36>(p, probe, rays)),
        _ => flat(tracer.trace_probe::<49>(p, probe, rays)),
    }
}

pub(crate) fn check_finite(coeffs: &[f32], s: usize, p: Vec3) -> Result<(), BakeError> {
    if coeffs.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(BakeError::NonFinite {
            item: format!("probe {s} at {p}"),
        })
    }
}

/// Runs `f(index, position)` for every position on `control.threads` threads in fixed
/// chunks, reporting progress from the calling thread; results in index order.
fn parallel_probes(
    positions: &[Vec3],
    control: BakeControl<'_>,
    stage: &'static str,
    f: impl Fn(usize, Vec3) -> Traced + Sync,
) -> Result<Vec<Traced>, BakeError> {
    parallel_map(positions.len(), control, stage, |s| {
        let t = f(s, positions[s]);
        let rays = t.rays;
        (t, rays)
    })
}

/// Runs `f(index)` for every index below `n` on `control.threads` threads in fixed
/// chunks (`f` returns a result and the rays it traced), reporting progress from the
/// calling thread; results in index order, so independent of the thread count.
pub(crate) fn parallel_map<T: Send>(
    n: usize,
    control: BakeControl<'_>,
    stage: &'static str,
    f: impl Fn(usize) -> (T, u64) + Sync,
) -> Result<Vec<T>, BakeError> {
    let threads = match control.threads {
        0 => std::thread::available_parallelism().map_or(1, |t| t.get()),
        t => t,
    }
    .min(n.div_ceil(CHUNK))
    .max(1);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let rays = AtomicU64::new(0);
    let stop = AtomicBool::new(false);
    // Counted before each worker wakes the caller, so the caller never waits on a worker
    // that has already said it is done.
    let finished = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Vec<T>)>> = Mutex::new(Vec::new());
    let start = Instant::now();
    let cancelled = || control.cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    std::thread::scope(|scope| {
        let main = std::thread::current();
        let mut workers = Vec::with_capacity(threads);
        for _ in 0..threads {
            let main = main.clone();
            workers.push(scope.spawn(|| {
                let main = main;
                let mut mine = Vec::new();
                loop {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let c = next.fetch_add(1, Ordering::Relaxed);
                    let first = c * CHUNK;
                    if first >= n {
                        break;
                    }
                    let chunk: Vec<T> = (first..(first + CHUNK).min(n))
                        .map(|s| {
                            let (t, traced) = f(s);
                            rays.fetch_add(traced, Ordering::Relaxed);
                            t
                        })
                        .collect();
                    done.fetch_add(chunk.len(), Ordering::Relaxed);
                    mine.push((first, chunk));
                }
                results
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .extend(mine);
                finished.fetch_add(1, Ordering::Release);
                main.unpark();
            }));
        }
        loop {
            if cancelled() {
                stop.store(true, Ordering::Relaxed);
            }
            if let Some(report) = control.progress {
                report(Progress {
                    stage,
                    done: done.load(Ordering::Relaxed),
                    total: n,
                    rays: rays.load(Ordering::Relaxed),
                    elapsed: start.elapsed(),
                });
            }
            if finished.load(Ordering::Acquire) == workers.len() {
                break;
            }
            std::thread::park_timeout(Duration::from_millis(100));
        }
    });
    if stop.load(Ordering::Relaxed) {
        return Err(BakeError::Cancelled);
    }
    let mut chunks = results.into_inner().unwrap_or_else(|e| e.into_inner());
    chunks.sort_by_key(|c| c.0);
    let out: Vec<T> = chunks.into_iter().flat_map(|c| c.1).collect();
    debug_assert_eq!(out.len(), n);
    Ok(out)
}

/// A hash of what the bake depends on (geometry and emission), so a stale volume can be
/// told from a current one.
pub(crate) fn scene_hash(scene: &Scene) -> u64 {
    let mut h = 0u64;
    let mut mix = |x: u32| h = hash64(h ^ x as u64);
    for t in &scene.triangles {
        for p in t.p {
            p.to_array().iter().for_each(|v| mix(v.to_bits()));
        }
        mix(t.material);
    }
    for m in &scene.materials {
        m.emissive.to_array().iter().for_each(|v| mix(v.to_bits()));
        m.base_color
            .to_array()
            .iter()
            .for_each(|v| mix(v.to_bits()));
    }
    for l in &scene.lights {
        format!("{l:?}").bytes().for_each(|b| mix(b as u32));
    }
    h
}
