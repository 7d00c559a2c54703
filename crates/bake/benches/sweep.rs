//! Run time against error (`cargo xtask bench sweep`): for every bundled scene, one
//! bake per setting around the scene's own settings (`assets/scenes/NAME.toml`),
//! varying one thing at a time — rays per probe, bounces, bands, uniform spacing
//! against adaptive tolerance, one octree level deeper and one coarser, interpolation
//! mode, gradient step, the probe estimator (paths only, the radiance cache's texel and
//! gather rays), the noise target, encoding, backend, and a few cheap combinations of
//! them ("budget") — and for each: bake time, file bytes, query time and the irradiance
//! error against a reference. The town bakes only its layouts, the paths-only baseline
//! and the budget rows (`SweepScene::rows`).
//!
//! The reference is `trace_points` (what `irv reference` runs) at K random points in
//! open space with many rays (the doorway room four times as many) and L6, cached under `target/irv/reference/` by a hash of
//! the scene, its settings and the reference's own settings. The error is measured at
//! those points for random unit normals: per (point, normal), the largest channel's
//! |E − E_ref| over the reference's mean irradiance at that point plus 5 % of the
//! scene's mean; RMS and maximum over all pairs. The reference's own noise is bounded
//! by tracing the same points at 1/16 of its rays (a quarter of their difference) and
//! printed beside the smallest error the sweep scores.
//!
//! Near surfaces (issue 27): points 0.05–0.3 m in front of floors, furniture tops and
//! walls, both sides (`tests/common/near_surface.rs`), against `trace_points` at
//! `IRV_SWEEP_NEAR_RAYS` rays (65,536 by default; cached as the open-space reference);
//! per row the mean and largest error over those points (the same measure, per point the
//! largest over six axis normals) and the range of the groups' energy ratios (Σ read ÷
//! Σ reference per group: floor, furniture, walls, lit side, dark side).
//!
//! A scene whose config sets `[probes] noise_target` keeps it in every row, its noisy
//! probes traced again at the same multiple of the row's rays; `paths only` (the
//! estimator before issue 28) goes without it. A uniform layout whose octree would hold
//! more samples than an octree may is baked as a grid of that spacing.
//!
//! Writes `target/irv/sweep.csv` (one row per setting and mode) and prints Markdown
//! tables; `cargo xtask bench sweep` then draws the Pareto plots from the CSV.
//! `IRV_SWEEP_SCENES=a,b` limits the scenes, `IRV_SWEEP_ONLY=layout,budget` the
//! families of settings (the scene's own settings are always baked). Under `cargo test` (no `--bench`
//! argument) it makes a smoke run instead: one scene, a few rays, no files.

#[path = "../tests/common/accuracy.rs"]
mod accuracy;
#[path = "sweep/near.rs"]
mod near;
#[path = "../tests/common/near_surface.rs"]
mod near_surface;
#[path = "sweep/settings.rs"]
mod settings;

use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use accuracy::open_points;
use irv_bake::Backend;
use irv_bake::control::BakeControl;
use irv_bake::place::grid::{GridBake, GridSettings, bake_grid};
use irv_bake::place::octree::bake_octree;
use irv_bake::place::points::trace_points;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::trace::integrator::hash64;
use irv_bake::trace::vulkan::VulkanOptions;
use irv_bake::{BakeConfig, Bvh, Scene};
use irv_format::{AlignedBytes, Coefficients, Encoding, VolumeData};
use irv_runtime::{Mode, Volume};
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;
use near::NearReference;
use settings::{Setting, settings_for};

/// Bumped when the reference's meaning changes, so that old caches are not reused.
const REFERENCE_VERSION: u32 = 2;
/// Most samples a uniform layout baked as a grid may have (about 0.9 GB at L2 in f32,
/// and most of an hour to bake on two cores): finer ones are skipped, said on stderr.
const GRID_SAMPLES: usize = 1 << 23;
/// Bands of the reference (L6: every band the sweep bakes).
const REFERENCE_BANDS: u8 = 7;
/// Random normals per reference point.
const NORMALS_PER_POINT: usize = 16;
/// The error's floor, as a fraction of the scene's mean irradiance.
const ERROR_FLOOR: f32 = 0.05;
/// Points per query-time measurement.
const QUERY_POINTS: usize = 8192;

