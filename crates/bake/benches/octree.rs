//! Uniform grids against adaptive octrees on every bundled scene (`cargo xtask bench
//! octree`): samples, bytes, bake time and interpolation error against the reference
//! tracer, for uniform grids at 1x, 2x and 4x the finest spacing and adaptive bakes at
//! several tolerances. One bake per row (each takes seconds, so run-to-run noise is
//! small against the differences); the error is measured as in `tests/octree.rs`
//! (`tests/common/accuracy.rs`). Prints a Markdown table and writes
//! `target/irv/octree-sweep.csv` and `target/irv/octree-sweep.svg` (error against
//! samples). `IRV_SWEEP_RAYS` overrides the scenes' rays per probe. Under `cargo test`
//! (no `--bench` argument) it makes a smoke run instead: one scene, 16 rays, no files.

#[path = "../tests/common/accuracy.rs"]
mod accuracy;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use accuracy::{Reference, errors, mean, open_points, percentile};
use irv_bake::control::BakeControl;
use irv_bake::place::octree::{OctreeSettings, bake_octree};
use irv_bake::{BakeConfig, Bvh, Scene};

/// One bake of the sweep.
struct Row {
    scene: &'static str,
    layout: String,
    samples: usize,
    traced: usize,
    bytes: usize,
    seconds: f64,
    error_mean: f32,
    error_p90: f32,
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --all-targets` runs this without it: a
    // smoke run then (one scene, a few rays), so the test suite stays short.
    let smoke = !std::env::args().any(|a| a == "--bench");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let assets = root.join("assets/scenes");
    let rays_override = std::env::var("IRV_SWEEP_RAYS")
        .ok()
        .and_then(|r| r.parse::<u32>().ok());
    let mut rows = Vec::new();
    // Scene, finest spacing, levels below the root cells.
    let scenes: &[(&'static str, f32, u8)] = if smoke {
        &[("open-yard", 2.0, 3)]
    } else {
        &[
            ("cornell-box", 0.25, 3),
            ("doorway-room", 0.25, 3),
            ("open-yard", 0.5, 4),
        ]
    };
    let (points, reference_rays) = if smoke { (20, 64) } else { (200, 4096) };
    for &(name, finest, levels) in scenes {
        let scene = Scene::load(&assets.join(format!("{name}.gltf"))).unwrap();
        let config = BakeConfig::load(&assets.join(format!("{name}.toml"))).unwrap();
        let bvh = Bvh::build(&scene.triangles);
        let (bounds, _) = config.bake_box(&scene);
        let mut grid = config.grid_settings(config.sky().unwrap());
        grid.spacing = finest;
        if let Some(r) = rays_override {
            grid.probe.rays = r;
        }
        if smoke {
            grid.probe.rays = 16;
        }
        let tracer = grid.probe.tracer(&scene, &bvh);
        let t = Instant::now();
        let points = open_points(&tracer, bounds.min, bounds.max, points, 0x5eed);
        let reference = Reference::trace(&tracer, points, reference_rays);
        eprintln!(
            "{name}: reference at {} points in {:.1} s; {} rays per probe",
            reference.points.len(),
            t.elapsed().as_secs_f64(),
            grid.probe.rays
        );
        let base = OctreeSettings {
            max_level: levels,
            ..Default::default()
        };
        let mut configs: Vec<(String, OctreeSettings)> = Vec::new();
        for k in 0..3u8 {
            let level = levels - k;
            configs.push((
                format!("uniform {:.2} m", finest * (1 << k) as f32),
                OctreeSettings {
                    max_level: level,
                    min_level: level,
                    ..base.clone()
                },
            ));
        }
        for tolerance in [0.05f32, 0.1, 0.2, 0.4] {
            configs.push((
                format!("adaptive tol {tolerance}"),
                OctreeSettings {
                    tolerance,
                    ..base.clone()
                },
            ));
        }
        for (layout, octree) in configs {
            // Coarser uniform grids keep the root cells: their spacing doubles per level
            // dropped.
            let mut g = grid.clone();
            g.spacing = finest * (1 << (levels - octree.max_level)) as f32;
            let t = Instant::now();
            let o = bake_octree(&scene, &bvh, bounds, &g, &octree, BakeControl::default()).unwrap();
            let seconds = t.elapsed().as_secs_f64();
            let bytes = irv_format::to_bytes(&o.bake.volume).unwrap().len();
            let e = errors(&o.bake.volume, &reference, octree.error_floor);
            let row = Row {
                scene: name,
                layout,
                samples: o.bake.probes,
                traced: o.traced_samples,
                bytes,
                seconds,
                error_mean: mean(&e),
                error_p90: percentile(&e, 0.9),
            };
            eprintln!(
                "  {}: {} samples, {:.2} s, error {:.4}",
                row.layout, row.samples, row.seconds, row.error_mean
            );
            rows.push(row);
        }
    }

    println!("\n| scene | layout | samples | traced | bytes | bake s | error mean | error p90 |");
    println!("|---|---|---|---|---|---|---|---|");
    let mut csv = String::from("scene,layout,samples,traced,bytes,bake_s,error_mean,error_p90\n");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {} | {:.2} | {:.4} | {:.4} |",
            r.scene, r.layout, r.samples, r.traced, r.bytes, r.seconds, r.error_mean, r.error_p90
        );
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{:.3},{:.5},{:.5}",
            r.scene, r.layout, r.samples, r.traced, r.bytes, r.seconds, r.error_mean, r.error_p90
        );
    }
    if smoke {
        assert_eq!(rows.len(), 7, "every layout baked");
        return;
    }
    let out = root.join("target/irv");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("octree-sweep.csv"), csv).unwrap();
    std::fs::write(out.join("octree-sweep.svg"), plot(&rows)).unwrap();
    println!(
        "\nwrote {} and {}",
        out.join("octree-sweep.csv").display(),
        out.join("octree-sweep.svg").display()
    );
}

/// One panel per scene: mean error against samples (log scale), uniform grids and
/// adaptive bakes as two lines.
fn plot(rows: &[Row]) -> String {
    let scenes: Vec<&str> = {
        let mut s: Vec<&str> = rows.iter().map(|r| r.scene).collect();
        s.dedup();
        s
    };
    let (w, h, pad) = (360.0f64, 260.0f64, 50.0f64);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-family=\"sans-serif\" font-size=\"11\">\n",
        w * scenes.len() as f64,
        h
    );
    for (i, scene) in scenes.iter().enumerate() {
        let x0 = i as f64 * w;
        let mine: Vec<&Row> = rows.iter().filter(|r| r.scene == *scene).collect();
        let (lo, hi) = mine.iter().fold((f64::MAX, 0.0f64), |(lo, hi), r| {
            (lo.min(r.samples as f64), hi.max(r.samples as f64))
        });
        let (lx, hx) = (
            lo.log10().floor(),
            hi.log10().ceil().max(lo.log10().floor() + 1.0),
        );
        let ey = mine.iter().map(|r| r.error_mean as f64).fold(0.0, f64::max) * 1.15;
        let px = |s: usize| x0 + pad + ((s as f64).log10() - lx) / (hx - lx) * (w - 1.5 * pad);
        let py = |e: f32| h - pad - e as f64 / ey * (h - 1.8 * pad);
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"18\" font-weight=\"bold\">{scene}</text>",
            x0 + pad
        );
        let _ = writeln!(
            svg,
            "<line x1=\"{a}\" y1=\"{b}\" x2=\"{c}\" y2=\"{b}\" stroke=\"black\"/><line x1=\"{a}\" y1=\"{b}\" x2=\"{a}\" y2=\"{d}\" stroke=\"black\"/>",
            a = x0 + pad,
            b = h - pad,
            c = x0 + w - 0.5 * pad,
            d = 0.8 * pad
        );
        let mut decade = lx;
        while decade <= hx {
            let x = x0 + pad + (decade - lx) / (hx - lx) * (w - 1.5 * pad);
            let _ = writeln!(
                svg,
                "<text x=\"{x}\" y=\"{}\" text-anchor=\"middle\">1e{decade}</text>",
                h - pad + 14.0
            );
            decade += 1.0;
        }
        for k in 0..=4 {
            let e = ey * k as f64 / 4.0;
            let _ = writeln!(
                svg,
                "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{e:.3}</text>",
                x0 + pad - 4.0,
                py(e as f32) + 4.0
            );
        }
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">samples</text>",
            x0 + w / 2.0,
            h - 12.0
        );
        for (prefix, colour) in [("uniform", "#1f77b4"), ("adaptive", "#ff7f0e")] {
            let mut pts: Vec<&&Row> = mine
                .iter()
                .filter(|r| r.layout.starts_with(prefix))
                .collect();
            pts.sort_by_key(|r| r.samples);
            let path: Vec<String> = pts
                .iter()
                .map(|r| format!("{:.1},{:.1}", px(r.samples), py(r.error_mean)))
                .collect();
            let _ = writeln!(
                svg,
                "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\" points=\"{}\"/>",
                path.join(" ")
            );
            for r in &pts {
                let _ = writeln!(
                    svg,
                    "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{colour}\"><title>{}: {} samples, error {:.4}</title></circle>",
                    px(r.samples),
                    py(r.error_mean),
                    r.layout,
                    r.samples,
                    r.error_mean
                );
            }
        }
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"34\" fill=\"#1f77b4\">uniform grids</text><text x=\"{}\" y=\"48\" fill=\"#ff7f0e\">adaptive octrees</text>",
            x0 + w - 130.0,
            x0 + w - 130.0
        );
    }
    svg.push_str("</svg>\n");
    svg
}
