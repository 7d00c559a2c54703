//! `irv bake` and `irv reference` end to end on a bundled scene.

use std::path::PathBuf;
use std::process::{Command, Output};

use irv_format::AlignedBytes;
use irv_runtime::{Mode, Volume};

mod common;
use common::{irv, root};

/// `irv bake SCENE -o OUT OPTIONS...`.
fn bake(scene: &std::path::Path, out: &std::path::Path, options: &[&str]) -> Output {
    let mut args = vec!["bake", scene.to_str().unwrap(), "-o", out.to_str().unwrap()];
    args.extend_from_slice(options);
    irv(&args)
}

/// A config whose bake traces what `irv reference` traces: rays and paths only, no
/// light samples at the probe and no radiance cache.
fn paths_only_config(name: &str) -> PathBuf {
    let path = scratch(name);
    std::fs::write(
        &path,
        "[probes]\nlight_samples_per_ray = 0.0\n\n[cache]\nenabled = false\n",
    )
    .unwrap();
    path
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("irv-cli-bake-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// `--encoding f16` writes f16 coefficients within f16's rounding of the f32 bake.
#[test]
fn encoding_option_stores_f16() {
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let options = [
        "--spacing",
        "1.0",
        "--max-level",
        "0",
        "--rays",
        "32",
        "--bounces",
        "1",
        "--backend",
        "cpu",
        "--quiet",
    ];
    let (f32_out, f16_out) = (scratch("enc-f32.irv"), scratch("enc-f16.irv"));
    assert!(bake(&scene, &f32_out, &options).status.success());
    let mut with_f16 = options.to_vec();
    with_f16.extend(["--encoding", "f16"]);
    let run = bake(&scene, &f16_out, &with_f16);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let (a, b) = (
        AlignedBytes::read_file(&f32_out).unwrap(),
        AlignedBytes::read_file(&f16_out).unwrap(),
    );
    let (a, b) = (
        Volume::from_bytes(a.as_bytes()).unwrap(),
        Volume::from_bytes(b.as_bytes()).unwrap(),
    );
    assert_eq!(a.file().encoding(), irv_format::Encoding::F32);
    assert_eq!(b.file().encoding(), irv_format::Encoding::F16);
    assert!(
        std::fs::metadata(&f16_out).unwrap().len() < std::fs::metadata(&f32_out).unwrap().len()
    );
    let (mut x, mut y) = (vec![0.0f32; 27], vec![0.0f32; 27]);
    for s in 0..a.file().sample_count() {
        a.file().sample_coefficients(s, &mut x);
        b.file().sample_coefficients(s, &mut y);
        for (p, q) in x.iter().zip(&y) {
            assert!(
                (p - q).abs() <= p.abs() * 2f32.powi(-11) + 6e-8,
                "sample {s}: {p} vs {q}"
            );
        }
    }
}

#[test]
fn bake_writes_a_volume_whose_probes_equal_the_reference_tracer() {
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let out = scratch("cornell.irv");
    let config = paths_only_config("paths.toml");
    let run = bake(
        &scene,
        &out,
        &[
            "--config",
            config.to_str().unwrap(),
            "--spacing",
            "1.0",
            "--max-level",
            "0",
            "--rays",
            "64",
            "--bounces",
            "2",
            "--backend",
            "cpu",
            "--quiet",
        ],
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    for word in [
        "wrote",
        "probes:",
        "rays/s",
        "time: load",
        "bands: truncation error",
    ] {
        assert!(stdout.contains(word), "{word} missing from\n{stdout}");
    }
    assert!(stderr.contains("backend: cpu"), "{stderr}");
    let bytes = AlignedBytes::read_file(&out).unwrap();
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    assert_eq!(vol.file().metadata().settings["bounces"], 2);

    // `irv reference` at the probe positions, point i traced as probe i: the same
    // estimator and random numbers as the bake, so every probe that was neither moved nor
    // filled is reproduced bit for bit.
    let positions = vol.file().positions();
    let csv: String = positions
        .iter()
        .map(|p| format!("{},{},{}\n", p[0], p[1], p[2]))
        .collect();
    let points = scratch("probes.csv");
    std::fs::write(&points, csv).unwrap();
    let run = irv(&[
        "reference",
        scene.to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
        "--rays",
        "64",
        "--bounces",
        "2",
        "--json",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), positions.len());
    let mut compared = 0;
    for (s, row) in rows.iter().enumerate() {
        if vol.file().validity()[s] != irv_format::layout::validity::VALID {
            continue;
        }
        let p = irv_sh::glam::Vec3::from_array(positions[s]);
        let baked = vol.sample::<9>(p, Mode::Nearest);
        let sh = row["sh"].as_array().unwrap();
        for k in 0..9 {
            for c in 0..3 {
                let want = sh[k][c].as_f64().unwrap() as f32;
                assert_eq!(baked[k][c], want, "probe {s}, coefficient {k}");
            }
        }
        compared += 1;
    }
    assert!(
        compared > positions.len() / 2,
        "{compared} of {}",
        positions.len()
    );
}

#[test]
fn bad_input_is_a_clear_error_and_writes_nothing() {
    let out = scratch("never.irv");
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let run = irv(&["bake", "no-such.gltf", "-o", out.to_str().unwrap()]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("no-such.gltf"));
    let run = bake(&scene, &out, &["--spacing", "0.001"]);
    assert!(!run.status.success());
    assert!(
        String::from_utf8_lossy(&run.stderr).contains("raise the spacing"),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let run = bake(
        &scene,
        &out,
        &["--backend", "vulkan", "--device", "no device has this name"],
    );
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("no device has this name"), "{stderr}");
    assert!(!out.exists());
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_the_bake_and_leaves_no_output() {
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let out = scratch("interrupted.irv");
    // Long enough to still be tracing after a second.
    let child = Command::new(env!("CARGO_BIN_EXE_irv"))
        .args([
            "bake",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--spacing",
            "0.1",
            "--rays",
            "4096",
            "--quiet",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("cancelled: nothing was written"),
        "{stderr}"
    );
    assert!(!out.exists());
    let dir = out.parent().unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains("interrupted.irv"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn the_real_cornell_box_bakes_to_a_plausible_volume() {
    // The Blender-exported Cornell box in ../shared (emissive ceiling lamp, no punctual
    // lights). In CI the shared data is always there; elsewhere say so and stop.
    let scene = root().join("../shared/scenes/cornell-vinc3r/cornellBox-2.80-Eevee-gltf.gltf");
    if !scene.exists() {
        assert!(
            std::env::var_os("CI").is_none(),
            "{} is missing in CI",
            scene.display()
        );
        eprintln!("skipping: {} not found", scene.display());
        return;
    }
    let out = scratch("vinc3r.irv");
    let run = bake(
        &scene,
        &out,
        &["--rays", "256", "--bounces", "2", "--quiet"],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let bytes = AlignedBytes::read_file(&out).unwrap();
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let up = irv_sh::glam::Vec3::Y;
    // Under the lamp (at y = 3), upward-facing irradiance beats downward-facing, and
    // everything is finite and non-negative where it faces the light.
    let p = irv_sh::glam::Vec3::new(0.0, 2.5, 0.5);
    let e_up = vol.irradiance(p, up, Mode::Trilinear);
    let e_down = vol.irradiance(p, -up, Mode::Trilinear);
    assert!(e_up.is_finite() && e_down.is_finite());
    assert!(
        e_up.min_element() > 0.0 && e_up.x > 2.0 * e_down.x,
        "{e_up} vs {e_down}"
    );
    // The red wall is at -x: light bounced off it is redder than light from +x.
    let q = irv_sh::glam::Vec3::new(0.0, 1.0, 0.5);
    let from_red = vol.irradiance(q, -irv_sh::glam::Vec3::X, Mode::Trilinear);
    let from_green = vol.irradiance(q, irv_sh::glam::Vec3::X, Mode::Trilinear);
    assert!(
        from_red.x / from_red.y > from_green.x / from_green.y,
        "{from_red} vs {from_green}"
    );
}

#[test]
fn the_vulkan_backend_bakes_the_same_volume() {
    // On lavapipe in CI (a missing device is a failure there); elsewhere whatever device
    // exists, or a note and nothing.
    let scene = root().join("assets/scenes/doorway-room.gltf");
    // The bundled config: light samples at the probe and the radiance cache, which the
    // CPU solves and the device reads.
    let config = root().join("assets/scenes/doorway-room.toml");
    let bake_with = |backend: &str, out: &PathBuf| {
        bake(
            &scene,
            out,
            &[
                "--config",
                config.to_str().unwrap(),
                "--spacing",
                "1.0",
                "--rays",
                "64",
                "--bounces",
                "2",
                "--backend",
                backend,
                "--quiet",
            ],
        )
    };
    let (cpu_out, gpu_out) = (scratch("doorway-cpu.irv"), scratch("doorway-vulkan.irv"));
    let gpu_run = bake_with("vulkan", &gpu_out);
    if !gpu_run.status.success() {
        let stderr = String::from_utf8_lossy(&gpu_run.stderr);
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true: {stderr}"
        );
        eprintln!("skipping: {stderr}");
        return;
    }
    let stdout = String::from_utf8_lossy(&gpu_run.stdout);
    assert!(stdout.contains("backend: vulkan ("), "{stdout}");
    for stage in ["path tracing", "projection", "device setup and uploads"] {
        assert!(stdout.contains(stage), "{stage} missing from\n{stdout}");
    }
    assert!(bake_with("cpu", &cpu_out).status.success());
    let (a, b) = (
        AlignedBytes::read_file(&cpu_out).unwrap(),
        AlignedBytes::read_file(&gpu_out).unwrap(),
    );
    let (cpu, gpu) = (
        Volume::from_bytes(a.as_bytes()).unwrap(),
        Volume::from_bytes(b.as_bytes()).unwrap(),
    );
    assert_eq!(cpu.file().validity(), gpu.file().validity());
    let mut close = 0;
    let positions = cpu.file().positions();
    for p in positions {
        let p = irv_sh::glam::Vec3::from_array(*p);
        let (x, y) = (
            cpu.sample::<9>(p, Mode::Nearest),
            gpu.sample::<9>(p, Mode::Nearest),
        );
        let scale = x[0].abs().max_element().max(1e-3);
        if (0..9).all(|k| (x[k] - y[k]).abs().max_element() <= 1e-3 * scale) {
            close += 1;
        }
    }
    assert!(
        close * 10 >= positions.len() * 9,
        "{close} of {} probes agree",
        positions.len()
    );
}

#[test]
fn auto_uses_a_vulkan_gpu_where_one_exists_else_the_cpu() {
    let scene = root().join("assets/scenes/open-yard.gltf");
    let options = [
        "--spacing",
        "8.0",
        "--rays",
        "16",
        "--bounces",
        "1",
        "--quiet",
    ];
    let mut args = vec!["bake", scene.to_str().unwrap(), "-o"];
    args.extend_from_slice(&options);

    // No Vulkan driver at all: the loader is pointed at a manifest that does not exist.
    let out = scratch("yard-no-vulkan.irv");
    let mut none = args.clone();
    none.insert(3, out.to_str().unwrap());
    let run = Command::new(env!("CARGO_BIN_EXE_irv"))
        .args(&none)
        .env("VK_ICD_FILENAMES", "/nonexistent/irv-no-driver.json")
        .env("VK_DRIVER_FILES", "/nonexistent/irv-no-driver.json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("backend: cpu (auto: no Vulkan device"),
        "{stderr}"
    );
    assert!(out.exists());

    // The machine's own drivers: lavapipe at least in CI, where it must be there.
    let out = scratch("yard-auto.irv");
    let run = bake(&scene, &out, &options);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    if stderr.contains("backend: cpu (auto: no Vulkan device") {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true needs a Vulkan device: {stderr}"
        );
        eprintln!("no Vulkan device here: only the CPU branch was checked");
        return;
    }
    // A CPU implementation of Vulkan (lavapipe here) is never auto's choice: the CPU
    // backend is faster on the same cores.
    if stderr.contains("is a CPU implementation") {
        assert!(
            stderr.contains("backend: cpu (auto: the only Vulkan device"),
            "{stderr}"
        );
        // Named, it is used.
        let start = stderr.find("device, ").unwrap() + "device, ".len();
        let end = stderr.rfind(", is a CPU implementation").unwrap();
        let name = stderr[start..end].to_owned();
        let mut named = args.clone();
        named.insert(3, out.to_str().unwrap());
        named.extend(["--device", &name]);
        let named = Command::new(env!("CARGO_BIN_EXE_irv"))
            .args(&named)
            .output()
            .unwrap();
        let named_err = String::from_utf8_lossy(&named.stderr);
        assert!(named.status.success(), "{named_err}");
        assert!(named_err.contains("backend: vulkan on "), "{named_err}");
        assert!(named_err.contains("(Cpu; auto)"), "{named_err}");
        return;
    }
    assert!(stderr.contains("backend: vulkan on "), "{stderr}");
    assert!(stderr.contains("; auto)"), "{stderr}");
    assert!(!stderr.contains("(Cpu;"), "{stderr}");
}

#[test]
fn an_octree_bake_reports_its_levels_and_loads_in_the_runtime() {
    let scenes = root().join("assets/scenes");
    let out = scratch("doorway-octree.irv");
    let config = scenes.join("doorway-room.toml");
    let run = bake(
        &scenes.join("doorway-room.gltf"),
        &out,
        &[
            "--config",
            config.to_str().unwrap(),
            "--rays",
            "64",
            "--bounces",
            "1",
            "--backend",
            "cpu",
            "--quiet",
        ],
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for word in [
        "in an octree of",
        "samples per level: L0 ",
        "leaves per level: L0 ",
        "estimated interpolation error",
        "bands: truncation error",
        "bytes: nodes ",
        "time: heuristics",
    ] {
        assert!(stdout.contains(word), "{word} missing from\n{stdout}");
    }
    let bytes = AlignedBytes::read_file(&out).unwrap();
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let file = vol.file();
    // As deep as the scene's config asks.
    let depth = irv_bake::BakeConfig::load(&config)
        .unwrap()
        .octree
        .max_level;
    assert!(depth >= 2, "the doorway room's config bakes an octree");
    assert_eq!(file.record().max_level, depth);
    assert_eq!(file.metadata().settings["layout"], "octree");
    // Coarse somewhere, fine somewhere.
    let levels: std::collections::BTreeSet<u8> = file
        .nodes()
        .iter()
        .filter(|n| n.first_child == irv_format::layout::NO_CHILD)
        .map(|n| n.level)
        .collect();
    assert!(levels.len() >= 2 && levels.contains(&depth), "{levels:?}");
    // Continuous lighting across the threshold, through the links.
    let a = vol.sample::<9>(irv_sh::glam::Vec3::new(3.0, 1.0, 4.5), Mode::Trilinear);
    assert!(a[0].min_element() > 0.0, "{a:?}");
}

/// Samples the grid puts outside the Cornell box (its 0.4 m lattice overshoots the +x
/// wall) get no light and no clear segment to those inside: flagged unreachable, and the
/// summary says how many and where.
#[test]
fn the_summary_says_which_samples_nobody_can_reach() {
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let config = scratch("outside.toml");
    std::fs::write(
        &config,
        "[grid]\nspacing = 0.4\n[octree]\nmax_level = 0\n[probes]\nrays = 32\nbounces = 1\n",
    )
    .unwrap();
    let out = scratch("outside.irv");
    let run = bake(&scene, &out, &["--config", config.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let bytes = AlignedBytes::read_file(&out).unwrap();
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let file = vol.file();
    let flagged: Vec<[f32; 3]> = (0..file.positions().len())
        .filter(|&s| file.validity()[s] & irv_format::layout::validity::UNREACHABLE != 0)
        .map(|s| file.positions()[s])
        .collect();
    assert!(!flagged.is_empty());
    // The box spans [0, 5.56] x [0, 5.49] x [0, 5.59].
    let beyond = [5.56, 5.49, 5.59];
    for p in &flagged {
        assert!(
            (0..3).any(|a| p[a] < 0.0 || p[a] > beyond[a]),
            "{p:?} is in the box"
        );
    }
    let line = stdout
        .lines()
        .find(|l| l.starts_with("unreachable: "))
        .unwrap_or_else(|| panic!("no unreachable line in\n{stdout}"));
    assert!(
        line.starts_with(&format!("unreachable: {} samples in ", flagged.len())),
        "{line}"
    );
    assert!(line.contains(" from (5.63, "), "{line}");
    let info = common::irv(&["info", out.to_str().unwrap(), "--json"]);
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(info["unreachable_samples"], flagged.len());
}
