//! The adaptive octree bake: samples only where irradiance changes.
//!
//! The bake box is covered by root cells of `spacing · 2^max_level` (stretched to fit the
//! box exactly, so the finest spacing is at most `spacing`). Samples sit on one integer
//! lattice of the finest cells; every position is traced once and shared by the cells
//! that have it as a corner. Level by level:
//!
//! 1. A cell is a *candidate* for refinement when it is shallower than `min_level`,
//!    contains geometry (exact triangle–box test through the BVH), has a corner whose
//!    harmonic mean scene depth `N / Σ 1/dᵢ` is below `depth_ratio` × its size, or when
//!    the irradiance changes across one of its edges by more than `gradient_threshold`.
//!    Cells whose corners are all inside geometry and which hold no geometry are solid:
//!    never refined.
//! 2. The error test: the 19 points its children would add are traced and compared with
//!    the parent's trilinear interpolation. The cell is refined when it is a candidate or
//!    when that error exceeds `tolerance` (with `volume_weight`, a tolerance scaled down
//!    for coarser cells by the volume they cover; [`OctreeSettings::volume_weight`]; at
//!    most `surface_tolerance` in cells near geometry).
//! 3. After the deepest level, culling works bottom-up: a refined cell whose children are
//!    all leaves and whose own error test passed loses its children again. Heuristics
//!    thus say where to look deeper; the error says what to keep.
//!
//! The error of a prediction is the RMS over the sphere of the irradiance difference
//! (each band weighted by the clamped-cosine factor, Parseval), divided by the sample's
//! mean irradiance plus `error_floor` × the volume's mean: a relative error that does
//! not demand precision in near-black corners. With `noise_margin` > 0 only what exceeds
//! that many standard errors of the difference counts (the samples' own noise,
//! [`Traced::noise`](crate::trace::Traced), the point's and its prediction's, taken as
//! independent), so noise is not refined.
//!
//! The error tests trace every position with the same directions and random numbers
//! (common random numbers), so Monte Carlo noise is smooth across the volume and a test
//! measures lighting, not noise. Noise alike in neighbouring samples is also noise that
//! interpolation cannot average away, so the samples the tree keeps are traced again,
//! each with random numbers of its own (from its lattice point, as a grid's probes are),
//! at the probes' rays (the tests trace at `test_rays` where that is fewer); the
//! gradients' differences keep the shared ones.
//!
//! The phases live in their own files: `lattice.rs` (cells, the store of traced
//! positions, tracing new ones), `refine.rs` (the level loop), `cull.rs` (culling and the
//! final tree) and `gradients.rs`; this file validates the settings and assembles the
//! volume.

mod cull;
mod gradients;
mod lattice;
mod refine;

use std::collections::{BTreeSet, HashMap};
use std::time::{Duration, Instant};

use irv_format::layout::{NO_CHILD, validity};
use irv_format::{Gradients, VolumeData};
use irv_sh::glam::Vec3;
use serde_json::json;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::BakeControl;
use crate::fixup::bands::Measure;
use crate::fixup::encode::{encode_coefficients, metadata};
use crate::fixup::validity::dilate;
use crate::fixup::{NoiseRetrace, band_truncation_errors, noise_stats};
use crate::place::grid::{GridBake, GridSettings};
use crate::place::{InTile, TileFrame, check_settings, start_session, tile_or_own_tracer};
use crate::scene::{Aabb, Scene};
use crate::trace::integrator::Tracer;
use lattice::{Ctx, Store};

/// Deepest level an octree may have below its root cells.
pub const MAX_LEVELS: u8 = 8;

/// Most samples one octree bake may trace.
pub const MAX_SAMPLES: usize = 1 << 22;

