//! `cargo xtask bench instructions`: instructions per runtime query, counted by
//! valgrind's callgrind on the runtime bench binary. Unlike the timings these counts do
//! not move with the machine's load, so a kernel change can be judged on a noisy VM
//! (they say nothing of cache misses or stalls: the timings still decide).

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};

/// Queries per iteration in `crates/runtime/benches/runtime.rs`.
const QUERIES: f64 = 4096.0;

/// (bench row at depth 0, its group, the fused entry point it calls, queries per call).
const ROWS: [(&str, &str, &str, f64); 16] = [
    ("trilinear walk", QUERY, "sample_fused", 1.0),
    ("taylor walk", QUERY, "sample_fused", 1.0),
    ("tricubic walk", QUERY, "sample_fused", 1.0),
    (
        "cursor trilinear walk",
        QUERY,
        "sample_at_cursor_fused",
        1.0,
    ),
    ("cursor taylor walk", QUERY, "sample_at_cursor_fused", 1.0),
    ("cursor tricubic walk", QUERY, "sample_at_cursor_fused", 1.0),
    ("batch trilinear walk", QUERY, "sample_batch_fused", QUERIES),
    ("batch taylor walk", QUERY, "sample_batch_fused", QUERIES),
    // Random points: the batch's locating and prefetching ahead against `sample`.
    ("trilinear random", QUERY, "sample_fused", 1.0),
    ("taylor random", QUERY, "sample_fused", 1.0),
    (
        "batch trilinear random",
        QUERY,
        "sample_batch_fused",
        QUERIES,
    ),
    ("batch taylor random", QUERY, "sample_batch_fused", QUERIES),
    // Every query in a leaf with a visibility lattice, against the same volume without.
    (
        "trilinear walk, without lattices",
        VISIBILITY,
        "sample_fused",
        1.0,
    ),
    (
        "trilinear walk, every leaf a lattice",
        VISIBILITY,
        "sample_fused",
        1.0,
    ),
    (
        "taylor walk, without lattices",
        VISIBILITY,
        "sample_fused",
        1.0,
    ),
    (
        "taylor walk, every leaf a lattice",
        VISIBILITY,
        "sample_fused",
        1.0,
    ),
];

const QUERY: &str = "query L2 depth 0";
const VISIBILITY: &str = "visibility L2 depth 0";

/// Builds the runtime bench binary and counts its walk and random rows; or counts `binary`, a bench
/// binary built elsewhere (say in a `git worktree` of an older commit, to compare).
pub(crate) fn count(out_dir: &Path, binary: Option<&str>) -> Result<()> {
    if let Some(binary) = binary {
        crate::prereq::ensure_package(
            crate::prereq::has_valgrind,
            "valgrind",
            "instruction counts",
        )?;
        return run(Path::new(binary), out_dir);
    }
    crate::prereq::ensure_package(
        crate::prereq::has_valgrind,
        "valgrind",
        "instruction counts",
    )?;
    let output = crate::cargo()
        .args([
            "bench",
            "--no-run",
            "-p",
            "irv-runtime",
            "--bench",
            "runtime",
        ])
        .args(["--message-format=json"])
        .stderr(std::process::Stdio::inherit())
        .output()
        .context("building the runtime benchmarks")?;
    if !output.status.success() {
        bail!("building the runtime benchmarks failed");
    }
    let bench = String::from_utf8_lossy(&output.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|m| m["target"]["name"] == "runtime" && m["target"]["kind"][0] == "bench")
        .find_map(|m| m["executable"].as_str().map(std::path::PathBuf::from))
        .context("no runtime bench executable in cargo's output")?;
    run(&bench, out_dir)
}

fn run(bench: &Path, out_dir: &Path) -> Result<()> {
    std::fs::create_dir_all(out_dir)?;
    println!(
        "\nInstructions per query (callgrind, depth 0, walks and random points; L2 f32 with gradients):\n"
    );
    println!("| row | instructions |");
    println!("|---|---|");
    for (row, group, entry, per_call) in ROWS {
        let file = format!("{group} {row}").replace([' ', ','], "_");
        let out = out_dir.join(format!("{file}.callgrind"));
        let status = Command::new("valgrind")
            .args(["--tool=callgrind", "--quiet"])
            .arg(format!("--callgrind-out-file={}", out.display()))
            .arg(bench)
            .args([
                "--bench",
                &format!("^{group}/{row}$"),
                "--profile-time",
                "1",
            ])
            // A volume small enough to build quickly under valgrind; no `locate` group.
            .env("IRV_BENCH_DEPTHS", "0")
            .env("IRV_BENCH_SIDE", "16")
            .env("IRV_BENCH_SKIP_LOCATE", "1")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .context("running valgrind")?;
        if !status.success() {
            bail!("valgrind on `{row}` failed ({status})");
        }
        let (cost, calls) = inclusive(&out, entry)?;
        if calls == 0 {
            bail!("`{row}` made no call to {entry} (did the CPU or valgrind lack AVX2?)");
        }
        println!("| {row} | {:.0} |", cost as f64 / (calls as f64 * per_call));
    }
    Ok(())
}

/// Total inclusive instruction count of the calls to `function` in a callgrind output
/// file, and how many calls there were.
fn inclusive(path: &Path, function: &str) -> Result<(u64, u64)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    // Names are compressed: `(id) name` the first time, `(id)` after.
    let mut names: HashMap<String, String> = HashMap::new();
    let mut target = false;
    let mut pending_calls: Option<u64> = None;
    let (mut cost, mut calls) = (0u64, 0u64);
    for line in text.lines() {
        if let Some(rest) = line
            .strip_prefix("cfn=")
            .or_else(|| line.strip_prefix("fn="))
        {
            let name = match rest.split_once(' ') {
                Some((id, name)) => {
                    names.insert(id.to_owned(), name.to_owned());
                    name.to_owned()
                }
                None => names.get(rest).cloned().unwrap_or_default(),
            };
            // Only a `cfn=` line names the callee of the `calls=` that follows.
            // A method of `Volume` named `function`, wherever its impl lives
            // (`irv_runtime::Volume::f`, `irv_runtime::query::<impl …::Volume>::f`).
            target = line.starts_with("cfn=")
                && name.contains("Volume")
                && name.match_indices(function).any(|(at, _)| {
                    let after = &name[at + function.len()..];
                    !after.starts_with(|c: char| c.is_alphanumeric() || c == '_')
                        && name[..at].ends_with("::")
                });
            continue;
        }
        if let Some(rest) = line.strip_prefix("calls=") {
            pending_calls = if target {
                rest.split_whitespace().next().and_then(|c| c.parse().ok())
            } else {
                None
            };
            continue;
        }
        if let Some(n) = pending_calls.take() {
            // The line after `calls=`: position(s), then the inclusive cost.
            let inclusive: u64 = line
                .split_whitespace()
                .last()
                .and_then(|c| c.parse().ok())
                .with_context(|| format!("callgrind cost line `{line}`"))?;
            cost += inclusive;
            calls += n;
        }
    }
    Ok((cost, calls))
}
