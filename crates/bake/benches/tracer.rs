//! Criterion benchmarks of the tracer (`cargo xtask bench tracer`): BVH build time and
//! incoherent closest-hit rays on the bundled scenes, the real Cornell box (from
//! `../shared`, when present) and a 1M-triangle soup; probes per second on the bundled
//! scenes at 256 / 1024 / 4096 rays per probe (one thread, their bake settings' bounces
//! and sky).

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_bake::{BakeConfig, Bvh, Scene};
use irv_sh::glam::Vec3;

mod common;

use common::{Rng, rays};

fn tracer(c: &mut Criterion) {
    let scenes = common::scenes();
    let mut g = c.benchmark_group("bvh build");
    g.sample_size(10);
    for (name, tris) in &scenes {
        g.throughput(Throughput::Elements(tris.len() as u64));
        g.bench_function(name.as_str(), |b| b.iter(|| black_box(Bvh::build(tris))));
    }
    g.finish();
    let mut g = c.benchmark_group("closest hit, incoherent");
    g.sample_size(10);
    const RAYS: usize = 10_000;
    g.throughput(Throughput::Elements(RAYS as u64));
    for (name, tris) in &scenes {
        let bvh = Bvh::build(tris);
        let (lo, hi) = common::bounds(tris);
        let rays = rays(lo, hi, RAYS);
        g.bench_function(name.as_str(), |b| {
            b.iter(|| {
                let mut hits = 0u32;
                for &(o, d) in &rays {
                    hits += bvh.closest_hit(o, d, f32::INFINITY).is_some() as u32;
                }
                black_box(hits)
            })
        });
    }
    g.finish();
}

/// Whole probes: the integrator with its bounces, NEE and MIS, at the bake box's centre
/// region (probe positions spread over the box).
fn probes(c: &mut Criterion) {
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let mut g = c.benchmark_group("probes");
    g.sample_size(10);
    const PROBES: usize = 16;
    g.throughput(Throughput::Elements(PROBES as u64));
    for name in common::BUNDLED {
        let scene = Scene::load(&assets.join(format!("{name}.gltf"))).expect("bundled scene");
        let config = BakeConfig::load(&assets.join(format!("{name}.toml"))).expect("config");
        let settings = config.grid_settings(config.sky().expect("sky"));
        let bvh = Bvh::build(&scene.triangles);
        let tracer = settings.probe.tracer(&scene, &bvh);
        let (bounds, _) = config.bake_box(&scene);
        let mut rng = Rng(3);
        let points: Vec<Vec3> = (0..PROBES)
            .map(|_| bounds.min + (bounds.max - bounds.min) * rng.vec())
            .collect();
        for rays in [256u32, 1024, 4096] {
            g.bench_function(format!("{name} {rays} rays"), |b| {
                b.iter(|| {
                    let mut acc = 0.0;
                    for (i, p) in points.iter().enumerate() {
                        acc += tracer.trace_probe::<9>(*p, i as u64, rays).sh[0].x;
                    }
                    black_box(acc)
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, tracer, probes);
criterion_main!(benches);
