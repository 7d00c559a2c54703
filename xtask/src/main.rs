//! `cargo xtask <verb>`: everything a contributor or CI runs.
//!
//! - `bake [SCENE] [irv bake options]`: the main job, `irv bake` on a bundled scene
//!   (`cornell-box` by default) with its settings, to `target/irv/SCENE.irv`, then a
//!   preview render of it, `target/irv/SCENE.png`.
//! - `test`: make prerequisites present, then formatting, tidy, lints, every test.
//! - `tidy`: the structural rules (`tidy.rs`): layers, module docs, file sizes.
//! - `bench [sh|format|runtime|tracer|vulkan|octree|sweep|near|probes|embree|prt|set|instructions|all]`: criterion benchmarks (runtime also prints its table; `embree` installs libembree-dev and is not part of `all`; `instructions [BENCH_BINARY]` counts instructions per runtime query under valgrind, installing it, also not part of `all`).
//! - `assets [--check]`: regenerate the procedural assets in `assets/` (or check them).
//! - `hashes [--bless]`: bake fixed outputs on the CPU and compare their hashes with
//!   `tests/hashes/hashes.txt`, what a refactoring must not change (`hashes.rs`; not part
//!   of `test`).
//! - `golden [--bless]`: bake the bundled scenes, render fixed views, compare them with
//!   `tests/golden/*.png` (part of `test`).
//! - `slurm`: a tiled bake as a Slurm job array on a one-node cluster started here
//!   (`slurm.rs`; part of `test`).
//! - `bevy`: the Cornell box exported to Bevy and rendered in a real Bevy app
//!   (`examples/bevy`), compared with `irv render` (`bevy.rs`; not part of `test`).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

