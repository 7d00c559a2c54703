//! `irv render` end to end on a bundled scene (through wgpu: lavapipe in CI, where a
//! missing adapter fails instead of skipping).

use std::path::{Path, PathBuf};
use std::process::Output;

use irv_format::AlignedBytes;
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

mod common;
use common::{irv, quick_bake, root};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("irv-cli-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn scene() -> PathBuf {
    root().join("assets/scenes/cornell-box.gltf")
}

/// A coarse, quick bake of the Cornell box.
fn baked(name: &str) -> PathBuf {
    let out = scratch(name);
    quick_bake(&out);
    out
}

/// Runs `irv render`; `None` (skip) where there is no adapter outside CI.
fn render(args: &[&str]) -> Option<Output> {
    let mut all = vec!["render"];
    all.extend_from_slice(args);
    let run = irv(&all);
    let stderr = String::from_utf8_lossy(&run.stderr);
    if !run.status.success() && stderr.contains("no GPU adapter") {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true and no GPU adapter: {stderr}"
        );
        eprintln!("skipping: {stderr}");
        return None;
    }
    Some(run)
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20))
}

#[test]
fn render_writes_the_image_and_the_objects_light_agrees_with_the_runtime() {
    let volume = baked("lit.irv");
    let out = scratch("lit.png");
    let centre = Vec3::new(2.8, 2.0, 2.8);
    let Some(run) = render(&[
        scene().to_str().unwrap(),
        "--volume",
        volume.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--width",
        "160",
        "--height",
        "120",
        "--object",
        "2.8,2.0,2.8,0.5",
        "--stats",
    ]) else {
        return;
    };
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("render: wrote"), "{stderr}");
    // Nothing but irv's own lines: no driver or layer noise (CI has no desktop session).
    for line in stderr.lines() {
        assert!(
            line.starts_with("render: "),
            "stray line on stderr: {line:?}"
        );
    }
    assert_eq!(png_size(&out), (160, 120));
    let stats: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&run.stdout).trim()).unwrap();
    let o = &stats["objects"][0];
    assert!(o["pixels"].as_u64().unwrap() > 200, "{stats}");
    let mean: Vec<f32> = (0..3)
        .map(|i| o["mean_radiance"][i].as_f64().unwrap() as f32)
        .collect();
    // The sphere (albedo 0.8) shows 0.8 E(n) / pi for its normals: its mean lies within
    // the range the CPU runtime gives over all directions at the centre.
    let bytes = AlignedBytes::read_file(&volume).unwrap();
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let k = vol
        .object_lighting::<9>(centre, Mode::Trilinear)
        .constants();
    let (mut lo, mut hi) = (f32::INFINITY, 0.0f32);
    for i in 0..200 {
        // Spherical Fibonacci directions.
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / 200.0;
        let phi = i as f32 * 2.399_963;
        let r = (1.0 - z * z).sqrt();
        let n = Vec3::new(r * phi.cos(), r * phi.sin(), z);
        let e = k.irradiance(centre + 0.5 * n, n).y * 0.8 / std::f32::consts::PI;
        lo = lo.min(e);
        hi = hi.max(e);
    }
    assert!(
        mean[1] >= 0.98 * lo && mean[1] <= 1.02 * hi,
        "mean {mean:?} outside [{lo}, {hi}]"
    );
}

#[test]
fn every_view_and_frame_sequences_render() {
    let volume = baked("views.irv");
    for view in ["probes", "cells", "validity", "slice"] {
        let out = scratch(&format!("{view}.png"));
        let Some(run) = render(&[
            scene().to_str().unwrap(),
            "--volume",
            volume.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--width",
            "64",
            "--height",
            "48",
            "--view",
            view,
            "--mode",
            "tricubic",
        ]) else {
            return;
        };
        assert!(
            run.status.success(),
            "{view}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert_eq!(png_size(&out), (64, 48));
    }
    // The slice against a reference (the volume itself: zero error).
    let out = scratch("error.png");
    let run = render(&[
        scene().to_str().unwrap(),
        "--volume",
        volume.to_str().unwrap(),
        "--view",
        "slice",
        "--reference",
        volume.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "24",
    ])
    .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    // Three frames along a path.
    let out = scratch("walk.png");
    let run = render(&[
        scene().to_str().unwrap(),
        "--volume",
        volume.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "24",
        "--object",
        "1,1,1",
        "--path",
        "1,1,1:4,3,4",
        "--frames",
        "3",
    ])
    .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for f in 0..3 {
        assert!(scratch(&format!("walk-{f:03}.png")).exists());
    }
}

#[test]
fn bad_render_arguments_are_clear_errors() {
    let volume = baked("bad.irv");
    let (s, v) = (scene(), volume.to_str().unwrap().to_owned());
    let s = s.to_str().unwrap();
    let out = scratch("bad.png");
    let o = out.to_str().unwrap();
    for (args, says) in [
        (
            vec![s, "--volume", "/nonexistent.irv", "-o", o],
            "nonexistent.irv",
        ),
        (
            vec![s, "--volume", &v, "-o", o, "--camera", "1,2,3"],
            "--camera",
        ),
        (
            vec![s, "--volume", &v, "-o", o, "--camera", "1,1,1:1,1,1"],
            "--camera",
        ),
        (
            vec![s, "--volume", &v, "-o", o, "--object", "1,2"],
            "--object",
        ),
        (
            vec![s, "--volume", &v, "-o", o, "--object", "1,2,3,-1"],
            "radius",
        ),
        (
            vec![s, "--volume", &v, "-o", o, "--path", "0,0,0:1,1,1"],
            "--path",
        ),
        (
            vec![s, "--volume", &v, "-o", o, "--reference", &v],
            "--reference",
        ),
        (
            vec![s, "--volume", &v, "-o", o, "--frames", "0"],
            "--frames",
        ),
        (
            vec!["/nonexistent.gltf", "--volume", &v, "-o", o],
            "nonexistent.gltf",
        ),
    ] {
        let run = irv(&[&["render"][..], &args].concat());
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}
