//! Criterion benchmarks of tiled volumes (`cargo xtask bench set`): the same field as one
//! volume and as a `VolumeSet` of 4 × 1 × 4 tiles, queried on the runtime bench's walk
//! and random points (trilinear and Taylor, L2), and loading a tile of about 10 MB
//! (CRC, copy into aligned memory, validation and the direct-leaf walk).
//!
//! Issue 30's goals: a set's query at most 1.2x a single volume's; a 10 MB tile loaded
//! in at most 10 ms.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_format::layout::validity;
use irv_format::{
    AlignedBytes, Coefficients, Encoding, Gradients, Metadata, TileBounds, TileEntry, TileSet,
    VolumeData, to_bytes,
};
use irv_runtime::{Mode, Volume, VolumeSet};
use irv_sh::ShRgbL2;
use irv_sh::glam::Vec3;

const SIDE: f32 = 64.0;
const QUERIES: usize = 4096;
/// Root cells of 1 m refined twice: 0.25 m leaves.
const DEPTH: u8 = 2;

/// A volume over `[min, max]` of 1 m root cells refined everywhere to `DEPTH`, its
/// samples a smooth field of their position (so that tiles agree where they meet).
fn volume(min: Vec3, max: Vec3) -> Vec<u8> {
    let dims = (max - min).round().to_array().map(|c| c as u32);
    let tree = irv_format::build_octree(min.to_array(), max.to_array(), dims, DEPTH, |l, _, _| {
        l < DEPTH
    })
    .unwrap();
    let n = tree.positions.len();
    let mut values = Vec::with_capacity(n * 27);
    for p in &tree.positions {
        let p = Vec3::from_array(*p);
        for k in 0..27 {
            values.push(
                0.5 + 0.01 * k as f32 + 0.1 * (0.3 * p.x).sin() * (0.2 * p.z).cos() + 0.01 * p.y,
            );
        }
    }
    let (coefficients, _) = Coefficients::encode(&values, 3, Encoding::F32);
    to_bytes(&VolumeData {
        bounds_min: min.to_array(),
        bounds_max: max.to_array(),
        root_dims: dims,
        min_level: 0,
        max_level: DEPTH,
        bands: 3,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients,
        gradients: Some(Gradients {
            samples: (0..n as u32).collect(),
            values: (0..n * 81)
                .map(|k| 0.001 * (k % 7) as f32 - 0.003)
                .collect(),
        }),
        validity: vec![validity::VALID; n],
        metadata: Metadata {
            generator: "bench".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    })
    .unwrap()
}

/// The 64 × 8 × 64 m box as one volume, and as tiles of 16 × 8 × 16 m.
const HEIGHT: f32 = 8.0;
const TILES: u32 = 4;

/// The index of `tiles` over `[0, max]`.
fn index(max: [f32; 3], tiles_per_axis: [u32; 3], tiles: Vec<TileEntry>) -> TileSet {
    TileSet {
        format: "irvset".into(),
        version: [1, 0],
        generator: "bench".into(),
        scene_hash: "0000000000000000".into(),
        settings_hash: "0000000000000000".into(),
        settings: Default::default(),
        bounds: TileBounds { min: [0.0; 3], max },
        tiles_per_axis,
        tiles,
    }
}

fn set() -> VolumeSet {
    let size = SIDE / TILES as f32;
    let mut files = Vec::new();
    let mut entries = Vec::new();
    for z in 0..TILES {
        for x in 0..TILES {
            let min = Vec3::new(x as f32 * size, 0.0, z as f32 * size);
            let max = min + Vec3::new(size, HEIGHT, size);
            let bytes = volume(min, max);
            entries.push(TileEntry {
                index: [x, 0, z],
                file: format!("t{x}_{z}.irv"),
                bounds: TileBounds {
                    min: min.to_array(),
                    max: max.to_array(),
                },
                bytes: bytes.len() as u64,
                crc32c: TileEntry::crc_of(&bytes),
            });
            files.push(bytes);
        }
    }
    let index = index([SIDE, HEIGHT, SIDE], [TILES, 1, TILES], entries);
    let mut set = VolumeSet::new(index, usize::MAX).unwrap();
    set.request(Vec3::ZERO, Vec3::new(SIDE, HEIGHT, SIDE));
    while let Some(r) = set.poll() {
        let t = r.tile;
        set.load(t, &files[t]).unwrap();
    }
    set
}

/// A walk along a line across the box (crossing tiles), and random points in it.
fn points() -> [(&'static str, Vec<Vec3>); 2] {
    let extent = Vec3::new(SIDE, HEIGHT, SIDE) * 0.999;
    let start = Vec3::new(1.0, 1.0, 1.0);
    let end = Vec3::new(SIDE - 1.0, HEIGHT - 1.0, SIDE * 0.7);
    let walk = (0..QUERIES)
        .map(|i| start + (end - start) * (i as f32 / QUERIES as f32))
        .collect();
    let mut s = 7u64;
    let mut r = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    let random = (0..QUERIES)
        .map(|_| Vec3::new(r(), r(), r()) * extent)
        .collect();
    [("walk", walk), ("random", random)]
}

fn queries(c: &mut Criterion) {
    let whole = AlignedBytes::copy_from(&volume(Vec3::ZERO, Vec3::new(SIDE, HEIGHT, SIDE)));
    let single = Volume::from_bytes(whole.as_bytes()).unwrap();
    let set = set();
    let mut g = c.benchmark_group("set");
    g.throughput(Throughput::Elements(QUERIES as u64));
    for (name, pts) in points() {
        for (mname, mode) in [("trilinear", Mode::Trilinear), ("taylor", Mode::Taylor)] {
            g.bench_function(format!("single {mname} {name}"), |b| {
                b.iter(|| {
                    let mut acc = 0.0;
                    for p in &pts {
                        let sh: ShRgbL2 = single.sample(*p, mode);
                        acc += sh.coeffs[0].x;
                    }
                    black_box(acc)
                })
            });
            g.bench_function(format!("set {mname} {name}"), |b| {
                b.iter(|| {
                    let mut acc = 0.0;
                    for p in &pts {
                        let sh: ShRgbL2 = set.sample(*p, mode).unwrap_or_default();
                        acc += sh.coeffs[0].x;
                    }
                    black_box(acc)
                })
            });
        }
    }
    g.finish();
}

fn load(c: &mut Criterion) {
    // 10 × 3 × 10 m of 0.25 m leaves with gradients: about 10 MB.
    let bytes = volume(Vec3::ZERO, Vec3::new(10.0, 3.0, 10.0));
    let index = index(
        [10.0, 3.0, 10.0],
        [1, 1, 1],
        vec![TileEntry {
            index: [0, 0, 0],
            file: "t.irv".into(),
            bounds: TileBounds {
                min: [0.0; 3],
                max: [10.0, 3.0, 10.0],
            },
            bytes: bytes.len() as u64,
            crc32c: TileEntry::crc_of(&bytes),
        }],
    );
    let mut g = c.benchmark_group("set load");
    g.sample_size(20);
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function(format!("tile of {:.1} MB", bytes.len() as f64 / 1e6), |b| {
        b.iter(|| {
            let mut set = VolumeSet::new(index.clone(), usize::MAX).unwrap();
            set.load(0, &bytes).unwrap();
            black_box(set.resident_bytes())
        })
    });
    g.finish();
}

criterion_group!(benches, queries, load);
criterion_main!(benches);
