//! What `irv render` and `irv view` share: the arguments that say what to draw and how
//! ([`ShowArgs`], flattened into both), the view and slice choices, and loading the
//! scene, volumes and object meshes, validated the same way for both.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use irv_format::{AlignedBytes, RuntimeLight};
use irv_render::{Camera, Mesh, ObjectShading, Slice, SliceShows, Sun, View};
use irv_runtime::{Mode, Volume, VolumeSet};
use irv_sh::glam::{Vec2, Vec3};

/// The arguments `irv render` and `irv view` share.
#[derive(clap::Args)]
pub(crate) struct ShowArgs {
    /// The glTF scene the volume was baked from.
    pub(crate) scene: PathBuf,
    /// The baked `.irv` volume, or a tiled bake's `.irvset` index (`render`: every tile,
    /// each lighting the scene in its own box).
    #[arg(long)]
    pub(crate) volume: PathBuf,
    /// Interpolation mode (scene, objects, slice; `view`: M cycles).
    #[arg(long, default_value_t = Mode::Trilinear, value_parser = crate::mode_parser())]
    pub(crate) mode: Mode,
    /// Camera `EX,EY,EZ:TX,TY,TZ[:FOV]`: eye, target, vertical field of view in degrees
    /// (default 60); `view` orbits about its target. Default: inside the volume's bounds
    /// near its -z face, looking +z (`view`: turning about the centre).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) camera: Option<String>,
    /// Exposure (radiance multiplier before the tone curve). Default: automatic, the
    /// volume's median sample brightness to mid-grey.
    #[arg(long)]
    pub(crate) exposure: Option<f32>,
    /// How far above surfaces the scene samples the volume (metres).
    #[arg(long, default_value_t = 0.02)]
    pub(crate) surface_bias: f32,
    /// The moving object's straight path `X,Y,Z:X,Y,Z`: `render` moves the first
    /// `--object` along it over `--frames`; `view` travels it back and forth (default:
    /// across the bounds' longest horizontal side, through the centre).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) path: Option<String>,
    /// A glTF mesh for the moving objects instead of a sphere (centred on its bounds'
    /// centre).
    #[arg(long)]
    pub(crate) object_mesh: Option<PathBuf>,
    /// How objects are lit: per vertex from the centroid's sample and gradient (the
    /// talk's demo), per pixel like the scene, or by PRT (`render --object-transfer`);
    /// `view`: V toggles.
    #[arg(long, value_enum, default_value_t = ShadingArg::Vertex)]
    pub(crate) object_shading: ShadingArg,
    /// The slice plane's axis (`--view slice`; `view`: X cycles).
    #[arg(long, value_enum, default_value_t = AxisArg::Y)]
    pub(crate) slice_axis: AxisArg,
    /// A reference volume (e.g. a finer bake): the slice shows the relative irradiance
    /// error against it instead of the irradiance.
    #[arg(long)]
    pub(crate) reference: Option<PathBuf>,
    /// Relative error at the top of the slice's colour ramp.
    #[arg(long, default_value_t = 0.5)]
    pub(crate) max_error: f32,
    /// Leave out the sun the volume leaves to the renderer (a bake with `[lights]
    /// directional = "runtime"`, the default): show the volume's light alone.
    #[arg(long)]
    pub(crate) no_sun: bool,
}

/// What is drawn (`--view`; keys 1–5 in `irv view`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ViewKind {
    /// The scene lit by the volume.
    Lit,
    /// The probes, each shaded by its own irradiance.
    Probes,
    /// Leaf cells coloured by level.
    Cells,
    /// The probes coloured by validity.
    Validity,
    /// A plane through the volume: irradiance, or the error against `--reference`.
    Slice,
}

impl ViewKind {
    /// The name `--view` takes (`irv view`'s title and state file use it).
    #[cfg_attr(not(feature = "view"), allow(dead_code))]
    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::Lit => "lit",
            Self::Probes => "probes",
            Self::Cells => "cells",
            Self::Validity => "validity",
            Self::Slice => "slice",
        }
    }

    /// The renderer's view; `slice` is the plane when this is [`ViewKind::Slice`].
    pub(crate) fn view<'r>(self, slice: impl FnOnce() -> Slice<'r>) -> View<'r> {
        match self {
            Self::Lit => View::Lit,
            Self::Probes => View::Probes,
            Self::Cells => View::Cells,
            Self::Validity => View::Validity,
            Self::Slice => View::Slice(slice()),
        }
    }
}

