//! The sun a volume leaves to the renderer: `irv query --scene` adds it back, so that at
//! its samples a volume baked with `[lights] directional = "runtime"` (the default) reads
//! what a bake with `"baked"` holds; `irv export bevy` names the sun Bevy must draw.

mod common;

use common::{irv, ok, root};

/// The rows of `irv query --json` as `sh` values, per point.
fn sh_rows(json: &str) -> Vec<Vec<[f32; 3]>> {
    let rows: serde_json::Value = serde_json::from_str(json).expect("query prints JSON");
    rows.as_array()
        .expect("an array of rows")
        .iter()
        .map(|r| serde_json::from_value(r["sh"].clone()).expect("sh: [[r, g, b], ...]"))
        .collect()
}

#[test]
fn query_with_the_scene_adds_the_sun_the_volume_left_to_the_renderer() {
    let dir = std::env::temp_dir().join(format!("irv-cli-lights-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = root().join("assets/scenes/doorway-room.gltf");
    let scene = scene.to_str().unwrap();
    // Every sample where it was placed and used as it is, so both bakes hold the same
    // samples and a query at one reads it alone.
    let common = "[grid]\nspacing = 1.0\n[octree]\nmax_level = 0\n[probes]\nrays = 64\nbounces = 1\n\
                  [validity]\ninvalid = \"keep\"\nvisibility = false\nunreachable = false\n\
                  [sky]\ncolor = [3000.0, 4500.0, 7000.0]\n";
    let bake = |name: &str, extra: &str| {
        let config = dir.join(format!("{name}.toml"));
        std::fs::write(&config, format!("{common}{extra}")).unwrap();
        let out = dir.join(format!("{name}.irv"));
        ok(irv(&[
            "bake",
            scene,
            "--config",
            config.to_str().unwrap(),
            "--backend",
            "cpu",
            "--quiet",
            "-o",
            out.to_str().unwrap(),
        ]));
        out
    };
    let runtime = bake("runtime", "");
    let baked = bake("baked", "[lights]\ndirectional = \"baked\"\n");
    let bytes = irv_format::AlignedBytes::read_file(&runtime).unwrap();
    let positions = irv_format::Volume::from_bytes(bytes.as_bytes())
        .unwrap()
        .positions()
        .to_vec();
    let points = dir.join("points.csv");
    let lines: Vec<String> = positions
        .iter()
        .map(|p| format!("{},{},{}", p[0], p[1], p[2]))
        .collect();
    std::fs::write(&points, lines.join("\n")).unwrap();
    let query = |volume: &std::path::Path, with_scene: bool| {
        let mut args = vec![
            "query",
            volume.to_str().unwrap(),
            "--points",
            points.to_str().unwrap(),
            "--json",
        ];
        if with_scene {
            args.extend(["--scene", scene]);
        }
        sh_rows(&ok(irv(&args)))
    };
    let (plain, added, held) = (
        query(&runtime, false),
        query(&runtime, true),
        query(&baked, false),
    );
    // The baked volume holds no runtime light: the scene adds nothing to it.
    assert_eq!(held, query(&baked, true));
    let mut sunlit = 0;
    for ((a, b), c) in plain.iter().zip(&added).zip(&held) {
        if a != b {
            sunlit += 1;
        }
        let scale = c[0].iter().fold(1.0f32, |m, v| m.max(v.abs()));
        for (x, y) in b.iter().zip(c) {
            for k in 0..3 {
                assert!(
                    (x[k] - y[k]).abs() <= 1e-4 * scale,
                    "with the scene {b:?}, baked {c:?}"
                );
            }
        }
    }
    assert!(
        sunlit > 0 && sunlit < positions.len(),
        "{sunlit} of {} samples in the sun",
        positions.len()
    );
    // The Bevy export names the sun Bevy must draw, and only where the volume left it out.
    let export = |volume: &std::path::Path| {
        let out = volume.with_extension("ktx2");
        ok(irv(&[
            "export",
            "bevy",
            volume.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]));
        let text = std::fs::read_to_string(out.with_extension("json")).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()
    };
    let lights = &export(&runtime)["runtime_lights"];
    assert_eq!(lights.as_array().map(Vec::len), Some(1), "{lights}");
    assert_eq!(lights[0]["kind"], "directional");
    assert!(export(&baked).get("runtime_lights").is_none());
    let _ = std::fs::remove_dir_all(&dir);
}
