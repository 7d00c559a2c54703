//! `irv validate` and `irv info` on files of the format's committed corpus.

use std::path::PathBuf;
use std::process::Command;

fn corpus(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../format/tests/corpus")
        .join(name)
}

fn irv(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_irv"))
        .args(args)
        .output()
        .expect("irv runs")
}

#[test]
fn validate_reports_the_verdict_and_code() {
    let ok = corpus("valid-f16.irv");
    let out = irv(&["validate", ok.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("valid (format 1.1"), "{text}");

    for (file, code) in [
        ("flip-samples-0.irv", 8),
        ("newer-major.irv", 3),
        ("octree-self-cycle.irv", 16),
    ] {
        let out = irv(&["validate", corpus(file).to_str().unwrap()]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(!out.status.success(), "{file} must be reported invalid");
        assert!(text.contains(&format!("code: {code}")), "{file}: {text}");
        assert!(text.contains(&format!("E{code:03}")), "{file}: {text}");
    }
    let out = irv(&["validate", "/nonexistent/volume.irv"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("code: 21"));
}

#[test]
fn info_summarises_as_text_and_json() {
    let f = corpus("valid-f32.irv");
    let out = irv(&["info", f.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["encoding"], "f32");
    assert_eq!(v["format_version"], serde_json::json!([1, 1]));
    assert!(v["visibility_leaves"].as_u64().unwrap() >= 2);
    assert!((2..=9).contains(&v["visibility_points_per_axis"].as_u64().unwrap()));
    assert!(v["samples"].as_u64().unwrap() > 0);
    assert!(v["samples_with_gradients"].as_u64().unwrap() > 0);
    assert!(v["path_samples"].as_u64().unwrap() > 0);
    let kinds: Vec<&str> = v["sections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["kind"].as_str().unwrap())
        .collect();
    assert_eq!(
        kinds,
        [
            "volume",
            "octree",
            "samples",
            "gradients",
            "validity",
            "metadata",
            "path samples",
            "visibility"
        ]
    );
    assert_eq!(v["metadata"]["generator"], "irv-format tests");
    let leaves: u64 = v["leaves_per_level"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .sum();
    assert!(leaves > 0 && leaves < v["nodes"].as_u64().unwrap() + 1);

    let out = irv(&["info", f.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("sections") && text.contains("path samples"),
        "{text}"
    );
    let bad = irv(&["info", corpus("metadata-not-json.irv").to_str().unwrap()]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("E018"));
}

#[test]
fn query_samples_points_from_csv() {
    let dir = std::env::temp_dir().join(format!("irv-cli-query-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let points = dir.join("p.csv");
    std::fs::write(&points, "# x,y,z\n0.5, 1.0, 0.2\n\n3.0,2.0,1.0\n-50,0,0\n").unwrap();
    let normals = dir.join("n.csv");
    std::fs::write(&normals, "0,1,0\n1,0,0\n0,0,-1\n").unwrap();
    let f = corpus("valid-f32.irv");
    let args = [
        "query",
        f.to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
    ];
    let out = irv(&[
        &args[..],
        &[
            "--normals",
            normals.to_str().unwrap(),
            "--mode",
            "taylor",
            "--json",
        ],
    ]
    .concat());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let info: serde_json::Value =
        serde_json::from_slice(&irv(&["info", f.to_str().unwrap(), "--json"]).stdout).unwrap();
    let bands = info["bands"].as_u64().unwrap() as usize;
    for r in rows {
        assert_eq!(r["sh"].as_array().unwrap().len(), bands * bands);
        assert_eq!(r["irradiance"].as_array().unwrap().len(), 3);
    }
    assert_eq!(rows[0]["p"], serde_json::json!([0.5, 1.0, 0.2]));
    // Without normals there is no irradiance; every mode runs.
    for mode in ["nearest", "trilinear", "idw", "taylor", "tricubic"] {
        let out = irv(&[&args[..], &["--mode", mode, "--json"]].concat());
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(v[0].get("irradiance").is_none(), "{mode}");
    }
    // Bad input names the file and line.
    std::fs::write(&points, "1,2,3\n1,2\n").unwrap();
    let out = irv(&args);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("p.csv:2"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(&points, "1,2,3\n").unwrap();
    let out = irv(&[&args[..], &["--normals", normals.to_str().unwrap()]].concat());
    assert!(String::from_utf8_lossy(&out.stderr).contains("3 normals for 1 points"));
}

/// A reader that stops early (`irv info V.irv | head -0`) ends `irv` quietly, as SIGPIPE
/// ends other tools, instead of a panic on the failed write.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_irv_without_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let f = corpus("valid-f32.irv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_irv"))
        .args(["info", f.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before irv can write (it is still starting up).
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        out.status.success() || out.status.signal() == Some(13),
        "{:?}: {stderr}",
        out.status
    );
}
