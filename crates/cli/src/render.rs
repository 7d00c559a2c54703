//! `irv render`: a baked volume lighting its scene, as a PNG (headless, lavapipe is
//! enough), with the debug views and moving objects.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use irv_format::AlignedBytes;
use irv_render::{
    Camera, FrameSettings, Gpu, Mesh, Object, ObjectShading, Renderer, Slice, SliceShows, View,
};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::{Quat, Vec2, Vec3};
use serde::Serialize;

/// Arguments of `irv render`.
#[derive(clap::Args)]
pub(crate) struct RenderArgs {
    /// The glTF scene the volume was baked from.
    scene: PathBuf,
    /// The baked `.irv` volume.
    #[arg(long)]
    volume: PathBuf,
    /// Output PNG. With `--frames N`, `NAME-000.png` … `NAME-(N-1).png`.
    #[arg(short, long, default_value = "render.png")]
    output: PathBuf,
    /// What to show.
    #[arg(long, value_enum, default_value_t = ViewArg::Lit)]
    view: ViewArg,
    /// Interpolation mode (scene, objects, slice).
    #[arg(long, default_value_t = Mode::Trilinear, value_parser = crate::mode_parser())]
    mode: Mode,
    /// Camera `EX,EY,EZ:TX,TY,TZ[:FOV]`: eye, target, vertical field of view in degrees
    /// (default 60). Default: inside the volume's bounds near its -z face, looking +z.
    #[arg(long)]
    camera: Option<String>,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Exposure (radiance multiplier before the tone curve). Default: automatic, the
    /// volume's median sample brightness to mid-grey.
    #[arg(long)]
    exposure: Option<f32>,
    /// How far above surfaces the scene samples the volume (metres).
    #[arg(long, default_value_t = 0.02)]
    surface_bias: f32,
    /// A moving object: a sphere `X,Y,Z[,RADIUS]` (radius 0.25 m by default), or the
    /// `--object-mesh` placed there. Repeat for more.
    #[arg(long)]
    object: Vec<String>,
    /// A glTF mesh for the objects instead of a sphere (centred on its bounds' centre).
    #[arg(long)]
    object_mesh: Option<PathBuf>,
    /// A PRT transfer file (`irv transfer`): the objects are its first mesh, lit by
    /// precomputed radiance transfer (self-shadowing and bounce light) from the volume's
    /// lighting at the object and its gradient. Implies `--object-shading prt`.
    #[arg(long, conflicts_with = "object_mesh")]
    object_transfer: Option<PathBuf>,
    /// Turns the objects about +y by this many degrees.
    #[arg(long, default_value_t = 0.0)]
    object_yaw: f32,
    /// Light the objects from the volume's path samples (a bake with `[path]`) at this
    /// time in seconds instead of from the volume (per-vertex and PRT shading).
    #[arg(long)]
    object_path_time: Option<f32>,
    /// How objects are lit: per vertex from the centroid's sample and gradient (the
    /// talk's demo), or per pixel like the scene.
    #[arg(long, value_enum, default_value_t = ShadingArg::Vertex)]
    object_shading: ShadingArg,
    /// Moves the first object along a straight path `X,Y,Z:X,Y,Z` over `--frames`.
    #[arg(long)]
    path: Option<String>,
    /// Frames along `--path` (ends included).
    #[arg(long, default_value_t = 1)]
    frames: u32,
    /// The slice plane's axis (`--view slice`).
    #[arg(long, value_enum, default_value_t = AxisArg::Y)]
    slice_axis: AxisArg,
    /// The slice plane's coordinate (default: the middle of the bounds).
    #[arg(long)]
    slice_at: Option<f32>,
    /// A reference volume (e.g. a finer bake): the slice shows the relative irradiance
    /// error against it instead of the irradiance.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Relative error at the top of the slice's colour ramp.
    #[arg(long, default_value_t = 0.5)]
    max_error: f32,
    /// Print per frame, as JSON lines, the exposure and each object's position, pixel
    /// count and mean linear radiance.
    #[arg(long)]
    stats: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum ViewArg {
    Lit,
    Probes,
    Cells,
    Validity,
    Slice,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum ShadingArg {
    Vertex,
    Pixel,
    /// Precomputed radiance transfer (needs `--object-transfer`).
    Prt,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum AxisArg {
    X,
    Y,
    Z,
}

#[derive(Serialize)]
struct FrameStats {
    frame: u32,
    file: String,
    exposure: f32,
    objects: Vec<ObjectStats>,
}

#[derive(Serialize)]
struct ObjectStats {
    position: [f32; 3],
    pixels: usize,
    mean_radiance: Option<[f32; 3]>,
}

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
/// Reads and validates a `.irvt` file.
pub(crate) fn load_transfer(path: &Path) -> Result<irv_format::AlignedBytes> {
    let bytes = irv_format::AlignedBytes::read_file(path)?;
    irv_format::Transfer::from_bytes(bytes.as_bytes())
        .with_context(|| format!("{} is not a valid transfer file", path.display()))?;
    Ok(bytes)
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

pub(crate) fn load_object_mesh(path: &Path) -> Result<Mesh> {
    let s = irv_bake::Scene::load(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let m = scene_mesh(&s);
    let (lo, hi) = m
        .bounds()
        .with_context(|| format!("{}: no triangles", path.display()))?;
    let mut centred = Mesh::default();
    centred.append(&m, -0.5 * (lo + hi));
    Ok(centred)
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

pub(crate) fn load_volume(path: &Path) -> Result<AlignedBytes> {
    let bytes = AlignedBytes::read_file(path)?;
    Volume::from_bytes(bytes.as_bytes()).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(bytes)
}

pub(crate) fn run(args: &RenderArgs) -> Result<()> {
    let bytes = load_volume(&args.volume)?;
    let vol = Volume::from_bytes(bytes.as_bytes()).expect("validated above");
    let reference_bytes = args.reference.as_deref().map(load_volume).transpose()?;
    let reference = reference_bytes
        .as_ref()
        .map(|b| Volume::from_bytes(b.as_bytes()).expect("validated above"));
    let scene = irv_bake::Scene::load(&args.scene)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.scene.display()))?;
    let mesh = scene_mesh(&scene);
    let object_mesh = args
        .object_mesh
        .as_deref()
        .map(load_object_mesh)
        .transpose()?;
    let transfer = args
        .object_transfer
        .as_deref()
        .map(load_transfer)
        .transpose()?;
    let mut objects = Vec::new();
    for o in &args.object {
        let parts: Vec<f32> = o
            .split(',')
            .map(|f| f.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("--object: expected X,Y,Z[,RADIUS], found `{o}`"))?;
        if !(3..=4).contains(&parts.len()) || parts.iter().any(|x| !x.is_finite()) {
            bail!("--object: expected X,Y,Z[,RADIUS] finite numbers, found `{o}`");
        }
        let radius = parts.get(3).copied().unwrap_or(0.25);
        if radius <= 0.0 {
            bail!("--object `{o}`: the radius must be positive");
        }
        let position = Vec3::new(parts[0], parts[1], parts[2]);
        let rotation = Quat::from_rotation_y(args.object_yaw.to_radians());
        let shading = object_shading(args.object_shading, transfer.is_some())?;
        let mut object = match (&object_mesh, &transfer) {
            (_, Some(t)) => {
                let file =
                    irv_format::Transfer::from_bytes(t.as_bytes()).expect("validated when loaded");
                Object::with_transfer(&file, 0, position, rotation)?
            }
            (Some(m), None) => Object {
                mesh: m.clone(),
                position,
                rotation,
                shading,
                transfer: None,
                path_time: None,
            },
            (None, None) => Object {
                rotation,
                ..Object::sphere(position, radius, shading)
            },
        };
        object.path_time = args.object_path_time;
        objects.push(object);
    }
    let path = args.path.as_deref().map(parse_path).transpose()?;
    if path.is_some() && objects.is_empty() {
        bail!("--path moves the first --object; give one");
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let (min, max) = vol.bounds();
    let camera = match &args.camera {
        Some(c) => parse_camera(c)?,
        None => Camera::inside(min, max),
    };
    let mode = args.mode;
    let axis = match args.slice_axis {
        AxisArg::X => 0,
        AxisArg::Y => 1,
        AxisArg::Z => 2,
    };
    if args.reference.is_some() && !matches!(args.view, ViewArg::Slice) {
        bail!("--reference is for --view slice");
    }
    let slice = Slice {
        axis,
        at: args.slice_at.unwrap_or(0.5 * (min[axis] + max[axis])),
        shows: match &reference {
            Some(r) => SliceShows::ErrorAgainst {
                reference: r,
                max_error: args.max_error,
            },
            None => SliceShows::Irradiance,
        },
        resolution: 192,
    };
    let view = match args.view {
        ViewArg::Lit => View::Lit,
        ViewArg::Probes => View::Probes,
        ViewArg::Cells => View::Cells,
        ViewArg::Validity => View::Validity,
        ViewArg::Slice => View::Slice(slice),
    };
    let gpu = Gpu::new(false)?;
    eprintln!(
        "render: {} ({:?}), {} triangles, {} samples",
        gpu.adapter.name,
        gpu.adapter.device_type,
        mesh.len() / 3,
        vol.file().sample_count()
    );
    let renderer = Renderer::new(&gpu, &vol, &mesh)?;
    let mut settings = FrameSettings {
        width: args.width,
        height: args.height,
        mode,
        view,
        exposure: args.exposure,
        objects,
        surface_bias: args.surface_bias,
        ..FrameSettings::new(camera)
    };
    for frame in 0..args.frames {
        if let Some((a, b)) = path {
            let t = if args.frames > 1 {
                frame as f32 / (args.frames - 1) as f32
            } else {
                0.0
            };
            settings.objects[0].position = a.lerp(b, t);
        }
        let img = renderer.render(&gpu, &vol, &settings)?;
        let out = if args.frames > 1 {
            let stem = args
                .output
                .file_stem()
                .unwrap_or_default()
                .to_string_lossy();
            args.output.with_file_name(format!("{stem}-{frame:03}.png"))
        } else {
            args.output.clone()
        };
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        img.save_png(&out)?;
        if args.stats {
            let stats = FrameStats {
                frame,
                file: out.display().to_string(),
                exposure: img.exposure,
                objects: settings
                    .objects
                    .iter()
                    .enumerate()
                    .map(|(k, o)| ObjectStats {
                        position: o.position.to_array(),
                        pixels: img.object_pixels(k),
                        mean_radiance: img.object_mean(k).map(|m| m.to_array()),
                    })
                    .collect(),
            };
            println!("{}", serde_json::to_string(&stats)?);
        }
        eprintln!("render: wrote {}", out.display());
    }
    Ok(())
}
