//! `irv bake` of a tiled config: shards and a merge write what one process writes, byte
//! for byte; a rerun keeps finished tiles and bakes only what is missing or stale; the
//! index names every tile with its length and CRC; bad requests fail with a reason.

use std::path::{Path, PathBuf};
use std::process::Output;

use irv_format::{TileEntry, TileSet};

mod common;
use common::{irv, ok, root};

const CONFIG: &str = "\
[grid]
spacing = 0.5

[octree]
max_level = 2
tolerance = 0.3

[probes]
rays = 48
bounces = 1

[sky]
color = [3000.0, 4500.0, 7000.0]

[tiles]
size = 2.0
";

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("irv-cli-tiles-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn config(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("tiles.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `irv bake` of the doorway room with `config` to `out`, plus `options`.
fn bake(config: &Path, out: &Path, options: &[&str]) -> Output {
    let scene = root().join("assets/scenes/doorway-room.gltf");
    let mut args = vec![
        "bake",
        scene.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--backend",
        "cpu",
        "--quiet",
    ];
    args.extend_from_slice(options);
    irv(&args)
}

/// The volumes and the index in `dir`, by name, with their bytes.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "irv" || e == "irvset"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    out.sort();
    out
}

#[test]
fn shards_and_a_merge_write_what_one_process_writes() {
    let (one, three) = (scratch("one"), scratch("three"));
    let whole = ok(bake(&config(&one, CONFIG), &one.join("world.irvset"), &[]));
    let c = config(&three, CONFIG);
    let out = three.join("world.irvset");
    // The radiance cache solved once, for every shard to read.
    let prepared = ok(bake(&c, &out, &["--prepare"]));
    assert!(prepared.contains("radiance cache:"), "{prepared}");
    assert!(three.join("world.cache").exists());
    let mut shard_tiles = 0;
    for shard in ["1/3", "0/3", "2/3"] {
        let run = bake(&c, &out, &["--shard", shard]);
        assert!(String::from_utf8_lossy(&run.stderr).contains("read from"));
        let s = ok(run);
        assert!(s.contains("shard done"), "{s}");
        shard_tiles += s.lines().filter(|l| l.contains(": baked ")).count();
    }
    ok(bake(&c, &out, &["--merge"]));
    let (a, b) = (files(&one), files(&three));
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for (x, y) in a.iter().zip(&b) {
        assert!(x.1 == y.1, "{} differs", x.0);
    }
    // The index names every tile once, with its file's length and CRC.
    let set = TileSet::from_json(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(set.tiles.len() >= 8, "{:?}", set.tiles_per_axis);
    assert_eq!(shard_tiles, set.tiles.len());
    assert_eq!(
        whole.lines().filter(|l| l.contains(": baked ")).count(),
        set.tiles.len()
    );
    for t in &set.tiles {
        let bytes = std::fs::read(three.join(&t.file)).unwrap();
        assert_eq!(t.bytes, bytes.len() as u64);
        assert_eq!(t.crc32c, TileEntry::crc_of(&bytes));
    }
    assert!(set.settings.contains_key("rays_per_probe"));
    assert!(!set.settings.contains_key("tile_index"));
}

#[test]
fn a_rerun_keeps_finished_tiles_and_bakes_what_is_missing_or_stale() {
    let dir = scratch("resume");
    let c = config(&dir, CONFIG);
    let out = dir.join("world.irvset");
    ok(bake(&c, &out, &[]));
    let before = files(&dir);
    let n = TileSet::from_json(&std::fs::read_to_string(&out).unwrap())
        .unwrap()
        .tiles
        .len();
    let again = ok(bake(&c, &out, &[]));
    assert!(again.contains(&format!("0 baked, {n} kept")), "{again}");
    assert_eq!(files(&dir), before);

    // A killed shard leaves tiles missing: the merge names them and writes no index.
    let lost = dir.join("world.1_0_0.irv");
    std::fs::remove_file(&lost).unwrap();
    std::fs::remove_file(&out).unwrap();
    let merge = bake(&c, &out, &["--merge"]);
    assert!(!merge.status.success());
    let err = String::from_utf8_lossy(&merge.stderr);
    assert!(
        err.contains("1 of") && err.contains("world.1_0_0.irv"),
        "{err}"
    );
    assert!(!out.exists());
    let resumed = ok(bake(&c, &out, &[]));
    assert!(
        resumed.contains(&format!("1 baked, {} kept", n - 1)),
        "{resumed}"
    );
    assert_eq!(files(&dir), before);

    // A cache saved for other settings is not read: the tile is solved and baked as
    // before.
    std::fs::remove_file(dir.join("world.0_1_0.irv")).unwrap();
    let other_cache = dir.join("other-cache");
    std::fs::create_dir_all(&other_cache).unwrap();
    let c3 = config(&other_cache, &CONFIG.replace("bounces = 1", "bounces = 2"));
    ok(bake(&c3, &other_cache.join("world.irvset"), &["--prepare"]));
    std::fs::copy(other_cache.join("world.cache"), dir.join("world.cache")).unwrap();
    let run = bake(&c, &out, &[]);
    assert!(String::from_utf8_lossy(&run.stderr).contains("another scene or settings"));
    assert!(ok(run).contains(&format!("1 baked, {} kept", n - 1)));
    assert_eq!(files(&dir), before);

    // A tile baked with other settings is baked again.
    let stale = dir.join("world.0_0_0.irv");
    let other = dir.join("other");
    std::fs::create_dir_all(&other).unwrap();
    let c2 = config(&other, &CONFIG.replace("rays = 48", "rays = 40"));
    ok(bake(&c2, &other.join("world.irvset"), &[]));
    std::fs::copy(other.join("world.0_0_0.irv"), &stale).unwrap();
    let rebaked = ok(bake(&c, &out, &[]));
    assert!(
        rebaked.contains(&format!("1 baked, {} kept", n - 1)),
        "{rebaked}"
    );
    assert_eq!(files(&dir), before);
}

#[test]
fn tiled_requests_that_cannot_work_fail_with_the_reason() {
    let dir = scratch("bad");
    let c = config(&dir, CONFIG);
    let cases: [(&[&str], &str, &str); 5] = [
        (&["--shard", "3/3"], "world.irvset", "below the count"),
        (&["--shard", "x"], "world.irvset", "I/N"),
        (&[], "world.irv", ".irvset"),
        (
            &["--shard", "0/2", "--merge"],
            "world.irvset",
            "cannot be used",
        ),
        (&["--prepare", "--merge"], "world.irvset", "cannot be used"),
    ];
    for (options, name, reason) in cases {
        let run = bake(&c, &dir.join(name), options);
        assert!(!run.status.success(), "{options:?}");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(err.contains(reason), "{options:?}: {err}");
    }
    let untiled = config(&dir, &CONFIG.replace("[tiles]\nsize = 2.0\n", ""));
    let run = bake(&untiled, &dir.join("v.irv"), &["--shard", "0/2"]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("[tiles]"));
}

#[test]
fn irv_query_reads_a_tiled_bake_across_its_tile_borders() {
    let dir = scratch("query");
    let grid = CONFIG.replace("max_level = 2", "max_level = 0");
    let c = config(&dir, &grid);
    let out = dir.join("world.irvset");
    ok(bake(&c, &out, &[]));
    let set = TileSet::from_json(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(set.tiles_per_axis[0] >= 2);
    let face = set.tiles[1].bounds.min[0];
    let (y, z) = (1.2f32, 1.1f32);
    let xs: Vec<f32> = (0..=60).map(|k| face - 0.3 + 0.01 * k as f32).collect();
    let points = dir.join("walk.txt");
    std::fs::write(
        &points,
        xs.iter()
            .map(|x| format!("{x},{y},{z}\n"))
            .collect::<String>(),
    )
    .unwrap();
    let l0 = |file: &Path| -> Vec<f32> {
        let json = ok(irv(&[
            "query",
            file.to_str().unwrap(),
            "--points",
            points.to_str().unwrap(),
            "--json",
        ]));
        let rows: serde_json::Value = serde_json::from_str(&json).unwrap();
        rows.as_array()
            .unwrap()
            .iter()
            .map(|r| r["sh"][0][1].as_f64().unwrap() as f32)
            .collect()
    };
    let walk = l0(&out);
    // Across the face the light changes no more than elsewhere along the walk.
    let steps: Vec<(f32, f32)> = xs
        .windows(2)
        .zip(walk.windows(2))
        .map(|(x, v)| (x[0], (v[1] - v[0]).abs()))
        .collect();
    let at_face = steps
        .iter()
        .filter(|(x, _)| (x - face).abs() < 0.015)
        .map(|s| s.1)
        .fold(0.0f32, f32::max);
    let elsewhere = steps
        .iter()
        .filter(|(x, _)| (x - face).abs() > 0.05)
        .map(|s| s.1)
        .fold(0.0f32, f32::max);
    let scale = walk.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(
        at_face <= 2.0 * elsewhere + 1e-4 * scale,
        "step {at_face} at the face, {elsewhere} elsewhere"
    );
    // Each point is the tile's own answer.
    let first = l0(&dir.join(&set.tiles[0].file));
    let second = l0(&dir.join(&set.tiles[1].file));
    for (k, x) in xs.iter().enumerate() {
        let own = if *x < face { first[k] } else { second[k] };
        assert_eq!(walk[k], own, "x = {x}");
    }
}

#[test]
fn irv_render_lights_each_part_of_the_scene_from_its_own_tile() {
    let dir = scratch("render");
    let c = config(&dir, CONFIG);
    let out = dir.join("world.irvset");
    ok(bake(&c, &out, &[]));
    let set = TileSet::from_json(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let scene = root().join("assets/scenes/doorway-room.gltf");
    let render = |volume: &Path, png: &Path| {
        ok(irv(&[
            "render",
            scene.to_str().unwrap(),
            "--volume",
            volume.to_str().unwrap(),
            "--camera",
            "1.0,2.2,0.5:3.6,1.0,4.0:70",
            "--exposure",
            "0.002",
            "--width",
            "96",
            "--height",
            "72",
            "-o",
            png.to_str().unwrap(),
        ]));
        image::open(png).unwrap().to_rgba8().into_raw()
    };
    let whole = render(&out, &dir.join("set.png"));
    let own: Vec<Vec<u8>> = set
        .tiles
        .iter()
        .enumerate()
        .map(|(i, t)| render(&dir.join(&t.file), &dir.join(format!("tile{i}.png"))))
        .collect();
    // Every pixel is what one tile alone draws there (no hole, no mixture), and the view
    // takes in several tiles.
    let mut used = vec![0usize; own.len()];
    for (k, px) in whole.chunks_exact(4).enumerate() {
        let from = own
            .iter()
            .position(|o| &o[4 * k..4 * k + 4] == px)
            .unwrap_or_else(|| panic!("pixel {k} ({px:?}) is no tile's"));
        used[from] += 1;
    }
    assert!(
        used.iter().filter(|&&n| n > 100).count() >= 2,
        "pixels per tile: {used:?}"
    );
    // A reference is for one volume.
    let refused = irv(&[
        "render",
        scene.to_str().unwrap(),
        "--volume",
        out.to_str().unwrap(),
        "--view",
        "slice",
        "--reference",
        dir.join(&set.tiles[0].file).to_str().unwrap(),
        "-o",
        dir.join("refused.png").to_str().unwrap(),
    ]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("index"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
}
