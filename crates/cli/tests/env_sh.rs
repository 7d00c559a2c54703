//! `irv env-sh` end to end: real probes in, JSON out; bad input out with a clear error.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn shared() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/envmaps");
    assert!(p.is_dir(), "shared test data missing at {}", p.display());
    p
}

fn irv(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_irv"))
        .args(args)
        .output()
        .expect("the irv binary runs")
}

fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "irv failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

fn coefficients(v: &serde_json::Value) -> Vec<[f64; 3]> {
    v["coefficients"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let c = c.as_array().unwrap();
            [
                c[0].as_f64().unwrap(),
                c[1].as_f64().unwrap(),
                c[2].as_f64().unwrap(),
            ]
        })
        .collect()
}

#[test]
fn prints_the_coefficients_of_a_real_probe() {
    let path = shared().join("uffizi.hdr");
    let v = json(&irv(&[
        "env-sh",
        path.to_str().unwrap(),
        "--bands",
        "3",
        "--json",
    ]));
    assert_eq!(v["bands"], 3);
    assert_eq!(v["convention"], "irv");
    assert_eq!(v["kind"], "radiance");
    let c = coefficients(&v);
    assert_eq!(c.len(), 9);
    // The same numbers as the library computes.
    let map = irv_sh_load(&path);
    let lib = map.project(3).unwrap();
    for (a, b) in c.iter().zip(lib.coeffs()) {
        for ch in 0..3 {
            assert!(
                (a[ch] - b[ch] as f64).abs() <= 1e-6 * (1.0 + a[ch].abs()),
                "{a:?} vs {b}"
            );
        }
    }
}

fn irv_sh_load(path: &Path) -> irv_sh::env::EnvMap {
    irv_sh::env::load(path, irv_sh::env::EnvLayout::Auto).unwrap()
}

#[test]
fn irradiance_and_conventions_relate_as_documented() {
    let path = shared().join("grace-cube.dds");
    let p = path.to_str().unwrap();
    let radiance = coefficients(&json(&irv(&["env-sh", p, "--bands", "3", "--json"])));
    let irr = json(&irv(&[
        "env-sh",
        p,
        "--bands",
        "3",
        "--irradiance",
        "--json",
    ]));
    assert_eq!(irr["kind"], "irradiance");
    let irr = coefficients(&irr);
    let a = [
        std::f64::consts::PI,
        2.0 * std::f64::consts::PI / 3.0,
        std::f64::consts::PI / 4.0,
    ];
    for i in 0..9 {
        let l = (i as f64).sqrt() as usize;
        for ch in 0..3 {
            assert!((irr[i][ch] - a[l] * radiance[i][ch]).abs() < 1e-5 * (1.0 + irr[i][ch].abs()));
        }
    }
    let dx = json(&irv(&[
        "env-sh",
        p,
        "--bands",
        "3",
        "--convention",
        "directx",
        "--json",
    ]));
    assert_eq!(dx["convention"], "directx");
    let dx = coefficients(&dx);
    // Condon–Shortley: odd m flips sign.
    for (i, s) in [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0]
        .iter()
        .enumerate()
    {
        for ch in 0..3 {
            assert_eq!(dx[i][ch], s * radiance[i][ch]);
        }
    }
}

