//! The bundled Cornell box in Bevy, lit only by the irradiance volume `irv export bevy`
//! wrote, rendered headless (no window: Vulkan through lavapipe is enough) to one PNG.
//! `cargo xtask bevy` runs it and compares the image with `irv render` of the same view.
//!
//! ```sh
//! irv-bevy-example --assets DIR --scene cornell-box.gltf --volume cornell.ktx2 \
//!     --camera EX,EY,EZ:TX,TY,TZ:FOV --width W --height H --exposure E \
//!     [--character X,Y,Z,RADIUS] -o out.png
//! ```
//!
//! `DIR` holds the scene, the texture and its sidecar (`cornell.json`: the transform and
//! intensity). No lights, no ambient light, no environment map: what lights the scene is
//! the volume, and the lamp's emission. Tone mapping is off (`irv render --tone-map
//! clamp` matches it) and the exposure multiplies radiance as irv's does.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bevy::app::{AppExit, ScheduleRunnerPlugin};
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::light::IrradianceVolume;
use bevy::prelude::*;
use bevy::render::render_resource::{TextureFormat, TextureUsages};
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
use bevy::window::ExitCondition;

/// The command line.
#[derive(Resource, Clone)]
struct Args {
    assets: PathBuf,
    scene: String,
    volume: String,
    eye: Vec3,
    target: Vec3,
    fov_degrees: f32,
    width: u32,
    height: u32,
    exposure: f32,
    /// A grey sphere standing in for a character: centre and radius.
    character: Option<(Vec3, f32)>,
    output: PathBuf,
}

fn parse_vec3(s: &str) -> Vec3 {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse().expect("a number"))
        .collect();
    assert_eq!(v.len(), 3, "expected x,y,z: {s}");
    Vec3::new(v[0], v[1], v[2])
}

fn args() -> Args {
    let mut a = Args {
        assets: PathBuf::from("."),
        scene: "cornell-box.gltf".into(),
        volume: "cornell.ktx2".into(),
        eye: Vec3::new(2.78, 2.74, 0.3),
        target: Vec3::new(2.78, 2.5, 5.5),
        fov_degrees: 70.0,
        width: 256,
        height: 192,
        exposure: 1.0,
        character: None,
        output: PathBuf::from("bevy.png"),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        match flag.as_str() {
            "--assets" => a.assets = PathBuf::from(value),
            "--scene" => a.scene = value,
            "--volume" => a.volume = value,
            "--camera" => {
                let parts: Vec<&str> = value.split(':').collect();
                a.eye = parse_vec3(parts[0]);
                a.target = parse_vec3(parts[1]);
                if let Some(f) = parts.get(2) {
                    a.fov_degrees = f.parse().expect("a field of view in degrees");
                }
            }
            "--width" => a.width = value.parse().expect("a width"),
            "--height" => a.height = value.parse().expect("a height"),
            "--exposure" => a.exposure = value.parse().expect("an exposure"),
            "--character" => {
                let v: Vec<f32> = value
                    .split(',')
                    .map(|x| x.trim().parse().expect("a number"))
                    .collect();
                assert_eq!(v.len(), 4, "--character X,Y,Z,RADIUS");
                a.character = Some((Vec3::new(v[0], v[1], v[2]), v[3]));
            }
            "-o" | "--output" => a.output = PathBuf::from(value),
            other => panic!("unknown argument {other}"),
        }
    }
    a
}

/// The sidecar `irv export bevy` writes beside the texture.
struct Sidecar {
    translation: Vec3,
    scale: Vec3,
    intensity: f32,
}

fn sidecar(path: &std::path::Path) -> Sidecar {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // Three fields of a small JSON object, read without a JSON crate.
    let numbers = |key: &str| -> Vec<f32> {
        let at = text
            .find(&format!("\"{key}\""))
            .unwrap_or_else(|| panic!("{} has no {key}", path.display()));
        let rest = &text[at + key.len() + 2..];
        let rest = &rest[rest.find(':').unwrap() + 1..];
        let end = if rest.trim_start().starts_with('[') {
            rest.find(']').unwrap() + 1
        } else {
            rest.find([',', '}']).unwrap()
        };
        rest[..end]
            .trim()
            .trim_matches(|c| c == '[' || c == ']')
            .split(',')
            .map(|x| x.trim().parse().expect("a number"))
            .collect()
    };
    let t = numbers("translation");
    let s = numbers("scale");
    Sidecar {
        translation: Vec3::new(t[0], t[1], t[2]),
        scale: Vec3::new(s[0], s[1], s[2]),
        intensity: numbers("intensity")[0],
    }
}

/// The frames captured so far: pipelines compile in the background on first use, so the
/// image is kept once three captures in a row agree and show more than the background.
#[derive(Resource, Default, Clone)]
struct Captures(Arc<Mutex<CaptureState>>);

#[derive(Default)]
struct CaptureState {
    /// A screenshot was asked for and has not arrived.
    pending: bool,
    /// Frames since the last capture arrived.
    frames: u32,
    /// How many captures so far.
    count: u32,
    last: Option<Vec<u8>>,
    /// Captures in a row equal to the one before.
    stable: u32,
    done: bool,
}

