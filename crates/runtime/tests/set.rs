//! Volume sets: tiles load on request within a budget, least recently requested first
//! out; a tile that is not the index's is refused; a query crossing a shared face reads
//! the same light from either side, and a trilinear field is exact across the set.

use irv_format::layout::validity;
use irv_format::{
    Coefficients, Metadata, TileBounds, TileEntry, TileSet, VolumeData, build_octree, to_bytes,
};
use irv_runtime::{Mode, RuntimeError, VolumeSet};
use irv_sh::glam::Vec3;

/// Tiles of 2 × 1 × 1 m along x, grid spacing 0.25 m (8 × 4 × 4 cells).
const TILES: usize = 3;

/// The field the samples hold: linear (so trilinear reproduces it exactly) in `lin`
/// mode, otherwise with a bend.
fn field(p: Vec3, k: usize, lin: bool) -> f32 {
    let base = 1.0 + 0.3 * p.x - 0.2 * p.y + 0.1 * p.z + 0.05 * k as f32;
    if lin {
        base
    } else {
        base + 0.4 * (2.0 * p.x).sin() * (3.0 * p.z).cos()
    }
}

/// Tile `i`'s file: [2i, 2i + 2] × [0, 1] × [0, 1], its samples at `field`.
fn tile(i: usize, lin: bool) -> Vec<u8> {
    let min = Vec3::new(2.0 * i as f32, 0.0, 0.0);
    let max = min + Vec3::new(2.0, 1.0, 1.0);
    let dims = [8, 4, 4];
    let tree = build_octree(min.to_array(), max.to_array(), dims, 0, |_, _, _| false).unwrap();
    let n = tree.positions.len();
    let mut values = Vec::with_capacity(n * 27);
    for p in &tree.positions {
        for k in 0..27 {
            values.push(field(Vec3::from_array(*p), k, lin));
        }
    }
    let (coefficients, _) = Coefficients::encode(&values, 3, irv_format::Encoding::F32);
    let data = VolumeData {
        bounds_min: min.to_array(),
        bounds_max: max.to_array(),
        root_dims: dims,
        min_level: 0,
        max_level: 0,
        bands: 3,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients,
        gradients: None,
        validity: vec![validity::VALID; n],
        metadata: Metadata {
            generator: "set test".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    };
    to_bytes(&data).unwrap()
}

fn index(files: &[Vec<u8>]) -> TileSet {
    TileSet {
        format: "irvset".into(),
        version: [1, 0],
        generator: "set test".into(),
        scene_hash: "0000000000000000".into(),
        settings_hash: "0000000000000000".into(),
        settings: Default::default(),
        bounds: TileBounds {
            min: [0.0; 3],
            max: [2.0 * TILES as f32, 1.0, 1.0],
        },
        tiles_per_axis: [TILES as u32, 1, 1],
        tiles: files
            .iter()
            .enumerate()
            .map(|(i, f)| TileEntry {
                index: [i as u32, 0, 0],
                file: format!("t{i}.irv"),
                bounds: TileBounds {
                    min: [2.0 * i as f32, 0.0, 0.0],
                    max: [2.0 * i as f32 + 2.0, 1.0, 1.0],
                },
                bytes: f.len() as u64,
                crc32c: TileEntry::crc_of(f),
            })
            .collect(),
    }
}

fn loaded_all(lin: bool) -> VolumeSet {
    let files: Vec<Vec<u8>> = (0..TILES).map(|i| tile(i, lin)).collect();
    let mut set = VolumeSet::new(index(&files), usize::MAX).unwrap();
    set.request(Vec3::splat(-1.0), Vec3::splat(10.0));
    while let Some(r) = set.poll() {
        let t = r.tile;
        assert_eq!(r.file, format!("t{t}.irv"));
        assert!(set.load(t, &files[t]).unwrap().is_empty());
    }
    set
}

#[test]
fn tiles_load_on_request_and_the_least_recently_requested_leave_first() {
    let files: Vec<Vec<u8>> = (0..TILES).map(|i| tile(i, true)).collect();
    let one = files[0].len();
    // Room for two tiles.
    let mut set = VolumeSet::new(index(&files), 2 * one + one / 2).unwrap();
    let at = |x: f32| Vec3::new(x, 0.5, 0.5);
    assert!(set.poll().is_none());
    assert!(set.sample::<9>(at(1.0), Mode::Trilinear).is_none());
    // A box over the first two tiles asks for both, in index order.
    set.request(at(1.0), at(2.5));
    let asked: Vec<usize> = std::iter::from_fn(|| set.poll().map(|r| r.tile)).collect();
    assert_eq!(asked, [0, 1]);
    for t in asked {
        assert!(set.load(t, &files[t]).unwrap().is_empty());
    }
    assert_eq!(set.resident_bytes(), files[0].len() + files[1].len());
    assert!(set.sample::<9>(at(1.0), Mode::Trilinear).is_some());
    // A loaded tile is not asked for again.
    set.request(at(0.5), at(0.6));
    assert!(set.poll().is_none());
    // Tile 2 needs room: tile 1 was requested less recently than tile 0.
    set.request(at(5.0), at(5.5));
    let r = set.poll().unwrap();
    assert_eq!(r.tile, 2);
    assert_eq!(set.load(2, &files[2]).unwrap(), [1]);
    assert!(set.is_loaded(0) && !set.is_loaded(1) && set.is_loaded(2));
    assert!(set.sample::<9>(at(3.0), Mode::Trilinear).is_none());
    assert!(set.sample::<9>(at(5.0), Mode::Trilinear).is_some());
    assert!(set.resident_bytes() <= 2 * one + one / 2);
    // Outside the set: nothing to ask for, nothing to read.
    set.request(Vec3::splat(50.0), Vec3::splat(60.0));
    assert!(set.poll().is_none());
    assert!(
        set.sample::<9>(Vec3::splat(50.0), Mode::Trilinear)
            .is_none()
    );
}

#[test]
fn a_tile_that_is_not_the_index_s_is_refused() {
    let files: Vec<Vec<u8>> = (0..TILES).map(|i| tile(i, true)).collect();
    let mut set = VolumeSet::new(index(&files), usize::MAX).unwrap();
    let code = |e: RuntimeError| match e {
        RuntimeError::Tile { what, .. } => what,
        other => panic!("{other}"),
    };
    assert!(code(set.load(0, &files[1]).unwrap_err()).contains("CRC"));
    assert!(code(set.load(0, &files[0][..100]).unwrap_err()).contains("length"));
    assert!(code(set.load(TILES, &files[0]).unwrap_err()).contains("not a tile"));
    // The right bytes, but another tile's bounds.
    let mut wrong = index(&files);
    wrong.tiles[0].bytes = files[1].len() as u64;
    wrong.tiles[0].crc32c = TileEntry::crc_of(&files[1]);
    let mut set = VolumeSet::new(wrong, usize::MAX).unwrap();
    assert!(code(set.load(0, &files[1]).unwrap_err()).contains("bounds"));
    assert!(!set.is_loaded(0));
    assert!(VolumeSet::from_json("{}", 1).is_err());
}

#[test]
fn queries_cross_shared_faces_without_a_seam() {
    // A linear field: trilinear reproduces it everywhere, tile borders included.
    let set = loaded_all(true);
    let mut worst = 0.0f32;
    for k in 0..=600 {
        let p = Vec3::new(k as f32 * 0.01, 0.37, 0.61);
        let sh = set.sample::<9>(p, Mode::Trilinear).unwrap();
        for (c, v) in sh.coeffs.iter().enumerate() {
            worst = worst.max((v.x - field(p, 3 * c, true)).abs());
        }
    }
    assert!(worst < 1e-5, "{worst}");
    // A bent field: on either side of a face, a hair apart, every mode reads nearly the
    // same (no jump beyond what the field itself changes over the step).
    let set = loaded_all(false);
    for mode in Mode::ALL {
        if mode == Mode::Nearest {
            continue;
        }
        for face in [2.0f32, 4.0] {
            for (y, z) in [(0.1, 0.2), (0.5, 0.5), (0.93, 0.7)] {
                let below = Vec3::new(face - 1e-4, y, z);
                let above = Vec3::new(face + 1e-4, y, z);
                let (a, b) = (
                    set.sample::<9>(below, mode).unwrap(),
                    set.sample::<9>(above, mode).unwrap(),
                );
                let on = set.sample::<9>(Vec3::new(face, y, z), mode).unwrap();
                for c in 0..9 {
                    let jump = (a.coeffs[c].x - b.coeffs[c].x).abs();
                    assert!(jump < 2e-3, "{mode} at x = {face}, {y}, {z}: {jump}");
                    assert!((on.coeffs[c].x - b.coeffs[c].x).abs() < 2e-3, "{mode}");
                }
            }
        }
    }
}

#[test]
fn a_point_s_tile_is_the_index_s_on_and_between_the_faces() {
    let set = loaded_all(true);
    let mut xs: Vec<f32> = (0..=1200).map(|k| -0.1 + k as f32 * 0.0051).collect();
    for face in [0.0f32, 2.0, 4.0, 6.0] {
        xs.extend([face, face.next_down(), face.next_up()]);
    }
    for x in xs {
        for (y, z) in [(0.5, 0.5), (0.0, 1.0), (1.0, 0.0), (1.0001, 0.5)] {
            let p = Vec3::new(x, y, z);
            let by_index = set
                .index()
                .tile_at(p.to_array())
                .map(|t| t.index[0] as usize);
            assert_eq!(set.tile_at(p), by_index, "{p}");
        }
    }
}
