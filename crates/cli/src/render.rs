//! `irv render`: a baked volume lighting its scene, as a PNG (headless, lavapipe is
//! enough), with the debug views and moving objects.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use irv_render::{FrameSettings, Gpu, Object, Renderer, Tile, ToneMap};
use irv_sh::glam::{Quat, Vec3};
use serde::Serialize;

use crate::show::{ShowArgs, ViewKind, check_size, load_transfer, object_shading, slice};

/// Arguments of `irv render`.
#[derive(clap::Args)]
pub(crate) struct RenderArgs {
    #[command(flatten)]
    show: ShowArgs,
    /// Output PNG. With `--frames N`, `NAME-000.png` … `NAME-(N-1).png`.
    #[arg(short, long, default_value = "render.png")]
    output: PathBuf,
    /// What to show.
    #[arg(long, value_enum, default_value_t = ViewKind::Lit)]
    view: ViewKind,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// A moving object: a sphere `X,Y,Z[,RADIUS]` (radius 0.25 m by default), or the
    /// `--object-mesh` placed there. Repeat for more.
    #[arg(long, allow_hyphen_values = true)]
    object: Vec<String>,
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
    /// Frames along `--path` (ends included).
    #[arg(long, default_value_t = 1)]
    frames: u32,
    /// The slice plane's coordinate (default: the middle of the bounds).
    #[arg(long, allow_hyphen_values = true)]
    slice_at: Option<f32>,
    /// How exposed radiance becomes the PNG's values: the ACES filmic fit, or clamped (an
    /// engine's view with tone mapping off, e.g. `cargo xtask bevy`'s comparison).
    #[arg(long, value_enum, default_value_t = ToneMapArg::Aces)]
    tone_map: ToneMapArg,
    /// Print per frame, as JSON lines, the exposure and each object's position, pixel
    /// count and mean linear radiance.
    #[arg(long)]
    stats: bool,
}

/// `--tone-map`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ToneMapArg {
    /// Narkowicz's fit of the ACES filmic curve.
    Aces,
    /// Clamped to [0, 1].
    Clamp,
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

pub(crate) fn run(args: &RenderArgs) -> Result<()> {
    let show = &args.show;
    check_size(args.width, args.height)?;
    if show.reference.is_some() && args.view != ViewKind::Slice {
        bail!("--reference is for --view slice");
    }
    let loaded = show.load()?;
    let volumes = loaded.tiles();
    let tiles: Vec<Tile<'_>> = volumes
        .iter()
        .map(|(volume, min, max)| Tile {
            volume,
            min: *min,
            max: *max,
        })
        .collect();
    let reference = loaded.reference();
    if reference.is_some() && tiles.len() > 1 {
        bail!("--reference compares one volume with another; name one tile's .irv, not an index");
    }
    let mesh = &loaded.mesh;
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
        let shading = object_shading(show.object_shading, transfer.is_some())?;
        let mut object = match (&loaded.object_mesh, &transfer) {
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
    let path = show.path()?;
    if path.is_some() && objects.is_empty() {
        bail!("--path moves the first --object; give one");
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let (min, max) = loaded.bounds();
    let camera = match show.camera()? {
        Some(c) => c,
        None => loaded.default_camera(&loaded.central_volume()),
    };
    let axis = show.slice_axis.index();
    let view = args.view.view(|| {
        slice(
            axis,
            args.slice_at.unwrap_or(0.5 * (min[axis] + max[axis])),
            reference.as_ref().map(|r| (r, show.max_error)),
        )
    });
    let gpu = Gpu::new(false)?;
    let samples: usize = tiles.iter().map(|t| t.volume.file().sample_count()).sum();
    eprintln!(
        "render: {} ({:?}), {} triangles, {samples} samples{}",
        gpu.adapter.name,
        gpu.adapter.device_type,
        mesh.len() / 3,
        if tiles.len() > 1 {
            format!(" in {} tiles", tiles.len())
        } else {
            String::new()
        }
    );
    let renderer = Renderer::tiled(&gpu, &tiles, mesh)?;
    let mut settings = FrameSettings {
        width: args.width,
        height: args.height,
        mode: show.mode,
        view,
        exposure: show.exposure,
        objects,
        surface_bias: show.surface_bias,
        tone_map: match args.tone_map {
            ToneMapArg::Aces => ToneMap::Aces,
            ToneMapArg::Clamp => ToneMap::Clamp,
        },
        sun: (!show.no_sun).then(|| loaded.runtime_sun()).flatten(),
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
        let img = renderer.render_tiled(&gpu, &tiles, &settings)?;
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
