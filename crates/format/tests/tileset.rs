//! Tile indices: a round trip, the lookup of a point's tile, and every reading rule of
//! `docs/FORMAT.md` with its code.

use irv_format::tileset::{MAX_TILES, TILESET_FORMAT, TILESET_VERSION};
use irv_format::{FormatError, TileBounds, TileEntry, TileSet};

/// A 3 × 2 × 1 set over [0, 6] × [0, 4] × [0, 1], tiles 2 m × 2 m.
fn set() -> TileSet {
    let edges = [
        [0.0f32, 2.0, 4.0, 6.0].as_slice(),
        &[0.0, 2.0, 4.0],
        &[0.0, 1.0],
    ];
    let mut tiles = Vec::new();
    for z in 0..1u32 {
        for y in 0..2u32 {
            for x in 0..3u32 {
                let i = [x, y, z];
                tiles.push(TileEntry {
                    index: i,
                    file: format!("world.{x}_{y}_{z}.irv"),
                    bounds: TileBounds {
                        min: [0, 1, 2].map(|a| edges[a][i[a] as usize]),
                        max: [0, 1, 2].map(|a| edges[a][i[a] as usize + 1]),
                    },
                    bytes: 1000 + x as u64,
                    crc32c: format!("{:08x}", 0xdead_0000u32 + x),
                });
            }
        }
    }
    TileSet {
        format: TILESET_FORMAT.to_owned(),
        version: TILESET_VERSION,
        generator: "irv-bake test".to_owned(),
        scene_hash: "0123456789abcdef".to_owned(),
        settings_hash: "fedcba9876543210".to_owned(),
        settings: [("spacing".to_owned(), serde_json::json!(0.5))]
            .into_iter()
            .collect(),
        bounds: TileBounds {
            min: [0.0; 3],
            max: [6.0, 4.0, 1.0],
        },
        tiles_per_axis: [3, 2, 1],
        tiles,
    }
}

fn code_of(set: &TileSet) -> u16 {
    // The reader sees what the writer would have written without its own check; JSON
    // has no infinities, so a non-finite bound is written as a number f32 cannot hold
    // (`serde_json` writes them as `null`).
    let text = serde_json::to_string(set).unwrap().replace("null", "1e39");
    TileSet::from_json(&text)
        .expect_err("invalid set accepted")
        .code()
}

#[test]
fn a_set_reads_back_as_written_and_deterministically() {
    let s = set();
    let text = s.to_json().unwrap();
    assert_eq!(TileSet::from_json(&text).unwrap(), s);
    assert_eq!(text, TileSet::from_json(&text).unwrap().to_json().unwrap());
    assert!(text.ends_with("}\n"));
}

#[test]
fn a_point_finds_the_tile_whose_box_holds_it() {
    let s = set();
    let at = |p: [f32; 3]| s.tile_at(p).map(|t| t.index);
    assert_eq!(at([0.0, 0.0, 0.0]), Some([0, 0, 0]));
    assert_eq!(at([2.0, 0.5, 0.5]), Some([1, 0, 0]));
    assert_eq!(at([1.999, 3.0, 0.5]), Some([0, 1, 0]));
    assert_eq!(at([6.0, 4.0, 1.0]), Some([2, 1, 0]));
    assert_eq!(at([6.01, 1.0, 0.5]), None);
    assert_eq!(at([f32::NAN, 1.0, 0.5]), None);
}

#[test]
fn every_reading_rule_has_its_code() {
    type Break = fn(&mut TileSet);
    let cases: &[(&str, Break, u16)] = &[
        ("format", |s| s.format = "irv".into(), 26),
        ("newer major", |s| s.version = [2, 0], 3),
        ("scene hash", |s| s.scene_hash = "0123".into(), 26),
        (
            "settings hash",
            |s| s.settings_hash = "FEDCBA9876543210".into(),
            26,
        ),
        (
            "set bounds infinite",
            |s| s.bounds.max[1] = f32::INFINITY,
            14,
        ),
        ("set bounds empty", |s| s.bounds.max[2] = 0.0, 26),
        ("count", |s| s.tiles_per_axis = [3, 2, 2], 26),
        ("zero", |s| s.tiles_per_axis = [0, 2, 1], 26),
        (
            "too many",
            |s| s.tiles_per_axis = [MAX_TILES as u32, 2, 1],
            12,
        ),
        ("order", |s| s.tiles.swap(0, 1), 26),
        ("separator", |s| s.tiles[2].file = "../x.irv".into(), 26),
        ("hidden", |s| s.tiles[2].file = ".x.irv".into(), 26),
        ("empty name", |s| s.tiles[2].file = String::new(), 26),
        (
            "duplicate name",
            |s| s.tiles[2].file = s.tiles[1].file.clone(),
            26,
        ),
        ("crc", |s| s.tiles[0].crc32c = "xyz".into(), 26),
        ("tile NaN", |s| s.tiles[4].bounds.min[0] = f32::INFINITY, 14),
        ("tile empty", |s| s.tiles[4].bounds.max[1] = 2.0, 26),
        ("row", |s| s.tiles[4].bounds.max[0] = 3.5, 26),
        (
            "gap",
            |s| {
                for t in s.tiles.iter_mut().filter(|t| t.index[0] == 1) {
                    t.bounds.min[0] = 2.5;
                }
            },
            26,
        ),
        ("short", |s| s.bounds.max[0] = 7.0, 26),
    ];
    for (name, breaks, code) in cases {
        let mut s = set();
        breaks(&mut s);
        assert_eq!(code_of(&s), *code, "{name}");
        assert!(s.to_json().is_err(), "{name}: the writer wrote it");
    }
    let e = TileSet::from_json("{\"format\": 3}").unwrap_err();
    assert!(matches!(e, FormatError::TileSet { .. }), "{e}");
    assert_eq!(TileSet::from_json("not json").unwrap_err().code(), 26);
    // A volume file's bytes are not an index.
    assert_eq!(TileSet::from_json("IRV\0VOL").unwrap_err().code(), 26);
}
