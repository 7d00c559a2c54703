//! A uniform grid of probes over a box, written as an `irv-format` volume.
//!
//! Probes are traced in parallel in fixed chunks; each probe's result depends only on its
//! index and position (counter-based random numbers), and results are stored by index,
//! so the file is bit-identical for any thread count. Probes inside geometry are then
//! relocated out of it (virtual offset) and/or filled from valid neighbours (dilation),
//! as [`InvalidProbes`](crate::fixup::InvalidProbes) says; their flags go into the file.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use irv_format::layout::validity;
use irv_format::{VolumeData, build_octree};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::BakeControl;
use crate::fixup::encode::{encode_coefficients, metadata};
use crate::fixup::gradients::{difference, usable_side};
use crate::fixup::validity::{ValiditySettings, dilate, flag, relocate, relocation_target};
use crate::fixup::{
    NoiseRetrace, NoiseStats, UnreachableRegion, band_truncation_errors, check_finite, noise_stats,
};
use crate::place::{InTile, TileFrame, check_settings, start_session, tile_or_own_tracer};
use crate::scene::{Aabb, Scene};
use crate::trace::cache::CacheStats;
use crate::trace::integrator::Tracer;
use crate::trace::probe::ProbeSettings;
use crate::trace::{Backend, BackendStats};

/// Most probes one grid may hold (a 256³ grid); more is almost certainly a unit mistake.
pub const MAX_PROBES: u64 = 1 << 24;

/// How to lay out and bake a grid. In a bake config `[grid]` holds the layout, the
/// bands, the gradients and the encoding; `probe` is `[probes]` (with `[sky]`),
/// `validity` is `[validity]`, and the caller chooses the backend
/// (`BakeConfig::grid_settings` puts them together).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridSettings {
    /// Distance between neighbouring probes (metres); an octree's finest spacing.
    pub spacing: f32,
    /// SH bands per probe, 1..=[`MAX_BANDS`](crate::trace::MAX_BANDS) (the Vulkan
    /// backend projects up to [`GPU_MAX_BANDS`](crate::trace::vulkan::GPU_MAX_BANDS);
    /// more bake on the CPU).
    pub bands: u8,
    /// Per-probe settings.
    #[serde(skip)]
    pub probe: ProbeSettings,
    /// Probes inside geometry.
    #[serde(skip)]
    pub validity: ValiditySettings,
    /// Bake per-coefficient SH gradients by central differences at ± this fraction of
    /// the spacing along each axis (six more probes each, traced with the probe's own
    /// rotation and random numbers so that Monte Carlo noise largely cancels in the
    /// difference), one-sided where a surface lies between the probe and one of them,
    /// for the runtime's Taylor and tricubic modes. `None`: no gradients.
    pub gradient_step: Option<f32>,
    /// How the file stores the coefficients: f32, or f16 / 8-bit at about half / a
    /// third of the sample bytes (`docs/BENCHMARKS.md`, the sweep, says what each costs).
    pub encoding: irv_format::Encoding,
    /// What traces the probes.
    #[serde(skip)]
    pub backend: Backend,
}

impl Default for GridSettings {
    fn default() -> Self {
        Self {
            spacing: 0.25,
            bands: 3,
            probe: ProbeSettings::default(),
            validity: ValiditySettings::default(),
            gradient_step: None,
            encoding: irv_format::Encoding::F32,
            backend: Backend::Cpu,
        }
    }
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
    /// Groups of samples nobody can reach, flagged `UNREACHABLE` (largest first).
    pub unreachable: Vec<UnreachableRegion>,
    /// Rays traced, shadow rays included.
    pub rays: u64,
    /// Share of the traced energy the firefly clamp removed (0 without a clamp).
    pub clamped_fraction: f64,
    /// Time tracing probes.
    pub trace_time: Duration,
    /// What the radiance cache probe rays read held and cost, when there was one.
    pub cache: Option<CacheStats>,
    /// Time solving it.
    pub cache_time: Duration,
    /// Time relocating and dilating.
    pub fix_time: Duration,
    /// Time tracing the gradients' extra probes.
    pub gradient_time: Duration,
    /// What traced the probes: "cpu", "vulkan (DEVICE)", "vulkan (DEVICE), then cpu".
    pub backend: String,
    /// What tracing cost on a device, when one traced.
    pub backend_stats: Option<BackendStats>,
    /// Per band count `b` in `1..=bands`: the mean relative irradiance error of keeping
    /// only bands `< b` ([`band_truncation_errors`], floor 0.05).
    pub band_errors: Vec<f32>,
    /// The probes' own Monte Carlo noise, in the same measure (floor 0.05).
    pub noise: NoiseStats,
    /// Things the user should know (a device that failed and what took over).
    pub warnings: Vec<String>,
    /// Where each relocated sample (by index into the volume's positions) was traced:
    /// the point whose light its value holds, which the visibility lattices test
    /// segments to (for tools that do the same).
    pub traced_at: HashMap<u32, Vec3>,
    /// The probes traced again for `[probes] noise_target`.
    pub noisy: NoiseRetrace,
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
    bake_grid_in(scene, bvh, bounds, None, settings, control)
}

