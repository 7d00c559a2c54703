//! The bake configuration file (TOML). Every key is optional; what is left out takes the
//! default shown here (`crates/bake/default-bake.toml`, which a test checks against the
//! code), and that is also what `irv bake` uses without `--config`:
//!
//! ```toml
#![doc = include_str!("../default-bake.toml")]
//! ```
//!
//! Unknown keys are errors (a misspelt key would otherwise be silently ignored).
//!
//! Sections are the settings types themselves: `[grid]` is [`GridSettings`] (its own
//! keys), `[probes]` [`ProbeSettings`], `[validity]` [`ValiditySettings`], `[octree]`
//! [`OctreeSettings`], `[lights]` [`LightSettings`]. `[sky]` names files, which [`BakeConfig::sky`] loads, and
//! [`BakeConfig::grid_settings`] puts the grid's parts together.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use irv_sh::glam::Vec3;
use serde::Deserialize;

use crate::BakeError;
use crate::error::{ImportError, SettingsError};
use crate::fixup::validity::ValiditySettings;
use crate::place::grid::GridSettings;
use crate::place::octree::OctreeSettings;
use crate::place::path::PathSampleSettings;
use crate::scene::animation::AnimationPath;
use crate::scene::sky::Sky;
use crate::scene::{Aabb, Scene};
use crate::trace::probe::{CacheSettings, LightSettings, ProbeSettings};

/// A parsed bake configuration; see the module docs for the file format. Its
/// [`Default`], each section its settings type's, is what `irv bake` uses without
/// `--config` (`default-bake.toml`): an adaptive octree, 0.25 m finest in 1 m root cells.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BakeConfig {
    /// `[grid]`: spacing, bands, gradients and encoding; the rest of the
    /// [`GridSettings`] comes from `[probes]`, `[validity]`, `[sky]` and `[run]`
    /// ([`grid_settings`](Self::grid_settings)).
    pub grid: GridSettings,
    /// Adaptive refinement (`max_level = 0`: a uniform grid instead).
    pub octree: OctreeSettings,
    /// Per-probe tracing (the sky is `[sky]`).
    pub probes: ProbeSettings,
    /// The surface radiance cache probe rays read.
    pub cache: CacheSettings,
    /// Probes inside geometry.
    pub validity: ValiditySettings,
    /// What escaping rays see.
    pub sky: SkyConfig,
    /// Which lights' direct light the renderer draws instead of the probes.
    pub lights: LightSettings,
    /// The box to fill (overrides the scene's).
    pub bake_box: Option<BoxConfig>,
    /// How the bake runs.
    pub run: RunConfig,
    /// Lighting sampled along an animation path too (stored in the volume file).
    pub path: Option<PathConfig>,
    /// The bake split into tiles, each its own volume file ([`crate::tiles`]).
    pub tiles: Option<TilesConfig>,
    /// Directory relative paths are resolved against (the config file's).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// `[sky]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SkyConfig {
    /// Constant radiance (cd/m²) when there is no map.
    pub color: [f32; 3],
    /// Environment map, relative to the config file.
    pub map: Option<PathBuf>,
    /// Scale of the map or colour.
    pub intensity: f32,
}

/// `[bake_box]`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxConfig {
    /// Minimum corner.
    pub min: [f32; 3],
    /// Maximum corner.
    pub max: [f32; 3],
}

/// `[path]`: samples along an animation path, from a glTF node's translation
/// animation or a polyline.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PathConfig {
    /// A glTF node whose translation animation is the path.
    pub node: Option<String>,
    /// Or a polyline, walked at constant speed.
    pub points: Option<Vec<[f32; 3]>>,
    /// Seconds the polyline takes.
    pub duration: f32,
    /// Evenly timed samples over the path.
    pub samples: u32,
    /// Gradient step in metres (0: no gradients).
    pub gradient_step: f32,
}

