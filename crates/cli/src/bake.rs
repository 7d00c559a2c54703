//! `irv bake` and `irv reference`: glTF scenes in, probes out.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use irv_bake::control::{BakeControl, Progress};
use irv_bake::place::octree::OctreeBake;
use irv_bake::place::points::trace_points;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::trace::vulkan::{DeviceKind, Gpu, VulkanOptions};
use irv_bake::{Backend, BakeConfig, BakeError, Bvh, Scene};
use irv_sh::glam::Vec3;

use crate::query::{Row, read_vectors};

/// Which backend traces the probes.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum BackendArg {
    /// Vulkan where a device exists, else the CPU.
    Auto,
    /// The CPU path tracer.
    Cpu,
    /// Vulkan compute.
    Vulkan,
}

/// Arguments of `irv bake`.
#[derive(clap::Args)]
pub(crate) struct BakeArgs {
    /// The scene (`.gltf` or `.glb`).
    scene: PathBuf,
    /// Where to write the volume.
    #[arg(short, long)]
    output: PathBuf,
    /// Bake settings (TOML; every key optional, see `irv_bake::config`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Which backend traces the probes: `auto` uses the best Vulkan GPU where there is one
    /// (discrete > integrated > virtual), else the CPU backend, never a CPU implementation
    /// of Vulkan unless `--device` names it; it says which.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    backend: BackendArg,
    /// The Vulkan device to use: a substring of its name (see the names `--backend
    /// vulkan` prints).
    #[arg(long)]
    device: Option<String>,
    /// Overrides `grid.spacing` (metres; an octree's finest).
    #[arg(long)]
    spacing: Option<f32>,
    /// Overrides `probes.rays`.
    #[arg(long)]
    rays: Option<u32>,
    /// Overrides `probes.bounces`.
    #[arg(long)]
    bounces: Option<u32>,
    /// Overrides `run.threads` (0 = every core).
    #[arg(long)]
    threads: Option<usize>,
    /// Overrides `octree.max_level`: levels of adaptive refinement below root cells of
    /// `spacing · 2^N` (0: a uniform grid).
    #[arg(long)]
    max_level: Option<u8>,
    /// Overrides `octree.tolerance` (relative irradiance error).
    #[arg(long)]
    tolerance: Option<f32>,
    /// Overrides `grid.encoding`: how the file stores coefficients.
    #[arg(long, value_enum)]
    encoding: Option<EncodingArg>,
    /// No progress line.
    #[arg(long, short)]
    quiet: bool,
    /// A tiled bake (`[tiles]`): bake only shard I of N (`0/4`..`3/4`), a deterministic
    /// share of the tiles; `--merge` then writes the index.
    #[arg(long, value_name = "I/N")]
    shard: Option<crate::tiled::Shard>,
    /// A tiled bake: write the index from the tiles the shards baked (naming any missing).
    #[arg(long, conflicts_with = "shard")]
    merge: bool,
    /// A tiled bake: solve the radiance cache once and save it beside the index
    /// (`NAME.cache`), for every shard to read instead of solving it again.
    #[arg(long, conflicts_with_all = ["shard", "merge"])]
    prepare: bool,
}

/// `--encoding`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum EncodingArg {
    /// 32-bit floats.
    F32,
    /// 16-bit floats (about half the sample bytes; saturates at 65504).
    F16,
    /// 8 bits per coefficient against an f16 L0 (about a third).
    Unorm8,
}

/// Arguments of `irv reference`.
#[derive(clap::Args)]
pub(crate) struct ReferenceArgs {
    /// The scene (`.gltf` or `.glb`).
    scene: PathBuf,
    /// Points, one `x,y,z` per line.
    #[arg(long)]
    points: PathBuf,
    /// Rays per point.
    #[arg(long, default_value_t = 16384)]
    rays: u32,
    /// Overrides `probes.bounces`.
    #[arg(long)]
    bounces: Option<u32>,
    /// SH bands of the output.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(1..=7))]
    bands: u8,
    /// Sky, seed and path settings (the grid keys are ignored).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print JSON (same layout as `irv query --json`).
    #[arg(long)]
    json: bool,
}

fn load_config(path: Option<&Path>) -> Result<BakeConfig> {
    Ok(match path {
        Some(p) => BakeConfig::load(p)?,
        None => BakeConfig::default(),
    })
}