/// `--object-shading`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ShadingArg {
    /// Per vertex from the centroid's sample and gradient.
    Vertex,
    /// Per pixel like the scene.
    Pixel,
    /// Precomputed radiance transfer (needs `--object-transfer`).
    Prt,
}

/// `--slice-axis`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum AxisArg {
    X,
    Y,
    Z,
}

impl AxisArg {
    /// 0, 1 or 2.
    pub(crate) fn index(self) -> usize {
        match self {
            Self::X => 0,
            Self::Y => 1,
            Self::Z => 2,
        }
    }
}

/// A slice of `axis` at `at` showing irradiance, or the error against `reference`.
pub(crate) fn slice<'r>(
    axis: usize,
    at: f32,
    reference: Option<(&'r Volume<'r>, f32)>,
) -> Slice<'r> {
    Slice {
        axis,
        at,
        shows: match reference {
            Some((reference, max_error)) => SliceShows::ErrorAgainst {
                reference,
                max_error,
            },
            None => SliceShows::Irradiance,
        },
        resolution: 192,
    }
}

/// `--volume`, read and validated.
enum Volumes {
    /// A `.irv` file's bytes.
    One(AlignedBytes),
    /// A tile index with every tile loaded.
    Tiles(Box<VolumeSet>),
}

/// The files [`ShowArgs`] names, read and validated.
pub(crate) struct Loaded {
    /// What `--volume` names: [`Loaded::volume`] and [`Loaded::tiles`] view it.
    volume: Volumes,
    /// `--volume` as given, for messages.
    volume_path: PathBuf,
    /// The reference volume's, when given.
    reference: Option<AlignedBytes>,
    /// The scene as the renderer draws it.
    pub(crate) mesh: Mesh,
    /// `--object-mesh`, centred.
    pub(crate) object_mesh: Option<Mesh>,
    /// The scene as imported (its cameras and triangles frame the default view).
    scene: irv_bake::Scene,
}

impl Loaded {
    /// The volume, where `--volume` names one file.
    pub(crate) fn volume(&self) -> Result<Volume<'_>> {
        match &self.volume {
            Volumes::One(bytes) => {
                Ok(Volume::from_bytes(bytes.as_bytes()).expect("validated when loaded"))
            }
            Volumes::Tiles(_) => bail!(
                "{} is a tile index; this command shows one volume (`irv render` takes an \
                 index, or name one tile's .irv)",
                self.volume_path.display()
            ),
        }
    }

    /// The volumes with the boxes they light: one volume everywhere, or each tile of an
    /// index in its box, the index's outer sides pushed to infinity so that the scene
    /// beyond them is lit by the nearest tile (as a volume answers outside its bounds).
    pub(crate) fn tiles(&self) -> Vec<(Volume<'_>, Vec3, Vec3)> {
        match &self.volume {
            Volumes::One(_) => {
                let v = self.volume().expect("one volume");
                vec![(v, Vec3::NEG_INFINITY, Vec3::INFINITY)]
            }
            Volumes::Tiles(set) => {
                let index = set.index();
                index
                    .tiles
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        let mut lo = Vec3::from_array(t.bounds.min);
                        let mut hi = Vec3::from_array(t.bounds.max);
                        for a in 0..3 {
                            if t.index[a] == 0 {
                                lo[a] = f32::NEG_INFINITY;
                            }
                            if t.index[a] + 1 == index.tiles_per_axis[a] {
                                hi[a] = f32::INFINITY;
                            }
                        }
                        let v = set.volume(i).expect("every tile loaded").clone();
                        (v, lo, hi)
                    })
                    .collect()
            }
        }
    }

    /// The bounds of the volume or of the index.
    pub(crate) fn bounds(&self) -> (Vec3, Vec3) {
        match &self.volume {
            Volumes::One(_) => self.volume().expect("one volume").bounds(),
            Volumes::Tiles(set) => {
                let b = set.index().bounds;
                (Vec3::from_array(b.min), Vec3::from_array(b.max))
            }
        }
    }

    /// The volume, or the index's tile at its centre: what frames the default view.
    pub(crate) fn central_volume(&self) -> Volume<'_> {
        match &self.volume {
            Volumes::One(_) => self.volume().expect("one volume"),
            Volumes::Tiles(set) => {
                let (lo, hi) = self.bounds();
                set.volume_at(0.5 * (lo + hi))
                    .map(|(_, v)| v.clone())
                    .or_else(|| set.volume(0).cloned())
                    .expect("every tile loaded")
            }
        }
    }

    /// The sun the volume leaves to the renderer (its metadata's first runtime
    /// directional light), warning about any further ones, which are not drawn.
    pub(crate) fn runtime_sun(&self) -> Option<Sun> {
        let volume = self.central_volume();
        let mut suns = volume
            .file()
            .metadata()
            .runtime_lights
            .iter()
            .filter_map(|l| match *l {
                RuntimeLight::Directional {
                    direction,
                    illuminance,
                } => Some(Sun {
                    direction: Vec3::from_array(direction),
                    illuminance: Vec3::from_array(illuminance),
                }),
                _ => None,
            });
        let sun = suns.next();
        let more = suns.count();
        if more > 0 {
            eprintln!(
                "irv: warning: the volume leaves {} directional lights to the renderer; only the first is drawn",
                more + 1
            );
        }
        sun
    }

    /// The reference volume, when given.
    pub(crate) fn reference(&self) -> Option<Volume<'_>> {
        self.reference
            .as_ref()
            .map(|b| Volume::from_bytes(b.as_bytes()).expect("validated when loaded"))
    }

    /// Where the view starts without `--camera` ([`default_camera`]); computed only
    /// then, as it builds a BVH and sorts the volume's samples.
    pub(crate) fn default_camera(&self, volume: &Volume<'_>) -> Camera {
        default_camera(&self.scene, volume)
    }
}

