//! Per-query tables from criterion's saved estimates (`target/criterion`), so the numbers
//! in `docs/BENCHMARKS.md` come from one command.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use serde_json::Value;

/// (group, function, parameter) → median ns per element.
fn medians(dir: &Path) -> Result<BTreeMap<(String, String, String), f64>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.file_name().is_some_and(|n| n == "new") {
                    let read = |f: &str| -> Result<Value> {
                        let path = p.join(f);
                        let text = std::fs::read_to_string(&path)
                            .with_context(|| format!("reading {}", path.display()))?;
                        Ok(serde_json::from_str(&text)?)
                    };
                    let (Ok(b), Ok(est)) = (read("benchmark.json"), read("estimates.json")) else {
                        continue;
                    };
                    let elements = b["throughput"]["Elements"].as_f64().unwrap_or(1.0);
                    let median = est["median"]["point_estimate"].as_f64().unwrap_or(f64::NAN);
                    let key = (
                        b["group_id"].as_str().unwrap_or("").to_owned(),
                        b["function_id"].as_str().unwrap_or("").to_owned(),
                        b["value_str"].as_str().unwrap_or("").to_owned(),
                    );
                    out.insert(key, median / elements);
                } else {
                    stack.push(p);
                }
            }
        }
    }
    Ok(out)
}

fn fmt_ns(ns: f64) -> String {
    if ns >= 10_000.0 {
        format!("{:.1} µs", ns / 1000.0)
    } else if ns >= 100.0 {
        format!("{ns:.0} ns")
    } else {
        format!("{ns:.1} ns")
    }
}

/// Prints the runtime suite's tables (markdown).
pub(crate) fn print_runtime(dir: &Path) -> Result<()> {
    let m = medians(dir)?;
    let depths: Vec<u32> = (0..=8)
        .filter(|d| m.keys().any(|k| k.0 == format!("query L2 depth {d}")))
        .collect();
    println!("\nns per query (median), L2, by octree depth:\n");
    print!("| mode, points |");
    for d in &depths {
        print!(" {d} |");
    }
    println!();
    println!("|---|{}", "---|".repeat(depths.len()));
    for pattern in ["random", "walk"] {
        for mode in [
            "nearest",
            "trilinear",
            "idw",
            "taylor",
            "tricubic",
            "batch trilinear",
            "batch taylor",
            "cursor trilinear",
            "cursor taylor",
            "cursor tricubic",
            // Random points, depth 0: the corners' data alone (the memory's share), and
            // one line per corner (the least any layout could read).
            "floor line",
            "floor trilinear",
            "floor taylor",
        ] {
            let f = format!("{mode} {pattern}");
            let row: Vec<String> = depths
                .iter()
                .map(|d| {
                    m.get(&(format!("query L2 depth {d}"), f.clone(), String::new()))
                        .map_or("".into(), |v| fmt_ns(*v))
                })
                .collect();
            if row.iter().any(|c| !c.is_empty()) {
                println!("| {f} | {} |", row.join(" | "));
            }
        }
    }
    let apply: Vec<String> = ["trilinear walk", "taylor walk"]
        .iter()
        .filter_map(|f| {
            m.get(&("apply L2".to_owned(), (*f).to_owned(), String::new()))
                .map(|v| format!("| {f} | {} |", fmt_ns(*v)))
        })
        .collect();
    if !apply.is_empty() {
        println!("\nthe blend alone (`apply` on prepared stencils, depth 0), ns per query:\n");
        println!("| mode, points | apply |");
        println!("|---|---|");
        for row in apply {
            println!("{row}");
        }
    }
    let mut locate: BTreeMap<u64, BTreeMap<String, f64>> = BTreeMap::new();
    for ((g, f, v), ns) in &m {
        if g == "locate" {
            locate
                .entry(v.parse().unwrap_or(0))
                .or_default()
                .insert(f.clone(), *ns);
        }
    }
    if !locate.is_empty() {
        println!("\nlocate, ns per point (median):\n");
        println!("| leaves | octree | linear scan | ratio |");
        println!("|---|---|---|---|");
        for (leaves, r) in &locate {
            let (o, s) = (r.get("octree").copied(), r.get("linear scan").copied());
            let ratio = match (o, s) {
                (Some(o), Some(s)) => format!("{:.0}x", s / o),
                _ => String::new(),
            };
            println!(
                "| {leaves} | {} | {} | {ratio} |",
                o.map_or("".into(), fmt_ns),
                s.map_or("".into(), fmt_ns)
            );
        }
    }
    Ok(())
}

/// Prints the Vulkan-against-CPU table: rays/s and probes/s per scene and backend.
pub(crate) fn print_vulkan(dir: &Path) -> Result<()> {
    let m = medians(dir)?;
    let mut rows: BTreeMap<String, [Option<(f64, f64)>; 2]> = BTreeMap::new();
    for ((g, f, v), ns_per_ray) in &m {
        if g != "probes, vulkan vs cpu" {
            continue;
        }
        let rays_per_probe: f64 = v.parse().unwrap_or(f64::NAN);
        let rays_per_s = 1e9 / ns_per_ray;
        let (scene, backend) = f.rsplit_once(' ').unwrap_or((f.as_str(), ""));
        let slot = match backend {
            "cpu" => 0,
            "vulkan" => 1,
            _ => continue,
        };
        rows.entry(scene.to_owned()).or_default()[slot] =
            Some((rays_per_s, rays_per_s / rays_per_probe));
    }
    println!("\nVulkan against the CPU backend (32 probes x 256 rays, medians):\n");
    println!(
        "| scene | CPU rays/s | CPU probes/s | Vulkan rays/s | Vulkan probes/s | Vulkan / CPU |"
    );
    println!("|---|---|---|---|---|---|");
    let cell = |x: Option<(f64, f64)>| {
        x.map_or(["-".to_owned(), "-".to_owned()], |(r, p)| {
            [format!("{:.2} M", r / 1e6), format!("{p:.0}")]
        })
    };
    for (scene, [cpu, gpu]) in &rows {
        let ratio = match (cpu, gpu) {
            (Some(c), Some(g)) => format!("{:.2}x", g.0 / c.0),
            _ => "-".to_owned(),
        };
        let (c, g) = (cell(*cpu), cell(*gpu));
        println!(
            "| {scene} | {} | {} | {} | {} | {ratio} |",
            c[0], c[1], g[0], g[1]
        );
    }
    Ok(())
}
