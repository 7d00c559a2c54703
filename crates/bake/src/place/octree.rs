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
//!    when that error exceeds `tolerance`.
//! 3. After the deepest level, culling works bottom-up: a refined cell whose children are
//!    all leaves and whose own error test passed loses its children again. Heuristics
//!    thus say where to look deeper; the error says what to keep.
//!
//! The error of a prediction is the RMS over the sphere of the irradiance difference
//! (each band weighted by the clamped-cosine factor, Parseval), divided by the sample's
//! mean irradiance plus `error_floor` × the volume's mean: a relative error that does
//! not demand precision in near-black corners.
//!
//! All samples use the same directions and random numbers (common random numbers), so
//! Monte Carlo noise is smooth across the volume and the error test measures lighting,
//! not noise.

use std::collections::{BTreeSet, HashMap};
use std::time::{Duration, Instant};

use irv_format::layout::{NO_CHILD, validity};
use irv_format::{Gradients, Metadata, VolumeData, build_octree};
use irv_sh::glam::Vec3;
use serde_json::json;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::BakeControl;
use crate::fixup::bands::Measure;
use crate::fixup::encode::{encode_coefficients, scene_hash};
use crate::fixup::gradients::{difference, usable_side};
use crate::fixup::validity::{dilate, flag, relocate, relocation_target};
use crate::fixup::{band_truncation_errors, check_finite};
use crate::place::grid::{GridBake, GridSettings};
use crate::place::{check_settings, far_from_origin};
use crate::scene::{Aabb, Scene};
use crate::trace::Session;

/// Deepest level an octree may have below its root cells.
pub const MAX_LEVELS: u8 = 8;

/// Most samples one octree bake may trace.
pub const MAX_SAMPLES: usize = 1 << 22;

/// How to refine, cull and store an adaptive bake. Spacing, bands, probes, validity and
/// gradients come from [`GridSettings`]; its `spacing` is the finest spacing.
#[derive(Clone, Debug, PartialEq)]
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
    /// Look deeper in cells that contain geometry.
    pub geometry: bool,
    /// Look deeper where a corner's harmonic mean scene depth is below this multiple of
    /// the cell size; 0 disables it.
    pub depth_ratio: f32,
    /// Rays per sample for the harmonic mean depth.
    pub depth_rays: u32,
    /// Look deeper where irradiance changes by more than this (relative error units)
    /// along a cell edge; 0 disables it.
    pub gradient_threshold: f32,
    /// Remove children that the parent predicts within `tolerance`.
    pub cull: bool,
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
            max_level: 3,
            min_level: 0,
            tolerance: 0.1,
            error_floor: 0.05,
            geometry: true,
            // Off: on the bundled scenes it made the bake trace 2-6x more positions for
            // the same tree (the error test already finds what it would).
            depth_ratio: 0.0,
            depth_rays: 64,
            gradient_threshold: 0.5,
            cull: true,
            gradient_gain: 0.25,
            band_target: None,
        }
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
    /// Mean of the tested leaves' largest errors.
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

/// One cell of the subdivision.
#[derive(Clone, Copy, Debug)]
struct Cell {
    level: u8,
    /// Lattice coordinates of the minimum corner.
    min: [u32; 3],
    first_child: u32,
    /// Largest error of the children's points predicted from this cell; NaN: untested.
    error: f32,
    geometry: bool,
}

/// Every traced position and what it saw.
struct Store {
    index: HashMap<[u32; 3], u32>,
    keys: Vec<[u32; 3]>,
    coeffs: Vec<f32>,
    flags: Vec<u8>,
    depth: Vec<f32>,
    /// Coefficients per sample.
    nb: usize,
}

impl Store {
    /// Whether `p` was traced and is valid.
    fn valid(&self, p: [u32; 3]) -> bool {
        self.index
            .get(&p)
            .is_some_and(|&s| self.flags[s as usize] & validity::VALID != 0)
    }

