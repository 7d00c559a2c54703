//! `irv view` end to end: a real window on a virtual X server (Xvfb), presented through
//! wgpu (lavapipe in CI), driven by scripted keys. In CI a missing Xvfb or adapter fails
//! instead of skipping.
#![cfg(feature = "view")]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

mod common;
use common::{irv, quick_bake, root};

fn ci() -> bool {
    std::env::var("CI").as_deref() == Ok("true")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("irv-cli-view-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A virtual X server on a display number it picks itself, stopped on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Option<Self> {
        let spawned = Command::new("Xvfb")
            // -displayfd: the server picks a free display and writes its number once it
            // accepts connections, so there is no race and no clash with other runs.
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "640x480x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) => {
                assert!(!ci(), "CI=true and Xvfb does not start: {e}");
                eprintln!("skipping: no Xvfb ({e}); Debian: apt-get install xvfb");
                return None;
            }
        };
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let n = line.trim();
        assert!(!n.is_empty(), "Xvfb printed no display number");
        Some(Self {
            display: format!(":{n}"),
            child,
        })
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn xyz(v: &serde_json::Value) -> String {
    let a: Vec<String> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().to_string())
        .collect();
    a.join(",")
}

/// Keys change what the window draws frame by frame, the object moves until paused, and
/// the screenshot of the last frame is the image `irv render` makes of the same state.
#[test]
fn scripted_window_follows_its_keys_and_matches_irv_render() {
    let Some(x) = Xvfb::start() else { return };
    let volume = scratch("box.irv");
    quick_bake(&volume);
    let scene = root().join("assets/scenes/cornell-box.gltf");
    let shot = scratch("view.png");
    let runtime_dir = scratch("xdg");
    std::fs::create_dir_all(&runtime_dir).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_irv"))
        .args([
            "view",
            scene.to_str().unwrap(),
            "--volume",
            volume.to_str().unwrap(),
            "--width",
            "160",
            "--height",
            "120",
            "--object-radius",
            "0.3",
            "--keys",
            "3,m,v,space,right,up",
            "--frames",
            "7",
            "--screenshot",
            shot.to_str().unwrap(),
            "--validation",
        ])
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", &runtime_dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    if !run.status.success() && stderr.contains("no GPU adapter") {
        assert!(!ci(), "CI=true and no GPU adapter: {stderr}");
        eprintln!("skipping: {stderr}");
        return;
    }
    assert!(run.status.success(), "irv view failed: {stderr}");
    let frames: Vec<serde_json::Value> = String::from_utf8_lossy(&run.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(frames.len(), 7, "one report per frame presented");
    // One key before each of the first six frames.
    let field = |k: usize, f: &str| frames[k][f].as_str().unwrap().to_owned();
    assert_eq!(field(0, "view"), "cells");
    assert_eq!(field(0, "mode"), "trilinear");
    assert_eq!(field(1, "mode"), "idw");
    assert_eq!(field(1, "shading"), "vertex");
    assert_eq!(field(2, "shading"), "pixel");
    assert_eq!(frames[0]["size"], serde_json::json!([160, 120]));
    // The object moves each frame until space (before frame 3) pauses it.
    assert_eq!(frames[2]["object"], frames[3]["object"]);
    assert_ne!(frames[0]["object"], frames[1]["object"]);
    assert_ne!(frames[1]["object"], frames[2]["object"]);
    assert_eq!(frames[3]["object"], frames[6]["object"]);
    // Right and up turn the orbit: the eye moves, the target stays.
    assert_eq!(frames[2]["eye"], frames[3]["eye"]);
    assert_ne!(frames[3]["eye"], frames[4]["eye"]);
    assert_ne!(frames[4]["eye"], frames[5]["eye"]);
    assert_eq!(frames[5]["eye"], frames[6]["eye"]);
    assert_eq!(frames[0]["target"], frames[6]["target"]);

    let last = &frames[6];
    let object = format!("{},0.3", xyz(&last["object"]));
    let camera = format!(
        "{}:{}:{}",
        xyz(&last["eye"]),
        xyz(&last["target"]),
        last["fov"].as_f64().unwrap()
    );
    let exposure = last["exposure"].as_f64().unwrap().to_string();
    let rendered = scratch("render.png");
    let run = irv(&[
        "render",
        scene.to_str().unwrap(),
        "--volume",
        volume.to_str().unwrap(),
        "--view",
        "cells",
        "--mode",
        "idw",
        "--camera",
        &camera,
        "--width",
        "160",
        "--height",
        "120",
        "--exposure",
        &exposure,
        "--object",
        &object,
        "--object-shading",
        "pixel",
        "-o",
        rendered.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let a = std::fs::read(&shot).unwrap();
    let b = std::fs::read(&rendered).unwrap();
    assert!(a.len() > 1000, "the screenshot is a real image");
    assert!(
        a == b,
        "the window's last frame ({}) differs from irv render's ({})",
        shot.display(),
        rendered.display()
    );
}

/// Without a display the command says so and points to `irv render`.
#[test]
fn without_a_display_it_says_what_it_needs() {
    let volume = scratch("nodisplay.irv");
    quick_bake(&volume);
    let run = Command::new(env!("CARGO_BIN_EXE_irv"))
        .args([
            "view",
            root()
                .join("assets/scenes/cornell-box.gltf")
                .to_str()
                .unwrap(),
            "--volume",
            volume.to_str().unwrap(),
            "--frames",
            "1",
        ])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("needs a display") && stderr.contains("irv render"),
        "{stderr}"
    );
}

/// Bad options fail before any window opens.
#[test]
fn bad_options_are_clear_errors() {
    let scene = root().join("assets/scenes/cornell-box.gltf");
    for (args, says) in [
        (vec!["--keys", "3,F13"], "unknown key `F13`"),
        (vec!["--frames", "0"], "--frames"),
        (vec!["--path-seconds", "0"], "--path-seconds"),
    ] {
        let mut all = vec!["view", scene.to_str().unwrap(), "--volume", "missing.irv"];
        all.extend(args);
        let run = irv(&all);
        assert!(!run.status.success());
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(stderr.contains(says), "{all:?}: {stderr}");
    }
}
