//! The offline baker: glTF scenes in, path-traced SH probes out.
//!
//! The crate is layered; each layer imports only the layers listed before it:
//!
//! - [`error`](BakeError) and [`control`]: the error type; threads, progress,
//!   cancellation and the deterministic parallel loop.
//! - [`scene`]: data in. glTF import into world-space triangles, Lambertian materials,
//!   punctual lights, the bake box ([`scene::sky`], [`scene::animation`]), with the
//!   units and bad-input rules.
//! - [`accel`]: the flattened BVH and its 8-wide form (layouts documented; the CPU
//!   walks the wide one, the Vulkan backend uploads the binary one unchanged) with
//!   watertight closest- and any-hit queries and ulp ray offsets.
//! - [`trace`]: [`TraceBackend`] and its backends: the path tracer
//!   ([`trace::integrator`]) on the CPU ([`trace::cpu`]) or in Vulkan compute
//!   ([`trace::vulkan`]), and the lost-device policy ([`trace::fallback`]).
//! - [`fixup`]: the passes every strategy shares: validity, relocation, dilation,
//!   gradients, band errors, encoding.
//! - [`place`]: where samples go: uniform grids ([`place::grid`]), adaptive octrees
//!   ([`place::octree`]), animation paths ([`place::path`]) and given points
//!   ([`place::points`], for `irv reference`).
//! - [`prt`]: PRT transfer vectors of meshes in object space.
//! - [`config`]: the TOML bake configuration ([`BakeConfig`]).
//! - [`tiles`]: the bake box split into tiles, baked one by one or in shards.
//! - [`bake`]: the one call that bakes a scene as a config says.

pub mod accel;
pub mod config;
pub mod control;
mod error;
pub mod fixup;
pub mod place;
pub mod prt;
pub mod scene;
pub mod tiles;
pub mod trace;

pub use accel::{
    Bvh, BvhNode, BvhTriangle, Hit, WideNode, offset_ray_origin, triangle_overlaps_box,
};
pub use config::BakeConfig;
pub use control::{BakeControl, Progress};
pub use error::{BakeError, DeviceError, ImportError, SettingsError};
pub use fixup::{InvalidProbes, ValiditySettings};
pub use place::grid::{GridBake, GridSettings};
pub use place::octree::{OctreeBake, OctreeSettings};
pub use scene::sky::Sky;
pub use scene::{
    Aabb, Alpha, ImportReport, Light, Material, ObjectMesh, Scene, SceneCamera, Texture,
    TextureRef, Triangle, Wrap, load_node_path, load_object_meshes,
};
pub use trace::{Backend, TraceBackend};

use std::time::{Duration, Instant};

/// What [`bake`] made: the volume, how it was laid out, and the path samples in it.
#[derive(Clone, Debug, PartialEq)]
pub struct Bake {
    /// The layout the config chose, with its report.
    pub layout: Layout,
    /// The path samples stored in the volume, when the config has a `[path]`.
    pub path: Option<PathBake>,
    /// Time building the BVH.
    pub bvh_time: Duration,
}

/// How the samples were laid out.
#[derive(Clone, Debug, PartialEq)]
pub enum Layout {
    /// A uniform grid (`octree.max_level = 0`).
    Grid(GridBake),
    /// An adaptive octree.
    Octree(OctreeBake),
}

/// What sampling the animation path did.
#[derive(Clone, Debug, PartialEq)]
pub struct PathBake {
    /// How it was sampled.
    pub settings: place::path::PathSampleSettings,
    /// The path's first and last key time.
    pub span: (f32, f32),
}

impl Bake {
    /// The volume and what tracing it did (an octree's [`OctreeBake::bake`]).
    pub fn grid(&self) -> &GridBake {
        match &self.layout {
            Layout::Grid(g) => g,
            Layout::Octree(o) => &o.bake,
        }
    }

    /// The octree's report, when the bake was adaptive.
    pub fn octree(&self) -> Option<&OctreeBake> {
        match &self.layout {
            Layout::Grid(_) => None,
            Layout::Octree(o) => Some(o),
        }
    }

    /// The volume, ready for `irv_format::to_bytes`.
    pub fn volume(&self) -> &irv_format::VolumeData {
        &self.grid().volume
    }

    /// The volume, to change before writing it.
    pub fn volume_mut(&mut self) -> &mut irv_format::VolumeData {
        match &mut self.layout {
            Layout::Grid(g) => &mut g.volume,
            Layout::Octree(o) => &mut o.bake.volume,
        }
    }
}