/// How to refine, cull and store an adaptive bake. Spacing, bands, probes, validity and
/// gradients come from [`GridSettings`]; its `spacing` is the finest spacing. It is the
/// bake config's `[octree]` section as it stands, [`Default`] included (`max_level = 0`
/// there bakes a uniform grid instead).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OctreeSettings {
    /// Levels below the root cells (≥ 1; the root cells are `spacing · 2^max_level`).
    pub max_level: u8,
    /// Every cell is refined at least to this level.
    pub min_level: u8,
    /// The relative irradiance error an interpolated point may have (error test and
    /// culling).
    pub tolerance: f32,
    /// Fraction of the volume's mean irradiance added to every error's denominator.
    pub error_floor: f32,
    /// Standard errors of the samples' own noise discounted from every error (error
    /// test, edge heuristic); 0 compares the samples as they are.
    pub noise_margin: f32,
    /// Weigh a cell's error by the share of the volume it covers: a cell of 2ᵏ times the
    /// deepest tested size passes only below `tolerance · 2^{-3k/2}`, so every cell's
    /// error² × volume has one bound and the tolerance buys the volume's RMS error, not
    /// each cell's largest (a coarse cell's error reaches 8ᵏ times the query points).
    pub volume_weight: bool,
    /// Look deeper in cells that contain geometry.
    pub geometry: bool,
    /// Look deeper where a corner's harmonic mean scene depth is below this multiple of
    /// the cell size; 0 disables it.
    pub depth_ratio: f32,
    /// Rays per sample for the harmonic mean depth.
    pub depth_rays: u32,
    /// Rays per position in the error tests (at most the probes'); the samples the tree
    /// keeps are traced again at the probes' rays, so the positions the cull drops cost
    /// a fraction of a probe. `None`: the probes' rays, every position traced once. Fewer
    /// rays make the tests noisier, which refines more where the tolerance is tight
    /// (they compare samples of one ray count, with common random numbers).
    pub test_rays: Option<u32>,
    /// Look deeper where irradiance changes by more than this (relative error units)
    /// along a cell edge; 0 disables it.
    pub gradient_threshold: f32,
    /// Remove children that the parent predicts within `tolerance`.
    pub cull: bool,
    /// The most a cell near geometry (holding some, or beside a cell that does: where
    /// objects stand) may have where that is below its `tolerance`: what an object
    /// there reads is that cell's error, whatever share of the volume it covers, and a
    /// shadow edge or a corner needs finer samples than the air around it. `None`: the
    /// same tolerance everywhere.
    pub surface_tolerance: Option<f32>,
    /// Store a sample's gradient only where it moves the interpolated value by more than
    /// this fraction of `tolerance` (relative error units) somewhere in its cells.
    pub gradient_gain: f32,
    /// Bake `bands` but keep the fewest bands whose truncation error (same units) is at
    /// most this; `None` keeps them all.
    pub band_target: Option<f32>,
}

impl Default for OctreeSettings {
    fn default() -> Self {
        Self {
            // With the grid's 0.25 m: 1 m root cells, so open space costs a sample a
            // cubic metre while every cell holding geometry reaches 0.25 m, which the
            // dark side of a wall needs (docs/BENCHMARKS.md, the near-surface bench).
            max_level: 2,
            min_level: 0,
            tolerance: 0.1,
            error_floor: 0.05,
            // Off: samples share their directions and random numbers, so neighbours'
            // noise largely cancels in the error test, and discounting each sample's
            // own (larger) noise leaves real error unrefined (docs/BENCHMARKS.md).
            noise_margin: 0.0,
            volume_weight: true,
            geometry: true,
            // Off: it makes the bake trace several times more positions for the same tree
            // (the error test already finds what it would; docs/BENCHMARKS.md).
            depth_ratio: 0.0,
            depth_rays: 64,
            test_rays: None,
            // Off: on every bundled scene the bake is byte for byte the same without it
            // (the cull removes what it forces), and sooner (docs/BENCHMARKS.md).
            gradient_threshold: 0.0,
            cull: true,
            surface_tolerance: None,
            gradient_gain: 0.25,
            band_target: None,
        }
    }
}

impl OctreeSettings {
    /// The rays per position of the error tests for probes of `rays` rays.
    pub fn test_rays_for(&self, rays: u32) -> u32 {
        self.test_rays.unwrap_or(rays).clamp(1, rays.max(1))
    }

    /// The largest error a cell of `level` may have without being refined (or with its
    /// children culled): `tolerance` at the deepest tested level; with `volume_weight`,
    /// `tolerance · (s₁/s)^{3/2}` for a cell of size `s` against that level's `s₁`; and
    /// at most `surface_tolerance` in a cell `near_surface`.
    pub(crate) fn threshold(&self, level: u8, near_surface: bool) -> f32 {
        let t = self.volume_threshold(level);
        match self.surface_tolerance {
            Some(s) if near_surface => t.min(s),
            _ => t,
        }
    }