const MODES: [(Mode, &str); 5] = [
    (Mode::Nearest, "nearest"),
    (Mode::Trilinear, "trilinear"),
    (Mode::InverseDistance, "idw"),
    (Mode::Taylor, "taylor"),
    (Mode::Tricubic, "tricubic"),
];

/// A scene of the sweep, and how many times the base reference rays its reference needs
/// to stay under a third of the errors the sweep scores there. Its layout rows vary the
/// finest spacing and octree depth of its own config.
struct SweepScene {
    name: &'static str,
    ref_scale: u32,
    /// The families and settings (by label) it bakes besides its own settings; `None`:
    /// every one.
    rows: Option<&'static [&'static str]>,
}

const fn scene(name: &'static str, ref_scale: u32) -> SweepScene {
    SweepScene {
        name,
        ref_scale,
        rows: None,
    }
}

const SCENES: [SweepScene; 4] = [
    scene("cornell-box", 1),
    scene("doorway-room", 4),
    scene("open-yard", 4),
    // The town, untiled, only for what its size lets a sweep afford here: its layouts
    // against the uniform grid of its finest spacing, the paths-only baseline of the
    // quarter-time goal and the cheap combinations (each of its bakes is a minute or more;
    // gradients, the Vulkan row and the rest would take hours).
    SweepScene {
        name: "town",
        ref_scale: 1,
        rows: Some(&[
            "layout",
            "one level coarser",
            "paths only, 1x rays",
            "budget",
        ]),
    },
];

/// The reference: irradiance at points for normals.
struct Reference {
    /// `(point, normal, irradiance)`.
    pairs: Vec<(Vec3, Vec3, Vec3)>,
    /// Per point (every `NORMALS_PER_POINT` pairs): the mean irradiance over its normals.
    point_mean: Vec<f32>,
    /// Mean over every pair.
    mean: f32,
    /// Per pair: the irradiance of the lights the bakes leave to the renderer (a read adds it).
    direct: Vec<Vec3>,
    seconds: f64,
    cached: bool,
}

fn fnv1a(h: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *h ^= *b as u64;
        *h = h.wrapping_mul(0x100_0000_01b3);
    }
}

fn luma(v: Vec3) -> f32 {
    v.element_sum() / 3.0
}