impl ShowArgs {
    /// Checks the numbers both commands take, then reads the scene, the volumes and
    /// the object mesh.
    pub(crate) fn load(&self) -> Result<Loaded> {
        if let Some(e) = self.exposure
            && !(e.is_finite() && e > 0.0)
        {
            bail!("--exposure must be a positive number");
        }
        if !(self.surface_bias.is_finite() && self.surface_bias >= 0.0) {
            bail!("--surface-bias must be a non-negative number of metres");
        }
        if !(self.max_error.is_finite() && self.max_error > 0.0) {
            bail!("--max-error must be a positive number");
        }
        let volume = if self.volume.extension().is_some_and(|e| e == "irvset") {
            Volumes::Tiles(Box::new(load_tiles(&self.volume)?))
        } else {
            Volumes::One(load_volume(&self.volume)?)
        };
        let reference = self.reference.as_deref().map(load_volume).transpose()?;
        let scene = irv_bake::Scene::load(&self.scene)?;
        let object_mesh = self
            .object_mesh
            .as_deref()
            .map(load_object_mesh)
            .transpose()?;
        Ok(Loaded {
            volume,
            volume_path: self.volume.clone(),
            reference,
            mesh: scene_mesh(&scene),
            object_mesh,
            scene,
        })
    }

    /// `--camera`, when given.
    pub(crate) fn camera(&self) -> Result<Option<Camera>> {
        self.camera.as_deref().map(parse_camera).transpose()
    }

    /// `--path`, when given.
    pub(crate) fn path(&self) -> Result<Option<(Vec3, Vec3)>> {
        self.path.as_deref().map(parse_path).transpose()
    }
}

/// The view without `--camera`, framed as a user would: the glTF's first camera; else,
/// from inside the volume, the valid sample nearest the centre finds the horizontal axis
/// direction with the most open space in front of it, and the eye steps back from there
/// to a valid sample near the surface behind, looking across (a closed room seen from
/// inside, never its outer wall). Where that space is an open side (no surface before
/// the volume's edge, a surface the other way: a Cornell box's front) the view turns
/// round and looks in from that side.
pub(crate) fn default_camera(scene: &irv_bake::Scene, volume: &Volume<'_>) -> Camera {
    if let Some(c) = scene.cameras.first() {
        let camera = Camera {
            up: c.up,
            fov_y_degrees: c.fov_y_degrees,
            ..Camera::look_at(c.eye, c.eye + c.forward)
        };
        if camera.is_valid() {
            return camera;
        }
    }
    let file = volume.file();
    let valid: Vec<Vec3> = file
        .positions()
        .iter()
        .zip(file.validity())
        .filter(|(_, v)| **v == irv_format::layout::validity::VALID)
        .map(|(p, _)| Vec3::from_array(*p))
        .collect();
    frame_inside(
        &irv_bake::Bvh::build(&scene.triangles),
        volume.bounds(),
        &valid,
    )
}

