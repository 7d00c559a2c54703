//! Pareto plots of the sweep (`cargo xtask bench sweep`): from `target/irv/sweep.csv`,
//! irradiance error against bake time, file bytes and query time, one panel per scene,
//! every setting a point coloured by what it varies, and the Pareto front (the settings
//! no other setting beats on both axes) as a line. PNG, drawn with plotters.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use plotters::prelude::*;

/// One row of `sweep.csv`.
#[derive(Clone, Debug)]
pub(crate) struct SweepRow {
    pub(crate) scene: String,
    pub(crate) sweep: String,
    pub(crate) setting: String,
    pub(crate) mode: String,
    pub(crate) bytes: f64,
    pub(crate) bake_s: f64,
    pub(crate) query_ns: f64,
    pub(crate) err_rms: f64,
}

pub(crate) fn read_csv(path: &Path) -> Result<Vec<SweepRow>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .context("empty sweep CSV")?
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .with_context(|| format!("{}: no column {name}", path.display()))
    };
    let (scene, sweep, setting, mode) =
        (col("scene")?, col("sweep")?, col("setting")?, col("mode")?);
    let (bytes, bake_s, query_ns, err) = (
        col("bytes")?,
        col("bake_s")?,
        col("query_ns")?,
        col("err_rms")?,
    );
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != header.len() {
            bail!(
                "{} line {}: {} fields, expected {}",
                path.display(),
                i + 2,
                f.len(),
                header.len()
            );
        }
        let num = |k: usize| -> Result<f64> {
            f[k].parse().with_context(|| {
                format!(
                    "{} line {}: `{}` is not a number",
                    path.display(),
                    i + 2,
                    f[k]
                )
            })
        };
        rows.push(SweepRow {
            scene: f[scene].into(),
            sweep: f[sweep].into(),
            setting: f[setting].into(),
            mode: f[mode].into(),
            bytes: num(bytes)?,
            bake_s: num(bake_s)?,
            query_ns: num(query_ns)?,
            err_rms: num(err)?,
        });
    }
    Ok(rows)
}

/// Indices of the Pareto front of `(x, y)` (both smaller is better), in increasing x.
pub(crate) fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let mut best = f64::INFINITY;
    order
        .into_iter()
        .filter(|&i| {
            let keep = points[i].1 < best;
            if keep {
                best = points[i].1;
            }
            keep
        })
        .collect()
}

const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers DejaVu Sans as plotters' "sans-serif" (installing Debian's
/// fonts-dejavu-core where it is missing and we may).
fn register_font() -> Result<()> {
    let find = || FONT_PATHS.iter().map(PathBuf::from).find(|p| p.exists());
    crate::prereq::ensure_package(
        || find().is_some(),
        "fonts-dejavu-core",
        "the plots' labels",
    )?;
    let path = find().context("DejaVu Sans")?;
    let bytes: &'static [u8] = Box::leak(std::fs::read(&path)?.into_boxed_slice());
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow::anyhow!("{}: not a usable font", path.display()))?;
    Ok(())
}

const COLOURS: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// A plot's x axis: what it reads from a row.
type Metric = fn(&SweepRow) -> f64;

