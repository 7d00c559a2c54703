//! PRT shading and path-sample lookups (`cargo xtask bench prt`): per-vertex shading
//! cost at L2 / L3 / L4 with and without the gradient, the per-object lighting setup
//! (rotation into object space), and `PathLighting` lookups by time.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_format::transfer::TransferVertex;
use irv_format::{
    AlignedBytes, PathSamples, TransferData, TransferKind, TransferMesh, VolumeData,
    transfer_to_bytes,
};
use irv_runtime::{ObjectLighting, PathLighting, PrtLighting, PrtObject};
use irv_sh::glam::{Quat, Vec3};
use irv_sh::{ShRgb, ShRotator};

const VERTICES: usize = 10_000;

struct Rng(u64);

impl Rng {
    fn f32(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

fn transfer_file(bands: u8) -> AlignedBytes {
    let mut rng = Rng(1);
    let per = (bands as usize).pow(2) * 3;
    let data = TransferData {
        bands,
        kind: TransferKind::Shadowed,
        bounces: 0,
        rays: 256,
        meshes: vec![TransferMesh {
            name: "bench".into(),
            vertices: (0..VERTICES)
                .map(|_| TransferVertex {
                    position: [rng.f32(), rng.f32(), rng.f32()],
                    normal: [0.0, 1.0, 0.0],
                })
                .collect(),
            indices: (0..VERTICES as u32 / 3 * 3).collect(),
            vectors: (0..VERTICES * per).map(|_| rng.f32()).collect(),
        }],
        metadata: Default::default(),
    };
    AlignedBytes::copy_from(&transfer_to_bytes(&data).expect("valid"))
}

fn lighting<const N: usize>(rng: &mut Rng) -> ObjectLighting<N> {
    let mut sh = || {
        let mut s = ShRgb::<N>::ZERO;
        for c in &mut s.coeffs {
            *c = Vec3::new(rng.f32(), rng.f32(), rng.f32());
        }
        s
    };
    ObjectLighting {
        centroid: Vec3::ZERO,
        sh: sh(),
        gradient: [sh(), sh(), sh()],
    }
}

fn shade_at<const N: usize>(c: &mut Criterion, bands: u8) {
    let bytes = transfer_file(bands);
    let object = PrtObject::from_bytes(bytes.as_bytes()).expect("valid");
    let rotator = ShRotator::new(bands as usize).expect("bands");
    let world = lighting::<N>(&mut Rng(2));
    let q = Quat::from_axis_angle(Vec3::new(0.3, 0.8, 0.1).normalize(), 0.7);
    let mut out = vec![Vec3::ZERO; VERTICES];
    let mut g = c.benchmark_group(format!("prt shade L{}", bands - 1));
    g.throughput(Throughput::Elements(VERTICES as u64));
    for gradient in [false, true] {
        let l = PrtLighting::new(&world, q, Vec3::ONE, gradient, &rotator).expect("lighting");
        let name = if gradient { "with gradient" } else { "plain" };
        g.bench_function(name, |b| {
            b.iter(|| {
                object.shade(0, black_box(&l), &mut out).expect("shades");
                black_box(out[VERTICES / 2])
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("prt lighting setup");
    g.bench_function(format!("L{} with gradient", bands - 1), |b| {
        b.iter(|| {
            black_box(
                PrtLighting::new(black_box(&world), q, Vec3::ONE, true, &rotator).expect("ok"),
            )
        })
    });
    g.finish();
}

fn shading(c: &mut Criterion) {
    shade_at::<9>(c, 3);
    shade_at::<16>(c, 4);
    shade_at::<25>(c, 5);
}

fn path(c: &mut Criterion) {
    let mut rng = Rng(3);
    let n = 256;
    let volume = VolumeData {
        bounds_min: [0.0; 3],
        bounds_max: [1.0; 3],
        root_dims: [1, 1, 1],
        min_level: 0,
        max_level: 0,
        bands: 3,
        nodes: vec![irv_format::layout::Node {
            first_child: irv_format::layout::NO_CHILD,
            corners: [0, 1, 2, 3, 4, 5, 6, 7],
            first_link: 0,
            link_count: 0,
            level: 0,
            flags: 0,
            junctions: 0,
            visibility: [0; 3],
        }],
        links: Vec::new(),
        positions: (0..8)
            .map(|k| [(k & 1) as f32, (k >> 1 & 1) as f32, (k >> 2 & 1) as f32])
            .collect(),
        coefficients: irv_format::Coefficients::F32(vec![0.5; 8 * 27]),
        gradients: None,
        validity: vec![irv_format::layout::validity::VALID; 8],
        metadata: Default::default(),
        path: Some(PathSamples {
            bands: 3,
            times: (0..n).map(|k| k as f32 * 0.1).collect(),
            positions: (0..n).map(|k| [k as f32 * 0.01, 0.5, 0.5]).collect(),
            coefficients: (0..n * 27).map(|_| rng.f32()).collect(),
            gradients: Some((0..n * 81).map(|_| rng.f32()).collect()),
        }),
        visibility: None,
    };
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(&volume).expect("valid"));
    let file = irv_format::Volume::from_bytes(bytes.as_bytes()).expect("valid");
    let path = PathLighting::new(&file).expect("a path");
    let times: Vec<f32> = (0..1024).map(|k| k as f32 * 0.0249).collect();
    let mut g = c.benchmark_group("path lighting, 256 samples");
    g.throughput(Throughput::Elements(times.len() as u64));
    g.bench_function("sample L2", |b| {
        b.iter(|| {
            times
                .iter()
                .map(|&t| path.sample::<9>(t).coeffs[0].x)
                .sum::<f32>()
        })
    });
    g.bench_function("object lighting L2 with offset", |b| {
        b.iter(|| {
            times
                .iter()
                .map(|&t| {
                    path.object_lighting::<9>(t, Vec3::new(0.1, 0.0, -0.1))
                        .sh
                        .coeffs[0]
                        .x
                })
                .sum::<f32>()
        })
    });
    g.finish();
}

criterion_group!(benches, shading, path);
criterion_main!(benches);