#[test]
fn accepts_six_faces_and_every_window() {
    let dir = std::env::temp_dir().join(format!("irv-cli-faces-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let faces: Vec<String> = (0..6)
        .map(|k| {
            let p = dir.join(format!("f{k}.hdr"));
            let px = vec![image_rgb(1.0 + k as f32); 8 * 8];
            write_hdr(&p, &px, 8, 8);
            p.to_str().unwrap().to_owned()
        })
        .collect();
    let mut args = vec!["env-sh"];
    args.extend(faces.iter().map(String::as_str));
    for window in ["none", "hann", "lanczos", "auto"] {
        let mut a = args.clone();
        a.extend(["--bands", "4", "--window", window, "--json"]);
        let v = json(&irv(&a));
        assert_eq!(coefficients(&v).len(), 16);
        assert_eq!(v["window"], window);
    }
}

fn image_rgb(v: f32) -> [f32; 3] {
    [v, v, v]
}

/// A minimal uncompressed Radiance RGBE writer (flat scanlines), so this test does not
/// depend on the library's own decoder to produce its input.
fn write_hdr(path: &Path, px: &[[f32; 3]], w: usize, h: usize) {
    let mut out = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n").into_bytes();
    for p in px {
        let m = p[0].max(p[1]).max(p[2]);
        if m < 1e-32 {
            out.extend_from_slice(&[0, 0, 0, 0]);
        } else {
            let e = m.log2().floor() as i32 + 1;
            let scale = 256.0 / 2f32.powi(e);
            out.extend_from_slice(&[
                (p[0] * scale) as u8,
                (p[1] * scale) as u8,
                (p[2] * scale) as u8,
                (e + 128) as u8,
            ]);
        }
    }
    std::fs::write(path, out).unwrap();
}

fn expect_failure(args: &[&str], needles: &[&str]) {
    let out = irv(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(
            err.contains(n),
            "{args:?}: stderr should mention `{n}`: {err}"
        );
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("irv-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_owned();
    let missing = dir.join("missing.hdr");
    expect_failure(&["env-sh", &s(&missing)], &["missing.hdr"]);
    let truncated = dir.join("truncated.dds");
    let real = std::fs::read(shared().join("galileo-cube.dds")).unwrap();
    std::fs::write(&truncated, &real[..real.len() - 1000]).unwrap();
    expect_failure(&["env-sh", &s(&truncated)], &["truncated.dds", "truncated"]);
    let empty = dir.join("empty.hdr");
    std::fs::write(&empty, b"").unwrap();
    expect_failure(&["env-sh", &s(&empty)], &["empty.hdr"]);
    let zero = dir.join("zero.hdr");
    std::fs::write(&zero, b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 0 +X 0\n").unwrap();
    expect_failure(&["env-sh", &s(&zero)], &["zero.hdr"]);
    let dirpath = s(&dir);
    expect_failure(&["env-sh", &dirpath], &[&dirpath]);
    // Faces of different sizes.
    let faces: Vec<String> = (0..6)
        .map(|k| {
            let p = dir.join(format!("face{k}.hdr"));
            let n = if k == 5 { 4 } else { 8 };
            write_hdr(&p, &vec![[1.0; 3]; n * n], n, n);
            s(&p)
        })
        .collect();
    let mut args = vec!["env-sh"];
    args.extend(faces.iter().map(String::as_str));
    expect_failure(&args, &["face5.hdr", "-Z"]);
    // Arguments.
    expect_failure(
        &["env-sh", &faces[0], &faces[1]],
        &["one environment file or six"],
    );
    expect_failure(&["env-sh", &faces[0], "--bands", "0"], &["bands"]);
    expect_failure(&["env-sh", &faces[0], "--bands", "1000"], &["bands"]);
    expect_failure(
        &["env-sh", &faces[0], "--convention", "nope"],
        &["convention"],
    );
}

#[test]
fn angular_light_probes_are_read_with_layout_angular() {
    // A uniform angular probe: the disc is the whole sphere, so L00 = 2√π L and the
    // higher coefficients vanish (up to the texel-centre rule at the rim).
    let dir = std::env::temp_dir().join(format!("irv-cli-angular-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("probe.hdr");
    let n = 256;
    write_hdr(&p, &vec![[0.5, 0.5, 0.5]; n * n], n, n);
    let v = json(&irv(&[
        "env-sh",
        p.to_str().unwrap(),
        "--layout",
        "angular",
        "--bands",
        "2",
        "--json",
    ]));
    let c = coefficients(&v);
    let want = 2.0 * std::f64::consts::PI.sqrt() * 0.5;
    assert!((c[0][0] - want).abs() < 0.01 * want, "{:?}", c[0]);
    for k in 1..4 {
        assert!(c[k][0].abs() < 0.01 * want, "coefficient {k}: {:?}", c[k]);
    }
    // Auto layout takes a square image as an angular probe too.
    let auto = coefficients(&json(&irv(&[
        "env-sh",
        p.to_str().unwrap(),
        "--bands",
        "2",
        "--json",
    ])));
    assert_eq!(auto, c);
}
