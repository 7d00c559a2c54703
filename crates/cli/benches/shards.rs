//! Tiled bakes as processes (`cargo xtask bench set`, after the runtime's set bench): a
//! bundled scene's own settings with `[tiles]`, baked by one `irv bake --threads 1`
//! and by two shards at once (`--shard 0/2` and `1/2`, one thread each), each solving
//! the radiance cache or both reading it from `--prepare` (run before them on both
//! cores: the one step that does not shard), the merge,
//! and each bake's peak memory at several tile sizes (`/usr/bin/time -f %M`). Medians of
//! `IRV_SHARDS_RUNS` runs (default 3); prints a markdown table.
//!
//! Issue 30's goals: two shards' wall time at most 0.6x one process's; the merge at most
//! 1 % of the bake; a bake's memory not growing with the number of tiles.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch() -> PathBuf {
    root().join("target/irv/bench-shards")
}

/// The scene's config with `[tiles] size = size` and its sky map's path made absolute;
/// for a smoke run at 64 rays, without a noise target (at 64 rays every probe is over
/// it) and one octree level less deep at twice the spacing (the same roots): the code
/// paths without the bake's cost.
fn config(scene: &str, size: f32, smoke: bool) -> PathBuf {
    let assets = root().join("assets/scenes");
    let mut text = std::fs::read_to_string(assets.join(format!("{scene}.toml"))).unwrap();
    if smoke {
        text = text
            .lines()
            .filter(|l| !l.starts_with("noise_target") && !l.starts_with("noisy_probe_rays"))
            .map(|l| {
                let value = |key: &str| l.strip_prefix(key).map(str::trim);
                let spacing = value("spacing = ").and_then(|v| v.parse::<f32>().ok());
                let level = value("max_level = ").and_then(|v| v.parse::<u8>().ok());
                if l.starts_with("rays = ") {
                    "rays = 64\n".to_owned()
                } else if let Some(spacing) = spacing {
                    format!("spacing = {}\n", spacing * 2.0)
                } else if let Some(level) = level.filter(|&k| k > 1) {
                    format!("max_level = {}\n", level - 1)
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
    }
    let sky = root().join("assets/env/sky.hdr");
    let text = text.replace(
        "\"../env/sky.hdr\"",
        &format!("{:?}", sky.display().to_string()),
    ) + &format!("\n[tiles]\nsize = {size}\n");
    let path = scratch().join(format!("{scene}-{size}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn bake(scene: &str, config: &Path, out: &Path, extra: &[&str]) -> Command {
    let gltf = root().join(format!("assets/scenes/{scene}.gltf"));
    let mut c = Command::new(env!("CARGO_BIN_EXE_irv"));
    let threads = if extra.contains(&"--prepare") {
        "0"
    } else {
        "1"
    };
    c.args([
        "bake",
        gltf.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ])
    .args([
        "-o",
        out.to_str().unwrap(),
        "--backend",
        "cpu",
        "--threads",
        threads,
    ])
    .arg("--quiet")
    .args(extra);
    c
}

/// Two shards at once; their wall time and each one's.
fn shards(scene: &str, config: &Path, out: &Path) -> (Duration, Vec<Duration>) {
    let t = Instant::now();
    let children: Vec<_> = ["0/2", "1/2"]
        .iter()
        .map(|s| {
            let mut c = bake(scene, config, out, &["--shard", s]);
            c.stdout(std::process::Stdio::piped());
            c.stderr(std::process::Stdio::piped());
            (c.spawn().unwrap(), Instant::now())
        })
        .collect();
    let mut each = Vec::new();
    for (child, started) in children {
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        each.push(started.elapsed());
    }
    (t.elapsed(), each)
}

fn fresh(dir: &Path) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
}

fn run(mut c: Command) {
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

/// Peak resident memory of a one-process bake with `config`, in MB (`None` without
/// `/usr/bin/time`); `out` is the index, or the volume of an untiled config.
fn peak_mb(scene: &str, config: &Path, out: &Path) -> Option<f64> {
    let time = Path::new("/usr/bin/time");
    if !time.exists() {
        return None;
    }
    fresh(out.parent()?);
    let inner = bake(scene, config, out, &[]);
    let mut c = Command::new(time);
    c.args(["-f", "%M"])
        .arg(inner.get_program())
        .args(inner.get_args());
    let out = c.output().ok()?;
    let text = String::from_utf8_lossy(&out.stderr);
    let kb: f64 = text.lines().last()?.trim().parse().ok()?;
    Some(kb / 1024.0)
}

fn main() {
    // `cargo bench` passes `--bench` (a filter, if any, is ignored); `cargo test
    // --all-targets` runs this without it: then one run of the yard, as a smoke test.
    let bench = std::env::args().any(|a| a == "--bench");
    let runs: usize = std::env::var("IRV_SHARDS_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if bench { 3 } else { 1 });
    std::fs::create_dir_all(scratch()).unwrap();
    println!(
        "| scene (tiles) | one process, 1 thread | 2 shards, 1 thread each, each solving the cache | ratio | `--prepare` (2 threads), then 2 shards reading it | ratio | merge | merge ÷ bake |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let scenes: &[(&str, f32)] = if bench {
        &[("open-yard", 8.0), ("doorway-room", 2.0)]
    } else {
        &[("open-yard", 8.0)]
    };
    for &(scene, size) in scenes {
        let c = config(scene, size, !bench);
        let dir = scratch().join(scene);
        let out = dir.join("w.irvset");
        let (mut one, mut two, mut prepared, mut merge) = (vec![], vec![], vec![], vec![]);
        let (mut each, mut tiles) = (Vec::new(), 0);
        for _ in 0..runs {
            fresh(&dir);
            let t = Instant::now();
            run(bake(scene, &c, &out, &[]));
            one.push(t.elapsed());
            tiles = std::fs::read_dir(&dir)
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .path()
                        .extension()
                        .is_some_and(|x| x == "irv")
                })
                .count();
            fresh(&dir);
            let (wall, times) = shards(scene, &c, &out);
            two.push(wall);
            each.push(times);
            fresh(&dir);
            let t = Instant::now();
            run(bake(scene, &c, &out, &["--prepare"]));
            shards(scene, &c, &out);
            prepared.push(t.elapsed());
            let t = Instant::now();
            run(bake(scene, &c, &out, &["--merge"]));
            merge.push(t.elapsed());
        }
        let each = each[each.len() / 2]
            .iter()
            .map(|d| format!("{:.2}", d.as_secs_f64()))
            .collect::<Vec<_>>()
            .join(" and ");
        let [one, two, prepared, merge] = [one, two, prepared, merge].map(median);
        let s = |d: Duration| d.as_secs_f64();
        println!(
            "| {scene} ({tiles} tiles of {size} m) | {:.2} s | {:.2} s ({each} s) | {:.2} | {:.2} s | {:.2} | {:.3} s | {:.1} % |",
            s(one),
            s(two),
            s(two) / s(one),
            s(prepared),
            s(prepared) / s(one),
            s(merge),
            100.0 * s(merge) / s(one)
        );
    }
    if !bench {
        return;
    }
    println!();
    println!("| scene | tile size | peak memory of a one-process bake |");
    println!("|---|---|---|");
    for (scene, sizes) in [
        ("open-yard", [None, Some(8.0f32), Some(16.0), Some(40.0)]),
        ("doorway-room", [None, Some(2.0), Some(4.0), Some(8.0)]),
    ] {
        for size in sizes {
            let dir = scratch().join(format!("{scene}-mem"));
            let (c, out, label) = match size {
                Some(size) => (
                    config(scene, size, false),
                    dir.join("w.irvset"),
                    format!("{size} m"),
                ),
                None => (
                    root().join(format!("assets/scenes/{scene}.toml")),
                    dir.join("w.irv"),
                    "untiled".to_owned(),
                ),
            };
            let mb = peak_mb(scene, &c, &out);
            println!(
                "| {scene} | {label} | {} |",
                mb.map_or("(no /usr/bin/time)".to_owned(), |m| format!("{m:.1} MB"))
            );
        }
    }
}