/// [`default_camera`] without a glTF camera: a view from inside `bounds`, at one of the
/// `valid` sample positions, across the most open horizontal extent.
fn frame_inside(bvh: &irv_bake::Bvh, (min, max): (Vec3, Vec3), valid: &[Vec3]) -> Camera {
    // Open space from `p` along unit `d`: to the first surface or the volume's side, and
    // whether a surface closes that way (bake boxes stop short of walls, so it looks a
    // quarter of the volume past its side).
    let reach = |p: Vec3, d: Vec3| -> (f32, bool) {
        let exit = (0..3)
            .filter(|&a| d[a] != 0.0)
            .map(|a| ((if d[a] > 0.0 { max[a] } else { min[a] }) - p[a]) / d[a])
            .fold(f32::INFINITY, f32::min)
            .max(0.0);
        match bvh.closest_hit(p, d, exit) {
            Some(h) => (h.t, true),
            None => (exit, bvh.any_hit(p, d, exit + 0.25 * (max - min).length())),
        }
    };
    let free = |p: Vec3, d: Vec3| reach(p, d).0;
    // The valid sample nearest `to` that sees `seen_from` (nothing in between).
    let nearest = |to: Vec3, seen_from: Option<Vec3>| -> Option<Vec3> {
        let mut by_distance: Vec<(f32, Vec3)> =
            valid.iter().map(|&p| (p.distance_squared(to), p)).collect();
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
        by_distance
            .into_iter()
            .map(|(_, p)| p)
            .find(|&p| seen_from.is_none_or(|s| s == p || !bvh.any_hit(p, s - p, 1.0)))
    };
    let centre = 0.5 * (min + max);
    let Some(middle) = nearest(centre, None) else {
        return Camera::inside(min, max);
    };
    // Along the horizontal axes, as rooms are built and photographed (a diagonal is
    // always longer, and looks into a corner), the classic view down +z first; a later
    // one must be clearly more open to win, so symmetric rooms keep the first.
    let directions = [Vec3::Z, Vec3::X, Vec3::NEG_Z, Vec3::NEG_X];
    let mut best = (directions[0], free(middle, directions[0]));
    for &dir in &directions[1..] {
        let f = free(middle, dir);
        if f > 1.05 * best.1 {
            best = (dir, f);
        }
    }
    let (mut dir, _) = best;
    if !reach(middle, dir).1 && reach(middle, -dir).1 {
        dir = -dir;
    }
    let behind = free(middle, -dir);
    let eye = nearest(middle - dir * (0.8 * behind), Some(middle)).unwrap_or(middle);
    let ahead = free(eye, dir).max(1e-3);
    // A little below the horizon: floors and objects in view.
    let target = eye + dir * ahead - Vec3::Y * (0.15 * ahead);
    let camera = Camera {
        fov_y_degrees: 65.0,
        ..Camera::look_at(eye, target)
    };
    if camera.is_valid() {
        camera
    } else {
        Camera::inside(min, max)
    }
}

/// Checks an image or window size.
pub(crate) fn check_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        bail!("--width and --height must be at least 1");
    }
    Ok(())
}

/// The shading `--object-shading` asks for; PRT whenever a transfer file is given.
pub(crate) fn object_shading(arg: ShadingArg, has_transfer: bool) -> Result<ObjectShading> {
    Ok(match (arg, has_transfer) {
        (_, true) => ObjectShading::Prt,
        (ShadingArg::Prt, false) => bail!("--object-shading prt needs --object-transfer"),
        (ShadingArg::Vertex, false) => ObjectShading::PerVertex,
        (ShadingArg::Pixel, false) => ObjectShading::PerPixel,
    })
}