impl Default for PathConfig {
    fn default() -> Self {
        Self {
            node: None,
            points: None,
            duration: 10.0,
            samples: 64,
            gradient_step: 0.1,
        }
    }
}

/// `[tiles]`: the bake box split into tiles of about `size` metres, each its own
/// volume file, named by a tile index (`.irvset`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TilesConfig {
    /// A tile's edge (metres), rounded to a whole number of root cells (`spacing ·
    /// 2^max_level`), at least one.
    pub size: f32,
}

/// `[run]`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Worker threads, 0 = all cores.
    pub threads: usize,
    /// What traces the probes. Not a file key: the caller chooses (`irv bake
    /// --backend`), since the file describes the scene's bake, not the machine.
    #[serde(skip)]
    pub backend: crate::trace::Backend,
}

impl Default for SkyConfig {
    fn default() -> Self {
        Self {
            color: [0.0; 3],
            map: None,
            intensity: 1.0,
        }
    }
}

impl BakeConfig {
    /// Reads and parses a config file; relative paths in it resolve against its directory.
    pub fn load(path: &Path) -> Result<Self, BakeError> {
        let text = std::fs::read_to_string(path).map_err(|source| BakeError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
        Self::parse(&text, base).map_err(|e| match e {
            BakeError::Settings(SettingsError::Parse { path: None, source }) => {
                BakeError::Settings(SettingsError::Parse {
                    path: Some(path.to_path_buf()),
                    source,
                })
            }
            BakeError::Settings(e) => BakeError::Settings(SettingsError::InFile {
                path: path.to_path_buf(),
                source: Box::new(e),
            }),
            e => e,
        })
    }

    /// Parses config text; `base_dir` is where relative paths point from.
    pub fn parse(text: &str, base_dir: PathBuf) -> Result<Self, BakeError> {
        let mut c: BakeConfig =
            toml::from_str(text).map_err(|source| SettingsError::Parse { path: None, source })?;
        c.base_dir = base_dir;
        c.check()?;
        Ok(c)
    }

    fn check(&self) -> Result<(), BakeError> {
        let bad = |what: String| Err(BakeError::settings(what));
        let s = &self.sky;
        if !s.color.iter().all(|c| c.is_finite() && *c >= 0.0) {
            return bad(format!(
                "sky.color {:?} must be finite and non-negative",
                s.color
            ));
        }
        if !(s.intensity.is_finite() && s.intensity >= 0.0) {
            return bad(format!(
                "sky.intensity {} must be finite and non-negative",
                s.intensity
            ));
        }
        if let Some(c) = self.probes.path.firefly_clamp
            && !(c.is_finite() && c > 0.0)
        {
            return bad(format!(
                "probes.firefly_clamp {c} must be a positive radiance"
            ));
        }
        let v = &self.validity;
        if !(0.0..=1.0).contains(&v.max_back_face_fraction) {
            return bad(format!(
                "validity.max_back_face_fraction {} outside 0..=1",
                v.max_back_face_fraction
            ));
        }
        if !(v.max_relocation.is_finite() && v.max_relocation >= 0.0) {
            return bad(format!(
                "validity.max_relocation {} must be >= 0",
                v.max_relocation
            ));
        }
        if let Some(p) = &self.path {
            match (&p.node, &p.points) {
                (Some(_), None) | (None, Some(_)) => {}
                _ => return bad("path: give either node or points".into()),
            }
            if !(p.gradient_step.is_finite() && p.gradient_step >= 0.0) {
                return bad(format!(
                    "path.gradient_step {} must be >= 0 metres",
                    p.gradient_step
                ));
            }
        }
        if let Some(t) = &self.tiles {
            if !(t.size.is_finite() && t.size > 0.0) {
                return bad(format!("tiles.size {} must be a positive length", t.size));
            }
            if self.path.is_some() {
                return bad("a [path] is stored in one volume; a tiled bake cannot hold it".into());
            }
        }
        if let Some(b) = &self.bake_box {
            let (min, max) = (Vec3::from_array(b.min), Vec3::from_array(b.max));
            if !(min.is_finite() && max.is_finite() && min.cmplt(max).all()) {
                return bad(format!(
                    "bake_box min {min} must be below max {max} on every axis"
                ));
            }
        }
        Ok(())
    }

    /// The animation path and how to sample it, when the config has a `[path]`; a
    /// node's animation is read from `scene_file`.
    pub fn path(
        &self,
        scene_file: &Path,
    ) -> Result<Option<(AnimationPath, PathSampleSettings)>, BakeError> {
        let Some(p) = &self.path else {
            return Ok(None);
        };
        let path = match (&p.node, &p.points) {
            (Some(node), _) => crate::scene::load_node_path(scene_file, node)?,
            (None, Some(points)) => {
                let points: Vec<Vec3> = points.iter().map(|p| Vec3::from_array(*p)).collect();
                AnimationPath::polyline(&points, p.duration)?
            }
            (None, None) => {
                return Err(BakeError::settings("path: give either node or points"));
            }
        };
        let grid = self.grid_settings(Sky::default());
        Ok(Some((
            path,
            PathSampleSettings {
                samples: p.samples,
                bands: grid.bands,
                rays: grid.probe.rays,
                gradient_step: (p.gradient_step > 0.0).then_some(p.gradient_step),
            },
        )))
    }

    /// The sky this config describes (loads the map).
    pub fn sky(&self) -> Result<Sky, BakeError> {
        let k = self.sky.intensity;
        match &self.sky.map {
            None => Ok(Sky::Constant(Vec3::from_array(self.sky.color) * k)),
            Some(rel) => {
                let path = self.base_dir.join(rel);
                let mut map =
                    irv_sh::env::load(&path, irv_sh::env::EnvLayout::Auto).map_err(|e| {
                        BakeError::from(ImportError::Image {
                            item: path.display().to_string(),
                            message: e.to_string(),
                        })
                    })?;
                if k != 1.0 {
                    scale_map(&mut map, k);
                }
                Ok(Sky::Map(Arc::new(map)))
            }
        }
    }

    /// The grid settings, with `sky` (from [`sky`](Self::sky)).
    pub fn grid_settings(&self, sky: Sky) -> GridSettings {
        GridSettings {
            probe: ProbeSettings {
                sky,
                cache: self.cache,
                lights: self.lights,
                ..self.probes.clone()
            },
            validity: self.validity,
            backend: self.run.backend.clone(),
            ..self.grid.clone()
        }
    }

    /// The octree settings, or `None` for a uniform grid (`max_level = 0`).
    pub fn octree_settings(&self) -> Option<OctreeSettings> {
        (self.octree.max_level > 0).then(|| self.octree.clone())
    }

    /// The box to fill and where it came from: this config, the scene's marked node, or
    /// the scene's bounds.
    pub fn bake_box(&self, scene: &Scene) -> (Aabb, &'static str) {
        if let Some(b) = &self.bake_box {
            let aabb = Aabb {
                min: Vec3::from_array(b.min),
                max: Vec3::from_array(b.max),
            };
            return (aabb, "the config");
        }
        match scene.bake_box {
            Some(b) => (b, "the glTF node marked irv_bake_box"),
            None => (scene.bounds, "the scene's bounds"),
        }
    }
}

fn scale_map(map: &mut irv_sh::env::EnvMap, k: f32) {
    use irv_sh::env::EnvMap;
    match map {
        EnvMap::Equirect { texels, .. } | EnvMap::Angular { texels, .. } => {
            texels.iter_mut().for_each(|t| *t *= k);
        }
        EnvMap::Cube { faces, .. } => faces
            .iter_mut()
            .flat_map(|f| f.iter_mut())
            .for_each(|t| *t *= k),
        // Layouts irv-sh adds later are not scaled until taught here.
        #[allow(unreachable_patterns)]
        _ => {}
    }
}
