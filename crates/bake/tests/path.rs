//! Samples along an animation path (`irv_bake::place::path`, read by `irv_runtime::PathLighting`)
//! against the analytic field of a point light, and against a volume baked over the same
//! space: both approximate the one field, and the path samples take a fraction of the
//! volume's bytes.

mod common;

use irv_bake::control::BakeControl;
use irv_bake::place::grid::{GridSettings, bake_grid};
use irv_bake::place::path::{PathSampleSettings, bake_path};
use irv_bake::scene::animation::AnimationPath;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::trace::probe::ProbeSettings;
use irv_bake::{Aabb, Bvh};
use irv_format::AlignedBytes;
use irv_runtime::{Mode, PathLighting, Volume};
use irv_sh::ShRgbL2;
use irv_sh::glam::Vec3;

const LIGHT: Vec3 = Vec3::new(0.3, 3.0, -0.4);
const INTENSITY: f32 = 50.0;

/// A point light over a dark floor far below: direct light only, which the baker
/// projects exactly (`E · Y(ω)` for the light's direction ω and irradiance E).
fn scene() -> irv_bake::Scene {
    let mut scene = common::emitter_scene(200.0, -50.0);
    scene.materials[0].emissive = Vec3::ZERO;
    scene.materials[0].base_color = irv_sh::glam::Vec4::new(0.0, 0.0, 0.0, 1.0);
    // It faces down: turned to face the probes above (validity goes by winding).
    for t in &mut scene.triangles {
        t.p.swap(1, 2);
    }
    scene.lights.push(irv_bake::scene::Light::Point {
        position: LIGHT,
        intensity: Vec3::splat(INTENSITY),
        range: None,
    });
    scene
}

fn analytic(p: Vec3) -> ShRgbL2 {
    let to = LIGHT - p;
    let e = INTENSITY / to.length_squared();
    let y = irv_sh::basis::eval_basis_fixed::<9>(to.normalize());
    let mut sh = ShRgbL2::ZERO;
    for i in 0..9 {
        sh.coeffs[i] = Vec3::splat(e * y[i]);
    }
    sh
}

/// Largest irradiance error over the six axis normals, relative to the largest
/// irradiance there: what shading an object with this SH gets wrong.
fn error(got: &ShRgbL2, p: Vec3) -> f32 {
    let want = analytic(p);
    let normals = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    let scale = normals
        .iter()
        .map(|&n| want.irradiance(n).x)
        .fold(0.0, f32::max);
    normals
        .iter()
        .map(|&n| (got.irradiance(n).x - want.irradiance(n).x).abs())
        .fold(0.0, f32::max)
        / scale
}

fn probe() -> ProbeSettings {
    ProbeSettings {
        rays: 16,
        path: irv_bake::trace::probe::PathSettings {
            bounces: 0,
            ..Default::default()
        },
        ..Default::default()
    }
}

