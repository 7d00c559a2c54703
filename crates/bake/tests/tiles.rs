//! Tiled bakes: plans tile the bake box, shards split the tiles, and neighbouring tiles
//! hold the samples of their shared face at the same positions with the same values, on
//! grids and octrees.

use std::collections::HashMap;
use std::path::Path;

use irv_bake::control::BakeControl;
use irv_bake::tiles::TilePlan;
use irv_bake::{BakeConfig, Bvh, Scene, bake_tile};
use irv_format::Coefficients;
use irv_format::layout::validity;

fn doorway(extra: &str) -> (Scene, Bvh, BakeConfig) {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&assets.join("doorway-room.gltf")).unwrap();
    let bvh = Bvh::build(&scene.triangles);
    let text = format!(
        "[probes]\nrays = 64\nbounces = 1\n\n[sky]\ncolor = [3000.0, 4500.0, 7000.0]\n\n{extra}"
    );
    let config = BakeConfig::parse(&text, assets).unwrap();
    (scene, bvh, config)
}

/// Every sample of every tile: position bits to (tile, validity flags, coefficients).
type Samples = HashMap<[u32; 3], Vec<(usize, u8, Vec<f32>)>>;

fn bake_all(scene: &Scene, bvh: &Bvh, config: &BakeConfig, plan: &TilePlan) -> Samples {
    let mut samples: Samples = HashMap::new();
    for t in 0..plan.tiles.len() {
        let bake = bake_tile(config, scene, bvh, plan, t, BakeControl::default()).unwrap();
        let v = bake.volume();
        assert_eq!(
            v.bounds_min,
            plan.tiles[t].bounds.min.to_array(),
            "tile {t}"
        );
        assert_eq!(
            v.bounds_max,
            plan.tiles[t].bounds.max.to_array(),
            "tile {t}"
        );
        assert!(plan.is_current(t, &v.metadata, plan.tiles[t].bounds));
        let Coefficients::F32(c) = &v.coefficients else {
            panic!("f32 expected")
        };
        let w = (v.bands as usize).pow(2) * 3;
        for (s, p) in v.positions.iter().enumerate() {
            samples.entry(p.map(f32::to_bits)).or_default().push((
                t,
                v.validity[s],
                c[s * w..(s + 1) * w].to_vec(),
            ));
        }
    }
    samples
}

/// Samples two tiles hold, and how many of them both hold with the same values (those
/// traced where they stand; a dilated one is filled from its own tile's neighbours).
fn shared(samples: &Samples) -> (usize, usize) {
    let (mut both, mut equal) = (0, 0);
    for copies in samples.values().filter(|c| c.len() > 1) {
        both += 1;
        let traced = |f: u8| f & validity::VALID != 0 && f & validity::DILATED == 0;
        if copies.iter().all(|c| traced(c.1)) {
            assert!(
                copies
                    .windows(2)
                    .all(|w| w[0].1 == w[1].1 && w[0].2 == w[1].2),
                "a shared sample differs between tiles {:?}",
                copies.iter().map(|c| c.0).collect::<Vec<_>>()
            );
            equal += 1;
        }
    }
    (both, equal)
}

#[test]
fn grid_tiles_share_their_faces_bit_for_bit() {
    let (scene, bvh, config) =
        doorway("[grid]\nspacing = 0.5\n\n[octree]\nmax_level = 0\n\n[tiles]\nsize = 2.0\n");
    let plan = TilePlan::new(&config, &scene, &bvh).unwrap();
    assert!(plan.tiles.len() >= 8, "{:?}", plan.tiles_per_axis);
    // The tiles tile the box: along each axis, each tile starts where the one before it
    // ends, the first at the box's min and the last at its max.
    let [nx, ny, _] = plan.tiles_per_axis.map(|n| n as usize);
    for (t, tile) in plan.tiles.iter().enumerate() {
        for a in 0..3 {
            let stride = [1, nx, nx * ny][a];
            if tile.index[a] == 0 {
                assert_eq!(tile.bounds.min[a], plan.bounds.min[a]);
            } else {
                assert_eq!(tile.bounds.min[a], plan.tiles[t - stride].bounds.max[a]);
            }
            if tile.index[a] + 1 == plan.tiles_per_axis[a] {
                assert_eq!(tile.bounds.max[a], plan.bounds.max[a]);
            }
        }
    }
    let samples = bake_all(&scene, &bvh, &config, &plan);
    let (both, equal) = shared(&samples);
    assert!(both > 100, "{both} shared samples");
    assert!(
        equal * 10 >= both * 9,
        "{equal} of {both} shared samples traced"
    );
    // The whole lattice's points, each in at least one tile.
    let cells = ((plan.bounds.max - plan.bounds.min) / 0.5).round();
    let points = (cells + 1.0).to_array().iter().product::<f32>() as usize;
    assert_eq!(samples.len(), points);
}