    fn volume_threshold(&self, level: u8) -> f32 {
        if !self.volume_weight {
            return self.tolerance;
        }
        let coarser = self.max_level.saturating_sub(1).saturating_sub(level);
        self.tolerance * (-1.5 * coarser as f32).exp2()
    }
}

/// What an octree bake did, beyond what [`GridBake`] says.
#[derive(Clone, Debug, PartialEq)]
pub struct OctreeBake {
    /// The volume and the counts, times and backend every bake reports (`probes` is the
    /// samples in the file; `trace_time` covers subdivision and the error tests).
    pub bake: GridBake,
    /// Samples in the file by the level that introduced their position.
    pub samples_per_level: Vec<usize>,
    /// Leaf cells by level.
    pub leaves_per_level: Vec<usize>,
    /// Positions traced, the error tests' points that were culled included.
    pub traced_samples: usize,
    /// Leaves whose error was tested (all but those at the deepest level).
    pub tested_leaves: usize,
    /// Mean of the tested leaves' largest errors (beyond the samples' noise,
    /// [`OctreeSettings::noise_margin`]).
    pub error_mean: f32,
    /// Largest error of a tested leaf.
    pub error_max: f32,
    /// Samples that carry gradients.
    pub gradient_samples: usize,
    /// Gradients computed but not stored (they changed nothing that mattered).
    pub gradients_dropped: usize,
    /// Gradient evaluations shared with samples already traced.
    pub gradient_shared: usize,
    /// Per band count `b` in `1..=baked bands`: the mean relative irradiance error of
    /// keeping only bands `< b` (the last entry is 0).
    pub band_errors: Vec<f32>,
    /// Bands traced (the file keeps `volume.bands`).
    pub baked_bands: u8,
    /// Time in the subdivision heuristics (geometry tests, depth rays).
    pub heuristic_time: Duration,
    /// Time building, culling and linking the tree.
    pub tree_time: Duration,
}

/// Stage names for progress reports, by level.
const STAGES: [&str; MAX_LEVELS as usize + 1] = [
    "octree level 0",
    "octree level 1",
    "octree level 2",
    "octree level 3",
    "octree level 4",
    "octree level 5",
    "octree level 6",
    "octree level 7",
    "octree level 8",
];

/// Bakes an adaptive octree over `bounds`; see the module docs.
pub fn bake_octree(
    scene: &Scene,
    bvh: &Bvh,
    bounds: Aabb,
    settings: &GridSettings,
    octree: &OctreeSettings,
    control: BakeControl<'_>,
) -> Result<OctreeBake, BakeError> {
    bake_octree_in(scene, bvh, bounds, None, settings, octree, control)
}

/// Bakes one tile of an octree: `frame`'s root cells, refined on their own, with the
/// whole lattice's positions ([`TileFrame`]), traced by `tracer` (made once for every
/// tile).
pub fn bake_octree_tile(
    scene: &Scene,
    bvh: &Bvh,
    frame: &TileFrame,
    settings: &GridSettings,
    octree: &OctreeSettings,
    tracer: &Tracer<'_>,
    control: BakeControl<'_>,
) -> Result<OctreeBake, BakeError> {
    let bounds = frame.bounds(1 << octree.max_level);
    bake_octree_in(
        scene,
        bvh,
        bounds,
        Some(InTile { frame, tracer }),
        settings,
        octree,
        control,
    )
}

