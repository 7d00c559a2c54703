//! `irv export bevy`: the KTX2 file, decoded by the `ktx2` crate and sampled the way
//! Bevy's `irradiance_volume.wgsl` documents (position clamped to the voxel centres,
//! three trilinear taps of the atlas, the normal's squared components blending them),
//! reads what `irv query` reads, within the fit and resampling errors the export reports;
//! each voxel holds the least-squares ambient cube of the volume's SH at its centre, in
//! Bevy's face layout; and a uniform sky lights a white surface in Bevy as in irv.

use std::path::{Path, PathBuf};

use irv_format::layout::validity;
use irv_format::{Coefficients, Encoding, Metadata, VolumeData};
use irv_sh::glam::Vec3;
use irv_sh::{AmbientCube, ShRgbL2};

mod common;
use common::{irv, ok, quick_bake};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("irv-cli-export-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The decoded texture and its sidecar.
struct Exported {
    json: serde_json::Value,
    /// Voxels per axis.
    res: [usize; 3],
    /// Texels (x fastest), RGBA.
    texels: Vec<[f32; 4]>,
}

fn export(volume: &Path, out: &Path, extra: &[&str]) -> Exported {
    let mut args = vec![
        "export",
        "bevy",
        volume.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(irv(&args));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
            .unwrap();
    let res: [usize; 3] =
        core::array::from_fn(|a| json["resolution"][a].as_u64().unwrap() as usize);
    let bytes = std::fs::read(out).unwrap();
    let reader = ktx2::Reader::new(&bytes[..]).expect("a KTX2 file the ktx2 crate reads");
    let header = reader.header();
    let half = match header.format {
        Some(ktx2::Format::R16G16B16A16_SFLOAT) => true,
        Some(ktx2::Format::R32G32B32A32_SFLOAT) => false,
        other => panic!("format {other:?}"),
    };
    assert_eq!(
        [header.pixel_width, header.pixel_height, header.pixel_depth],
        [res[0] as u32, 2 * res[1] as u32, 3 * res[2] as u32],
        "Bevy's atlas is X x 2Y x 3Z"
    );
    assert_eq!((header.level_count, header.face_count), (1, 1));
    assert!(header.supercompression_scheme.is_none());
    let dfd: Vec<_> = reader.dfd_blocks().collect();
    assert_eq!(dfd.len(), 1);
    let basic = ktx2::DfdBlockBasic::parse(dfd[0].data).unwrap();
    assert_eq!(
        basic.header.transfer_function,
        Some(ktx2::TransferFunction::Linear)
    );
    assert_eq!(basic.sample_information().count(), 4);
    let level = reader.levels().next().unwrap();
    let texels: Vec<[f32; 4]> = if half {
        level
            .data
            .chunks_exact(8)
            .map(|t| {
                core::array::from_fn(|c| {
                    irv_sh::half::f16_to_f32(u16::from_le_bytes([t[2 * c], t[2 * c + 1]]))
                })
            })
            .collect()
    } else {
        level
            .data
            .chunks_exact(16)
            .map(|t| {
                core::array::from_fn(|c| {
                    f32::from_le_bytes([t[4 * c], t[4 * c + 1], t[4 * c + 2], t[4 * c + 3]])
                })
            })
            .collect()
    };
    assert_eq!(texels.len(), res[0] * 2 * res[1] * 3 * res[2]);
    Exported { json, res, texels }
}

fn vec3(v: &serde_json::Value) -> Vec3 {
    Vec3::new(
        v[0].as_f64().unwrap() as f32,
        v[1].as_f64().unwrap() as f32,
        v[2].as_f64().unwrap() as f32,
    )
}

impl Exported {
    /// Bevy's `irradiance_volume_light` times the intensity, written from its shader: the
    /// diffuse light of a white surface at `p` facing `n`.
    fn bevy(&self, p: Vec3, n: Vec3) -> Vec3 {
        let res = Vec3::new(self.res[0] as f32, self.res[1] as f32, self.res[2] as f32);
        let atlas = res * Vec3::new(1.0, 2.0, 3.0);
        let unit = (p - vec3(&self.json["translation"])) / vec3(&self.json["scale"]);
        let stp = ((unit + 0.5) * res).clamp(Vec3::splat(0.5), res - 0.5);
        let uvw = stp / atlas;
        let neg = |v: f32| if v < 0.0 { 0.5 } else { 0.0 };
        let taps = [
            uvw + Vec3::new(0.0, neg(n.x), 0.0),
            uvw + Vec3::new(0.0, neg(n.y), 1.0 / 3.0),
            uvw + Vec3::new(0.0, neg(n.z), 2.0 / 3.0),
        ];
        let nn = n * n;
        let intensity = self.json["intensity"].as_f64().unwrap() as f32;
        (self.trilinear(taps[0], atlas) * nn.x
            + self.trilinear(taps[1], atlas) * nn.y
            + self.trilinear(taps[2], atlas) * nn.z)
            * intensity
    }

    /// A linear-filtered, clamp-to-edge texture sample at normalised `uvw`.
    fn trilinear(&self, uvw: Vec3, atlas: Vec3) -> Vec3 {
        let size = [atlas.x as usize, atlas.y as usize, atlas.z as usize];
        let t = uvw * atlas - 0.5;
        let base = t.floor();
        let f = t - base;
        let mut out = Vec3::ZERO;
        for k in 0..8 {
            let d = [k & 1, (k >> 1) & 1, (k >> 2) & 1];
            let idx: [usize; 3] = core::array::from_fn(|a| {
                (base[a] as i64 + d[a] as i64).clamp(0, size[a] as i64 - 1) as usize
            });
            let w: f32 = (0..3)
                .map(|a| if d[a] == 1 { f[a] } else { 1.0 - f[a] })
                .product();
            let texel = self.texels[idx[0] + size[0] * (idx[1] + size[1] * idx[2])];
            out += w * Vec3::new(texel[0], texel[1], texel[2]);
        }
        out
    }

    fn stat(&self, what: &str, which: &str) -> f32 {
        self.json[what][which].as_f64().unwrap() as f32
    }
}

/// `irv query --json` at `points` (with `normals`, their irradiance).
fn query(volume: &Path, dir: &Path, points: &[Vec3], normals: &[Vec3]) -> serde_json::Value {
    let lines = |v: &[Vec3]| {
        v.iter()
            .map(|p| format!("{},{},{}\n", p.x, p.y, p.z))
            .collect::<String>()
    };
    let (pf, nf) = (dir.join("points.csv"), dir.join("normals.csv"));
    std::fs::write(&pf, lines(points)).unwrap();
    std::fs::write(&nf, lines(normals)).unwrap();
    let json = ok(irv(&[
        "query",
        volume.to_str().unwrap(),
        "--points",
        pf.to_str().unwrap(),
        "--normals",
        nf.to_str().unwrap(),
        "--json",
    ]));
    serde_json::from_str(&json).unwrap()
}

fn luma(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

#[test]
fn bevy_reads_the_volume_within_the_reported_fit_and_resampling_errors() {
    let dir = scratch("bake");
    let volume = dir.join("cornell.irv");
    quick_bake(&volume);
    let out = dir.join("bevy/cornell.ktx2");
    let e = export(&volume, &out, &["--spacing", "0.5"]);
    let (lo, hi) = {
        let (t, s) = (vec3(&e.json["translation"]), vec3(&e.json["scale"]));
        (t - 0.5 * s, t + 0.5 * s)
    };
    // Each voxel holds the least-squares cube of the SH at its centre, over π, in
    // Bevy's layout: the faces are its texels, read exactly at the centre.
    let [nx, ny, nz] = e.res;
    let cell = (hi - lo) / Vec3::new(nx as f32, ny as f32, nz as f32);
    let voxels: Vec<[usize; 3]> = vec![
        [0, 0, 0],
        [nx - 1, ny / 2, nz / 3],
        [nx / 2, ny - 1, nz - 1],
    ];
    let centres: Vec<Vec3> = voxels
        .iter()
        .map(|v| lo + (Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32) + 0.5) * cell)
        .collect();
    let rows = query(&volume, &dir, &centres, &vec![Vec3::Y; centres.len()]);
    let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    for (k, c) in centres.iter().enumerate() {
        let sh: Vec<Vec3> = (0..9).map(|i| vec3(&rows[k]["sh"][i])).collect();
        let cube = AmbientCube::fit(&ShRgbL2::new(sh.try_into().unwrap()));
        for (f, axis) in axes.iter().enumerate() {
            let expected = cube.faces[f] / std::f32::consts::PI;
            let read = e.bevy(*c, *axis);
            assert!(
                (read - expected).abs().max_element() <= 2e-3 * expected.abs().max_element() + 1e-4,
                "voxel {:?} face {f}: Bevy reads {read}, the fit is {expected}",
                voxels[k]
            );
        }
    }
    // At random points and normals (not the export's own), what Bevy reads against the
    // volume, relative to the export's scale.
    let mut seed = 0x51ed_270b_a4e1_2c9du64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let count = 2000;
    let points: Vec<Vec3> = (0..count)
        .map(|_| lo + Vec3::new(next(), next(), next()) * (hi - lo))
        .collect();
    let normals: Vec<Vec3> = (0..count)
        .map(|_| {
            let z = 2.0 * next() - 1.0;
            let phi = 2.0 * std::f32::consts::PI * next();
            let r = (1.0 - z * z).max(0.0).sqrt();
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect();
    let rows = query(&volume, &dir, &points, &normals);
    let scale = e.json["mean_irradiance"].as_f64().unwrap() as f32;
    let mut diffs: Vec<f32> = (0..count)
        .map(|k| {
            let irv = luma(vec3(&rows[k]["irradiance"]));
            let bevy = luma(e.bevy(points[k], normals[k])) * std::f32::consts::PI;
            (bevy - irv).abs() / scale
        })
        .collect();
    diffs.sort_by(f32::total_cmp);
    let mean = diffs.iter().sum::<f32>() / count as f32;
    let max = diffs[count - 1];
    let bound_mean = e.stat("fit_error", "mean") + e.stat("resample_error", "mean");
    let bound_max = e.stat("fit_error", "max") + e.stat("resample_error", "max");
    eprintln!(
        "Bevy against irv query: mean {mean:.4} (fit + resampling {bound_mean:.4}), \
         max {max:.4} ({bound_max:.4})"
    );
    // Other points than the export's, and half floats: a tenth of slack.
    assert!(mean <= 1.1 * bound_mean + 1e-3, "{mean} > {bound_mean}");
    assert!(max <= 1.1 * bound_max + 1e-3, "{max} > {bound_max}");
    // And the file is what the export measured: its own total agrees.
    let reported = e.stat("total_error", "mean");
    assert!(
        (mean - reported).abs() <= 0.15 * reported + 1e-3,
        "measured {mean}, reported {reported}"
    );
}

/// A 2 m cube of constant radiance `l` (a uniform sky, nothing in it), 2³ root cells.
fn furnace(l: Vec3, path: &Path) {
    let (min, max, dims) = ([0.0; 3], [2.0; 3], [2, 2, 2]);
    let tree = irv_format::build_octree(min, max, dims, 0, |_, _, _| false).unwrap();
    let y00 = (4.0 * std::f32::consts::PI).sqrt();
    let mut sample = [0.0f32; 27];
    sample[..3].copy_from_slice(&(l * y00).to_array());
    let n = tree.positions.len();
    let values: Vec<f32> = (0..n).flat_map(|_| sample).collect();
    let data = VolumeData {
        bounds_min: min,
        bounds_max: max,
        root_dims: dims,
        min_level: 0,
        max_level: 0,
        bands: 3,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients: Coefficients::encode(&values, 3, Encoding::F32).0,
        gradients: None,
        validity: vec![validity::VALID; n],
        metadata: Metadata {
            generator: "export test".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    };
    std::fs::write(path, irv_format::to_bytes(&data).unwrap()).unwrap();
}

#[test]
fn a_uniform_sky_lights_a_white_surface_in_bevy_as_in_irv() {
    let dir = scratch("furnace");
    for (l, format, intensity) in [
        (Vec3::new(0.5, 1.0, 2.0), "rgba16f", 1.0f32),
        (Vec3::new(0.5, 1.0, 2.0), "rgba32f", 1.0),
        // Beyond a half float: scaled into range, the intensity gives it back.
        (Vec3::new(4.0e4, 8.0e4, 1.6e5), "rgba16f", 8.0),
    ] {
        let volume = dir.join("furnace.irv");
        furnace(l, &volume);
        let e = export(&volume, &dir.join("furnace.ktx2"), &["--format", format]);
        assert_eq!(e.json["format"], format);
        assert_eq!(e.json["intensity"].as_f64().unwrap() as f32, intensity);
        // irv's renderer reflects albedo · E / π = L off a white surface (E = π L); Bevy
        // reflects albedo · texel · intensity.
        let e_irv = query(&volume, &dir, &[Vec3::ONE], &[Vec3::Y])[0]["irradiance"].clone();
        let irv_white = vec3(&e_irv) / std::f32::consts::PI;
        assert!((irv_white - l).abs().max_element() <= 1e-5 * l.max_element());
        for t in &e.texels {
            let stored = Vec3::new(t[0], t[1], t[2]) * intensity;
            assert!(
                (stored - l).abs().max_element() <= 1e-3 * l.max_element(),
                "{format}: texel {t:?} x {intensity} for radiance {l}"
            );
        }
        let bevy_white = e.bevy(Vec3::new(0.3, 1.7, 1.1), Vec3::new(0.6, 0.0, 0.8));
        assert!(
            (bevy_white - irv_white).abs().max_element() <= 1e-3 * l.max_element(),
            "{format}: Bevy {bevy_white}, irv {irv_white}"
        );
        assert!(e.stat("fit_error", "max") < 1e-4);
    }
}

#[test]
fn bad_export_requests_fail_with_the_reason() {
    let dir = scratch("bad");
    let volume = dir.join("furnace.irv");
    furnace(Vec3::ONE, &volume);
    let out = dir.join("x.ktx2");
    for (args, says) in [
        (vec!["--resolution", "4,4"], "three counts"),
        (vec!["--resolution", "0,4,4"], "at least 1"),
        (vec!["--resolution", "4,4,1000"], "2048"),
        (vec!["--spacing", "0"], "positive"),
    ] {
        let mut all = vec![
            "export",
            "bevy",
            volume.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        all.extend_from_slice(&args);
        let run = irv(&all);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            !run.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
    }
    assert!(!out.exists());
}
