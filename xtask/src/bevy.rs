//! `cargo xtask bevy`: the bundled Cornell box baked, exported with `irv export bevy`,
//! rendered in a real Bevy app (`examples/bevy`, its own workspace, headless on Vulkan)
//! and by `irv render` from the same view with the same exposure and tone mapping off
//! (`--tone-map clamp`, Bevy's `Tonemapping::None`), compared by SSIM against
//! [`MIN_SSIM`]. Not part of `test`: building Bevy alone takes longer on the 2-core CI
//! machine than the rest of the run.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The SSIM the two images must reach. What separates them is the ambient cubes' fit to
/// the SH (the format's own loss, reported by the export) and Bevy's PBR shading.
const MIN_SSIM: f64 = 0.95;

const CAMERA: &str = "2.78,2.74,0.3:2.78,2.5,5.5:70";
/// A sphere standing in for a character, shaded per pixel by both.
const CHARACTER: &str = "1.8,1.2,2.8,0.45";
const W: &str = "256";
const H: &str = "192";

pub(crate) fn run(root: &Path) -> Result<()> {
    let started = std::time::Instant::now();
    let work = root.join("target/irv/bevy");
    let assets = work.join("assets");
    std::fs::create_dir_all(&assets)?;
    crate::run(crate::cargo().args(["build", "--quiet", "--profile", "test", "-p", "irv"]))?;
    let irv = root.join("target/debug/irv");
    let scene = root.join("assets/scenes/cornell-box.gltf");
    let volume = work.join("cornell-box.irv");
    crate::run(
        Command::new(&irv)
            .arg("bake")
            .arg(&scene)
            .arg("--config")
            .arg(root.join("tests/golden/cornell-box.toml"))
            .args(["--backend", "cpu", "--quiet", "-o"])
            .arg(&volume),
    )?;
    crate::run(
        Command::new(&irv)
            .args(["export", "bevy"])
            .arg(&volume)
            .arg("-o")
            .arg(assets.join("cornell.ktx2")),
    )?;
    std::fs::copy(&scene, assets.join("cornell-box.gltf"))
        .context("cannot copy the scene beside the volume")?;
    // irv first, at its automatic exposure, which Bevy then takes.
    let irv_png = work.join("irv.png");
    let out = Command::new(&irv)
        .arg("render")
        .arg(&scene)
        .arg("--volume")
        .arg(&volume)
        .args(["--camera", CAMERA, "--width", W, "--height", H])
        .args(["--object", CHARACTER, "--object-shading", "pixel"])
        .args([
            "--tone-map",
            "clamp",
            "--surface-bias",
            "0",
            "--stats",
            "-o",
        ])
        .arg(&irv_png)
        .output()
        .context("cannot run irv render")?;
    if !out.status.success() {
        bail!(
            "irv render failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let stats: serde_json::Value = serde_json::from_str(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .find(|l| l.starts_with('{'))
            .context("irv render --stats printed no frame")?,
    )?;
    let exposure = stats["exposure"]
        .as_f64()
        .context("irv render --stats gave no exposure")?;
    let manifest = root.join("examples/bevy/Cargo.toml");
    // Its own target folder (examples/bevy/target, ignored), as its own workspace.
    let target_dir = root.join("examples/bevy/target");
    crate::run(
        crate::cargo()
            .args(["build", "--quiet", "--manifest-path"])
            .arg(&manifest)
            .env_remove("CARGO_TARGET_DIR"),
    )?;
    let bevy_png = work.join("bevy.png");
    let _ = std::fs::remove_file(&bevy_png);
    crate::run(
        Command::new(target_dir.join("debug/irv-bevy-example"))
            .arg("--assets")
            .arg(&assets)
            .args(["--scene", "cornell-box.gltf", "--volume", "cornell.ktx2"])
            .args(["--camera", CAMERA, "--width", W, "--height", H])
            .args([
                "--exposure",
                &exposure.to_string(),
                "--character",
                CHARACTER,
                "-o",
            ])
            .arg(&bevy_png)
            .env("WGPU_BACKEND", "vulkan"),
    )?;
    if !bevy_png.exists() {
        bail!("the Bevy app exited without writing {}", bevy_png.display());
    }
    match crate::golden::compare(&irv_png, &bevy_png, MIN_SSIM)? {
        Ok(ssim) => eprintln!(
            "bevy: Bevy against irv render: SSIM {ssim:.4} (>= {MIN_SSIM}), exposure {exposure}, in {:.0} s",
            started.elapsed().as_secs_f64()
        ),
        Err(why) => bail!("bevy: Bevy against irv render: {why}"),
    }
    Ok(())
}