fn bake_octree_in(
    scene: &Scene,
    bvh: &Bvh,
    bounds: Aabb,
    tile: Option<InTile<'_, '_>>,
    settings: &GridSettings,
    octree: &OctreeSettings,
    control: BakeControl<'_>,
) -> Result<OctreeBake, BakeError> {
    let frame = tile.map(|t| t.frame);
    let bad = |what: String| BakeError::settings(what);
    check_settings(settings, bounds)?;
    if !(1..=MAX_LEVELS).contains(&octree.max_level) || octree.min_level > octree.max_level {
        return Err(bad(format!(
            "octree levels: need 1 <= max_level <= {MAX_LEVELS} and min_level <= max_level (got {} and {})",
            octree.max_level, octree.min_level
        )));
    }
    for (name, v) in [
        ("tolerance", octree.tolerance),
        ("error_floor", octree.error_floor),
        ("noise_margin", octree.noise_margin),
        ("depth_ratio", octree.depth_ratio),
        ("gradient_threshold", octree.gradient_threshold),
        ("gradient_gain", octree.gradient_gain),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(format!("octree {name} {v} must be finite and >= 0")));
        }
    }
    if octree.tolerance <= 0.0 {
        return Err(bad("octree tolerance must be positive".into()));
    }
    if let Some(t) = octree.surface_tolerance
        && !(t.is_finite() && t > 0.0)
    {
        return Err(bad(format!(
            "octree surface_tolerance {t} must be finite and positive"
        )));
    }
    if octree.test_rays == Some(0) {
        return Err(bad("octree test_rays must be at least 1".into()));
    }
    if let Some(t) = octree.band_target
        && !(t.is_finite() && t >= 0.0)
    {
        return Err(bad(format!("band target {t} must be finite and >= 0")));
    }
    let levels = octree.max_level;
    let fine = 1u32 << levels;
    let extent = bounds.max - bounds.min;
    let root_size = settings.spacing * fine as f32;
    let dims = match frame {
        Some(f) => f.dims,
        None => (extent / root_size)
            .ceil()
            .max(Vec3::ONE)
            .to_array()
            .map(|c| c as u32),
    };

    let root_samples = dims
        .iter()
        .fold(1u64, |n, &d| n.saturating_mul(d as u64 + 1));
    if dims.iter().any(|&d| d as u64 * fine as u64 >= 1 << 20) || root_samples > MAX_SAMPLES as u64
    {
        return Err(bad(format!(
            "{dims:?} root cells of {levels} levels over a {extent} m box: raise the spacing"
        )));
    }
    let bmax = bounds.max.to_array();
    // The lattice's frame: this box's, or the whole bake's for a tile.
    let (bmin, step, offset) = match frame {
        Some(f) => (f.origin, f.step, f.offset),
        None => {
            let bmin = bounds.min.to_array().map(|v| v as f64);
            let step: [f64; 3] =
                [0, 1, 2].map(|a| (bmax[a] as f64 - bmin[a]) / (dims[a] as f64 * fine as f64));
            (bmin, step, [0; 3])
        }
    };
    let extent = dims.map(|d| d * fine);
    // A tile's faces with a neighbour: the whole lattice goes on beyond them.
    let shared = match frame {
        Some(f) => [0, 1, 2].map(|a| [f.offset[a] > 0, f.offset[a] + extent[a] + 1 < f.points[a]]),
        None => [[false; 2]; 3],
    };
    let mut ctx = Ctx {
        bmin,
        step,
        offset,
        extent,
        shared,
        settings,
        measure: Measure::new(settings.bands),
    };
    let nb = ctx.measure.nb;

    let cache_start = Instant::now();
    let mut owned = None;
    let tracer = tile_or_own_tracer(tile, &mut owned, settings, scene, bvh, control)?;
    let cache_time = cache_start.elapsed();
    let mut run = start_session(settings, tracer, bvh, bounds, control)?;
    let trace_start = Instant::now();
    let test_rays = octree.test_rays_for(settings.probe.rays);
    let mut store = Store::new(nb, test_rays == settings.probe.rays);
    let probe_rays = run.set_rays(test_rays);
    let refined = refine::refine(&mut run, &mut store, &mut ctx, bvh, octree, dims);
    run.set_rays(probe_rays);
    let (mut cells, heuristic_time) = refined?;
    let traced_samples = store.keys.len();

    // 3. Culling and the final tree.
    let tree_start = Instant::now();
    let local_step =
        [0, 1, 2].map(|a| (bmax[a] as f64 - bounds.min[a] as f64) / (dims[a] as f64 * fine as f64));
    let keep = |c: &lattice::Cell| ctx.on_shared_face(c.min, fine >> c.level);
    let mut tree =
        cull::cull_and_build(&mut cells, &store, octree, bounds, dims, local_step, keep)?;
    if frame.is_some() {
        // The tile's own layout placed them in its box; the samples stand where the
        // whole lattice puts them.
        for (p, k) in tree.positions.iter_mut().zip(&tree.keys) {
            *p = ctx.world(*k).to_array();
        }
    }
    let retrace_start = Instant::now();
    if settings.gradient_step.is_some() {
        // The gradients' differences take the kept samples' values at the probes'
        // rays with the error tests' random numbers.
        store.retrace(&mut run, &tree.sample_of, &ctx)?;
    }
    let retrace_time = retrace_start.elapsed();
    let trace_time = trace_start.elapsed() - heuristic_time - (retrace_start - tree_start);
    let nodes = tree.nodes;
    let keys = tree.keys;
    let sample_of = tree.sample_of;
    let kept_cells = tree.kept_cells;
    let mut values: Vec<f32> = Vec::with_capacity(keys.len() * nb * 3);
    let mut flags: Vec<u8> = Vec::with_capacity(keys.len());
    let mut noise: Vec<f32> = Vec::with_capacity(keys.len());
    for &s in &sample_of {
        values.extend(&store.coeffs[s * nb * 3..(s + 1) * nb * 3]);
        flags.push(store.flags[s]);
        noise.push(store.noise[s]);
    }
    // The error tests share one set of random numbers, so that their comparisons
    // cancel its noise; neighbouring samples' noise is then alike, and interpolation
    // cannot average it away. Each kept sample is traced again with its own (as a
    // grid's probes are); the gradients' differences keep the shared ones.
    let kept_start = Instant::now();
    let shared_values = values.clone();
    let own_rays = store.trace_kept_own(
        &mut run,
        &ctx,
        &keys,
        &sample_of,
        &mut values,
        &mut flags,
        &mut noise,
    )?;
    let noisy = match settings.probe.noise_target {
        Some(target) => {
            let at = |i: usize| (store.traced_at(sample_of[i], &ctx), ctx.probe_id(keys[i]));
            crate::fixup::noise::trace_noisy_again(
                &mut run,
                &mut values,
                &flags,
                &mut noise,
                settings.bands,
                octree.error_floor,
                target,
                settings.probe.noisy_probe_rays(),
                settings.validity.max_back_face_fraction,
                at,
            )?
        }
        None => NoiseRetrace::default(),
    };
    let kept_time = kept_start.elapsed();
    let trace_time = trace_time + kept_time;
    let relocated_kept = flags
        .iter()
        .filter(|f| **f & validity::RELOCATED != 0)
        .count();

    // Dilation along the leaves' edges, pass by pass.
    let fix_start = Instant::now();
    let mut dilated = 0;
    if settings.validity.invalid.dilates() {
        let mut edges: BTreeSet<(u32, u32)> = BTreeSet::new();
        for n in nodes.iter().filter(|n| n.first_child == NO_CHILD) {
            for k in 0..8 {
                for a in 0..3 {
                    let j = k | (1 << a);
                    if j != k {
                        edges.insert((n.corners[k], n.corners[j]));
                        edges.insert((n.corners[j], n.corners[k]));
                    }
                }
            }
        }
        // Each sample's neighbours along leaf edges, in ascending order.
        let mut around: Vec<Vec<u32>> = vec![Vec::new(); keys.len()];
        for &(s, n) in &edges {
            around[s as usize].push(n);
        }
        dilated = dilate(
            settings.validity.dilation_passes,
            &mut values,
            &mut flags,
            nb * 3,
            |s, out| out.extend(around[s].iter().map(|&n| n as usize)),
        );
    }
    let invalid = flags.iter().filter(|f| **f & validity::VALID == 0).count();
    let fix_time = fix_start.elapsed();

    // Gradients at samples traced where they stand, at ± h × the finest leaf size
    // touching them; evaluations on lattice points already traced are shared.
    let gradient_start = Instant::now();
    let grads = gradients::octree_gradients(
        &mut run,
        &store,
        &ctx,
        bvh,
        octree,
        &nodes,
        &keys,
        &flags,
        &shared_values,
    )?;
    let gradients = grads.gradients;
    let (gradient_samples, gradients_dropped, gradient_shared) =
        (grads.samples, grads.dropped, grads.shared);
    let gradient_time = gradient_start.elapsed();
    let report = run.finish();
    let mut warnings = report.warnings;

    // Bands: what truncating each sample to fewer bands costs, and the choice.
    let baked_bands = settings.bands;
    let band_errors = band_truncation_errors(&values, &flags, baked_bands, octree.error_floor);
    let noise = noise_stats(&values, &flags, &noise, baked_bands, octree.error_floor);
    let bands = match octree.band_target {
        Some(target) => (1..=baked_bands)
            .find(|&b| band_errors[b as usize - 1] <= target)
            .unwrap_or(baked_bands),
        None => baked_bands,
    };
    let (values, gradients) = if bands < baked_bands {
        let keep = (bands as usize).pow(2) * 3;
        let values: Vec<f32> = values
            .chunks(nb * 3)
            .flat_map(|c| c[..keep].to_vec())
            .collect();
        let gradients = gradients.map(|g| Gradients {
            samples: g.samples,
            values: g
                .values
                .chunks(nb * 3)
                .flat_map(|c| c[..keep].to_vec())
                .collect(),
        });
        (values, gradients)
    } else {
        (values, gradients)
    };

    // Summary numbers.
    let mut samples_per_level = vec![0usize; levels as usize + 1];
    for k in &keys {
        let tz = k
            .iter()
            .map(|&v| if v == 0 { 32 } else { v.trailing_zeros() })
            .min()
            .unwrap_or(32)
            .min(levels as u32);
        samples_per_level[(levels as u32 - tz) as usize] += 1;
    }
    let mut leaves_per_level = vec![0usize; levels as usize + 1];
    for n in nodes.iter().filter(|n| n.first_child == NO_CHILD) {
        leaves_per_level[n.level as usize] += 1;
    }
    let tested: Vec<f32> = kept_cells
        .iter()
        .map(|&c| cells[c])
        .filter(|c| c.first_child == NO_CHILD && c.error.is_finite())
        .map(|c| c.error)
        .collect();
    let error_mean = if tested.is_empty() {
        0.0
    } else {
        tested.iter().sum::<f32>() / tested.len() as f32
    };
    let error_max = tested.iter().copied().fold(0.0, f32::max);
    let min_level = nodes
        .iter()
        .filter(|n| n.first_child == NO_CHILD)
        .map(|n| n.level)
        .min()
        .unwrap_or(0);

    let coefficients = encode_coefficients(&values, bands, settings.encoding, &mut warnings);
    let meta = metadata(
        scene,
        &settings.probe,
        settings.spacing,
        settings.gradient_step,
        [
            ("layout", json!("octree")),
            ("tolerance", json!(octree.tolerance)),
            ("volume_weight", json!(octree.volume_weight)),
            ("test_rays", json!(test_rays)),
            ("error_floor", json!(octree.error_floor)),
            ("estimated_error_mean", json!(error_mean)),
            ("estimated_error_max", json!(error_max)),
            ("noise_margin", json!(octree.noise_margin)),
            ("noise_mean", json!(noise.mean)),
            ("noise_max", json!(noise.max)),
        ]
        .into_iter()
        .chain(
            octree
                .surface_tolerance
                .map(|t| ("surface_tolerance", json!(t))),
        ),
    );
    let probes = keys.len();

    let mut volume = VolumeData {
        bounds_min: bounds.min.to_array(),
        bounds_max: bmax,
        root_dims: dims,
        min_level,
        max_level: levels,
        bands,
        nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients,
        gradients,
        validity: flags,
        metadata: meta,
        path: None,
        visibility: None,
    };
    let traced_at: HashMap<u32, Vec3> = sample_of
        .iter()
        .enumerate()
        .filter_map(|(i, &s)| store.relocated_to.get(&(s as u32)).map(|&p| (i as u32, p)))
        .collect();
    let unreachable =
        crate::fixup::surface_passes(&mut volume, bvh, &traced_at, &settings.validity, control)?;
    Ok(OctreeBake {
        bake: GridBake {
            volume,
            probes,
            invalid,
            relocated: relocated_kept,
            dilated,
            unreachable,
            rays: store.rays + own_rays + grads.rays + noisy.rays_traced,
            clamped_fraction: if store.energy > 0.0 {
                store.clamped / store.energy
            } else {
                0.0
            },
            trace_time,
            cache: tracer.cache().map(|c| c.stats()),
            cache_time,
            fix_time,
            gradient_time,
            backend: report.backend,
            backend_stats: report.stats,
            band_errors: band_errors.clone(),
            noise,
            warnings,
            traced_at,
            noisy,
        },
        samples_per_level,
        leaves_per_level,
        traced_samples,
        tested_leaves: tested.len(),
        error_mean,
        error_max,
        gradient_samples,
        gradients_dropped,
        gradient_shared,
        band_errors,
        baked_bands,
        heuristic_time,
        tree_time: tree_start.elapsed() - fix_time - gradient_time - retrace_time - kept_time,
    })
}