fn load_scene(path: &Path) -> Result<(Scene, Bvh, Duration, Duration)> {
    let t = Instant::now();
    let scene = Scene::load(path)?;
    let load = t.elapsed();
    let t = Instant::now();
    let bvh = Bvh::build(&scene.triangles);
    Ok((scene, bvh, load, t.elapsed()))
}

/// A Ctrl-C flag: the first press stops the bake cleanly.
pub(crate) fn interrupt_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    // Fails only if a handler is already set (not in this binary): then Ctrl-C just
    // kills the process, which still writes nothing partial (see `write_atomically`).
    let _ = ctrlc::set_handler(move || f.store(true, Ordering::Relaxed));
    flag
}

/// Prints a progress line: probes done, rays/s, ETA (redrawn in place on a terminal,
/// one line per 10 % otherwise).
pub(crate) struct ProgressPrinter {
    tty: bool,
    quiet: bool,
    last_decile: std::cell::Cell<usize>,
}

impl ProgressPrinter {
    pub(crate) fn new(tty: bool, quiet: bool) -> Self {
        Self {
            tty,
            quiet,
            last_decile: std::cell::Cell::new(usize::MAX),
        }
    }

    pub(crate) fn report(&self, p: Progress) {
        if self.quiet || p.total == 0 {
            return;
        }
        let frac = p.done as f64 / p.total as f64;
        let secs = p.elapsed.as_secs_f64();
        let rate = if secs > 0.0 {
            p.rays as f64 / secs
        } else {
            0.0
        };
        let eta = if p.done > 0 {
            format!("{:.0} s", secs * (1.0 - frac) / frac)
        } else {
            "-".to_owned()
        };
        let line = format!(
            "{}: {}/{} ({:.1} %), {:.2} M rays/s, ETA {eta}",
            p.stage,
            p.done,
            p.total,
            100.0 * frac,
            rate / 1e6
        );
        if self.tty {
            eprint!("\r{line}    ");
            if p.done == p.total {
                eprintln!();
            }
        } else {
            let decile = (frac * 10.0) as usize;
            if decile != self.last_decile.get() {
                self.last_decile.set(decile);
                eprintln!("{line}");
            }
        }
        let _ = std::io::stderr().flush();
    }
}