/// The three plots, written beside the CSV; returns their paths.
pub(crate) fn draw(csv: &Path) -> Result<Vec<PathBuf>> {
    let rows = read_csv(csv)?;
    register_font()?;
    let mut scenes: Vec<String> = rows.iter().map(|r| r.scene.clone()).collect();
    scenes.dedup();
    let sweeps: Vec<String> = {
        let mut s: Vec<String> = Vec::new();
        for r in &rows {
            if !s.contains(&r.sweep) {
                s.push(r.sweep.clone());
            }
        }
        s
    };
    let colour =
        |sweep: &str| COLOURS[sweeps.iter().position(|s| s == sweep).unwrap_or(0) % COLOURS.len()];
    let metrics: [(&str, &str, Metric); 3] = [
        ("bake-time", "bake time (s)", |r| r.bake_s),
        ("bytes", "file size (bytes)", |r| r.bytes),
        ("query-time", "query time (ns, L2 irradiance)", |r| {
            r.query_ns
        }),
    ];
    let mut written = Vec::new();
    for (file, x_label, x_of) in metrics {
        let (w, h) = (520 * scenes.len().max(1) as u32, 500u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            root.fill(&WHITE)?;
            // The legend in a strip of its own, so that it hides no point.
            let (strip, body) = root.split_vertically(36);
            let mut x = 16i32;
            for (k, sweep) in sweeps.iter().enumerate() {
                let c = COLOURS[k % COLOURS.len()];
                strip.draw(&Circle::new((x, 18), 5, c.filled()))?;
                strip.draw(&Text::new(sweep.clone(), (x + 10, 10), ("sans-serif", 15)))?;
                x += 24 + 9 * sweep.len() as i32;
            }
            strip.draw(&PathElement::new(
                [(x, 18), (x + 20, 18)],
                BLACK.stroke_width(2),
            ))?;
            strip.draw(&Text::new(
                "Pareto front (nothing is both faster and more accurate)",
                (x + 26, 10),
                ("sans-serif", 15),
            ))?;
            let panels = body.split_evenly((1, scenes.len().max(1)));
            for (area, scene) in panels.iter().zip(&scenes) {
                let mine: Vec<&SweepRow> = rows
                    .iter()
                    .filter(|r| &r.scene == scene && x_of(r) > 0.0 && r.err_rms > 0.0)
                    .collect();
                if mine.is_empty() {
                    continue;
                }
                let points: Vec<(f64, f64)> = mine.iter().map(|r| (x_of(r), r.err_rms)).collect();
                let (x0, x1) = bounds(points.iter().map(|p| p.0));
                let (y0, y1) = bounds(points.iter().map(|p| p.1));
                let mut chart = ChartBuilder::on(area)
                    .caption(scene, ("sans-serif", 20))
                    .margin(12)
                    .x_label_area_size(42)
                    .y_label_area_size(64)
                    .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
                chart
                    .configure_mesh()
                    .x_desc(x_label)
                    .y_desc("irradiance error (relative RMS)")
                    .x_label_formatter(&|v| short(*v))
                    .y_label_formatter(&|v| short(*v))
                    .x_labels(6)
                    .y_labels(6)
                    .label_style(("sans-serif", 13))
                    .draw()?;
                let front: Vec<(f64, f64)> = pareto_front(&points)
                    .into_iter()
                    .map(|i| points[i])
                    .collect();
                chart.draw_series(LineSeries::new(front, BLACK.stroke_width(2)))?;
                for (r, p) in mine.iter().zip(&points) {
                    let c = colour(&r.sweep);
                    chart.draw_series(std::iter::once(Circle::new(*p, 4, c.filled())))?;
                }
            }
            root.present()?;
        }
        let path = csv.with_file_name(format!("sweep-{file}.png"));
        image::save_buffer(&path, &buf, w, h, image::ColorType::Rgb8)
            .with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// An axis label: three significant digits at most, k and M for thousands and millions.
fn short(v: f64) -> String {
    let (v, suffix) = if v >= 1e6 {
        (v / 1e6, "M")
    } else if v >= 1e3 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let digits = if v >= 100.0 {
        0
    } else if v >= 10.0 {
        1
    } else if v >= 1.0 {
        2
    } else {
        3
    };
    let s = format!("{v:.digits$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    format!("{s}{suffix}")
}

/// A log axis range around the values, padded a little.
fn bounds(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    let (lo, hi) = if lo.is_finite() && hi > 0.0 {
        (lo, hi)
    } else {
        (1.0, 10.0)
    };
    (lo / 1.3, hi * 1.3)
}

/// Markdown: per scene, the settings on the front of error against bake time.
pub(crate) fn front_table(rows: &[SweepRow]) -> String {
    let mut out = String::from(
        "| scene | setting | mode | bake s | bytes | query ns | error rms |\n|---|---|---|---|---|---|---|\n",
    );
    let mut scenes: Vec<&str> = rows.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    for scene in scenes {
        let mine: Vec<&SweepRow> = rows.iter().filter(|r| r.scene == scene).collect();
        let points: Vec<(f64, f64)> = mine.iter().map(|r| (r.bake_s, r.err_rms)).collect();
        for i in pareto_front(&points) {
            let r = mine[i];
            out.push_str(&format!(
                "| {} | {} | {} | {:.2} | {} | {:.1} | {:.4} |\n",
                r.scene, r.setting, r.mode, r.bake_s, r.bytes, r.query_ns, r.err_rms
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_labels_are_short() {
        assert_eq!(short(0.7000000000000001), "0.7");
        assert_eq!(short(0.1466), "0.147");
        assert_eq!(short(2_371_520.0), "2.37M");
        assert_eq!(short(44_672.0), "44.7k");
        assert_eq!(short(150.0), "150");
    }

    #[test]
    fn the_front_keeps_only_points_nothing_beats() {
        let p = [
            (1.0, 5.0),
            (2.0, 3.0),
            (2.5, 4.0),
            (3.0, 1.0),
            (0.5, 9.0),
            (4.0, 1.0),
        ];
        // (2.5, 4) is beaten by (2, 3); (4, 1) by (3, 1).
        assert_eq!(pareto_front(&p), vec![4, 0, 1, 3]);
        assert!(pareto_front(&[]).is_empty());
    }
}