/// Per neighbouring pair along x, trilinear queries on their shared face from either
/// tile: how many agree to 1e-4 of the larger, of how many.
fn faces_agree(config: &BakeConfig, scene: &Scene, bvh: &Bvh, plan: &TilePlan) -> (usize, usize) {
    let files: Vec<irv_format::AlignedBytes> = (0..plan.tiles.len())
        .map(|t| {
            let bake = bake_tile(config, scene, bvh, plan, t, BakeControl::default()).unwrap();
            irv_format::AlignedBytes::copy_from(&irv_format::to_bytes(bake.volume()).unwrap())
        })
        .collect();
    let volumes: Vec<irv_runtime::Volume> = files
        .iter()
        .map(|f| irv_runtime::Volume::from_bytes(f.as_bytes()).unwrap())
        .collect();
    let (mut agree, mut all) = (0, 0);
    for (t, tile) in plan.tiles.iter().enumerate() {
        if tile.index[0] + 1 == plan.tiles_per_axis[0] {
            continue;
        }
        let (a, b) = (&volumes[t], &volumes[t + 1]);
        let (lo, hi) = (tile.bounds.min, tile.bounds.max);
        for i in 1..12 {
            for j in 1..12 {
                let p = irv_sh::glam::Vec3::new(
                    hi.x,
                    lo.y + (hi.y - lo.y) * i as f32 / 12.0,
                    lo.z + (hi.z - lo.z) * j as f32 / 12.0,
                );
                let (x, y) = (
                    a.sample::<9>(p, irv_runtime::Mode::Trilinear),
                    b.sample::<9>(p, irv_runtime::Mode::Trilinear),
                );
                let scale = x.coeffs[0]
                    .abs()
                    .max(y.coeffs[0].abs())
                    .max_element()
                    .max(1e-6);
                let worst = (0..9)
                    .map(|c| (x.coeffs[c] - y.coeffs[c]).abs().max_element())
                    .fold(0.0f32, f32::max);
                all += 1;
                agree += (worst <= 1e-4 * scale) as usize;
            }
        }
    }
    (agree, all)
}

#[test]
fn octree_tiles_read_the_same_light_on_their_shared_faces() {
    // Cells on a face two tiles share are refined to the finest level on both sides, so
    // the face holds the same samples in both and queries on it agree.
    let (scene, bvh, config) = doorway(
        "[grid]\nspacing = 0.5\n\n[octree]\nmax_level = 2\ntolerance = 0.3\n\n[tiles]\nsize = 4.0\n",
    );
    let plan = TilePlan::new(&config, &scene, &bvh).unwrap();
    let (agree, all) = faces_agree(&config, &scene, &bvh, &plan);
    assert!(
        all >= 100 && agree * 100 >= all * 95,
        "{agree} of {all} face points agree"
    );
}

#[test]
fn octree_tiles_trace_their_shared_faces_alike() {
    let (scene, bvh, config) = doorway(
        "[grid]\nspacing = 0.5\n\n[octree]\nmax_level = 2\ntolerance = 0.3\n\n[tiles]\nsize = 4.0\n",
    );
    let plan = TilePlan::new(&config, &scene, &bvh).unwrap();
    assert!(plan.tiles.len() >= 4, "{:?}", plan.tiles_per_axis);
    let samples = bake_all(&scene, &bvh, &config, &plan);
    let (both, equal) = shared(&samples);
    assert!(both > 20, "{both} shared samples");
    assert!(
        equal * 10 >= both * 9,
        "{equal} of {both} shared samples traced"
    );
}

