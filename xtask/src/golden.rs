//! `cargo xtask golden [--bless]`: bake each bundled scene with the fixed settings in
//! `tests/golden/NAME.toml`, render fixed views with `irv render`, and compare them with
//! the committed `tests/golden/*.png` by SSIM, each against its own threshold. On a
//! failure `NAME-actual.png` and `NAME-difference.png` are written beside the reference
//! and named. `--bless` rewrites the references instead.
//!
//! Also a moving sphere crossing the doorway threshold, lit per vertex from the volume:
//! its mean radiance along the path must be continuous — a quarter of the step must
//! shrink the largest frame-to-frame change well below half (a pop would not shrink).
//!
//! The town is baked in tiles ([`TILED`]): its shot is `irv render` of the tile index, a
//! street crossing the face between two tiles, and the same view of the same settings
//! baked as one volume must look the same ([`TILED_MATCH_SSIM`]): a seam would not.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// One golden image: the scene, the `irv render` arguments, the SSIM it must reach.
struct Shot {
    name: &'static str,
    scene: &'static str,
    args: &'static [&'static str],
    min_ssim: f64,
}

const W: &str = "256";
const H: &str = "192";

const CORNELL_CAMERA: &str = "2.78,2.74,0.3:2.78,2.5,5.5:70";
const DOORWAY_CAMERA: &str = "1.0,2.2,0.5:3.6,1.0,4.0:70";
const YARD_CAMERA: &str = "14.0,9.0,16.0:0.0,1.0,0.0:55";
/// Down a street of the town, the face between its two golden tiles (x = 0) across the
/// street and the facade beyond.
const TOWN_CAMERA: &str = "-3.0,1.8,20.5:2.0,1.0,34.0:75";

/// Scenes whose golden config has a `[tiles]` table (its last): baked to a tile index.
const TILED: &[&str] = &["town"];
/// SSIM the render of a tiled bake must reach against the render of the same settings
/// baked as one volume.
const TILED_MATCH_SSIM: f64 = 0.99;

const SHOTS: &[Shot] = &[
    Shot {
        name: "cornell-box-lit",
        scene: "cornell-box",
        args: &["--camera", CORNELL_CAMERA, "--object", "1.8,1.2,2.8,0.45"],
        min_ssim: 0.97,
    },
    Shot {
        name: "cornell-box-probes",
        scene: "cornell-box",
        args: &["--camera", CORNELL_CAMERA, "--view", "probes"],
        min_ssim: 0.95,
    },
    Shot {
        name: "doorway-room-nearest",
        scene: "doorway-room",
        args: &["--camera", DOORWAY_CAMERA, "--mode", "nearest"],
        min_ssim: 0.97,
    },
    Shot {
        name: "doorway-room-trilinear",
        scene: "doorway-room",
        args: &["--camera", DOORWAY_CAMERA, "--mode", "trilinear"],
        min_ssim: 0.97,
    },
    Shot {
        name: "doorway-room-idw",
        scene: "doorway-room",
        args: &["--camera", DOORWAY_CAMERA, "--mode", "idw"],
        min_ssim: 0.97,
    },
    Shot {
        name: "doorway-room-taylor",
        scene: "doorway-room",
        args: &["--camera", DOORWAY_CAMERA, "--mode", "taylor"],
        min_ssim: 0.97,
    },
    Shot {
        name: "doorway-room-tricubic",
        scene: "doorway-room",
        args: &["--camera", DOORWAY_CAMERA, "--mode", "tricubic"],
        min_ssim: 0.97,
    },
    Shot {
        name: "doorway-room-cells",
        scene: "doorway-room",
        args: &["--camera", DOORWAY_CAMERA, "--view", "cells"],
        min_ssim: 0.93,
    },
    Shot {
        name: "doorway-room-validity",
        scene: "doorway-room",
        args: &["--camera", DOORWAY_CAMERA, "--view", "validity"],
        min_ssim: 0.95,
    },
    Shot {
        name: "doorway-room-slice",
        scene: "doorway-room",
        args: &[
            "--camera",
            DOORWAY_CAMERA,
            "--view",
            "slice",
            "--slice-axis",
            "y",
            "--slice-at",
            "1.0",
        ],
        min_ssim: 0.97,
    },
    Shot {
        name: "doorway-room-object-pixel",
        scene: "doorway-room",
        args: &[
            "--camera",
            DOORWAY_CAMERA,
            "--object",
            "3.0,1.0,3.6,0.35",
            "--object-shading",
            "pixel",
        ],
        min_ssim: 0.97,
    },
    Shot {
        name: "open-yard-lit",
        scene: "open-yard",
        args: &["--camera", YARD_CAMERA, "--object", "0.0,1.0,2.0,0.8"],
        min_ssim: 0.97,
    },
    Shot {
        name: "town-street-tiles",
        scene: "town",
        // The exposure of the sunlit street (the automatic one follows the median
        // sample, most of them indoors).
        args: &["--camera", TOWN_CAMERA, "--exposure", "0.000012"],
        min_ssim: 0.97,
    },
];

