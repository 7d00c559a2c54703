//! Criterion benchmarks of the reader (`cargo xtask bench format`).
//!
//! Goals from issue 3: validation ≥ 1 GB/s on one core; open + validate a 100 MB file
//! ≤ 100 ms.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_format::layout::{NO_CHILD, Node, validity};
use irv_format::{
    AlignedBytes, Coefficients, Encoding, Gradients, Metadata, Volume, VolumeData, to_bytes,
};

/// A ~100 MB volume: a 40³ root grid, 160 000 L4 samples in f32, a third with gradients.
fn big_volume() -> VolumeData {
    let dims = [40u32, 40, 40];
    let samples = 160_000usize;
    let bands = 5u8;
    let nb = 25;
    let nodes: Vec<Node> = (0..64_000)
        .map(|i| Node {
            first_child: NO_CHILD,
            corners: std::array::from_fn(|k| ((i * 8 + k) % samples) as u32),
            first_link: 0,
            link_count: 0,
            level: 0,
            flags: 0,
            junctions: 0,
            visibility: [0; 3],
        })
        .collect();
    let values: Vec<f32> = (0..samples * nb * 3)
        .map(|k| (k % 97) as f32 * 0.01 + 0.1)
        .collect();
    let (coefficients, _) = Coefficients::encode(&values, bands as u32, Encoding::F32);
    let with: Vec<u32> = (0..samples as u32).filter(|s| s % 3 == 0).collect();
    VolumeData {
        bounds_min: [0.0; 3],
        bounds_max: [40.0; 3],
        root_dims: dims,
        min_level: 0,
        max_level: 0,
        bands,
        nodes,
        links: Vec::new(),
        positions: (0..samples).map(|s| [s as f32 * 1e-3, 1.0, 2.0]).collect(),
        coefficients,
        gradients: Some(Gradients {
            values: vec![0.01; with.len() * nb * 9],
            samples: with,
        }),
        validity: vec![validity::VALID; samples],
        metadata: Metadata {
            generator: "bench".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    }
}

fn reader(c: &mut Criterion) {
    let bytes = AlignedBytes::copy_from(&to_bytes(&big_volume()).unwrap());
    let len = bytes.as_bytes().len();
    println!("volume file: {:.1} MB", len as f64 / 1e6);
    let mut g = c.benchmark_group("reader");
    g.sample_size(20);
    g.throughput(Throughput::Bytes(len as u64));
    g.bench_function("validate in memory", |b| {
        b.iter(|| {
            black_box(
                Volume::from_bytes(black_box(bytes.as_bytes()))
                    .unwrap()
                    .sample_count(),
            )
        })
    });
    let path = std::env::temp_dir().join(format!("irv-bench-{}.irv", std::process::id()));
    std::fs::write(&path, bytes.as_bytes()).unwrap();
    g.bench_function("open + validate from the page cache", |b| {
        b.iter(|| {
            let file = AlignedBytes::read_file(&path).unwrap();
            black_box(Volume::from_bytes(file.as_bytes()).unwrap().sample_count())
        })
    });
    g.finish();
    std::fs::remove_file(&path).ok();
}

criterion_group!(benches, reader);
criterion_main!(benches);