#[test]
fn shards_split_the_tiles_once_each_and_evenly() {
    let (scene, bvh, config) =
        doorway("[grid]\nspacing = 0.0625\n\n[octree]\nmax_level = 4\n\n[tiles]\nsize = 1.0\n");
    let plan = TilePlan::new(&config, &scene, &bvh).unwrap();
    let total: u64 = plan.tiles.iter().map(|t| t.cost).sum();
    let largest = plan.tiles.iter().map(|t| t.cost).max().unwrap();
    // Root cells that hold geometry cost more than empty ones (in an octree four
    // levels deep).
    let least = plan.tiles.iter().map(|t| t.cost).min().unwrap();
    assert!(largest > 3 * least, "{largest} against {least}");
    for count in 1..=5u32 {
        let mut seen = vec![0u32; plan.tiles.len()];
        for shard in 0..count {
            let mine = plan.shard(shard, count).unwrap();
            assert!(mine.windows(2).all(|w| w[0] < w[1]));
            let load: u64 = mine.iter().map(|&t| plan.tiles[t].cost).sum();
            assert!(
                load <= total / count as u64 + largest,
                "shard {shard}/{count}: {load} of {total}"
            );
            mine.iter().for_each(|&t| seen[t] += 1);
        }
        assert!(seen.iter().all(|&n| n == 1), "{count} shards");
    }
    assert!(plan.shard(2, 2).is_err() && plan.shard(0, 0).is_err());
}

#[test]
fn settings_that_change_a_tile_change_its_hash_and_threads_do_not() {
    let (scene, bvh, config) = doorway("[tiles]\nsize = 2.0\n");
    let plan = TilePlan::new(&config, &scene, &bvh).unwrap();
    let mut more_rays = config.clone();
    more_rays.probes.rays += 1;
    let mut threads = config.clone();
    threads.run.threads = 7;
    let hash = |c: &BakeConfig| TilePlan::new(c, &scene, &bvh).unwrap().settings_hash;
    assert_ne!(hash(&more_rays), plan.settings_hash);
    assert_eq!(hash(&threads), plan.settings_hash);
    // The radiance cache is the whole scene's: another tiling reads the same one.
    let mut retiled = config.clone();
    retiled.tiles = Some(irv_bake::config::TilesConfig { size: 4.0 });
    let other = TilePlan::new(&retiled, &scene, &bvh).unwrap();
    assert_ne!(other.settings_hash, plan.settings_hash);
    assert_eq!(other.cache_key(), plan.cache_key());
    let more = TilePlan::new(&more_rays, &scene, &bvh).unwrap();
    assert_ne!(more.cache_key(), plan.cache_key());
    let mut no_tiles = config.clone();
    no_tiles.tiles = None;
    assert!(TilePlan::new(&no_tiles, &scene, &bvh).is_err());
    assert!(BakeConfig::parse("[tiles]\nsize = -1.0\n", ".".into()).is_err());
}

#[test]
fn the_town_is_town_sized_and_plans_into_tiles() {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&assets.join("town.gltf")).unwrap();
    let config = BakeConfig::load(&assets.join("town.toml")).unwrap();
    let n = scene.triangles.len();
    assert!((80_000..=120_000).contains(&n), "{n} triangles");
    let extent = scene.bounds.max - scene.bounds.min;
    assert!(extent.x >= 200.0 && extent.z >= 200.0, "{extent}");
    let bvh = Bvh::build(&scene.triangles);
    let plan = TilePlan::new(&config, &scene, &bvh).unwrap();
    assert!(plan.tiles.len() >= 16, "{:?}", plan.tiles_per_axis);
    // Four shards within a tile's cost of an even split.
    let total: u64 = plan.tiles.iter().map(|t| t.cost).sum();
    let largest = plan.tiles.iter().map(|t| t.cost).max().unwrap();
    for s in 0..4 {
        let load: u64 = plan
            .shard(s, 4)
            .unwrap()
            .iter()
            .map(|&t| plan.tiles[t].cost)
            .sum();
        assert!(load <= total / 4 + largest, "shard {s}: {load} of {total}");
    }
}