/// Where the golden bake of `scene` goes: a volume, or a tiled scene's index.
fn baked(work: &Path, scene: &str) -> PathBuf {
    if TILED.contains(&scene) {
        work.join(scene).join(format!("{scene}.irvset"))
    } else {
        work.join(format!("{scene}.irv"))
    }
}

/// Bakes tiled `scene`'s golden settings as one volume: the config up to its `[tiles]`
/// table, written to the work folder.
fn bake_untiled(irv: &Path, root: &Path, work: &Path, scene: &str) -> Result<PathBuf> {
    let config = root.join(format!("tests/golden/{scene}.toml"));
    let text = std::fs::read_to_string(&config)
        .with_context(|| format!("cannot read {}", config.display()))?;
    let Some((untiled, tiles)) = text.split_once("\n[tiles]") else {
        bail!("{} has no [tiles] table", config.display());
    };
    if tiles.lines().any(|l| l.trim_start().starts_with('[')) {
        bail!(
            "{}: [tiles] must be the last table (the untiled bake keeps what is before it)",
            config.display()
        );
    }
    let untiled_config = work.join(format!("{scene}-one.toml"));
    std::fs::write(&untiled_config, format!("{untiled}\n"))?;
    let out = work.join(format!("{scene}-one.irv"));
    crate::run(
        Command::new(irv)
            .arg("bake")
            .arg(root.join(format!("assets/scenes/{scene}.gltf")))
            .arg("--config")
            .arg(&untiled_config)
            .args(["--backend", "cpu", "--quiet", "-o"])
            .arg(&out),
    )?;
    Ok(out)
}

/// The doorway crossing: a sphere from inside the room out through the doorway.
const CROSSING: &str = "3.0,1.0,2.6:3.0,1.0,5.6";
const CROSSING_CAMERA: &str = "3.0,1.5,0.6:3.0,1.0,5.0:60";
/// Frames of the crossing kept as goldens (of the coarse sequence).
const CROSSING_GOLDEN_FRAMES: [usize; 3] = [0, 10, 16];