    /// The coefficients traced at `p` (which must have been traced).
    fn coeffs_at(&self, p: [u32; 3]) -> &[f32] {
        let s = self.index[&p] as usize;
        &self.coeffs[s * self.nb * 3..(s + 1) * self.nb * 3]
    }
}

struct Ctx<'s> {
    bmin: [f64; 3],
    step: [f64; 3],
    settings: &'s GridSettings,
    measure: Measure,
}

impl Ctx<'_> {
    /// A lattice point's world position, computed exactly as `build_octree` does.
    fn world(&self, p: [u32; 3]) -> Vec3 {
        Vec3::from_array([0, 1, 2].map(|a| (self.bmin[a] + p[a] as f64 * self.step[a]) as f32))
    }

    /// Length of `units` lattice steps (the shortest axis).
    fn length(&self, units: u32) -> f32 {
        (units as f64 * self.step[0].min(self.step[1]).min(self.step[2])) as f32
    }
}

fn corner(min: [u32; 3], size: u32, k: usize) -> [u32; 3] {
    [0, 1, 2].map(|a| min[a] + ((k >> a) & 1) as u32 * size)
}

/// The spherical Fibonacci directions the depth heuristic casts.
fn depth_directions(n: u32) -> Vec<Vec3> {
    let golden = (1.0 + 5f32.sqrt()) / 2.0;
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f32 + 1.0) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = 2.0 * core::f32::consts::PI * (i as f32 / golden).fract();
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// Harmonic mean distance to the scene: `N / Σ 1/dᵢ` (misses add nothing).
fn harmonic_depth(bvh: &Bvh, p: Vec3, dirs: &[Vec3]) -> f32 {
    let sum: f32 = dirs
        .iter()
        .filter_map(|&d| bvh.closest_hit(p, d, f32::INFINITY))
        .map(|h| 1.0 / h.t.max(1e-6))
        .sum();
    if sum > 0.0 {
        dirs.len() as f32 / sum
    } else {
        f32::INFINITY
    }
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
    if let Some(t) = octree.band_target
        && !(t.is_finite() && t >= 0.0)
    {
        return Err(bad(format!("band target {t} must be finite and >= 0")));
    }
    let levels = octree.max_level;
    let fine = 1u32 << levels;
    let extent = bounds.max - bounds.min;
    let root_size = settings.spacing * fine as f32;
    let dims = (extent / root_size)
        .ceil()
        .max(Vec3::ONE)
        .to_array()
        .map(|c| c as u32);

    let root_samples = dims
        .iter()
        .fold(1u64, |n, &d| n.saturating_mul(d as u64 + 1));
    if dims.iter().any(|&d| d as u64 * fine as u64 >= 1 << 20) || root_samples > MAX_SAMPLES as u64
    {
        return Err(bad(format!(
            "{dims:?} root cells of {levels} levels over a {extent} m box: raise the spacing"
        )));
    }
    let bmin = bounds.min.to_array().map(|v| v as f64);
    let bmax = bounds.max.to_array();
    let step: [f64; 3] =
        [0, 1, 2].map(|a| (bmax[a] as f64 - bmin[a]) / (dims[a] as f64 * fine as f64));
    let mut ctx = Ctx {
        bmin,
        step,
        settings,
        measure: Measure::new(settings.bands),
    };
    let nb = ctx.measure.nb;

    let tracer = settings.probe.tracer(scene, bvh);
    tracer.check_inputs()?;
    let warnings: Vec<String> = far_from_origin(bounds, settings.spacing)
        .into_iter()
        .collect();
    let mut run = Session::start(
        &settings.backend,
        &tracer,
        bvh,
        control,
        settings.bands,
        settings.probe.rays,
        warnings,
    )?;
    let mut store = Store {
        index: HashMap::new(),
        keys: Vec::new(),
        coeffs: Vec::new(),
        flags: Vec::new(),
        depth: Vec::new(),
        nb,
    };
    let (mut total_rays, mut clamped, mut energy) = (0u64, 0.0f64, 0.0f64);
    let mut heuristic_time = Duration::ZERO;
    let dirs = depth_directions(octree.depth_rays.max(1));
    let trace_start = Instant::now();

    // Traces the positions not yet in the store (cells of `size` lattice units bring
    // them), relocating those inside geometry as the grid bake does.
    let mut ensure = |run: &mut Session<'_, '_>,
                      store: &mut Store,
                      points: &mut dyn Iterator<Item = [u32; 3]>,
                      size: u32,
                      stage: &'static str,
                      ctx: &Ctx<'_>|
     -> Result<(), BakeError> {
        let mut fresh: Vec<[u32; 3]> = Vec::new();
        let mut seen = BTreeSet::new();
        for p in points {
            if !store.index.contains_key(&p) && seen.insert(p) {
                fresh.push(p);
            }
        }
        if fresh.is_empty() {
            return Ok(());
        }
        if store.keys.len() + fresh.len() > MAX_SAMPLES {
            return Err(BakeError::settings(format!(
                "the octree needs more than {MAX_SAMPLES} samples; raise the tolerance or the spacing, or lower max_level"
            )));
        }
        let positions: Vec<Vec3> = fresh.iter().map(|&p| ctx.world(p)).collect();
        // Common random numbers: every sample is traced as probe 0.
        let ids = vec![0u64; fresh.len()];
        let traced = run.trace(&positions, &ids, stage)?;
        let mut moves: Vec<(usize, Vec3)> = Vec::new();
        let limit = ctx.settings.max_relocation * ctx.length(size);
        let push = 0.05 * ctx.length(size);
        let relocates = ctx.settings.invalid.relocates();
        let first = store.keys.len();
        for (k, (p, t)) in fresh.iter().zip(&traced).enumerate() {
            check_finite(&t.coeffs, first + k, positions[k])?;
            total_rays += t.rays;
            clamped += t.clamped;
            energy += t.energy;
            let flag = flag(t, ctx.settings.max_back_face_fraction);
            store.index.insert(*p, (first + k) as u32);
            store.keys.push(*p);
            store.coeffs.extend(&t.coeffs);
            store.flags.push(flag);
            store.depth.push(f32::NAN);
            if flag == validity::INSIDE_GEOMETRY
                && relocates
                && let Some(to) = relocation_target(t, positions[k], limit, push)
            {
                moves.push((first + k, to));
            }
        }
        if !moves.is_empty() {
            let (_, rays) = relocate(
                run,
                &moves,
                &vec![0u64; moves.len()],
                ctx.settings.max_back_face_fraction,
                &mut store.coeffs,
                &mut store.flags,
                nb * 3,
            )?;
            total_rays += rays;
        }
        Ok(())
    };

    let mut cells: Vec<Cell> = Vec::new();
    for r in 0..(dims[0] * dims[1] * dims[2]) {
        let min = [
            r % dims[0] * fine,
            r / dims[0] % dims[1] * fine,
            r / (dims[0] * dims[1]) * fine,
        ];
        cells.push(Cell {
            level: 0,
            min,
            first_child: NO_CHILD,
            error: f32::NAN,
            geometry: false,
        });
    }
    {
        let roots = cells.clone();
        let mut points = roots
            .iter()
            .flat_map(|c| (0..8).map(move |k| corner(c.min, fine, k)));
        ensure(&mut run, &mut store, &mut points, fine, STAGES[0], &ctx)?;
    }
    // The error floor: a fraction of the mean irradiance of the valid root samples.
    let (sum, count) = (0..store.keys.len())
        .filter(|&s| store.flags[s] & validity::VALID != 0)
        .fold((0.0f64, 0usize), |(a, n), s| {
            (
                a + ctx
                    .measure
                    .mean_irradiance(&store.coeffs[s * nb * 3..])
                    .max(0.0) as f64,
                n + 1,
            )
        });
    ctx.measure.floor = octree.error_floor
        * if count > 0 {
            (sum / count as f64) as f32
        } else {
            0.0
        };

    let mut frontier: Vec<usize> = (0..cells.len()).collect();
    for level in 0..levels {
        let size = fine >> level;
        let half = size / 2;
        // 1. Candidates by the heuristics.
        let t = Instant::now();
        let mut tests: Vec<(usize, bool)> = Vec::new();
        for &c in &frontier {
            let cell = cells[c];
            let lo = ctx.world(cell.min);
            let hi = ctx.world(cell.min.map(|v| v + size));
            let geometry = bvh.overlaps_box(lo, hi);
            cells[c].geometry = geometry;
            let corners: Vec<[u32; 3]> = (0..8).map(|k| corner(cell.min, size, k)).collect();
            if !geometry && corners.iter().all(|&p| !store.valid(p)) {
                continue; // solid: nothing to see inside
            }
            let mut forced = level < octree.min_level || (octree.geometry && geometry);
            if !forced && octree.depth_ratio > 0.0 {
                let limit = octree.depth_ratio * ctx.length(size);
                for &p in &corners {
                    let s = store.index[&p] as usize;
                    if store.depth[s].is_nan() {
                        store.depth[s] = harmonic_depth(bvh, ctx.world(p), &dirs);
                    }
                    if store.depth[s] < limit {
                        forced = true;
                        break;
                    }
                }
            }
            if !forced && octree.gradient_threshold > 0.0 {
                'edges: for k in 0..8 {
                    for a in 0..3 {
                        let j = k | (1 << a);
                        if j == k || !store.valid(corners[k]) || !store.valid(corners[j]) {
                            continue;
                        }
                        let (x, y) = (store.coeffs_at(corners[k]), store.coeffs_at(corners[j]));
                        if ctx.measure.error(x, y) > octree.gradient_threshold {
                            forced = true;
                            break 'edges;
                        }
                    }
                }
            }
            tests.push((c, forced));
        }
        heuristic_time += t.elapsed();

        // 2. The error test's points (the children's new corners), traced in one batch.
        let mut points = tests.iter().flat_map(|&(c, _)| {
            let min = cells[c].min;
            (0..27u32).filter_map(move |i| {
                let o = [i % 3, i / 3 % 3, i / 9];
                o.contains(&1)
                    .then(|| [0, 1, 2].map(|a| min[a] + o[a] * half))
            })
        });
        ensure(
            &mut run,
            &mut store,
            &mut points,
            half,
            STAGES[level as usize + 1],
            &ctx,
        )?;
        let mut next = Vec::new();
        for (c, forced) in tests {
            let min = cells[c].min;
            let corners: Vec<[u32; 3]> = (0..8).map(|k| corner(min, size, k)).collect();
            let values: Vec<Option<&[f32]>> = corners
                .iter()
                .map(|&p| store.valid(p).then(|| store.coeffs_at(p)))
                .collect();
            let mut worst = 0.0f32;
            for i in 0..27u32 {
                let o = [i % 3, i / 3 % 3, i / 9];
                if o.iter().all(|&v| v != 1) {
                    continue;
                }
                let p = [0, 1, 2].map(|a| min[a] + o[a] * half);
                if !store.valid(p) {
                    continue;
                }
                let mut predicted = vec![0.0f32; nb * 3];
                let mut total = 0.0f32;
                for (k, v) in values.iter().enumerate() {
                    let w: f32 = (0..3)
                        .map(|a| {
                            let t = o[a] as f32 * 0.5;
                            if (k >> a) & 1 == 1 { t } else { 1.0 - t }
                        })
                        .product();
                    if let Some(v) = v
                        && w > 0.0
                    {
                        total += w;
                        for (q, x) in predicted.iter_mut().zip(v.iter()) {
                            *q += w * x;
                        }
                    }
                }
                let e = if total > 0.0 {
                    predicted.iter_mut().for_each(|q| *q /= total);
                    ctx.measure.error(store.coeffs_at(p), &predicted)
                } else {
                    f32::INFINITY
                };
                worst = worst.max(e);
            }
            cells[c].error = worst;
            if forced || worst > octree.tolerance {
                cells[c].first_child = cells.len() as u32;
                for k in 0..8 {
                    next.push(cells.len());
                    cells.push(Cell {
                        level: level + 1,
                        min: corner(min, half, k),
                        first_child: NO_CHILD,
                        error: f32::NAN,
                        geometry: false,
                    });
                }
            }
        }
        frontier = next;
    }
    // Geometry of the deepest cells, for the node flags.
    let t = Instant::now();
    for &c in &frontier {
        let size = fine >> cells[c].level;
        cells[c].geometry = bvh.overlaps_box(
            ctx.world(cells[c].min),
            ctx.world(cells[c].min.map(|v| v + size)),
        );
    }
    heuristic_time += t.elapsed();
    let trace_time = trace_start.elapsed() - heuristic_time;
    let traced_samples = store.keys.len();

    // 3. Culling, bottom-up (children come after their parents).
    let tree_start = Instant::now();
    if octree.cull {
        for c in (0..cells.len()).rev() {
            let cell = cells[c];
            if cell.first_child == NO_CHILD || cell.level < octree.min_level {
                continue;
            }
            let f = cell.first_child as usize;
            let leaves = (f..f + 8).all(|k| cells[k].first_child == NO_CHILD);
            if leaves && cell.error <= octree.tolerance {
                cells[c].first_child = NO_CHILD;
            }
        }
    }
    // The final tree, rebuilt by the format's builder (shared corners, Morton order,
    // links and junctions) from the set of refined cells.
    let mut refined: BTreeSet<(u8, [u32; 3])> = BTreeSet::new();
    let mut geometry_cells: BTreeSet<(u8, [u32; 3])> = BTreeSet::new();
    let mut stack: Vec<usize> = (0..(dims[0] * dims[1] * dims[2]) as usize).collect();
    let mut kept_cells: Vec<usize> = Vec::new();
    while let Some(c) = stack.pop() {
        let cell = cells[c];
        kept_cells.push(c);
        if cell.geometry {
            geometry_cells.insert((cell.level, cell.min));
        }
        if cell.first_child != NO_CHILD {
            refined.insert((cell.level, cell.min));
            stack.extend(cell.first_child as usize..cell.first_child as usize + 8);
        }
    }
    let lattice_of = |p: [f32; 3]| -> [u32; 3] {
        [0, 1, 2].map(|a| ((p[a] as f64 - bmin[a]) / step[a]).round() as u32)
    };
    let tree = build_octree(
        bounds.min.to_array(),
        bmax,
        dims,
        levels,
        |level, min, _| refined.contains(&(level, lattice_of(min))),
    )
    .map_err(|e| bad(format!("octree layout: {e}")))?;
    let mut nodes = tree.nodes;
    // Node minimums, to set the geometry flag.
    let mut mins = vec![[0u32; 3]; nodes.len()];
    for (i, m) in mins
        .iter_mut()
        .enumerate()
        .take((dims[0] * dims[1] * dims[2]) as usize)
    {
        let i = i as u32;
        *m = [
            i % dims[0] * fine,
            i / dims[0] % dims[1] * fine,
            i / (dims[0] * dims[1]) * fine,
        ];
    }
    for i in 0..nodes.len() {
        let n = nodes[i];
        if n.first_child != NO_CHILD {
            let half = (fine >> n.level) / 2;
            for k in 0..8 {
                mins[n.first_child as usize + k] = corner(mins[i], half, k);
            }
        }
        if geometry_cells.contains(&(n.level, mins[i])) {
            nodes[i].flags |= 1;
        }
    }
    let keys: Vec<[u32; 3]> = tree.positions.iter().map(|&p| lattice_of(p)).collect();
    let sample_of: Vec<usize> = keys
        .iter()
        .map(|k| {
            store
                .index
                .get(k)
                .map(|&s| s as usize)
                .ok_or_else(|| bad(format!("octree sample {k:?} was never traced")))
        })
        .collect::<Result<_, _>>()?;
    let mut values: Vec<f32> = Vec::with_capacity(keys.len() * nb * 3);
    let mut flags: Vec<u8> = Vec::with_capacity(keys.len());
    for &s in &sample_of {
        values.extend(&store.coeffs[s * nb * 3..(s + 1) * nb * 3]);
        flags.push(store.flags[s]);
    }
    let relocated_kept = flags
        .iter()
        .filter(|f| **f & validity::RELOCATED != 0)
        .count();

    // Dilation along the leaves' edges, pass by pass.
    let fix_start = Instant::now();
    let mut dilated = 0;
    if settings.invalid.dilates() {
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
            settings.dilation_passes,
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
    let mut local = vec![u32::MAX; keys.len()];
    for n in nodes.iter().filter(|n| n.first_child == NO_CHILD) {
        for &c in &n.corners {
            local[c as usize] = local[c as usize].min(fine >> n.level);
        }
    }
    let (mut gradient_samples, mut gradients_dropped, mut gradient_shared) = (0, 0, 0);
    let gradients = match settings.gradient_step {
        None => None,
        Some(h) => {
            let chosen: Vec<usize> = (0..keys.len())
                .filter(|&s| flags[s] == validity::VALID)
                .collect();
            // Per chosen sample and (axis, sign): a store sample or a new trace.
            enum Eval {
                Stored(usize),
                New(usize),
            }
            let mut evals: Vec<Eval> = Vec::with_capacity(chosen.len() * 6);
            let mut at: Vec<Vec3> = Vec::new();
            let mut off_lattice: HashMap<[u64; 3], usize> = HashMap::new();
            for &s in &chosen {
                let units = h as f64 * local[s] as f64;
                for axis in 0..3 {
                    for sign in [1i64, -1] {
                        let lattice = (units.fract() == 0.0).then(|| {
                            let mut q = keys[s].map(|v| v as i64);
                            q[axis] += sign * units as i64;
                            q
                        });
                        let shared = lattice
                            .filter(|q| q.iter().all(|&v| v >= 0 && v <= u32::MAX as i64))
                            .and_then(|q| store.index.get(&q.map(|v| v as u32)))
                            .map(|&i| i as usize)
                            .filter(|&i| store.flags[i] == validity::VALID);
                        match shared {
                            Some(i) => {
                                gradient_shared += 1;
                                evals.push(Eval::Stored(i));
                            }
                            None => {
                                // In lattice units (f64, exact for the usual steps), so two
                                // samples' evaluations at one point are traced once.
                                let mut q = keys[s].map(|v| v as f64);
                                q[axis] += sign as f64 * units;
                                let key = q.map(f64::to_bits);
                                if let Some(&k) = off_lattice.get(&key) {
                                    gradient_shared += 1;
                                    evals.push(Eval::New(k));
                                } else {
                                    let p = Vec3::from_array(
                                        [0, 1, 2].map(|a| (bmin[a] + q[a] * step[a]) as f32),
                                    );
                                    off_lattice.insert(key, at.len());
                                    evals.push(Eval::New(at.len()));
                                    at.push(p);
                                }
                            }
                        }
                    }
                }
            }
            let traced = run.trace(&at, &vec![0u64; at.len()], "gradients")?;
            for (k, t) in traced.iter().enumerate() {
                total_rays += t.rays;
                check_finite(&t.coeffs, k, at[k])?;
            }
            let value = |e: &Eval| -> &[f32] {
                match *e {
                    Eval::Stored(i) => &store.coeffs[i * nb * 3..(i + 1) * nb * 3],
                    Eval::New(i) => &traced[i].coeffs,
                }
            };
            let mut samples = Vec::new();
            let mut out = Vec::new();
            for (k, &s) in chosen.iter().enumerate() {
                let units = h as f64 * local[s] as f64;
                let me = &values[s * nb * 3..(s + 1) * nb * 3];
                let mut g = Vec::with_capacity(nb * 9);
                for axis in 0..3 {
                    let reach = (units * step[axis]) as f32;
                    let side = |e: usize, sign: f32| {
                        let mut d = Vec3::ZERO;
                        d[axis] = sign;
                        usable_side(bvh, ctx.world(keys[s]), d, reach).then(|| value(&evals[e]))
                    };
                    let plus = side(6 * k + 2 * axis, 1.0);
                    let minus = side(6 * k + 2 * axis + 1, -1.0);
                    difference(&mut g, plus, minus, me, reach);
                }
                check_finite(&g, s, ctx.world(keys[s]))?;
                // Keep it where the Hermite curve it implies departs from the straight
                // line to a lattice neighbour by more than the gain allows: mid-edge,
                // that departure is (g·d − Δ) / 8.
                let d = local[s];
                let mut worst = 0.0f32;
                let mut neighbours = 0;
                for axis in 0..3 {
                    for sign in [1i64, -1] {
                        let mut q = keys[s].map(|v| v as i64);
                        q[axis] += sign * d as i64;
                        let Some(&n) = q
                            .iter()
                            .all(|&v| v >= 0)
                            .then(|| store.index.get(&q.map(|v| v as u32)))
                            .flatten()
                        else {
                            continue;
                        };
                        let n = n as usize;
                        if store.flags[n] & validity::VALID == 0 {
                            continue;
                        }
                        neighbours += 1;
                        let len = (d as f64 * step[axis]) as f32 * sign as f32;
                        let diff: Vec<f32> = (0..nb * 3)
                            .map(|i| {
                                (g[axis * nb * 3 + i] * len
                                    - (store.coeffs[n * nb * 3 + i] - me[i]))
                                    / 8.0
                            })
                            .collect();
                        worst = worst.max(ctx.measure.relative(&diff, me, 0));
                    }
                }
                if neighbours == 0 || worst > octree.gradient_gain * octree.tolerance {
                    samples.push(s as u32);
                    out.extend(g);
                    gradient_samples += 1;
                } else {
                    gradients_dropped += 1;
                }
            }
            (!samples.is_empty()).then_some(Gradients {
                samples,
                values: out,
            })
        }
    };
    let gradient_time = gradient_start.elapsed();
    let report = run.finish();
    let mut warnings = report.warnings;

    // Bands: what truncating each sample to fewer bands costs, and the choice.
    let baked_bands = settings.bands;
    let band_errors = band_truncation_errors(&values, &flags, baked_bands, octree.error_floor);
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
    let mut meta = std::collections::BTreeMap::new();
    let path = &settings.probe.path;

    meta.insert("layout".to_owned(), json!("octree"));
    meta.insert("bounces".to_owned(), json!(path.bounces));
    meta.insert("rays_per_probe".to_owned(), json!(settings.probe.rays));
    meta.insert("seed".to_owned(), json!(settings.probe.seed));
    meta.insert("spacing".to_owned(), json!(settings.spacing));
    meta.insert("tolerance".to_owned(), json!(octree.tolerance));
    meta.insert("error_floor".to_owned(), json!(octree.error_floor));
    meta.insert("estimated_error_mean".to_owned(), json!(error_mean));
    meta.insert("estimated_error_max".to_owned(), json!(error_max));
    if let Some(c) = path.firefly_clamp {
        meta.insert("firefly_clamp".to_owned(), json!(c));
    }
    if let Some(h) = settings.gradient_step {
        meta.insert("gradient_step".to_owned(), json!(h));
    }
    let probes = keys.len();

    Ok(OctreeBake {
        bake: GridBake {
            volume: VolumeData {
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
                metadata: Metadata {
                    generator: format!("irv-bake {}", env!("CARGO_PKG_VERSION")),
                    scene_hash: format!("{:016x}", scene_hash(scene)),
                    settings: meta,
                    ..Default::default()
                },
                path: None,
            },
            probes,
            invalid,
            relocated: relocated_kept,
            dilated,
            rays: total_rays,
            clamped_fraction: if energy > 0.0 { clamped / energy } else { 0.0 },
            trace_time,
            fix_time,
            gradient_time,
            backend: report.backend,
            backend_stats: report.stats,
            band_errors: band_errors.clone(),
            warnings,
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
        tree_time: tree_start.elapsed() - fix_time - gradient_time,
    })
}
