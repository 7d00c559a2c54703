//! Helpers shared by the `irv` end-to-end tests.

use std::path::PathBuf;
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