/// Uniform in [0, 1).
fn random01(state: &mut u64) -> f32 {
    *state = hash64(*state);
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

fn random_unit(state: &mut u64) -> Vec3 {
    loop {
        let mut next = || 2.0 * random01(state) - 1.0;
        let v = Vec3::new(next(), next(), next());
        let l = v.length_squared();
        if l > 1e-4 && l <= 1.0 {
            return v / l.sqrt();
        }
    }
}

impl Reference {
    fn from_pairs(pairs: Vec<(Vec3, Vec3, Vec3)>, seconds: f64, cached: bool) -> Self {
        let point_mean: Vec<f32> = pairs
            .chunks(NORMALS_PER_POINT)
            .map(|c| c.iter().map(|p| luma(p.2)).sum::<f32>() / c.len() as f32)
            .collect();
        let mean = pairs.iter().map(|p| luma(p.2)).sum::<f32>() / pairs.len().max(1) as f32;
        Self {
            direct: vec![Vec3::ZERO; pairs.len()],
            pairs,
            point_mean,
            mean,
            seconds,
            cached,
        }
    }

    /// Loads the cached reference for `key`, or traces it and writes the cache.
    fn load_or_trace(
        cache: Option<&Path>,
        tracer: &irv_bake::trace::integrator::Tracer<'_>,
        bounds: (Vec3, Vec3),
        points: usize,
        rays: u32,
    ) -> Self {
        if let Some(text) = cache.and_then(|c| std::fs::read_to_string(c).ok()) {
            let pairs: Option<Vec<_>> = cached_rows(&text, 9).map(|rows| {
                rows.iter()
                    .map(|v| {
                        (
                            Vec3::new(v[0], v[1], v[2]),
                            Vec3::new(v[3], v[4], v[5]),
                            Vec3::new(v[6], v[7], v[8]),
                        )
                    })
                    .collect()
            });
            if let Some(pairs) = pairs.filter(|p| p.len() == points * NORMALS_PER_POINT) {
                return Self::from_pairs(pairs, 0.0, true);
            }
        }
        let t = Instant::now();
        let pts = open_points(tracer, bounds.0, bounds.1, points, 0x5eed_5eed);
        let mut cpu = CpuBackend::new(tracer).expect("valid inputs");
        let sh = trace_points(
            &mut cpu,
            &pts,
            REFERENCE_BANDS,
            rays,
            BakeControl::default(),
        )
        .expect("reference traces");
        let mut state = 0x0a11_ce11_u64;
        let mut pairs = Vec::with_capacity(pts.len() * NORMALS_PER_POINT);
        for (p, c) in pts.iter().zip(&sh) {
            let mut coeffs = [Vec3::ZERO; 49];
            for (i, x) in coeffs.iter_mut().enumerate() {
                *x = Vec3::new(c[3 * i], c[3 * i + 1], c[3 * i + 2]);
            }
            let radiance = ShRgb::<49> { coeffs };
            for _ in 0..NORMALS_PER_POINT {
                let n = random_unit(&mut state);
                pairs.push((*p, n, radiance.irradiance(n)));
            }
        }
        let reference = Self::from_pairs(pairs, t.elapsed().as_secs_f64(), false);
        if let Some(c) = cache {
            let mut text = format!(
                "# irv sweep reference v{REFERENCE_VERSION}: {points} points x {NORMALS_PER_POINT} normals, {rays} rays, L{}\n# px,py,pz,nx,ny,nz,er,eg,eb\n",
                REFERENCE_BANDS - 1
            );
            for (p, n, e) in &reference.pairs {
                let _ = writeln!(
                    text,
                    "{},{},{},{},{},{},{},{},{}",
                    p.x, p.y, p.z, n.x, n.y, n.z, e.x, e.y, e.z
                );
            }
            if let Some(d) = c.parent() {
                std::fs::create_dir_all(d).unwrap();
            }
            std::fs::write(c, text).unwrap();
        }
        reference
    }

    /// (RMS, max) of the relative irradiance error of `other` (the same points and
    /// normals, traced with fewer rays) against this one.
    fn difference(&self, other: &Reference) -> (f32, f32) {
        self.score(|k, _, _| other.pairs[k].2)
    }

    /// (RMS, max) of the relative irradiance error of `vol` in `mode`.
    fn error(&self, vol: &Volume<'_>, mode: Mode) -> (f32, f32) {
        self.score(|k, p, n| vol.sample::<25>(p, mode).irradiance(n) + self.direct[k])
    }

    /// (RMS, max) over the pairs of the relative error of `got(pair, point, normal)`.
    fn score(&self, got: impl Fn(usize, Vec3, Vec3) -> Vec3) -> (f32, f32) {
        let mut sum = 0.0f64;
        let mut max = 0.0f32;
        for (k, (p, n, want)) in self.pairs.iter().enumerate() {
            let denominator =
                self.point_mean[k / NORMALS_PER_POINT].max(0.0) + ERROR_FLOOR * self.mean;
            let e = (got(k, *p, *n) - *want).abs().max_element() / denominator;
            sum += (e as f64) * (e as f64);
            max = max.max(e);
        }
        (((sum / self.pairs.len().max(1) as f64).sqrt()) as f32, max)
    }
}

/// Median nanoseconds per irradiance query (`bands²` coefficients) at random points.
fn query_ns(vol: &Volume<'_>, mode: Mode, bands: u8, points: &[(Vec3, Vec3)]) -> f64 {
    fn run<const N: usize>(vol: &Volume<'_>, mode: Mode, points: &[(Vec3, Vec3)]) -> f64 {
        let mut times = Vec::new();
        for _ in 0..7 {
            let t = Instant::now();
            let mut acc = Vec3::ZERO;
            for (p, n) in points {
                acc += vol.sample::<N>(black_box(*p), mode).irradiance(*n);
            }
            black_box(acc);
            times.push(t.elapsed().as_secs_f64() * 1e9 / points.len() as f64);
        }
        times.sort_by(f64::total_cmp);
        times[times.len() / 2]
    }
    match bands {
        1 => run::<1>(vol, mode, points),
        2 => run::<4>(vol, mode, points),
        3 => run::<9>(vol, mode, points),
        4 => run::<16>(vol, mode, points),
        5 => run::<25>(vol, mode, points),
        6 => run::<36>(vol, mode, points),
        _ => run::<49>(vol, mode, points),
    }
}

/// A reference cache's rows of `width` numbers (lines starting `#` skipped); `None` if
/// any row does not parse or has another width (the cache is then traced again).
pub(crate) fn cached_rows(text: &str, width: usize) -> Option<Vec<Vec<f32>>> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let v: Vec<f32> = l
                .split(',')
                .map(|x| x.parse().ok())
                .collect::<Option<_>>()?;
            (v.len() == width).then_some(v)
        })
        .collect()
}