/// Writes through a temporary file in the same directory and renames it into place, so
/// an interrupted or failed write never leaves a partial `path`.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .context("the output path has no file name")?;
    let tmp = dir.join(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .with_context(|| format!("writing {}", path.display()));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn secs(d: Duration) -> String {
    format!("{:.2} s", d.as_secs_f64())
}

/// The Vulkan device to bake on (the options that open it), or `None` for the CPU,
/// saying which and why.
fn choose_backend(backend: BackendArg, device: Option<&str>) -> Result<Option<VulkanOptions>> {
    let options = VulkanOptions {
        device: device.map(str::to_owned),
        ..Default::default()
    };
    match backend {
        BackendArg::Cpu => {
            eprintln!("backend: cpu");
            Ok(None)
        }
        BackendArg::Vulkan => {
            // Looked up, not opened: the bake opens it (and reopens it if it is lost).
            let info = Gpu::find(&options).context("--backend vulkan")?;
            eprintln!("backend: vulkan on {} ({:?})", info.name, info.kind);
            Ok(Some(options))
        }
        BackendArg::Auto => match Gpu::find(&options) {
            // Any device, ranked discrete > integrated > virtual > CPU; but a CPU
            // implementation of Vulkan (lavapipe, SwiftShader) traces several times slower
            // than the CPU backend on the same cores, so auto takes the CPU backend
            // instead, unless `--device` asked for that device by name.
            Ok(info) if info.kind == DeviceKind::Cpu && device.is_none() => {
                eprintln!(
                    "backend: cpu (auto: the only Vulkan device, {}, is a CPU implementation; `--backend vulkan` uses it)",
                    info.name
                );
                Ok(None)
            }
            Ok(info) => {
                eprintln!("backend: vulkan on {} ({:?}; auto)", info.name, info.kind);
                Ok(Some(options))
            }
            Err(e) => {
                eprintln!("backend: cpu (auto: no Vulkan device: {e})");
                Ok(None)
            }
        },
    }
}

pub(crate) fn run_bake(args: &BakeArgs) -> Result<()> {
    let total = Instant::now();
    let mut config = load_config(args.config.as_deref())?;
    if let Some(s) = args.spacing {
        config.grid.spacing = s;
    }
    if let Some(r) = args.rays {
        config.probes.rays = r;
    }
    if let Some(b) = args.bounces {
        config.probes.path.bounces = b;
    }
    if let Some(t) = args.threads {
        config.run.threads = t;
    }
    if let Some(l) = args.max_level {
        config.octree.max_level = l;
    }
    if let Some(t) = args.tolerance {
        config.octree.tolerance = t;
    }
    if let Some(e) = args.encoding {
        config.grid.encoding = match e {
            EncodingArg::F32 => irv_format::Encoding::F32,
            EncodingArg::F16 => irv_format::Encoding::F16,
            EncodingArg::Unorm8 => irv_format::Encoding::Unorm8,
        };
    }
    if let Some(options) = choose_backend(args.backend, args.device.as_deref())? {
        config.run.backend = Backend::Vulkan(options);
    }
    let t = Instant::now();
    let scene = Scene::load(&args.scene)?;
    let load_time = t.elapsed();
    let r = &scene.report;
    eprintln!(
        "scene: {} triangles from {} mesh instances, {} materials, {} lights{}",
        scene.triangles.len(),
        r.mesh_instances,
        scene.materials.len(),
        scene.lights.len(),
        if r.degenerate_triangles + r.non_triangle_primitives > 0 {
            format!(
                " ({} degenerate triangles and {} non-triangle primitives dropped)",
                r.degenerate_triangles, r.non_triangle_primitives
            )
        } else {
            String::new()
        }
    );
    if r.non_finite_texcoords > 0 {
        eprintln!(
            "warning: {} texture coordinates were NaN or infinite and were replaced by (0, 0)",
            r.non_finite_texcoords
        );
    }
    let settings = config.grid_settings(irv_bake::Sky::default());
    let (bounds, from) = config.bake_box(&scene);
    eprintln!(
        "bake box: {} to {} (from {from}); spacing {} m, {} rays, {} bounces, L{}, {}",
        bounds.min,
        bounds.max,
        settings.spacing,
        settings.probe.rays,
        settings.probe.path.bounces,
        settings.bands - 1,
        settings.encoding.name()
    );
    let cancel = interrupt_flag();
    let printer = ProgressPrinter::new(std::io::stderr().is_terminal(), args.quiet);
    let report = |p: Progress| printer.report(p);
    let control = BakeControl {
        threads: config.run.threads,
        progress: Some(&report),
        cancel: Some(&cancel),
    };
    if config.tiles.is_some() {
        let run = crate::tiled::TiledRun {
            output: &args.output,
            shard: args.shard,
            merge: args.merge,
            prepare: args.prepare,
        };
        crate::tiled::run_tiled(&run, &config, &scene, control)?;
        println!("total: {}", secs(total.elapsed()));
        return Ok(());
    }
    if args.shard.is_some() || args.merge || args.prepare {
        bail!(
            "--shard, --merge and --prepare split a tiled bake: the config needs a [tiles] section"
        );
    }
    let mut done = match irv_bake::bake(&config, &scene, control) {
        Err(BakeError::Cancelled) => {
            eprintln!();
            bail!("cancelled: nothing was written");
        }
        r => r?,
    };
    // What the path samples add: the volume's size without them (taken out and put
    // back, not copied).
    let path_report = match done.path.clone() {
        None => None,
        Some(p) => {
            let volume = done.volume_mut();
            let samples = volume.path.take();
            let volume_bytes = irv_format::to_bytes(volume).map(|b| b.len());
            volume.path = samples;
            let volume_bytes = volume_bytes.context("encoding the volume")?;
            Some((p.settings, p.span.0, p.span.1, volume_bytes))
        }
    };
    let bake = done.grid();
    let octree = done.octree();
    let t = Instant::now();
    let bytes = irv_format::to_bytes(&bake.volume).context("encoding the volume")?;
    write_atomically(&args.output, &bytes)?;
    let write_time = t.elapsed();
    let rays_per_s = bake.rays as f64 / bake.trace_time.as_secs_f64().max(1e-9);
    for w in &bake.warnings {
        eprintln!("irv: warning: {w}");
    }
    println!("wrote {} ({} bytes)", args.output.display(), bytes.len());
    println!(
        "backend: {}{}{}",
        bake.backend,
        match bake.backend_stats.map(|s| (s.trace_time, s.project_time)) {
            Some((Some(t), Some(p))) => format!(
                "; device time (timestamps): path tracing {}, projection {}",
                secs(t),
                secs(p)
            ),
            Some((Some(t), None)) => {
                format!("; device time (timestamps): path tracing {}", secs(t))
            }
            _ => String::new(),
        },
        bake.backend_stats.map_or(String::new(), |s| format!(
            "; host: device setup and uploads {}",
            secs(s.setup_time)
        ))
    );
    match &octree {
        None => println!(
            "probes: {} ({} x {} x {}), {} relocated, {} dilated, {} invalid",
            bake.probes,
            bake.volume.root_dims[0] + 1,
            bake.volume.root_dims[1] + 1,
            bake.volume.root_dims[2] + 1,
            bake.relocated,
            bake.dilated,
            bake.invalid
        ),
        Some(o) => print_octree_summary(bake, o),
    }
    print_unreachable(&bake.unreachable);
    print_runtime_lights(&bake.volume.metadata.runtime_lights);
    if let Some(vis) = &bake.volume.visibility {
        println!(
            "visibility: {} leaves with geometry carry a lattice of {}^3 points (no light from behind their surfaces)",
            vis.leaves.len(),
            vis.side as u32 + 1
        );
    }
    if let Some((p, t0, t1, volume_bytes)) = path_report {
        let path_bytes = bytes.len() - volume_bytes;
        println!(
            "path: {} samples over {t0}..{t1} s{}, {path_bytes} bytes ({:.1} % of the volume's {volume_bytes})",
            p.samples,
            p.gradient_step
                .map_or(String::new(), |h| format!(" with gradients (h = {h} m)")),
            100.0 * path_bytes as f64 / volume_bytes as f64
        );
    }
    let traced = octree.as_ref().map_or(bake.probes, |o| o.traced_samples);
    println!(
        "rays: {} ({:.2} M rays/s, {:.0} probes/s)",
        bake.rays,
        rays_per_s / 1e6,
        traced as f64 / bake.trace_time.as_secs_f64().max(1e-9)
    );
    // What dropping bands would cost: relative irradiance error of keeping fewer.
    println!(
        "bands: truncation error {} (baked {}, kept {})",
        bake.band_errors
            .iter()
            .enumerate()
            .map(|(b, e)| format!("{} bands {:.4}", b + 1, e))
            .collect::<Vec<_>>()
            .join(", "),
        octree.as_ref().map_or(bake.volume.bands, |o| o.baked_bands),
        bake.volume.bands
    );
    println!(
        "probe noise (relative standard error, an upper estimate from each probe's own rays; the radiance cache's not included): mean {:.4}, max {:.4}",
        bake.noise.mean, bake.noise.max
    );
    if let Some(target) = settings.probe.noise_target {
        println!(
            "noise target {target}: {} probes over it traced again at {} rays",
            bake.noisy.samples,
            settings.probe.noisy_probe_rays()
        );
    }
    if settings.probe.path.firefly_clamp.is_some() {
        println!(
            "firefly clamp removed {:.3} % of the energy",
            100.0 * bake.clamped_fraction
        );
    }
    if let Some(g) = &bake.volume.gradients {
        println!(
            "gradients: {} of {} probes ({} s)",
            g.samples.len(),
            bake.probes,
            secs(bake.gradient_time).trim_end_matches(" s")
        );
    }
    if let Some(o) = &octree {
        println!(
            "time: heuristics {}, octree {}",
            secs(o.heuristic_time),
            secs(o.tree_time)
        );
    }
    if let Some(c) = &bake.cache {
        println!(
            "radiance cache: {} records {:.3} m apart ({} unusable: under or inside geometry; {} beside a face standing on their surface, kept to their side of it), {} gather rays each, {} bounces, {} rays",
            c.records, c.texel, c.unusable, c.walled, c.rays_per_record, c.passes, c.rays
        );
    }
    println!(
        "time: load {}, bvh {}, cache {}, trace {}, relocate/dilate {}, gradients {}, write {}, total {}",
        secs(load_time),
        secs(done.bvh_time),
        secs(bake.cache_time),
        secs(bake.trace_time),
        secs(bake.fix_time),
        secs(bake.gradient_time),
        secs(write_time),
        secs(total.elapsed())
    );
    Ok(())
}

/// Where the samples nobody can reach are: how many, and the largest groups' boxes.
fn print_runtime_lights(lights: &[irv_format::RuntimeLight]) {
    let suns = lights
        .iter()
        .filter(|l| matches!(l, irv_format::RuntimeLight::Directional { .. }))
        .count();
    if suns > 0 {
        println!(
            "lights: {suns} directional light{} left to the renderer (its bounces are baked; \
             `[lights] directional = \"baked\"` bakes its direct light too)",
            if suns == 1 { "" } else { "s" }
        );
    }
}

fn print_unreachable(regions: &[irv_bake::fixup::UnreachableRegion]) {
    if regions.is_empty() {
        return;
    }
    let samples: usize = regions.iter().map(|r| r.samples).sum();
    let v = |p: Vec3| format!("({:.2}, {:.2}, {:.2})", p.x, p.y, p.z);
    let shown: Vec<String> = regions
        .iter()
        .take(3)
        .map(|r| format!("{} from {} to {}", r.samples, v(r.min), v(r.max)))
        .collect();
    println!(
        "unreachable: {samples} samples in {} groups received no light and are walled off from those that did (blended only where nothing else has weight; a bake box around the playable space leaves them out): {}{}",
        regions.len(),
        shown.join("; "),
        if regions.len() > 3 { "; ..." } else { "" }
    );
}

fn print_octree_summary(bake: &irv_bake::place::grid::GridBake, o: &OctreeBake) {
    let v = &bake.volume;
    let list = |xs: &[usize]| {
        xs.iter()
            .enumerate()
            .map(|(l, n)| format!("L{l} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!(
        "probes: {} in an octree of {} x {} x {} root cells, {} levels ({} positions traced, error tests included), {} relocated, {} dilated, {} invalid",
        bake.probes,
        v.root_dims[0],
        v.root_dims[1],
        v.root_dims[2],
        v.max_level,
        o.traced_samples,
        bake.relocated,
        bake.dilated,
        bake.invalid
    );
    println!("samples per level: {}", list(&o.samples_per_level));
    println!("leaves per level: {}", list(&o.leaves_per_level));
    println!(
        "estimated interpolation error beyond the samples' noise (relative, at {} tested leaves' child points): mean {:.4}, max {:.4}",
        o.tested_leaves, o.error_mean, o.error_max
    );
    if o.gradient_samples + o.gradients_dropped > 0 {
        println!(
            "gradients stored for {} samples, dropped for {} (no gain), {} evaluations shared with traced samples",
            o.gradient_samples, o.gradients_dropped, o.gradient_shared
        );
    }
    let coeff_bytes = v.positions.len() * (v.bands as usize).pow(2) * 12;
    let gradient_bytes = v
        .gradients
        .as_ref()
        .map_or(0, |g| g.values.len() * 4 + g.samples.len() * 4);
    println!(
        "bytes: nodes {}, links {}, positions {}, coefficients {}, gradients {}, validity {}",
        v.nodes.len() * 48,
        v.links.len() * 16,
        v.positions.len() * 12,
        coeff_bytes,
        gradient_bytes,
        v.validity.len()
    );
}

pub(crate) fn run_reference(args: &ReferenceArgs) -> Result<()> {
    let mut config = load_config(args.config.as_deref())?;
    if let Some(b) = args.bounces {
        config.probes.path.bounces = b;
    }
    let (scene, bvh, _, _) = load_scene(&args.scene)?;
    let points = read_vectors(&args.points)?;
    let settings = config.grid_settings(config.sky()?);
    let tracer = settings.probe.tracer(&scene, &bvh);
    let cancel = interrupt_flag();
    let control = BakeControl {
        threads: config.run.threads,
        progress: None,
        cancel: Some(&cancel),
    };
    let mut cpu = CpuBackend::new(&tracer)?;
    let sh = trace_points(&mut cpu, &points, args.bands, args.rays, control)?;
    let rows: Vec<Row> = points
        .iter()
        .zip(sh)
        .map(|(p, c)| Row {
            p: p.to_array(),
            sh: c.chunks_exact(3).map(|v| [v[0], v[1], v[2]]).collect(),
            irradiance: None,
        })
        .collect();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        for r in &rows {
            println!("{:?}: L0 {:?}", Vec3::from_array(r.p), r.sh[0]);
        }
    }
    Ok(())
}
