//! Criterion benchmarks of point queries (`cargo xtask bench runtime`).
//!
//! Goals from issue 4 (one core): trilinear L2 <= 25 ns, Taylor <= 60 ns per query.
//! The volume is a 64³ grid (274 625 L2 samples with gradients, ~120 MB), larger than the
//! CPU caches; queries are random points (cache-hostile) and a walk along a line
//! (coherent, like a moving object).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_format::layout::{NO_CHILD, Node, validity};
use irv_format::{AlignedBytes, Coefficients, Encoding, Gradients, Metadata, VolumeData, to_bytes};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

const N: u32 = 64;

fn grid() -> VolumeData {
    let s = N + 1;
    let idx = |x: u32, y: u32, z: u32| x + s * (y + s * z);
    let mut nodes = Vec::with_capacity((N * N * N) as usize);
    for z in 0..N {
        for y in 0..N {
            for x in 0..N {
                nodes.push(Node {
                    first_child: NO_CHILD,
                    corners: std::array::from_fn(|k| {
                        let k = k as u32;
                        idx(x + (k & 1), y + ((k >> 1) & 1), z + ((k >> 2) & 1))
                    }),
                    first_link: 0,
                    link_count: 0,
                    level: 0,
                    flags: 0,
                    junctions: 0,
                    reserved: [0; 3],
                });
            }
        }
    }
    let samples = (s * s * s) as usize;
    let positions: Vec<[f32; 3]> = (0..samples as u32)
        .map(|i| [(i % s) as f32, ((i / s) % s) as f32, (i / (s * s)) as f32])
        .collect();
    let values: Vec<f32> = (0..samples * 27)
        .map(|k| 0.2 + (k % 17) as f32 * 0.01)
        .collect();
    let (coefficients, _) = Coefficients::encode(&values, 3, Encoding::F32);
    VolumeData {
        bounds_min: [0.0; 3],
        bounds_max: [N as f32; 3],
        root_dims: [N; 3],
        min_level: 0,
        max_level: 0,
        bands: 3,
        nodes,
        links: Vec::new(),
        positions,
        coefficients,
        gradients: Some(Gradients {
            samples: (0..samples as u32).collect(),
            values: vec![0.001; samples * 81],
        }),
        validity: vec![validity::VALID; samples],
        metadata: Metadata {
            generator: "bench".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
    }
}

fn queries(c: &mut Criterion) {
    let bytes = AlignedBytes::copy_from(&to_bytes(&grid()).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let mut seed = 1u64;
    let mut r = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let random: Vec<Vec3> = (0..4096)
        .map(|_| Vec3::new(r(), r(), r()) * N as f32)
        .collect();
    let walk: Vec<Vec3> = (0..4096)
        .map(|i| Vec3::new(3.0, 5.0, 7.0) + Vec3::new(1.0, 0.4, 0.2) * (i as f32 * 0.01))
        .collect();
    let mut g = c.benchmark_group("query L2");
    g.throughput(Throughput::Elements(4096));
    for (name, pts) in [("random", &random), ("walk", &walk)] {
        for (mname, mode) in [
            ("trilinear", Mode::Trilinear),
            ("taylor", Mode::Taylor),
            ("nearest", Mode::Nearest),
        ] {
            g.bench_function(format!("{mname} {name}"), |b| {
                b.iter(|| {
                    let mut acc = Vec3::ZERO;
                    for p in pts.iter() {
                        acc += vol.sample::<9>(black_box(*p), mode).coeffs[4];
                    }
                    black_box(acc)
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, queries);
criterion_main!(benches);