#[test]
fn path_samples_agree_with_the_field_and_the_volume_in_a_fraction_of_its_bytes() {
    let scene = scene();
    let bvh = Bvh::build(&scene.triangles);
    let settings = GridSettings {
        spacing: 0.5,
        bands: 3,
        probe: probe(),
        ..Default::default()
    };
    let bounds = Aabb {
        min: Vec3::new(-2.0, 0.0, -2.0),
        max: Vec3::new(2.0, 2.0, 2.0),
    };
    let mut bake = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
    let volume_bytes = irv_format::to_bytes(&bake.volume).unwrap().len();

    let walk = AnimationPath::polyline(
        &[
            Vec3::new(-1.5, 0.5, -1.5),
            Vec3::new(1.5, 1.5, 0.0),
            Vec3::new(1.5, 0.5, 1.5),
        ],
        4.0,
    )
    .unwrap();
    let path_settings = PathSampleSettings {
        samples: 41,
        bands: 3,
        rays: 16,
        gradient_step: Some(0.05),
    };
    let tracer = settings.probe.tracer(&scene, &bvh);
    let mut cpu = CpuBackend::new(&tracer).unwrap();
    let samples = bake_path(
        &mut cpu,
        &bvh,
        &walk,
        &path_settings,
        BakeControl::default(),
    )
    .unwrap();
    bake.volume.path = Some(samples);
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(&bake.volume).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let path = PathLighting::new(vol.file()).expect("the file has path samples");
    assert_eq!(path.sample_count(), 41);
    assert_eq!(path.span(), (0.0, 4.0));
    let path_bytes: usize = 16 + 41 * (4 + 12 + 9 * 12 + 9 * 36);
    eprintln!(
        "bytes: volume {volume_bytes} ({} samples), path {path_bytes} (41 samples with gradients), {:.1} %",
        vol.file().sample_count(),
        100.0 * path_bytes as f64 / volume_bytes as f64
    );
    assert_eq!(
        bytes.as_bytes().len() - volume_bytes,
        path_bytes.next_multiple_of(16) + 32,
        "the path section (and its table entry) is what the file grew by"
    );

    // At the sample times the path holds the exact field; between them, linear in time.
    let (mut worst_path, mut worst_volume, mut worst_apart) = (0.0f32, 0.0f32, 0.0f32);
    for k in 0..=400 {
        let t = 4.0 * k as f32 / 400.0;
        let p = walk.position_at(t);
        let on_path = path.sample::<9>(t);
        let in_volume = vol.sample::<9>(p, Mode::Trilinear);
        worst_path = worst_path.max(error(&on_path, p));
        worst_volume = worst_volume.max(error(&in_volume, p));
        // The volume's value stands in for the field: how far apart the two are.
        let scale = analytic(p).irradiance(Vec3::Y).x;
        let apart = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z]
            .iter()
            .map(|&n| (on_path.irradiance(n).x - in_volume.irradiance(n).x).abs())
            .fold(0.0, f32::max)
            / scale;
        worst_apart = worst_apart.max(apart);
    }
    eprintln!(
        "largest irradiance error: path samples {worst_path:.4}, volume (trilinear) {worst_volume:.4}; apart {worst_apart:.4}"
    );
    for k in 0..41 {
        let t = 0.1 * k as f32;
        assert!(
            (path.position(t) - walk.position_at(t)).length() < 1e-5,
            "sample {k}"
        );
        assert!(
            error(&path.sample::<9>(t), walk.position_at(t)) < 1e-4,
            "sample {k}"
        );
    }
    // Tolerances: the path's samples are 0.1 s (~0.17 m) apart and cut the walk's
    // corner; the volume's cells are 0.5 m. Deterministic (direct light is projected
    // exactly), so these are bounds on interpolation, not on noise.
    assert!(worst_path < 0.04, "{worst_path}");
    assert!(worst_volume < 0.08, "{worst_volume}");
    assert!(worst_apart < 0.08, "{worst_apart}");
    // A third of the volume's bytes, and closer to the field along the path.
    assert!(path_bytes * 3 < volume_bytes && worst_path < worst_volume);

    // Off the path, the gradients extrapolate: better than the path value alone.
    let (mut with, mut without) = (0.0f32, 0.0f32);
    for k in 0..40 {
        let t = 0.1 * k as f32 + 0.05;
        let offset = Vec3::new(0.1, -0.08, 0.06);
        let p = path.position(t) + offset;
        with = with.max(error(&path.sample_offset::<9>(t, offset), p));
        without = without.max(error(&path.sample::<9>(t), p));
        let object = path.object_lighting::<9>(t, offset);
        assert!((object.centroid - p).length() < 1e-5);
    }
    eprintln!("0.14 m off the path: {with:.4} with gradients, {without:.4} without");
    assert!(with < 0.5 * without, "{with} against {without}");
}