/// Bakes `scene` as `config` says: the bake box, a uniform grid or an adaptive octree,
/// probes on the backend `config.run.backend` names, and the animation path's samples
/// when there is a `[path]` (a node's animation is read from `scene.path`).
pub fn bake(
    config: &BakeConfig,
    scene: &Scene,
    control: BakeControl<'_>,
) -> Result<Bake, BakeError> {
    if config.tiles.is_some() {
        return Err(BakeError::settings(
            "the config has [tiles]: bake each tile (bake_tile over a tiles::TilePlan)",
        ));
    }
    let t = Instant::now();
    let bvh = Bvh::build(&scene.triangles);
    let bvh_time = t.elapsed();
    let settings = config.grid_settings(config.sky()?);
    let (bounds, _) = config.bake_box(scene);
    let layout = match config.octree_settings() {
        Some(o) => Layout::Octree(place::octree::bake_octree(
            scene, &bvh, bounds, &settings, &o, control,
        )?),
        None => Layout::Grid(place::grid::bake_grid(
            scene, &bvh, bounds, &settings, control,
        )?),
    };
    let mut done = Bake {
        layout,
        path: None,
        bvh_time,
    };
    done.path = match config.path(&scene.path)? {
        None => None,
        Some((walk, path_settings)) => {
            let tracer = settings
                .probe
                .bake_tracer(scene, &bvh, settings.spacing, control)?;
            // A path holds a few hundred probes at most: the CPU traces them, whatever
            // traced the volume.
            let mut cpu = trace::cpu::CpuBackend::new(&tracer)?;
            let samples = place::path::bake_path(&mut cpu, &bvh, &walk, &path_settings, control)?;
            done.volume_mut().path = Some(samples);
            Some(PathBake {
                settings: path_settings,
                span: walk.span(),
            })
        }
    };
    Ok(done)
}

/// Bakes tile `t` of `plan` as `config` says: [`bake_tiles`] of one tile.
pub fn bake_tile(
    config: &BakeConfig,
    scene: &Scene,
    bvh: &Bvh,
    plan: &tiles::TilePlan,
    t: usize,
    control: BakeControl<'_>,
) -> Result<Bake, BakeError> {
    let mut out = None;
    let inputs = TileInputs {
        config,
        scene,
        bvh,
        plan,
    };
    bake_tiles(&inputs, &[t], CacheSource::Solve, control, |_, bake| {
        out = Some(bake);
        Ok(())
    })?;
    out.ok_or_else(|| BakeError::settings(format!("no tile {t} in the plan")))
}

/// What a tiled bake bakes from: the config, the scene, its BVH and the plan of tiles.
#[derive(Clone, Copy)]
pub struct TileInputs<'a> {
    /// The config, with its `[tiles]`.
    pub config: &'a BakeConfig,
    /// The scene.
    pub scene: &'a Scene,
    /// Its BVH.
    pub bvh: &'a Bvh,
    /// The tiles.
    pub plan: &'a tiles::TilePlan,
}

/// Where a tiled bake's radiance cache comes from.
#[derive(Clone, Debug)]
pub enum CacheSource {
    /// Solved here, once for every tile baked.
    Solve,
    /// Solved before ([`solve_tile_cache`], saved and read back): what solving gives,
    /// `None` where the config has no cache.
    Given(Option<trace::cache::RadianceCache>),
}

/// The radiance cache every tile of `config`'s bake reads (`None` where it has none),
/// solved once, for shards to share ([`CacheSource::Given`]).
pub fn solve_tile_cache(
    config: &BakeConfig,
    scene: &Scene,
    bvh: &Bvh,
    control: BakeControl<'_>,
) -> Result<Option<trace::cache::RadianceCache>, BakeError> {
    let settings = config.grid_settings(config.sky()?);
    settings
        .probe
        .solve_cache(scene, bvh, settings.spacing, control)
}

/// Bakes the tiles `which` of `inputs.plan` as its config says, in that order, handing
/// each to `done` as it finishes (so a caller writes it and memory holds one tile at a
/// time): a grid or an octree over the tile's root cells, every sample traced against
/// the whole scene with one radiance cache for all of them (solved here or given), its
/// metadata naming the tile and the settings hash ([`tiles::TilePlan::is_current`]).
pub fn bake_tiles(
    inputs: &TileInputs<'_>,
    which: &[usize],
    cache: CacheSource,
    control: BakeControl<'_>,
    mut done: impl FnMut(usize, Bake) -> Result<(), BakeError>,
) -> Result<(), BakeError> {
    let TileInputs {
        config,
        scene,
        bvh,
        plan,
    } = *inputs;
    if let Some(&t) = which.iter().find(|&&t| t >= plan.tiles.len()) {
        return Err(BakeError::settings(format!(
            "no tile {t} in a plan of {}",
            plan.tiles.len()
        )));
    }
    if which.is_empty() {
        return Ok(());
    }
    let settings = config.grid_settings(config.sky()?);
    let octree = config.octree_settings();
    let cache = match cache {
        CacheSource::Solve => settings
            .probe
            .solve_cache(scene, bvh, settings.spacing, control)?,
        CacheSource::Given(c) => c,
    };
    let tracer = settings.probe.bake_tracer_with(scene, bvh, cache)?;
    for &t in which {
        let tile = &plan.tiles[t];
        let layout = match &octree {
            Some(o) => Layout::Octree(place::octree::bake_octree_tile(
                scene,
                bvh,
                &tile.frame,
                &settings,
                o,
                &tracer,
                control,
            )?),
            None => Layout::Grid(place::grid::bake_grid_tile(
                scene,
                bvh,
                &tile.frame,
                &settings,
                &tracer,
                control,
            )?),
        };
        let mut bake = Bake {
            layout,
            path: None,
            bvh_time: Duration::ZERO,
        };
        let meta = &mut bake.volume_mut().metadata.settings;
        meta.insert("tile_index".into(), serde_json::json!(tile.index));
        meta.insert(
            "tile_settings_hash".into(),
            serde_json::json!(format!("{:016x}", plan.settings_hash)),
        );
        done(t, bake)?;
    }
    Ok(())
}