/// Captures before giving up (a capture every few frames).
const MAX_CAPTURES: u32 = 200;

fn main() {
    let a = args();
    let assets = std::fs::canonicalize(&a.assets).expect("the assets folder");
    App::new()
        .add_plugins(
            DefaultPlugins
                .set(AssetPlugin {
                    file_path: assets.display().to_string(),
                    ..default()
                })
                .set(WindowPlugin {
                    primary_window: None,
                    exit_condition: ExitCondition::DontExit,
                    ..default()
                }),
        )
        .add_plugins(ScheduleRunnerPlugin::run_loop(Duration::from_millis(5)))
        .insert_resource(GlobalAmbientLight {
            color: Color::WHITE,
            brightness: 0.0,
            ..default()
        })
        .insert_resource(a)
        .init_resource::<Captures>()
        .add_systems(Startup, setup)
        .add_systems(Update, capture)
        .run();
}

#[derive(Resource)]
struct Target(Handle<Image>);

#[derive(Resource)]
struct Loading(Vec<UntypedHandle>);

fn setup(
    mut commands: Commands,
    args: Res<Args>,
    asset_server: Res<AssetServer>,
    mut images: ResMut<Assets<Image>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    if let Some((centre, radius)) = args.character {
        // Grey 0.8 (linear), rough, no specular: lit by the volume alone, like irv's
        // objects shaded per pixel.
        commands.spawn((
            Mesh3d(meshes.add(Sphere::new(radius).mesh().uv(48, 24))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: Color::linear_rgb(0.8, 0.8, 0.8),
                perceptual_roughness: 1.0,
                metallic: 0.0,
                reflectance: 0.0,
                ..default()
            })),
            Transform::from_translation(centre),
        ));
    }
    let scene: Handle<WorldAsset> =
        asset_server.load(GltfAssetLabel::Scene(0).from_asset(args.scene.clone()));
    commands.spawn(WorldAssetRoot(scene.clone()));
    let voxels: Handle<Image> = asset_server.load(args.volume.clone());
    let side = sidecar(&args.assets.join(&args.volume).with_extension("json"));
    commands.spawn((
        IrradianceVolume {
            voxels: voxels.clone(),
            intensity: side.intensity,
            ..default()
        },
        Transform::from_translation(side.translation).with_scale(side.scale),
    ));
    commands.insert_resource(Loading(vec![scene.untyped(), voxels.untyped()]));
    let mut image =
        Image::new_target_texture(args.width, args.height, TextureFormat::Rgba8UnormSrgb, None);
    image.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    let target = images.add(image);
    commands.insert_resource(Target(target.clone()));
    commands.spawn((
        Camera3d::default(),
        RenderTarget::Image(target.into()),
        Projection::Perspective(PerspectiveProjection {
            fov: args.fov_degrees.to_radians(),
            near: 0.01,
            ..default()
        }),
        // irv's exposure multiplies radiance: Bevy's is 2^-ev100 / 1.2.
        bevy::camera::Exposure {
            ev100: (1.0 / (1.2 * args.exposure)).log2(),
        },
        Tonemapping::None,
        DebandDither::Disabled,
        Msaa::Off,
        Transform::from_translation(args.eye).looking_at(args.target, Vec3::Y),
    ));
}

fn capture(
    mut commands: Commands,
    captures: Res<Captures>,
    args: Res<Args>,
    target: Res<Target>,
    loading: Res<Loading>,
    asset_server: Res<AssetServer>,
    mut exit: MessageWriter<AppExit>,
) {
    let loaded = loading
        .0
        .iter()
        .all(|h| asset_server.is_loaded_with_dependencies(h.id()));
    let mut state = captures.0.lock().unwrap();
    if state.done {
        exit.write(AppExit::Success);
        return;
    }
    if state.count >= MAX_CAPTURES {
        eprintln!("irv-bevy-example: the frame never settled in {MAX_CAPTURES} captures");
        exit.write(AppExit::error());
        return;
    }
    state.frames += 1;
    if !loaded || state.pending || state.frames < 5 {
        return;
    }
    state.pending = true;
    let shared = captures.0.clone();
    let output = args.output.clone();
    commands.spawn(Screenshot::image(target.0.clone())).observe(
        move |captured: On<ScreenshotCaptured>| {
            let mut state = shared.lock().unwrap();
            state.pending = false;
            state.frames = 0;
            state.count += 1;
            let data = captured.image.data.clone().unwrap_or_default();
            // More than the clear colour: some pixel differs from the first.
            let drawn = data.chunks_exact(4).any(|p| p != &data[..4]);
            if drawn && state.last.as_ref() == Some(&data) {
                state.stable += 1;
            } else {
                state.stable = 0;
            }
            state.last = Some(data);
            if state.stable >= 2 {
                let image = captured.image.clone();
                let rgb = image
                    .try_into_dynamic()
                    .expect("an 8-bit RGBA target")
                    .to_rgb8();
                rgb.save(&output)
                    .unwrap_or_else(|e| panic!("{}: {e}", output.display()));
                println!("irv-bevy-example: wrote {}", output.display());
                state.done = true;
            }
        },
    );
}