#[test]
fn paths_are_checked_before_anything_is_traced() {
    let p = Vec3::ZERO;
    assert!(AnimationPath::polyline(&[p], 1.0).is_err());
    assert!(
        AnimationPath::polyline(&[p, p], 1.0).is_err(),
        "a path that does not move"
    );
    assert!(AnimationPath::polyline(&[p, Vec3::X], 0.0).is_err());
    assert!(AnimationPath::new(vec![0.0, 0.0], vec![p, Vec3::X]).is_err());
    assert!(AnimationPath::new(vec![0.0, f32::NAN], vec![p, Vec3::X]).is_err());
    let scene = scene();
    let bvh = Bvh::build(&scene.triangles);
    let probe = probe();
    let tracer = probe.tracer(&scene, &bvh);
    let mut cpu = CpuBackend::new(&tracer).unwrap();
    let walk = AnimationPath::polyline(&[p, Vec3::X], 1.0).unwrap();
    for s in [
        PathSampleSettings {
            samples: 1,
            bands: 3,
            rays: 4,
            gradient_step: None,
        },
        PathSampleSettings {
            samples: 4,
            bands: 0,
            rays: 4,
            gradient_step: None,
        },
        PathSampleSettings {
            samples: 4,
            bands: 3,
            rays: 0,
            gradient_step: None,
        },
        PathSampleSettings {
            samples: 4,
            bands: 3,
            rays: 4,
            gradient_step: Some(-1.0),
        },
    ] {
        assert!(
            bake_path(&mut cpu, &bvh, &walk, &s, BakeControl::default()).is_err(),
            "{s:?}"
        );
    }
}

/// A glTF whose node `Walker` (child of a node moved by +10 in x) has a translation
/// animation of three keys, with `interpolation`; the outputs are tripled (tangents
/// around each value) for a cubic spline.
fn animated(interpolation: &str) -> String {
    let times = [0.0f32, 1.0, 3.0];
    let keys = [[0.0f32, 1.0, 0.0], [2.0, 1.0, 0.0], [2.0, 1.0, 4.0]];
    let cubic = interpolation == "CUBICSPLINE";
    let outputs: Vec<[f32; 3]> = if cubic {
        keys.iter()
            .flat_map(|k| [[9.0; 3], *k, [-9.0; 3]])
            .collect()
    } else {
        keys.to_vec()
    };
    let mut bytes: Vec<u8> = times.iter().flat_map(|t| t.to_le_bytes()).collect();
    let at = bytes.len();
    bytes.extend(outputs.iter().flatten().flat_map(|v| v.to_le_bytes()));
    let b64 = common::gltf::base64(&bytes);
    format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0,
  "scenes": [{{"nodes": [0]}}],
  "nodes": [{{"name": "Parent", "translation": [10, 0, 0], "children": [1]}}, {{"name": "Walker"}}],
  "animations": [{{"channels": [{{"sampler": 0, "target": {{"node": 1, "path": "translation"}}}}],
                   "samplers": [{{"input": 0, "output": 1, "interpolation": "{interpolation}"}}]}}],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 3, "type": "SCALAR", "min": [0], "max": [3]}},
    {{"bufferView": 1, "componentType": 5126, "count": {n}, "type": "VEC3"}}
  ],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": {at}}},
    {{"buffer": 0, "byteOffset": {at}, "byteLength": {len}}}
  ],
  "buffers": [{{"byteLength": {total}, "uri": "data:application/octet-stream;base64,{b64}"}}]
}}"#,
        n = outputs.len(),
        len = outputs.len() * 12,
        total = bytes.len(),
    )
}

#[test]
fn a_nodes_translation_animation_is_a_path_in_world_space() {
    let dir = std::env::temp_dir().join(format!("irv-path-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for interpolation in ["LINEAR", "STEP", "CUBICSPLINE"] {
        let file = dir.join(format!("walker-{interpolation}.gltf"));
        std::fs::write(&file, animated(interpolation)).unwrap();
        let walk = irv_bake::load_node_path(&file, "Walker").unwrap();
        assert_eq!(walk.times, [0.0, 1.0, 3.0], "{interpolation}");
        // Through the parent's +10 in x.
        assert_eq!(
            walk.positions[1],
            Vec3::new(12.0, 1.0, 0.0),
            "{interpolation}"
        );
        assert_eq!(
            walk.position_at(2.0),
            Vec3::new(12.0, 1.0, 2.0),
            "{interpolation}"
        );
        assert_eq!(walk.position_at(-1.0), Vec3::new(10.0, 1.0, 0.0), "clamped");
    }
    let file = dir.join("walker-LINEAR.gltf");
    let e = irv_bake::load_node_path(&file, "Nobody").unwrap_err();
    assert!(e.to_string().contains("no node named"), "{e}");
    let e = irv_bake::load_node_path(&file, "Parent").unwrap_err();
    assert!(e.to_string().contains("no translation animation"), "{e}");
}