struct Row {
    scene: &'static str,
    sweep: &'static str,
    label: String,
    rays: u32,
    bounces: u32,
    bands: u8,
    layout: String,
    encoding: &'static str,
    backend: String,
    mode: &'static str,
    samples: usize,
    bytes: usize,
    bake_s: f64,
    query_ns: f64,
    err_rms: f32,
    err_max: f32,
    near_mean: f32,
    near_max: f32,
    near_energy_min: f32,
    near_energy_max: f32,
    near_rms: f32,
}

fn encoding_name(e: Encoding) -> &'static str {
    match e {
        Encoding::F32 => "f32",
        Encoding::F16 => "f16",
        Encoding::Unorm8 => "unorm8",
        _ => "other",
    }
}

fn layout_name(s: &Setting) -> String {
    match &s.octree {
        Some(o) if o.min_level == o.max_level => format!("uniform {} m", s.grid.spacing),
        Some(o) => format!(
            "adaptive {} m/{} tol {}",
            s.grid.spacing * (1 << o.max_level) as f32,
            o.max_level,
            o.tolerance
        ),
        None => format!("uniform {} m", s.grid.spacing),
    }
}

fn reencode(v: &VolumeData, e: Encoding) -> VolumeData {
    let mut out = v.clone();
    if let Coefficients::F32(c) = &v.coefficients {
        out.coefficients = Coefficients::encode(c, v.bands as u32, e).0;
    }
    out
}

fn bake(
    scene: &Scene,
    bvh: &Bvh,
    bounds: irv_bake::scene::Aabb,
    s: &Setting,
    vulkan: &VulkanOptions,
) -> Option<(GridBake, f64)> {
    let control = BakeControl::default();
    let grid = GridSettings {
        backend: if s.vulkan {
            Backend::Vulkan(vulkan.clone())
        } else {
            Backend::Cpu
        },
        ..s.grid.clone()
    };
    let t = Instant::now();
    let result = match &s.octree {
        Some(o) => bake_octree(scene, bvh, bounds, &grid, o, control).map(|b| b.bake),
        None => bake_grid(scene, bvh, bounds, &grid, control),
    };
    match result {
        Ok(b) => Some((b, t.elapsed().as_secs_f64())),
        Err(e) => {
            eprintln!("  {}: not baked: {e}", s.label);
            None
        }
    }
}