pub(crate) fn run(root: &Path, bless: bool) -> Result<()> {
    let started = std::time::Instant::now();
    let golden = root.join("tests/golden");
    let work = root.join("target/irv/golden");
    std::fs::create_dir_all(&work)?;
    // The test profile (optimised, in target/debug): `cargo xtask test` has just built
    // it for the tests, so CI compiles nothing more. Floating point does not depend on
    // the optimisation level, so bakes and renders are the release build's.
    crate::run(crate::cargo().args(["build", "--quiet", "--profile", "test", "-p", "irv"]))?;
    let irv = root.join("target/debug/irv");
    // Bake each scene once.
    let mut scenes: Vec<&str> = SHOTS.iter().map(|s| s.scene).collect();
    scenes.sort_unstable();
    scenes.dedup();
    for scene in &scenes {
        crate::run(
            Command::new(&irv)
                .arg("bake")
                .arg(root.join(format!("assets/scenes/{scene}.gltf")))
                .arg("--config")
                .arg(golden.join(format!("{scene}.toml")))
                .args(["--backend", "cpu", "--quiet", "-o"])
                .arg(baked(&work, scene)),
        )?;
    }
    let mut failures = Vec::new();
    let mut compare_one = |name: &str, actual: &Path, min_ssim: f64| -> Result<()> {
        let reference = golden.join(format!("{name}.png"));
        if bless {
            std::fs::copy(actual, &reference)
                .with_context(|| format!("cannot write {}", reference.display()))?;
            eprintln!("golden: blessed {}", reference.display());
            return Ok(());
        }
        match compare(&reference, actual, min_ssim)? {
            Ok(ssim) => eprintln!("golden: {name}: SSIM {ssim:.4} (>= {min_ssim})"),
            Err(why) => {
                eprintln!("golden: {name}: FAILED: {why}");
                failures.push(name.to_owned());
            }
        }
        Ok(())
    };
    let render = |scene: &str, volume: &Path, args: &[&str], out: &Path| {
        crate::run(
            Command::new(&irv)
                .arg("render")
                .arg(root.join(format!("assets/scenes/{scene}.gltf")))
                .arg("--volume")
                .arg(volume)
                .args(["--width", W, "--height", H])
                .args(args)
                .arg("-o")
                .arg(out),
        )
    };
    // Failures of the tiled-against-one-volume checks (`compare_one` holds `failures`).
    let mut mismatched = Vec::new();
    for shot in SHOTS {
        let actual = work.join(format!("{}.png", shot.name));
        render(shot.scene, &baked(&work, shot.scene), shot.args, &actual)?;
        compare_one(shot.name, &actual, shot.min_ssim)?;
        if TILED.contains(&shot.scene) {
            // The same view lit by one volume of the same settings.
            let one = bake_untiled(&irv, root, &work, shot.scene)?;
            let untiled = work.join(format!("{}-one.png", shot.name));
            render(shot.scene, &one, shot.args, &untiled)?;
            match compare(&untiled, &actual, TILED_MATCH_SSIM)? {
                Ok(ssim) => eprintln!(
                    "golden: {}: tiles against one volume: SSIM {ssim:.4} (>= {TILED_MATCH_SSIM})",
                    shot.name
                ),
                Err(why) => {
                    eprintln!(
                        "golden: {}: tiles against one volume: FAILED: {why}",
                        shot.name
                    );
                    mismatched.push(format!("{} (tiles against one volume)", shot.name));
                }
            }
        }
    }

    // The crossing, at two step sizes over the same path.
    let mut largest_step = Vec::new();
    for frames in [17usize, 65] {
        let out = work.join(format!("crossing{frames}.png"));
        let stats = Command::new(&irv)
            .arg("render")
            .arg(root.join("assets/scenes/doorway-room.gltf"))
            .arg("--volume")
            .arg(work.join("doorway-room.irv"))
            .args(["--width", W, "--height", H, "--camera", CROSSING_CAMERA])
            .args(["--object", "3.0,1.0,2.6,0.3", "--path", CROSSING])
            // The stats are linear radiance, whatever the exposure.
            .args(["--frames", &frames.to_string(), "--stats"])
            .arg("-o")
            .arg(&out)
            .output()
            .context("cannot run irv render")?;
        if !stats.status.success() {
            bail!(
                "irv render of the crossing failed: {}",
                String::from_utf8_lossy(&stats.stderr)
            );
        }
        let means = object_means(&String::from_utf8_lossy(&stats.stdout))?;
        if means.len() != frames {
            bail!("irv render gave {} frames of {frames}", means.len());
        }
        let scale = means.iter().cloned().fold(0.0, f64::max).max(1e-12);
        let steps: Vec<f64> = means
            .windows(2)
            .map(|w| (w[1] - w[0]).abs() / scale)
            .collect();
        let (at, max) = steps
            .iter()
            .enumerate()
            .fold((0, 0.0), |b, (i, &s)| if s > b.1 { (i, s) } else { b });
        eprintln!(
            "golden: crossing in {frames} frames: luminance {:.1} .. {:.1}, largest step {max:.4} of the brightest (frames {at}-{})",
            means.iter().cloned().fold(f64::INFINITY, f64::min),
            scale,
            at + 1
        );
        largest_step.push(max);
        if frames == 17 {
            for f in CROSSING_GOLDEN_FRAMES {
                let name = format!("doorway-crossing-{f:03}");
                let actual = work.join(format!("crossing17-{f:03}.png"));
                compare_one(&name, &actual, 0.97)?;
            }
        }
    }
    // Continuous lighting: the largest change per step shrinks with the step (a jump
    // stays the same size), and at the fine step it is small. Measured at 256 x 192
    // (`irv render ... --mode M --stats`): trilinear 0.213 at 17 frames, 0.070 at 65
    // (ratio 0.33); nearest, which pops, 0.59 and 0.41 (ratio 0.69).
    let ratio = largest_step[1] / largest_step[0].max(1e-12);
    if ratio > 0.5 || largest_step[1] > 0.12 {
        eprintln!(
            "golden: crossing: FAILED: at a quarter of the step the largest frame-to-frame \
             change is {:.3} of the brightest ({ratio:.2}x the coarse one; a continuous \
             path gives ~0.25-0.35x and stays under 0.12): popping",
            largest_step[1]
        );
        failures.push("doorway-crossing (popping)".into());
    } else {
        eprintln!(
            "golden: crossing: a quarter of the step scales the largest change by {ratio:.2}x, to {:.3} (no popping)",
            largest_step[1]
        );
    }
    failures.extend(mismatched);
    if !failures.is_empty() {
        bail!(
            "{} golden image check(s) failed: {} (see -actual.png and -difference.png in tests/golden/; \
             `cargo xtask golden --bless` accepts the new images)",
            failures.len(),
            failures.join(", ")
        );
    }
    eprintln!(
        "golden: {} images {} in {:.0} s",
        SHOTS.len() + CROSSING_GOLDEN_FRAMES.len(),
        if bless { "blessed" } else { "match" },
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The first object's mean luminance per frame from `irv render --stats` JSON lines.
fn object_means(stdout: &str) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for line in stdout.lines().filter(|l| l.starts_with('{')) {
        let v: serde_json::Value = serde_json::from_str(line)?;
        let m = &v["objects"][0]["mean_radiance"];
        let c: Vec<f64> = (0..3).filter_map(|i| m[i].as_f64()).collect();
        if c.len() != 3 {
            bail!("frame {} shows no object: {line}", v["frame"]);
        }
        out.push(0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]);
    }
    Ok(out)
}

