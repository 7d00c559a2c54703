//! Helpers shared by the `irv` end-to-end tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub(crate) fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs the `irv` binary with `args`.
pub(crate) fn irv(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_irv"))
        .args(args)
        .output()
        .expect("irv runs")
}

/// The stdout of a run that must succeed; otherwise fails the test with both outputs.
#[allow(dead_code)] // not every test file checks runs this way
pub(crate) fn ok(run: Output) -> String {
    assert!(
        run.status.success(),
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    String::from_utf8_lossy(&run.stdout).into_owned()
}

/// A coarse, quick CPU bake of the bundled Cornell box to `out` (1 m spacing, 64 rays,
/// two bounces), for tests that need some volume.
#[allow(dead_code)] // not every test file bakes
pub(crate) fn quick_bake(out: &Path) {
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let run = irv(&[
        "bake",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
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
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}