/// Writes `target/irv/sweep.csv` from the rows so far: after every setting, so that a
/// sweep stopped part way keeps what it measured.
fn write_csv(root: &Path, rows: &[Row]) {
    let mut csv = String::from(
        "scene,sweep,setting,rays,bounces,bands,layout,encoding,backend,mode,samples,bytes,bake_s,query_ns,err_rms,err_max,near_mean,near_max,near_energy_min,near_energy_max,near_rms\n",
    );
    // Fields are plain text without commas (a device name may have them).
    let field = |s: &str| s.replace(',', ";");
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{:.3},{:.1},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.5}",
            r.scene,
            r.sweep,
            field(&r.label),
            r.rays,
            r.bounces,
            r.bands,
            field(&r.layout),
            r.encoding,
            field(&r.backend),
            r.mode,
            r.samples,
            r.bytes,
            r.bake_s,
            r.query_ns,
            r.err_rms,
            r.err_max,
            r.near_mean,
            r.near_max,
            r.near_energy_min,
            r.near_energy_max,
            r.near_rms
        );
    }
    let out = root.join("target/irv/sweep.csv");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    std::fs::write(&out, csv).unwrap();
}

fn main() {
    let smoke = !std::env::args().any(|a| a == "--bench");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let assets = root.join("assets/scenes");
    let only: Option<Vec<String>> = std::env::var("IRV_SWEEP_SCENES")
        .ok()
        .map(|s| s.split(',').map(str::to_owned).collect());
    let (points, base_reference_rays) = if smoke { (8, 64) } else { (256, 65_536) };
    let near_rays: u32 = std::env::var("IRV_SWEEP_NEAR_RAYS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if smoke { 64 } else { 65_536 });
    let near_per_group = if smoke { 3 } else { 24 };
    let vulkan = VulkanOptions::default();
    let mut rows: Vec<Row> = Vec::new();
    let mut notes: Vec<String> = Vec::new();
    // Per scene: the bound on the reference's own noise (rms, max).
    let mut reference_noise: Vec<(&str, f32, f32)> = Vec::new();
    let scenes: Vec<&SweepScene> = SCENES
        .iter()
        .filter(|s| {
            if smoke {
                s.name == "open-yard"
            } else {
                only.as_ref().is_none_or(|o| o.iter().any(|n| n == s.name))
            }
        })
        .collect();
    for sc in scenes {
        let reference_rays = base_reference_rays * sc.ref_scale;
        let gltf = assets.join(format!("{}.gltf", sc.name));
        let toml = assets.join(format!("{}.toml", sc.name));
        let scene = Scene::load(&gltf).unwrap();
        let config = BakeConfig::load(&toml).unwrap();
        let bvh = Bvh::build(&scene.triangles);
        let (bounds, _) = config.bake_box(&scene);
        let mut grid = config.grid_settings(config.sky().unwrap());
        let mut octree = config.octree_settings();
        if smoke {
            grid.probe.rays = 16;
            grid.probe.noise_target = None;
            grid.spacing = 2.0;
            octree = None;
        }
        // The cache key: everything the reference depends on.
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        fnv1a(&mut h, &std::fs::read(&gltf).unwrap());
        fnv1a(&mut h, &std::fs::read(&toml).unwrap());
        if let Some(m) = &config.sky.map {
            fnv1a(
                &mut h,
                &std::fs::read(config.base_dir.join(m)).unwrap_or_default(),
            );
        }
        fnv1a(
            &mut h,
            format!("{REFERENCE_VERSION} {points} {reference_rays} {NORMALS_PER_POINT}").as_bytes(),
        );
        let cache =
            (!smoke).then(|| root.join(format!("target/irv/reference/{}-{h:016x}.csv", sc.name)));
        let tracer = grid.probe.tracer(&scene, &bvh);
        let mut reference = Reference::load_or_trace(
            cache.as_deref(),
            &tracer,
            (bounds.min, bounds.max),
            points,
            reference_rays,
        );
        // The reference's own noise: the same points at 1/16 of the rays differ from it
        // by about 4x its noise (1/√N, or less where the directions' stratification
        // pays), so a quarter of that difference bounds it.
        let check_rays = (reference_rays / 16).max(1);
        let check_cache = cache
            .as_ref()
            .map(|c| c.with_file_name(format!("{}-{h:016x}-check.csv", sc.name)));
        let check = Reference::load_or_trace(
            check_cache.as_deref(),
            &tracer,
            (bounds.min, bounds.max),
            points,
            check_rays,
        );
        let (check_rms, check_max) = reference.difference(&check);
        reference_noise.push((sc.name, check_rms / 4.0, check_max / 4.0));
        eprintln!(
            "{}: reference noise at most rms {:.4} / max {:.4} ({check_rays} rays differ by {check_rms:.4} / {check_max:.4})",
            sc.name,
            check_rms / 4.0,
            check_max / 4.0
        );
        eprintln!(
            "{}: reference at {} points x {NORMALS_PER_POINT} normals, {reference_rays} rays ({})",
            sc.name,
            reference.pairs.len() / NORMALS_PER_POINT,
            if reference.cached {
                "cached".to_string()
            } else {
                format!("traced in {:.1} s", reference.seconds)
            }
        );
        let mut h_near = h;
        fnv1a(
            &mut h_near,
            format!("near {near_per_group} {near_rays}").as_bytes(),
        );
        let near_cache = (!smoke).then(|| {
            root.join(format!(
                "target/irv/reference/{}-near-{h_near:016x}.csv",
                sc.name
            ))
        });
        let mut near = NearReference::load_or_trace(
            near_cache.as_deref(),
            &scene,
            &bvh,
            &tracer,
            (bounds.min, bounds.max),
            near_per_group,
            near_rays,
        );
        // What the renderer adds to every read: the direct light the scene's settings
        // leave to it (the sun, by default).
        let direct = grid
            .probe
            .tracer(&scene, &bvh)
            .with_lights(grid.probe.lights);
        // Projected at the reference's bands, so that it cancels the reference's own
        // share of the light, which the renderer draws exactly.
        let sun = |(p, n, _): &(Vec3, Vec3, Vec3)| direct.runtime_light_sh::<49>(*p).irradiance(*n);
        reference.direct = reference.pairs.iter().map(sun).collect();
        near.direct = near_surface::runtime_direct(&direct, &near.points);
        eprintln!(
            "{}: near-surface reference at {} points, {near_rays} rays{}",
            sc.name,
            near.points.len(),
            if near.cached { " (cached)" } else { "" }
        );
        // Query points: uniform in the bounds, with random normals.
        let mut state = 0x9e37_79b9_u64;
        let queries: Vec<(Vec3, Vec3)> = (0..if smoke { 64 } else { QUERY_POINTS })
            .map(|_| {
                let u = Vec3::new(
                    random01(&mut state),
                    random01(&mut state),
                    random01(&mut state),
                );
                (
                    bounds.min + u * (bounds.max - bounds.min),
                    random_unit(&mut state),
                )
            })
            .collect();
        let mut base_volume: Option<(VolumeData, f64, String)> = None;
        let mut settings = settings_for(&grid, &octree, bounds, smoke);
        if let Some(keep) = sc.rows {
            settings.retain(|s| {
                s.sweep == "base" || keep.iter().any(|k| *k == s.sweep || *k == s.label)
            });
        }
        for s in settings {
            // Encodings re-encode the base bake; everything else bakes.
            let (volume, bake_s, backend) = if s.sweep == "encoding" {
                let (v, t, b) = base_volume.as_ref().expect("the base comes first");
                (reencode(v, s.encoding), *t, b.clone())
            } else {
                match bake(&scene, &bvh, bounds, &s, &vulkan) {
                    Some((b, t)) => (b.volume, t, b.backend),
                    None => {
                        notes.push(format!("{}: {} not baked", sc.name, s.label));
                        continue;
                    }
                }
            };
            if s.sweep == "base" {
                base_volume = Some((volume.clone(), bake_s, backend.clone()));
            }
            let bytes = irv_format::to_bytes(&volume).unwrap();
            let aligned = AlignedBytes::copy_from(&bytes);
            let vol = Volume::from_bytes(aligned.as_bytes()).unwrap();
            let modes: Vec<(Mode, &'static str)> = if s.sweep == "modes" {
                MODES.to_vec()
            } else if s.sweep == "gradients" || s.grid.gradient_step.is_some() {
                MODES[1..]
                    .iter()
                    .copied()
                    .filter(|m| m.0 != Mode::InverseDistance)
                    .collect()
            } else {
                vec![(Mode::Trilinear, "trilinear")]
            };
            for (mode, mode_name) in modes {
                let (err_rms, err_max) = reference.error(&vol, mode);
                let near_score = near.error(&vol, mode);
                let ns = query_ns(&vol, mode, volume.bands, &queries);
                let row = Row {
                    scene: sc.name,
                    sweep: s.sweep,
                    label: s.label.clone(),
                    rays: s.grid.probe.rays,
                    bounces: s.grid.probe.path.bounces,
                    bands: volume.bands,
                    layout: layout_name(&s),
                    encoding: encoding_name(s.encoding),
                    backend: backend.clone(),
                    mode: mode_name,
                    samples: volume.positions.len(),
                    bytes: bytes.len(),
                    bake_s,
                    query_ns: ns,
                    err_rms,
                    err_max,
                    near_mean: near_score.mean,
                    near_max: near_score.max,
                    near_energy_min: near_score.energy_min,
                    near_energy_max: near_score.energy_max,
                    near_rms: near_score.rms,
                };
                eprintln!(
                    "  {:<9} {:<22} {:<9} {:>7} samples {:>9} B {:>7.2} s {:>6.1} ns  error rms {:.4} max {:.3}; near surfaces rms {:.4} mean {:.3} max {:.3}, energy x{:.2}..x{:.2}",
                    row.sweep,
                    row.label,
                    row.mode,
                    row.samples,
                    row.bytes,
                    row.bake_s,
                    row.query_ns,
                    row.err_rms,
                    row.err_max,
                    row.near_rms,
                    row.near_mean,
                    row.near_max,
                    row.near_energy_min,
                    row.near_energy_max
                );
                rows.push(row);
            }
            if !smoke {
                write_csv(&root, &rows);
            }
        }
    }
    if smoke {
        // Every setting baked and measured: base, rays, bounces, bands, three layouts
        // (a uniform grid among them), five modes, two encodings.
        assert_eq!(rows.len(), 14, "{} rows", rows.len());
        assert!(
            rows.iter()
                .all(|r| r.err_rms.is_finite() && r.err_max >= r.err_rms)
        );
        assert!(rows.iter().all(|r| r.near_mean.is_finite()
            && r.near_max >= r.near_mean
            && r.near_energy_max >= r.near_energy_min));
        return;
    }
    write_csv(&root, &rows);
    println!(
        "\n| scene | sweep | setting | mode | samples | bytes | bake s | query ns | error rms | error max | near rms | near ÷ open | near mean | near max | near energy |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {} | {} | {:.2} | {:.1} | {:.4} | {:.3} | {:.4} | {:.2} | {:.3} | {:.3} | ×{:.2}–{:.2} |",
            r.scene,
            r.sweep,
            r.label,
            r.mode,
            r.samples,
            r.bytes,
            r.bake_s,
            r.query_ns,
            r.err_rms,
            r.err_max,
            r.near_rms,
            r.near_rms / r.err_rms,
            r.near_mean,
            r.near_max,
            r.near_energy_min,
            r.near_energy_max
        );
    }
    println!(
        "\n| scene | reference noise, at most (rms / max) | smallest error rms of the sweep | ratio |"
    );
    println!("|---|---|---|---|");
    for (name, rms, max) in &reference_noise {
        let least = rows
            .iter()
            .filter(|r| r.scene == *name)
            .map(|r| r.err_rms)
            .fold(f32::INFINITY, f32::min);
        println!(
            "| {name} | {rms:.4} / {max:.4} | {least:.4} | {:.2} |",
            rms / least
        );
    }
    for n in notes {
        println!("\nnote: {n}");
    }
    eprintln!(
        "sweep: wrote {}",
        root.join("target/irv/sweep.csv").display()
    );
}