/// Compares `actual` with `reference`: `Ok(Ok(ssim))` when it passes, `Ok(Err(why))`
/// when it does not (the actual and difference images written beside the reference).
pub(crate) fn compare(
    reference: &Path,
    actual: &Path,
    min_ssim: f64,
) -> Result<Result<f64, String>> {
    let a = image::open(actual)
        .with_context(|| format!("cannot read {}", actual.display()))?
        .to_rgba8();
    let beside = |suffix: &str| -> PathBuf {
        let stem = reference.file_stem().unwrap_or_default().to_string_lossy();
        reference.with_file_name(format!("{stem}-{suffix}.png"))
    };
    let actual_copy = beside("actual");
    let Ok(r) = image::open(reference) else {
        a.save(&actual_copy)?;
        return Ok(Err(format!(
            "no reference {} (the new image is {}; bless it with `cargo xtask golden --bless`)",
            reference.display(),
            actual_copy.display()
        )));
    };
    let r = r.to_rgba8();
    if r.dimensions() != a.dimensions() {
        a.save(&actual_copy)?;
        return Ok(Err(format!(
            "size {:?} differs from the reference's {:?}; actual: {}",
            a.dimensions(),
            r.dimensions(),
            actual_copy.display()
        )));
    }
    let ssim = ssim(
        &luma(&r),
        &luma(&a),
        r.width() as usize,
        r.height() as usize,
    );
    if ssim >= min_ssim {
        // Stale failure images from an earlier run would mislead.
        let _ = std::fs::remove_file(&actual_copy);
        let _ = std::fs::remove_file(beside("difference"));
        return Ok(Ok(ssim));
    }
    a.save(&actual_copy)?;
    let diff = image::RgbaImage::from_fn(r.width(), r.height(), |x, y| {
        let (p, q) = (r.get_pixel(x, y), a.get_pixel(x, y));
        // Differences amplified 4x so that small ones show.
        let d = |i: usize| (4 * (p[i] as i32 - q[i] as i32).unsigned_abs()).min(255) as u8;
        image::Rgba([d(0), d(1), d(2), 255])
    });
    let diff_path = beside("difference");
    diff.save(&diff_path)?;
    Ok(Err(format!(
        "SSIM {ssim:.4} < {min_ssim}; actual: {}, difference: {}",
        actual_copy.display(),
        diff_path.display()
    )))
}