mod assets;
mod benchtable;
mod bevy;
mod golden;
mod hashes;
mod instructions;
mod plots;
mod prereq;
mod scenes;
mod slurm;
mod tidy;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = project_root();
    std::env::set_current_dir(&root)?;
    match args.first().map(String::as_str) {
        Some("bake") => bake(&root, &args[1..]),
        Some("test") => test(&root),
        Some("bench") => bench(&args[1..]),
        Some("fuzz") => fuzz(&root, &args[1..]),
        Some("golden") => golden::run(&root, args.get(1).map(String::as_str) == Some("--bless")),
        Some("assets") => assets::run(&root, args.get(1).map(String::as_str) == Some("--check")),
        Some("tidy") => tidy::run(&root),
        Some("hashes") => hashes::run(&root, args.get(1).map(String::as_str) == Some("--bless")),
        Some("slurm") => slurm::run(&root),
        Some("bevy") => bevy::run(&root),
        _ => {
            eprintln!(
                "usage: cargo xtask <bake | test | tidy | bench [sh|format|runtime|tracer|vulkan|octree|sweep|near|probes|embree|prt|set|instructions|all] | fuzz [--seconds N] | assets [--check] | golden [--bless] | hashes [--bless] | slurm | bevy>\n\n\
                 bake    bake a bundled scene (cornell-box, doorway-room, open-yard) to target/irv/\n\
                 test    install missing prerequisites, then fmt, tidy, clippy and every test\n\
                 tidy    check layering, module docs and file sizes\n\
                 bench   run the criterion benchmarks\n\
                 fuzz    fuzz the volume reader (cargo-fuzz; default 60 s)\n\
                 assets  regenerate the procedural assets (--check: fail if they are stale)\n\
                 golden  render the bundled scenes and compare with tests/golden (--bless: accept)\n\
                 hashes  bake fixed outputs and compare their hashes with tests/hashes (--bless: accept)\n\
                 slurm   a tiled bake as a Slurm job array on a one-node cluster started here\n\
                 bevy    export the Cornell box to Bevy, render it there and compare with irv render"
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

/// Bakes a bundled scene (`cornell-box` by default) with its settings to
/// `target/irv/NAME.irv` and renders a preview, `target/irv/NAME.png`.
fn bake(root: &Path, args: &[String]) -> Result<()> {
    // `cargo xtask bake [SCENE] [irv bake options, e.g. --rays 256]`.
    let (name, rest) = match args.split_first() {
        Some((n, rest)) if !n.starts_with('-') => (n.as_str(), rest),
        _ => ("cornell-box", args),
    };
    let scenes = root.join("assets/scenes");
    let scene = scenes.join(format!("{name}.gltf"));
    if !scene.exists() {
        let known: Vec<String> = std::fs::read_dir(&scenes)
            .map(|d| {
                d.flatten()
                    .filter_map(|e| {
                        e.file_name()
                            .to_str()?
                            .strip_suffix(".gltf")
                            .map(str::to_owned)
                    })
                    .collect()
            })
            .unwrap_or_default();
        anyhow::bail!(
            "no scene {}; the bundled ones are: {}",
            scene.display(),
            known.join(", ")
        );
    }
    let out_dir = root.join("target/irv");
    std::fs::create_dir_all(&out_dir)?;
    let config = scenes.join(format!("{name}.toml"));
    let tiled =
        std::fs::read_to_string(&config).is_ok_and(|t| t.lines().any(|l| l.trim() == "[tiles]"));
    if tiled {
        // A tiled config: the tiles and their index in `target/irv/NAME/` (`irv render`
        // takes one volume, so no preview).
        let out = out_dir.join(name).join(format!("{name}.irvset"));
        let mut cmd = cargo();
        cmd.args(["run", "--quiet", "--release", "-p", "irv", "--", "bake"])
            .arg(&scene)
            .arg("--config")
            .arg(&config)
            .arg("-o")
            .arg(&out)
            .args(rest);
        return run(&mut cmd);
    }
    let out = out_dir.join(format!("{name}.irv"));
    let mut cmd = cargo();
    cmd.args(["run", "--quiet", "--release", "-p", "irv", "--", "bake"])
        .arg(&scene)
        .arg("-o")
        .arg(&out);
    if config.exists() {
        cmd.arg("--config").arg(&config);
    }
    cmd.args(rest);
    run(&mut cmd)?;
    run(cargo()
        .args(["run", "--quiet", "--release", "-p", "irv", "--", "info"])
        .arg(&out))?;
    // A look at the result: the default view (inside the bounds, looking +z).
    let preview = out.with_extension("png");
    run(cargo()
        .args(["run", "--quiet", "--release", "-p", "irv", "--", "render"])
        .arg(&scene)
        .arg("--volume")
        .arg(&out)
        .arg("-o")
        .arg(&preview))?;
    eprintln!("xtask: preview {}", preview.display());
    Ok(())
}

fn test(root: &Path) -> Result<()> {
    let started = std::time::Instant::now();
    prereq::ensure()?;
    run(cargo().args(["fmt", "--all", "--check"]))?;
    tidy::run(root)?;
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
        ("irv-format", "libm"),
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
    // Tools teams take these three as published crates: each must package (its files,
    // the runtime's WGSL module among them, inside the crate).
    run(cargo().args([
        "package",
        "--quiet",
        "--no-verify",
        "--allow-dirty",
        "-p",
        "irv-sh",
        "-p",
        "irv-format",
        "-p",
        "irv-runtime",
    ]))?;
    // `irv` without its window (the `view` feature): no winit.
    run(cargo().args(["check", "--quiet", "-p", "irv", "--no-default-features"]))?;
    run(cargo().args(["test", "--workspace", "--all-targets"]))?;
    // Optional features with their own code paths.
    run(cargo().args([
        "test",
        "--quiet",
        "-p",
        "irv-format",
        "--features",
        "mmap",
        "--test",
        "roundtrip",
    ]))?;
    // Unoptimised, as a game's debug build compiles it: the queries' stack frames grow
    // with every inlined copy there, so the small-stack test has teeth only at opt-level 0.
    run(cargo().args([
        "test",
        "--quiet",
        "-p",
        "irv-runtime",
        "--test",
        "kernels",
        "--config",
        "profile.test.package.irv-runtime.opt-level=0",
        "--",
        "queries_fit_a_small_stack",
    ]))?;
    run(cargo().args(["test", "--workspace", "--doc"]))?;
    run(cargo()
        .args(["doc", "--workspace", "--no-deps", "--quiet"])
        .env("RUSTDOCFLAGS", "-D warnings"))?;
    golden::run(root, false)?;
    slurm::run(root)?;
    eprintln!(
        "xtask: all tests passed in {:.0} s",
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Fuzzes the volume reader with cargo-fuzz, seeding the corpus with the valid and
/// malformed files of `crates/format/tests/corpus`. Not part of `cargo xtask test`.
fn fuzz(root: &Path, args: &[String]) -> Result<()> {
    let seconds = match args {
        [] => 60,
        [flag, n] if flag == "--seconds" => n.parse().context("--seconds takes a whole number")?,
        _ => bail!("usage: cargo xtask fuzz [--seconds N]"),
    };
    let fuzz_dir = root.join("crates/format/fuzz");
    let corpus = fuzz_dir.join("corpus/load");
    std::fs::create_dir_all(&corpus)?;
    for entry in std::fs::read_dir(root.join("crates/format/tests/corpus"))? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "irv") {
            std::fs::copy(&path, corpus.join(path.file_name().expect("a file")))?;
        }
    }
    if Command::new("cargo")
        .args(["fuzz", "--version"])
        .output()
        .map(|o| !o.status.success())
        .unwrap_or(true)
    {
        bail!("cargo-fuzz is not installed: cargo install cargo-fuzz");
    }
    // cargo-fuzz passes nightly-only sanitizer flags; RUSTC_BOOTSTRAP lets the stable
    // toolchain (the only one these machines have) accept them.
    run(Command::new("cargo")
        .current_dir(&fuzz_dir)
        .env("RUSTC_BOOTSTRAP", "1")
        .args([
            "fuzz",
            "run",
            "load",
            "corpus/load",
            "--",
            &format!("-max_total_time={seconds}"),
            "-rss_limit_mb=1024",
        ]))
}

fn bench(args: &[String]) -> Result<()> {
    let which = args.first().map(String::as_str).unwrap_or("all");
    if which == "instructions" {
        let binary = args.get(1).map(String::as_str);
        return instructions::count(&project_root().join("target/irv/callgrind"), binary);
    }
    let suites: &[(&str, &str)] = match which {
        "sh" => &[("irv-sh", "sh")],
        "format" => &[("irv-format", "format")],
        "runtime" => &[("irv-runtime", "runtime")],
        "tracer" => &[("irv-bake", "tracer")],
        "vulkan" => &[("irv-bake", "vulkan")],
        "octree" => &[("irv-bake", "octree")],
        "sweep" => &[("irv-bake", "sweep")],
        "near" => &[("irv-bake", "near_surface")],
        "probes" => &[("irv-bake", "probes")],
        "embree" => &[("irv-bake", "embree")],
        "prt" => &[("irv-bake", "prt"), ("irv-runtime", "prt")],
        "set" => &[("irv-runtime", "set"), ("irv", "shards")],
        "all" => &[
            ("irv-sh", "sh"),
            ("irv-format", "format"),
            ("irv-runtime", "runtime"),
            ("irv-bake", "tracer"),
            ("irv-bake", "vulkan"),
            ("irv-bake", "octree"),
            ("irv-bake", "sweep"),
            ("irv-bake", "near_surface"),
            ("irv-bake", "probes"),
            ("irv-bake", "prt"),
            ("irv-runtime", "prt"),
            ("irv-runtime", "set"),
            ("irv", "shards"),
        ],
        other => {
            bail!(
                "unknown benchmark suite `{other}` (known: sh, format, runtime, tracer, vulkan, octree, sweep, near, probes, embree, prt, set, instructions, all)"
            )
        }
    };
    let extra = if args.is_empty() { &[][..] } else { &args[1..] };
    // `bench sweep --plots-only`: redraw the plots from the last sweep's CSV.
    let plots_only = which == "sweep" && extra == ["--plots-only"];
    for (package, name) in suites.iter().filter(|_| !plots_only) {
        let mut command = cargo();
        command.args(["bench", "-p", package, "--bench", name]);
        if *name == "embree" {
            prereq::ensure_package(prereq::has_embree, "libembree-dev", "the Embree comparison")?;
            command.args(["--features", "embree"]);
        }
        run(command.args(extra))?;
    }
    if suites.iter().any(|(_, n)| *n == "runtime") {
        benchtable::print_runtime(&project_root().join("target/criterion"))?;
    }
    if suites.iter().any(|(_, n)| *n == "vulkan") {
        benchtable::print_vulkan(&project_root().join("target/criterion"))?;
    }
    if suites.iter().any(|(_, n)| *n == "sweep") {
        let csv = project_root().join("target/irv/sweep.csv");
        for p in plots::draw(&csv)? {
            eprintln!("xtask: wrote {}", p.display());
        }
        println!("\nPareto front of error against bake time:\n");
        print!("{}", plots::front_table(&plots::read_csv(&csv)?));
    }
    Ok(())
}