/// Bakes one tile of a grid: the probes of `frame`'s cells, at the whole grid's positions
/// with the whole grid's probe ids ([`TileFrame`]), traced by `tracer` (made once for
/// every tile: its radiance cache is the whole scene's).
pub fn bake_grid_tile(
    scene: &Scene,
    bvh: &Bvh,
    frame: &TileFrame,
    settings: &GridSettings,
    tracer: &Tracer<'_>,
    control: BakeControl<'_>,
) -> Result<GridBake, BakeError> {
    bake_grid_in(
        scene,
        bvh,
        frame.bounds(1),
        Some(InTile { frame, tracer }),
        settings,
        control,
    )
}

fn bake_grid_in(
    scene: &Scene,
    bvh: &Bvh,
    bounds: Aabb,
    tile: Option<InTile<'_, '_>>,
    settings: &GridSettings,
    control: BakeControl<'_>,
) -> Result<GridBake, BakeError> {
    let frame = tile.map(|t| t.frame);
    let bad = |what: String| BakeError::settings(what);
    check_settings(settings, bounds)?;
    let extent = bounds.max - bounds.min;
    let cells = match frame {
        Some(f) => Vec3::from_array(f.dims.map(|d| d as f32)),
        None => (extent / settings.spacing).ceil().max(Vec3::ONE),
    };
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
    let max = match frame {
        Some(_) => bounds.max,
        None => bounds.min + cells * settings.spacing,
    };
    let mut tree = build_octree(bounds.min.to_array(), max.to_array(), dims, 0, |_, _, _| {
        false
    })
    .map_err(|e| bad(format!("grid layout: {e}")))?;
    // A probe's id: its index here, or in a tile its index in the whole grid.
    let mut ids: Vec<u64> = (0..tree.positions.len() as u64).collect();
    if let Some(f) = frame {
        let step = [0, 1, 2].map(|a| (max[a] as f64 - bounds.min[a] as f64) / dims[a] as f64);
        for (p, id) in tree.positions.iter_mut().zip(&mut ids) {
            let k =
                [0, 1, 2].map(|a| ((p[a] as f64 - bounds.min[a] as f64) / step[a]).round() as u32);
            *p = f.world(k).to_array();
            *id = f.probe_id(k);
        }
    }
    let positions: Vec<Vec3> = tree
        .positions
        .iter()
        .map(|p| Vec3::from_array(*p))
        .collect();
    let cache_start = Instant::now();
    let mut owned = None;
    let tracer = tile_or_own_tracer(tile, &mut owned, settings, scene, bvh, control)?;
    let cache_time = cache_start.elapsed();
    let mut run = start_session(settings, tracer, bvh, bounds, control)?;

    let start = Instant::now();
    let traced = run.trace(&positions, &ids, "probes")?;
    let trace_time = start.elapsed();

    let start = Instant::now();
    let nb = (settings.bands as usize).pow(2);
    let width = nb * 3;
    let mut values: Vec<f32> = Vec::with_capacity(positions.len() * width);
    let mut flags = Vec::with_capacity(positions.len());
    let mut noise: Vec<f32> = traced.iter().map(|t| t.noise).collect();
    let (mut total_rays, mut clamped, mut energy) = (0u64, 0.0f64, 0.0f64);
    for (s, t) in traced.iter().enumerate() {
        check_finite(&t.coeffs, s, positions[s])?;
        values.extend(&t.coeffs);
        total_rays += t.rays;
        clamped += t.clamped;
        energy += t.energy;
        flags.push(flag(t, settings.validity.max_back_face_fraction));
    }

    // Relocation: bake each invalid probe again, moved through the nearest back face,
    // with its own id (the same directions and random numbers).
    let mut relocated = 0;
    // Where each relocated probe was traced: the visibility lattices test segments to it.
    let mut traced_at: HashMap<u32, Vec3> = HashMap::new();
    if settings.validity.invalid.relocates() {
        let limit = settings.validity.max_relocation * settings.spacing;
        let push = 0.05 * settings.spacing;
        let moves: Vec<(usize, Vec3)> = flags
            .iter()
            .enumerate()
            .filter(|(_, f)| **f == validity::INSIDE_GEOMETRY)
            .filter_map(|(s, _)| {
                relocation_target(&traced[s], positions[s], limit, push).map(|p| (s, p))
            })
            .collect();
        let moved_ids: Vec<u64> = moves.iter().map(|m| ids[m.0]).collect();
        let (moved, rays) = relocate(
            &mut run,
            &moves,
            &moved_ids,
            settings.validity.max_back_face_fraction,
            &mut values,
            &mut flags,
            &mut noise,
            width,
        )?;
        relocated = moved;
        total_rays += rays;
        traced_at = moves
            .iter()
            .filter(|(s, _)| flags[*s] & validity::RELOCATED != 0)
            .map(|&(s, p)| (s as u32, p))
            .collect();
    }

    // The octree's error measure, whose floor the noise target and the summary share.
    let floor = crate::place::octree::OctreeSettings::default().error_floor;
    let noisy_start = Instant::now();
    let noisy = match settings.probe.noise_target {
        Some(target) => {
            let at = |s: usize| {
                let p = traced_at.get(&(s as u32)).copied();
                (p.unwrap_or(positions[s]), ids[s])
            };
            let noisy = crate::fixup::noise::trace_noisy_again(
                &mut run,
                &mut values,
                &flags,
                &mut noise,
                settings.bands,
                floor,
                target,
                settings.probe.noisy_probe_rays(),
                settings.validity.max_back_face_fraction,
                at,
            )?;
            total_rays += noisy.rays_traced;
            noisy
        }
        None => NoiseRetrace::default(),
    };
    let noisy_time = noisy_start.elapsed();
    let trace_time = trace_time + noisy_time;

    // Dilation: fill from the mean of valid face neighbours on the grid.
    let mut dilated = 0;
    if settings.validity.invalid.dilates() {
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
        let neighbours = |s: usize, out: &mut Vec<usize>| {
            let g = grid(positions[s]);
            for (axis, step) in [(0, -1i64), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)] {
                let mut q = g.map(|c| c as i64);
                q[axis] += step;
                if q[axis] < 0 || q[axis] >= side[axis] as i64 {
                    continue;
                }
                out.push(
                    index[(q[0] + side[0] as i64 * (q[1] + side[1] as i64 * q[2])) as usize]
                        as usize,
                );
            }
        };
        dilated = dilate(
            settings.validity.dilation_passes,
            &mut values,
            &mut flags,
            width,
            neighbours,
        );
    }
    let invalid = flags.iter().filter(|f| **f & validity::VALID == 0).count();
    let fix_time = start.elapsed() - noisy_time;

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
                        at_ids.push(ids[s as usize]);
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
    let mut warnings = report.warnings;

    let band_errors = band_truncation_errors(&values, &flags, settings.bands, floor);
    let noise = noise_stats(&values, &flags, &noise, settings.bands, floor);
    let coefficients =
        encode_coefficients(&values, settings.bands, settings.encoding, &mut warnings);
    let mut volume = VolumeData {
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
        metadata: metadata(
            scene,
            &settings.probe,
            settings.spacing,
            settings.gradient_step,
            [],
        ),
        path: None,
        visibility: None,
    };
    let unreachable =
        crate::fixup::surface_passes(&mut volume, bvh, &traced_at, &settings.validity, control)?;
    Ok(GridBake {
        traced_at,
        noisy,
        volume,
        probes: positions.len(),
        invalid,
        relocated,
        dilated,
        unreachable,
        rays: total_rays,
        clamped_fraction: if energy > 0.0 { clamped / energy } else { 0.0 },
        trace_time,
        cache: tracer.cache().map(|c| c.stats()),
        cache_time,
        fix_time,
        gradient_time,
        backend: report.backend,
        backend_stats: report.stats,
        band_errors,
        noise,
        warnings,
    })
}