/// `EX,EY,EZ:TX,TY,TZ[:FOV]`.
pub(crate) fn parse_camera(s: &str) -> Result<Camera> {
    let parts: Vec<&str> = s.split(':').collect();
    if !(2..=3).contains(&parts.len()) {
        bail!("--camera: expected EX,EY,EZ:TX,TY,TZ[:FOV], found `{s}`");
    }
    let mut c = Camera::look_at(
        crate::query::parse_xyz(parts[0], "--camera eye")?,
        crate::query::parse_xyz(parts[1], "--camera target")?,
    );
    if let Some(f) = parts.get(2) {
        c.fov_y_degrees = f
            .trim()
            .parse()
            .with_context(|| format!("--camera: field of view `{f}` is not a number"))?;
    }
    if !c.is_valid() {
        bail!(
            "--camera `{s}`: eye and target must differ, the view must not be vertical, \
             the field of view in (0, 180) degrees"
        );
    }
    Ok(c)
}

/// A straight path `X,Y,Z:X,Y,Z`.
pub(crate) fn parse_path(p: &str) -> Result<(Vec3, Vec3)> {
    let (a, b) = p
        .split_once(':')
        .with_context(|| format!("--path: expected X,Y,Z:X,Y,Z, found `{p}`"))?;
    Ok((
        crate::query::parse_xyz(a, "--path start")?,
        crate::query::parse_xyz(b, "--path end")?,
    ))
}

/// The scene's triangles as the renderer's mesh: base colour (times its texture at each
/// vertex) as albedo, emission as emitted radiance.
pub(crate) fn scene_mesh(scene: &irv_bake::Scene) -> Mesh {
    let mut mesh = Mesh::default();
    for t in &scene.triangles {
        let Some(m) = scene.materials.get(t.material as usize) else {
            continue;
        };
        let tex = |r: &Option<irv_bake::scene::TextureRef>, uv: Vec2| {
            r.as_ref()
                .and_then(|r| scene.textures.get(r.texture as usize))
                .map_or(Vec3::ONE, |tex| tex.sample(uv).truncate())
        };
        let n = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).normalize_or_zero();
        if n == Vec3::ZERO {
            continue;
        }
        for k in 0..3 {
            mesh.positions.push(t.p[k]);
            mesh.normals.push(n);
            mesh.albedo
                .push(m.base_color.truncate() * tex(&m.base_color_texture, t.uv[k]));
            mesh.emission
                .push(m.emissive * tex(&m.emissive_texture, t.uv[k]));
        }
    }
    mesh
}

/// A glTF file's triangles as one mesh centred on its bounds' centre, for a moving object.
pub(crate) fn load_object_mesh(path: &Path) -> Result<Mesh> {
    let s = irv_bake::Scene::load(path)?;
    let m = scene_mesh(&s);
    let (lo, hi) = m
        .bounds()
        .with_context(|| format!("{}: no triangles", path.display()))?;
    let mut centred = Mesh::default();
    centred.append(&m, -0.5 * (lo + hi));
    Ok(centred)
}

/// Reads and validates a `.irvt` file.
pub(crate) fn load_transfer(path: &Path) -> Result<AlignedBytes> {
    let bytes = AlignedBytes::read_file(path)?;
    irv_format::Transfer::from_bytes(bytes.as_bytes())
        .with_context(|| format!("{} is not a valid transfer file", path.display()))?;
    Ok(bytes)
}

/// Reads a tile index and every tile beside it, each checked against the index and
/// validated.
fn load_tiles(path: &Path) -> Result<VolumeSet> {
    let mut set = VolumeSet::open(path, usize::MAX)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let b = set.index().bounds;
    set.request(Vec3::from_array(b.min), Vec3::from_array(b.max));
    set.load_requested()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(set)
}

