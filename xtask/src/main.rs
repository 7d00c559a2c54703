//! `cargo xtask <verb>`: everything a contributor or CI runs.
//!
//! - `bake`: the main job on the bundled scene (until the baker lands: project the bundled
//!   sky into SH and print it).
//! - `test`: make prerequisites present, then formatting, lints, every test.
//! - `bench [sh]`: criterion benchmarks.
//! - `assets [--check]`: regenerate the procedural assets in `assets/` (or check them).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

mod assets;
mod prereq;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = project_root();
    std::env::set_current_dir(&root)?;
    match args.first().map(String::as_str) {
        Some("bake") => bake(&root),
        Some("test") => test(&root),
        Some("bench") => bench(&args[1..]),
        Some("assets") => assets::run(&root, args.get(1).map(String::as_str) == Some("--check")),
        _ => {
            eprintln!(
                "usage: cargo xtask <bake | test | bench [sh|format|all] | assets [--check]>\n\n\
                 bake    bake the bundled scene (today: project assets/env/sky.hdr into SH)\n\
                 test    install missing prerequisites, then fmt, clippy and every test\n\
                 bench   run the criterion benchmarks\n\
                 assets  regenerate the procedural assets (--check: fail if they are stale)"
            );
            bail!("no or unknown verb");
        }
    }
}

fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the root")
        .to_path_buf()
}

/// Runs a command, echoing it, and fails with its name on a non-zero exit.
pub(crate) fn run(cmd: &mut Command) -> Result<()> {
    eprintln!("xtask: $ {}", describe(cmd));
    let status = cmd
        .status()
        .with_context(|| format!("could not start {}", describe(cmd)))?;
    if !status.success() {
        bail!("`{}` failed ({status})", describe(cmd));
    }
    Ok(())
}

fn describe(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

fn bake(root: &Path) -> Result<()> {
    let sky = root.join("assets/env/sky.hdr");
    eprintln!(
        "xtask: the scene baker is not built yet (issues 5-7); projecting the bundled sky {}",
        sky.display()
    );
    run(cargo()
        .args(["run", "--quiet", "--release", "-p", "irv", "--", "env-sh"])
        .arg(&sky)
        .args(["--bands", "3"]))?;
    run(cargo()
        .args(["run", "--quiet", "--release", "-p", "irv", "--", "env-sh"])
        .arg(&sky)
        .args(["--bands", "3", "--irradiance", "--window", "auto"]))
}

fn test(root: &Path) -> Result<()> {
    let started = std::time::Instant::now();
    prereq::ensure_vulkan()?;
    run(cargo().args(["fmt", "--all", "--check"]))?;
    assets::run(root, true)?;
    run(cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--quiet",
        "--",
        "-D",
        "warnings",
    ]))?;
    // The runtime-facing crates must build without std.
    for (package, features) in [
        ("irv-sh", "libm"),
        ("irv-sh", "libm,alloc"),
        ("irv-runtime", "libm"),
    ] {
        run(cargo().args([
            "build",
            "--quiet",
            "-p",
            package,
            "--no-default-features",
            "--features",
            features,
        ]))?;
    }
    run(cargo().args(["test", "--workspace", "--all-targets"]))?;
    run(cargo().args(["test", "--workspace", "--doc"]))?;
    run(cargo()
        .args(["doc", "--workspace", "--no-deps", "--quiet"])
        .env("RUSTDOCFLAGS", "-D warnings"))?;
    eprintln!(
        "xtask: all tests passed in {:.0} s",
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn bench(args: &[String]) -> Result<()> {
    let which = args.first().map(String::as_str).unwrap_or("all");
    match which {
        "sh" => run(cargo()
            .args(["bench", "-p", "irv-sh", "--bench", "sh"])
            .args(&args[1..])),
        other => bail!("unknown benchmark suite `{other}` (known: sh)"),
    }
}
