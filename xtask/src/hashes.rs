//! `cargo xtask hashes [--bless]`: what a refactoring must not change. Bakes the bundled
//! scenes with the golden settings and with `tests/hashes/*.toml` (gradients, dilation,
//! relocation, a path, f16 and unorm8, an octree choosing its bands), bakes transfer
//! vectors of the bowl and traces `irv reference` points, all on the CPU, and compares
//! a hash of every output with `tests/hashes/hashes.txt` (`--bless` rewrites it).
//!
//! Not part of `cargo xtask test`: floating point is bit for bit the same for any
//! thread count on one machine, but the system's math library may round a last bit
//! differently on another CPU. Run it before and after a change on the same machine.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};

/// One output: its name and the `irv` arguments that make it (`OUT` is replaced by the
/// output path, `ROOT` by the repository root).
const RUNS: &[(&str, &[&str])] = &[
    (
        "golden-cornell-box.irv",
        &[
            "bake",
            "ROOT/assets/scenes/cornell-box.gltf",
            "--config",
            "ROOT/tests/golden/cornell-box.toml",
        ],
    ),
    (
        "golden-doorway-room.irv",
        &[
            "bake",
            "ROOT/assets/scenes/doorway-room.gltf",
            "--config",
            "ROOT/tests/golden/doorway-room.toml",
        ],
    ),
    (
        "golden-open-yard.irv",
        &[
            "bake",
            "ROOT/assets/scenes/open-yard.gltf",
            "--config",
            "ROOT/tests/golden/open-yard.toml",
        ],
    ),
    (
        "grad-cornell-box.irv",
        &[
            "bake",
            "ROOT/assets/scenes/cornell-box.gltf",
            "--config",
            "ROOT/tests/hashes/grid-grad.toml",
        ],
    ),
    (
        "grad-doorway-room.irv",
        &[
            "bake",
            "ROOT/assets/scenes/doorway-room.gltf",
            "--config",
            "ROOT/tests/hashes/grid-grad.toml",
        ],
    ),
    (
        "reloc-cornell-box.irv",
        &[
            "bake",
            "ROOT/assets/scenes/cornell-box.gltf",
            "--config",
            "ROOT/tests/hashes/grid-reloc.toml",
        ],
    ),
    (
        "reloc-doorway-room.irv",
        &[
            "bake",
            "ROOT/assets/scenes/doorway-room.gltf",
            "--config",
            "ROOT/tests/hashes/grid-reloc.toml",
        ],
    ),
    (
        "octb-doorway.irv",
        &[
            "bake",
            "ROOT/assets/scenes/doorway-room.gltf",
            "--config",
            "ROOT/tests/hashes/oct-bands.toml",
            "--threads",
            "1",
        ],
    ),
    (
        "octb-cornell.irv",
        &[
            "bake",
            "ROOT/assets/scenes/cornell-box.gltf",
            "--config",
            "ROOT/tests/hashes/oct-bands.toml",
        ],
    ),
    (
        "bowl.irvt",
        &[
            "transfer",
            "ROOT/assets/objects/bowl.gltf",
            "--rays",
            "64",
            "--bands",
            "4",
        ],
    ),
    (
        "bowl-shadowed.irvt",
        &[
            "transfer",
            "ROOT/assets/objects/bowl.gltf",
            "--kind",
            "shadowed",
            "--rays",
            "64",
        ],
    ),
];

/// 64-bit FNV-1a: enough to tell two outputs apart, no dependency.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

pub(crate) fn run(root: &Path, bless: bool) -> Result<()> {
    crate::run(crate::cargo().args(["build", "--quiet", "--profile", "test", "-p", "irv"]))?;
    let irv = root.join("target/debug/irv");
    let work = root.join("target/irv/hashes");
    std::fs::create_dir_all(&work)?;
    let root_s = root.to_string_lossy();
    let mut list = String::new();
    for (name, args) in RUNS {
        let out = work.join(name);
        let args: Vec<String> = args.iter().map(|a| a.replace("ROOT", &root_s)).collect();
        let mut cmd = Command::new(&irv);
        cmd.args(&args).arg("--quiet").arg("-o").arg(&out);
        if args[0] == "bake" {
            cmd.args(["--backend", "cpu"]);
        }
        let status = cmd
            .output()
            .with_context(|| format!("running irv for {name}"))?;
        if !status.status.success() {
            bail!("{name}: {}", String::from_utf8_lossy(&status.stderr));
        }
        let bytes = std::fs::read(&out)?;
        writeln!(list, "{:016x}  {name}", fnv1a(&bytes))?;
    }
    let reference = Command::new(&irv)
        .arg("reference")
        .arg(root.join("assets/scenes/doorway-room.gltf"))
        .arg("--points")
        .arg(root.join("tests/hashes/points.txt"))
        .args(["--rays", "256", "--json", "--config"])
        .arg(root.join("tests/hashes/oct-bands.toml"))
        .output()
        .context("running irv reference")?;
    if !reference.status.success() {
        bail!(
            "irv reference: {}",
            String::from_utf8_lossy(&reference.stderr)
        );
    }
    writeln!(list, "{:016x}  reference.json", fnv1a(&reference.stdout))?;
    let file = root.join("tests/hashes/hashes.txt");
    if bless {
        std::fs::write(&file, &list)?;
        eprintln!("hashes: wrote {}", file.display());
        return Ok(());
    }
    let expected = std::fs::read_to_string(&file)
        .with_context(|| format!("{} (make it with --bless)", file.display()))?;
    let differ: Vec<&str> = list
        .lines()
        .zip(expected.lines())
        .filter(|(a, b)| a != b)
        .map(|(a, _)| a.split_whitespace().nth(1).unwrap_or(""))
        .collect();
    if !differ.is_empty() || list.lines().count() != expected.lines().count() {
        bail!(
            "outputs changed: {differ:?} (compare with {})",
            file.display()
        );
    }
    eprintln!(
        "hashes: all {} outputs as in {}",
        list.lines().count(),
        file.display()
    );
    Ok(())
}
