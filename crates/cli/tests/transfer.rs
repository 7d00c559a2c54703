//! `irv transfer` on the bundled bowl, and `irv bake` with a `[path]` section.

use std::path::PathBuf;

use irv_format::{AlignedBytes, TransferKind};
use irv_runtime::{ObjectLighting, PrtLighting, PrtObject, Volume};
use irv_sh::glam::{Quat, Vec3};
use irv_sh::{ShRgb, ShRotator};

mod common;
use common::{irv, root};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("irv-cli-transfer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn transfer_writes_a_file_the_runtime_shades() {
    let out = bowl_transfer("bowl.irvt", &["--rays", "64", "--bounces", "1"]);
    // irv validate and irv info know transfer files.
    let run = irv(&["validate", out.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success() && text.contains("valid (transfer file"),
        "{text}"
    );
    let run = irv(&["info", out.to_str().unwrap(), "--json"]);
    let info: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(info["kind"], "interreflected");
    assert_eq!(info["meshes"][0]["triangles"], 1280);
    let mut bad = std::fs::read(&out).unwrap();
    let last = bad.len() - 40;
    bad[last] ^= 0x10;
    let corrupt = scratch("corrupt.irvt");
    std::fs::write(&corrupt, bad).unwrap();
    let run = irv(&["validate", corrupt.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(!run.status.success() && text.contains("code: 8"), "{text}");
    let bytes = AlignedBytes::copy_from(&std::fs::read(&out).unwrap());
    let object = PrtObject::from_bytes(bytes.as_bytes()).unwrap();
    let file = object.file();
    assert_eq!(
        (file.bands(), file.kind()),
        (3, TransferKind::Interreflected)
    );
    assert_eq!(file.metadata().mesh_names, ["glaze"]);

    // Under a sky from above, the bowl's inside bottom is darker than its rim.
    let mut sky = ShRgb::<9>::ZERO;
    sky.coeffs[0] = Vec3::splat(1.0);
    sky.coeffs[1] = Vec3::splat(0.8); // +y
    let world = ObjectLighting {
        centroid: Vec3::ZERO,
        sh: sky,
        gradient: [ShRgb::ZERO; 3],
    };
    let rotator = ShRotator::new(3).unwrap();
    let l = PrtLighting::new(&world, Quat::IDENTITY, Vec3::ZERO, false, &rotator).unwrap();
    let mesh = file.mesh(0).unwrap();
    let mut shaded = vec![Vec3::ZERO; mesh.vertices.len()];
    object.shade(0, &l, &mut shaded).unwrap();
    let mean = |keep: &dyn Fn(&irv_format::transfer::TransferVertex) -> bool| {
        let v: Vec<f32> = mesh
            .vertices
            .iter()
            .zip(&shaded)
            .filter(|(v, _)| keep(v))
            .map(|(_, s)| s.x)
            .collect();
        v.iter().sum::<f32>() / v.len() as f32
    };
    let bottom = mean(&|v| v.position[1] < 0.03 && v.normal[1] > 0.9);
    let rim = mean(&|v| v.position[1] > 0.149 && v.normal[1] > 0.9);
    assert!(bottom < 0.8 * rim, "bottom {bottom}, rim {rim}");
}

#[test]
fn transfer_refuses_bad_input_with_the_reason() {
    let bowl = root().join("assets/objects/bowl.gltf");
    let out = scratch("bad.irvt");
    let run = irv(&[
        "transfer",
        bowl.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--bands",
        "7",
    ]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("bands"));
    let missing = scratch("missing.gltf");
    let run = irv(&[
        "transfer",
        missing.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && stderr.contains("missing.gltf"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing is written on failure");
}

#[test]
fn bake_with_a_path_section_stores_path_samples() {
    let config = scratch("path.toml");
    std::fs::write(
        &config,
        "[grid]\nspacing = 1.0\n[probes]\nrays = 32\nbounces = 1\n\
         [path]\npoints = [[1.0, 1.0, 1.0], [4.0, 2.0, 4.0]]\nduration = 3.0\nsamples = 12\n",
    )
    .unwrap();
    let out = scratch("path.irv");
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let run = irv(&[
        "bake",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--backend",
        "cpu",
        "--quiet",
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("path: 12 samples over 0..3 s with gradients"),
        "{stdout}"
    );
    assert!(stdout.contains("% of the volume's"), "{stdout}");
    let bytes = AlignedBytes::copy_from(&std::fs::read(&out).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let path = irv_runtime::PathLighting::new(vol.file()).unwrap();
    assert_eq!(path.sample_count(), 12);
    assert!(path.has_gradients());
    assert!((path.position(3.0) - Vec3::new(4.0, 2.0, 4.0)).length() < 1e-5);
    // Lit by the ceiling light: positive light from above.
    assert!(path.sample::<9>(1.5).irradiance(Vec3::Y).x > 0.0);
}

/// `irv transfer` of the bundled bowl to `name` with `options`.
fn bowl_transfer(name: &str, options: &[&str]) -> PathBuf {
    let out = scratch(name);
    let bowl = root().join("assets/objects/bowl.gltf");
    let mut args = vec![
        "transfer",
        bowl.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(options);
    let run = irv(&args);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("wrote") && stdout.contains("vertices"),
        "{stdout}"
    );
    out
}

#[test]
fn render_lights_a_prt_object_from_the_volume() {
    let volume = scratch("cornell.irv");
    common::quick_bake(&volume);
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let mut means = Vec::new();
    for kind in ["unshadowed", "shadowed"] {
        let transfer = bowl_transfer(
            &format!("bowl-{kind}.irvt"),
            &["--kind", kind, "--rays", "64"],
        );
        let out = scratch(&format!("prt-{kind}.png"));
        let run = irv(&[
            "render",
            scene.to_str().unwrap(),
            "--volume",
            volume.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--width",
            "320",
            "--height",
            "240",
            // In open space, 1 m and more from every surface: the lighting there is the
            // probes' own, not an interpolation across a block's shadow.
            "--camera",
            "1.5,3.4,4.3:1.5,2.5,4.5",
            "--object",
            "1.5,2.5,4.5",
            "--object-transfer",
            transfer.to_str().unwrap(),
            "--object-yaw",
            "30",
            "--stats",
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        if !run.status.success() && stderr.contains("no GPU adapter") {
            assert!(std::env::var("CI").as_deref() != Ok("true"), "{stderr}");
            eprintln!("skipping: {stderr}");
            return;
        }
        assert!(run.status.success(), "{stderr}");
        let stats: serde_json::Value =
            serde_json::from_str(String::from_utf8_lossy(&run.stdout).trim()).unwrap();
        let o = &stats["objects"][0];
        assert!(o["pixels"].as_u64().unwrap() > 500, "{stats}");
        means.push(o["mean_radiance"][1].as_f64().unwrap());
    }
    eprintln!(
        "bowl mean radiance: unshadowed {}, shadowed {}",
        means[0], means[1]
    );
    // Looking into the bowl: its self-shadowing darkens it.
    assert!(means[1] > 0.0 && means[1] < 0.9 * means[0], "{means:?}");
    let run = irv(&[
        "render",
        scene.to_str().unwrap(),
        "--volume",
        volume.to_str().unwrap(),
        "-o",
        scratch("x.png").to_str().unwrap(),
        "--object-shading",
        "prt",
        "--object",
        "1,1,1",
    ]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("--object-transfer"));
}

#[test]
fn a_missing_file_is_reported_once() {
    let missing = scratch("nowhere.gltf");
    for command in ["transfer", "bake"] {
        let run = irv(&[
            command,
            missing.to_str().unwrap(),
            "-o",
            scratch("x.out").to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success());
        assert_eq!(
            stderr.matches("os error 2").count(),
            1,
            "{command}: {stderr}"
        );
    }
}