/// Reads and validates a `.irv` file.
pub(crate) fn load_volume(path: &Path) -> Result<AlignedBytes> {
    let bytes = AlignedBytes::read_file(path)?;
    Volume::from_bytes(bytes.as_bytes()).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use irv_bake::{Bvh, Triangle};
    use irv_sh::glam::Vec2;

    /// The six walls of the room `lo`..`hi`, two triangles each.
    fn room(lo: Vec3, hi: Vec3) -> Vec<Triangle> {
        let corner = |k: usize| {
            Vec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            )
        };
        let faces = [
            [0, 2, 6, 4],
            [1, 5, 7, 3],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 1, 3, 2],
            [4, 6, 7, 5],
        ];
        let tri = |a: usize, b: usize, c: usize| Triangle {
            p: [corner(a), corner(b), corner(c)],
            uv: [Vec2::ZERO; 3],
            material: 0,
        };
        faces
            .iter()
            .flat_map(|f| [tri(f[0], f[1], f[2]), tri(f[0], f[2], f[3])])
            .collect()
    }

    #[test]
    fn a_closed_room_in_a_larger_box_is_seen_from_inside_across_its_length() {
        let (lo, hi) = (Vec3::ZERO, Vec3::new(8.0, 3.0, 4.0));
        let bvh = Bvh::build(&room(lo, hi));
        // The bake box reaches past the walls, as a box around a building does.
        let bounds = (Vec3::splat(-1.0), Vec3::new(9.0, 4.0, 5.0));
        let inside = |p: Vec3| p.cmpgt(lo).all() && p.cmplt(hi).all();
        // Samples every 0.5 m; those outside the room are not valid.
        let valid: Vec<Vec3> = (0..=20)
            .flat_map(|i| (0..=10).flat_map(move |j| (0..=12).map(move |k| (i, j, k))))
            .map(|(i, j, k)| bounds.0 + 0.5 * Vec3::new(i as f32, j as f32, k as f32))
            .filter(|&p| inside(p))
            .collect();
        // Framing by the box alone puts the eye outside the room, facing its outer wall.
        assert!(!inside(Camera::inside(bounds.0, bounds.1).eye));
        let c = frame_inside(&bvh, bounds, &valid);
        assert!(c.is_valid(), "{c:?}");
        assert!(inside(c.eye), "{c:?}");
        let view = (c.target - c.eye).normalize();
        assert!(view.x.abs() > 0.9, "looks along the room's length: {view}");
        // From near the wall behind, across the room, with nothing in the way.
        let behind = if view.x > 0.0 {
            c.eye.x - lo.x
        } else {
            hi.x - c.eye.x
        };
        assert!(behind < 0.25 * (hi.x - lo.x), "{c:?}");
        assert!(!bvh.any_hit(c.eye, c.target - c.eye, 0.999), "{c:?}");
    }

    #[test]
    fn a_room_open_at_its_front_is_seen_from_the_opening_looking_in() {
        // A Cornell-box-like room without its -z wall, the bake box a metre out of the
        // opening: the most open way from the middle is out of it, at nothing.
        // A pillar stands in the middle, a little back, as a Cornell box's blocks do.
        let (lo, hi) = (Vec3::ZERO, Vec3::new(4.0, 3.0, 4.0));
        let mut walls: Vec<Triangle> = room(lo, hi)
            .into_iter()
            .filter(|t| !t.p.iter().all(|p| p.z == lo.z))
            .collect();
        walls.extend(room(Vec3::new(1.5, 0.0, 2.0), Vec3::new(2.5, 3.0, 2.5)));
        let bvh = Bvh::build(&walls);
        let bounds = (Vec3::new(0.1, 0.1, -0.1), Vec3::new(3.9, 2.9, 3.9));
        let pillar = |p: Vec3| (1.5..=2.5).contains(&p.x) && (2.0..=2.5).contains(&p.z);
        let valid: Vec<Vec3> = (0..=8)
            .flat_map(|i| (0..=6).flat_map(move |j| (0..=8).map(move |k| (i, j, k))))
            .map(|(i, j, k)| {
                bounds.0 + Vec3::new(0.475 * i as f32, 0.467 * j as f32, 0.5 * k as f32)
            })
            .filter(|&p| !pillar(p))
            .collect();
        let c = frame_inside(&bvh, bounds, &valid);
        assert!(c.is_valid(), "{c:?}");
        let view = (c.target - c.eye).normalize();
        assert!(view.z > 0.9, "looks into the room: {view}");
        assert!(c.eye.z < 1.0, "from the opening: {c:?}");
        assert!(bvh.any_hit(c.eye, view, 10.0), "a surface ahead: {c:?}");
    }
}
