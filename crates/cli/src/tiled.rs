//! `irv bake` of a config with `[tiles]`: each tile a volume file beside the tile index
//! (`-o DIR/NAME.irvset`), baked all at once, or a shard at a time (`--shard I/N`) and
//! merged (`--merge`); a tile already baked with the same scene and settings is kept, so
//! a killed bake resumes where it stopped. `--prepare` solves the radiance cache once
//! (`DIR/NAME.cache`) for every shard to read.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use irv_bake::control::BakeControl;
use irv_bake::tiles::TilePlan;
use irv_bake::trace::cache::RadianceCache;
use irv_bake::{Aabb, BakeConfig, BakeError, Bvh, CacheSource, Scene, TileInputs};
use irv_format::tileset::{TILESET_FORMAT, TILESET_VERSION};
use irv_format::{AlignedBytes, TileBounds, TileEntry, TileSet, Volume};
use irv_sh::glam::Vec3;

use crate::bake::write_atomically;

/// `--shard I/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Shard {
    pub(crate) index: u32,
    pub(crate) count: u32,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}`: expected I/N, e.g. 0/4"))?;
        let parse = |v: &str| {
            v.trim()
                .parse::<u32>()
                .map_err(|e| format!("`{s}`: {v}: {e}"))
        };
        let (index, count) = (parse(i)?, parse(n)?);
        if count == 0 || index >= count {
            return Err(format!(
                "`{s}`: the shard must be below the count (0/{count} .. {}/{count})",
                count.saturating_sub(1)
            ));
        }
        Ok(Self { index, count })
    }
}

/// What the tiled bake is asked to do.
pub(crate) struct TiledRun<'a> {
    pub(crate) output: &'a Path,
    pub(crate) shard: Option<Shard>,
    pub(crate) merge: bool,
    pub(crate) prepare: bool,
}

/// Where `--prepare` saves the radiance cache for the shards of the set at `output`.
fn cache_path(output: &Path) -> PathBuf {
    output.with_extension("cache")
}

/// Where tile `index` of the set written to `output` lives.
fn tile_path(output: &Path, index: [u32; 3]) -> Result<PathBuf> {
    let stem = output
        .file_stem()
        .and_then(|s| s.to_str())
        .context("the tile index's name is not UTF-8")?;
    let [x, y, z] = index;
    Ok(output.with_file_name(format!("{stem}.{x}_{y}_{z}.irv")))
}

/// The tile file at `path` if it is tile `t` of `plan` (valid, same scene, settings,
/// index and bounds): its entry for the index, and its metadata's settings.
fn finished_tile(
    plan: &TilePlan,
    t: usize,
    path: &Path,
) -> Option<(
    TileEntry,
    std::collections::BTreeMap<String, serde_json::Value>,
)> {
    let bytes = AlignedBytes::read_file(path).ok()?;
    let volume = Volume::from_bytes(bytes.as_bytes()).ok()?;
    let r = volume.record();
    let bounds = Aabb {
        min: Vec3::from_array(r.bounds_min),
        max: Vec3::from_array(r.bounds_max),
    };
    if !plan.is_current(t, volume.metadata(), bounds) {
        return None;
    }
    let entry = TileEntry {
        index: plan.tiles[t].index,
        file: path.file_name()?.to_str()?.to_owned(),
        bounds: TileBounds {
            min: r.bounds_min,
            max: r.bounds_max,
        },
        bytes: bytes.as_bytes().len() as u64,
        crc32c: TileEntry::crc_of(bytes.as_bytes()),
    };
    Some((entry, volume.metadata().settings.clone()))
}

/// Bakes the tiles `run` asks for and, unless it is one shard's share, writes the index.
pub(crate) fn run_tiled(
    run: &TiledRun<'_>,
    config: &BakeConfig,
    scene: &Scene,
    control: BakeControl<'_>,
) -> Result<()> {
    if run.output.extension().and_then(|e| e.to_str()) != Some("irvset") {
        bail!(
            "{}: a tiled bake writes a tile index: name it DIR/NAME.irvset (the tiles go beside it)",
            run.output.display()
        );
    }
    // The folder the tiles and the index go to (shards may start before anyone made it).
    if let Some(dir) = run.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let bvh = Bvh::build(&scene.triangles);
    let plan = TilePlan::new(config, scene, &bvh)?;
    if run.prepare {
        return prepare(run.output, config, scene, &bvh, &plan, control);
    }
    let [nx, ny, nz] = plan.tiles_per_axis;
    let mine: Vec<usize> = match (run.shard, run.merge) {
        (_, true) => Vec::new(),
        (Some(s), false) => plan.shard(s.index, s.count)?,
        (None, false) => (0..plan.tiles.len()).collect(),
    };
    eprintln!(
        "tiles: {nx} x {ny} x {nz} = {} of {:?} root cells over {} to {}{}",
        plan.tiles.len(),
        plan.root_cells_per_tile,
        plan.bounds.min,
        plan.bounds.max,
        match (run.shard, run.merge) {
            (_, true) => "; merging".to_owned(),
            (Some(s), _) => format!("; shard {}/{}: {} tiles", s.index, s.count, mine.len()),
            (None, _) => String::new(),
        }
    );
    let (mut baked, mut kept) = (0usize, 0usize);
    let start = Instant::now();
    let label =
        |k: usize, t: usize| format!("tile {:?} ({}/{})", plan.tiles[t].index, k + 1, mine.len());
    let mut todo = Vec::with_capacity(mine.len());
    for (k, &t) in mine.iter().enumerate() {
        let path = tile_path(run.output, plan.tiles[t].index)?;
        if finished_tile(&plan, t, &path).is_some() {
            println!(
                "{}: kept {} (baked with this scene and these settings)",
                label(k, t),
                path.display()
            );
            kept += 1;
        } else {
            todo.push((k, t));
        }
    }
    let which: Vec<usize> = todo.iter().map(|&(_, t)| t).collect();
    let cache = if which.is_empty() {
        CacheSource::Given(None)
    } else {
        prepared_cache(run.output, &plan, scene)
    };
    let mut failed: Option<anyhow::Error> = None;
    let mut since = Instant::now();
    let inputs = TileInputs {
        config,
        scene,
        bvh: &bvh,
        plan: &plan,
    };
    let result = irv_bake::bake_tiles(&inputs, &which, cache, control, |t, bake| {
        let k = todo.iter().find(|&&(_, u)| u == t).map_or(0, |&(k, _)| k);
        let label = label(k, t);
        let written = tile_path(run.output, plan.tiles[t].index).and_then(|path| {
            let bytes = irv_format::to_bytes(bake.volume()).context("encoding the tile")?;
            write_atomically(&path, &bytes)?;
            Ok((path, bytes.len()))
        });
        match written {
            Ok((path, len)) => {
                for w in &bake.grid().warnings {
                    eprintln!("irv: warning: {label}: {w}");
                }
                println!(
                    "{label}: baked {} samples in {:.2} s, wrote {} ({len} bytes)",
                    bake.grid().probes,
                    since.elapsed().as_secs_f64(),
                    path.display(),
                );
                baked += 1;
                since = Instant::now();
                Ok(())
            }
            Err(e) => {
                failed = Some(e.context(label));
                // Stops the loop; the error above is the one reported.
                Err(BakeError::Cancelled)
            }
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    match result {
        Err(BakeError::Cancelled) => {
            eprintln!();
            bail!(
                "cancelled: {baked} tiles baked, {kept} kept; the rest is not written (run it again to resume)"
            );
        }
        r => r?,
    }
    if !mine.is_empty() {
        println!(
            "tiles: {baked} baked, {kept} kept, in {:.2} s",
            start.elapsed().as_secs_f64()
        );
    }
    if run.shard.is_some() && !run.merge {
        println!(
            "shard done; when every shard has finished, `--merge` writes {}",
            run.output.display()
        );
        return Ok(());
    }
    write_index(&plan, run.output)
}

/// Solves the radiance cache every tile reads and saves it beside the index, for the
/// shards to read instead of each solving it.
fn prepare(
    output: &Path,
    config: &BakeConfig,
    scene: &Scene,
    bvh: &Bvh,
    plan: &TilePlan,
    control: BakeControl<'_>,
) -> Result<()> {
    let t = Instant::now();
    let cache = match irv_bake::solve_tile_cache(config, scene, bvh, control) {
        Err(BakeError::Cancelled) => bail!("cancelled: nothing was written"),
        r => r?,
    };
    let Some(cache) = cache else {
        println!("the config's probes read no radiance cache: nothing to prepare");
        return Ok(());
    };
    let path = cache_path(output);
    let bytes = cache.to_bytes(plan.cache_key());
    write_atomically(&path, &bytes)?;
    println!(
        "radiance cache: {} records solved in {:.2} s, wrote {} ({} bytes); shards read it",
        cache.stats().records,
        t.elapsed().as_secs_f64(),
        path.display(),
        bytes.len()
    );
    Ok(())
}

/// The cache `--prepare` saved for this plan, or [`CacheSource::Solve`] (saying why).
fn prepared_cache(output: &Path, plan: &TilePlan, scene: &Scene) -> CacheSource {
    let path = cache_path(output);
    let Ok(bytes) = std::fs::read(&path) else {
        return CacheSource::Solve;
    };
    match RadianceCache::from_bytes(&bytes, plan.cache_key(), scene.triangles.len()) {
        Some(cache) => {
            eprintln!("radiance cache: read from {}", path.display());
            CacheSource::Given(Some(cache))
        }
        None => {
            eprintln!(
                "radiance cache: {} was solved for another scene or settings (or is damaged); solving it here",
                path.display()
            );
            CacheSource::Solve
        }
    }
}

/// Writes the index from the finished tiles, or fails naming those missing or stale.
fn write_index(plan: &TilePlan, output: &Path) -> Result<()> {
    let mut entries = Vec::with_capacity(plan.tiles.len());
    let mut missing = Vec::new();
    let mut common: Option<std::collections::BTreeMap<String, serde_json::Value>> = None;
    for (t, tile) in plan.tiles.iter().enumerate() {
        let path = tile_path(output, tile.index)?;
        match finished_tile(plan, t, &path) {
            Some((entry, settings)) => {
                entries.push(entry);
                // The settings every tile shares (not a tile's index or error estimates).
                common = Some(match common {
                    None => settings,
                    Some(mut c) => {
                        c.retain(|k, v| settings.get(k) == Some(v));
                        c
                    }
                });
            }
            None => missing.push(path),
        }
    }
    if !missing.is_empty() {
        let names: Vec<String> = missing
            .iter()
            .take(8)
            .map(|p| p.display().to_string())
            .collect();
        bail!(
            "{} of {} tiles are missing or were baked with another scene or settings: {}{}; bake them (irv bake with --shard, or without it) and merge again",
            missing.len(),
            plan.tiles.len(),
            names.join(", "),
            if missing.len() > names.len() {
                ", ..."
            } else {
                ""
            }
        );
    }
    let set = TileSet {
        format: TILESET_FORMAT.to_owned(),
        version: TILESET_VERSION,
        generator: format!("irv-bake {}", env!("CARGO_PKG_VERSION")),
        scene_hash: format!("{:016x}", plan.scene_hash),
        settings_hash: format!("{:016x}", plan.settings_hash),
        settings: common.unwrap_or_default(),
        bounds: TileBounds {
            min: plan.bounds.min.to_array(),
            max: plan.bounds.max.to_array(),
        },
        tiles_per_axis: plan.tiles_per_axis,
        tiles: entries,
    };
    let text = set.to_json().context("the tile index")?;
    write_atomically(output, text.as_bytes())?;
    let bytes: u64 = set.tiles.iter().map(|t| t.bytes).sum();
    println!(
        "wrote {} ({} tiles, {bytes} bytes of volumes)",
        output.display(),
        set.tiles.len()
    );
    Ok(())
}