/// Rec. 709 luma of the sRGB-encoded pixels (SSIM is defined on the encoded values).
fn luma(img: &image::RgbaImage) -> Vec<f64> {
    img.pixels()
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .collect()
}

/// Mean structural similarity (Wang et al. 2004) over 8 × 8 windows at a stride of 4,
/// with the usual constants for 8-bit data. 1 for identical images.
pub(crate) fn ssim(a: &[f64], b: &[f64], w: usize, h: usize) -> f64 {
    const WIN: usize = 8;
    const STRIDE: usize = 4;
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    if w < WIN || h < WIN {
        // Too small for windows: one window over the whole image.
        return window_ssim(a, b, w, 0, 0, w, h, c1, c2);
    }
    let mut sum = 0.0;
    let mut n = 0usize;
    for y in (0..=h - WIN).step_by(STRIDE) {
        for x in (0..=w - WIN).step_by(STRIDE) {
            sum += window_ssim(a, b, w, x, y, WIN, WIN, c1, c2);
            n += 1;
        }
    }
    sum / n as f64
}

#[allow(clippy::too_many_arguments)]
fn window_ssim(
    a: &[f64],
    b: &[f64],
    stride: usize,
    x0: usize,
    y0: usize,
    ww: usize,
    wh: usize,
    c1: f64,
    c2: f64,
) -> f64 {
    let n = (ww * wh) as f64;
    let (mut ma, mut mb) = (0.0, 0.0);
    for y in y0..y0 + wh {
        for x in x0..x0 + ww {
            ma += a[y * stride + x];
            mb += b[y * stride + x];
        }
    }
    ma /= n;
    mb /= n;
    let (mut va, mut vb, mut cov) = (0.0, 0.0, 0.0);
    for y in y0..y0 + wh {
        for x in x0..x0 + ww {
            let (da, db) = (a[y * stride + x] - ma, b[y * stride + x] - mb);
            va += da * da;
            vb += db * db;
            cov += da * db;
        }
    }
    let d = n - 1.0;
    let (va, vb, cov) = (va / d, vb / d, cov / d);
    ((2.0 * ma * mb + c1) * (2.0 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2))
}

#[cfg(test)]
mod tests {
    use super::ssim;

    fn pattern(w: usize, h: usize) -> Vec<f64> {
        (0..w * h)
            .map(|i| ((i % w) * 7 + (i / w) * 13) as f64 % 256.0)
            .collect()
    }

    #[test]
    fn ssim_is_one_for_equal_images_and_drops_with_noise_and_shifts() {
        let (w, h) = (64, 48);
        let a = pattern(w, h);
        assert!((ssim(&a, &a, w, h) - 1.0).abs() < 1e-12);
        // A small uniform brightness change barely matters; noise and a shift do.
        let brighter: Vec<f64> = a.iter().map(|v| v + 2.0).collect();
        let s_bright = ssim(&a, &brighter, w, h);
        assert!(s_bright > 0.99, "{s_bright}");
        let noisy: Vec<f64> = a
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v + if (i * 2654435761) % 7 < 3 {
                    40.0
                } else {
                    -40.0
                }
            })
            .collect();
        let s_noise = ssim(&a, &noisy, w, h);
        assert!(s_noise < 0.9, "{s_noise}");
        let shifted: Vec<f64> = (0..w * h)
            .map(|i| a[(i / w) * w + (i % w + 3) % w])
            .collect();
        let s_shift = ssim(&a, &shifted, w, h);
        assert!(s_shift < s_bright, "{s_shift}");
        // Symmetric.
        assert!((ssim(&a, &noisy, w, h) - ssim(&noisy, &a, w, h)).abs() < 1e-12);
    }
}
