//! Criterion benchmarks of the tracer (`cargo xtask bench tracer`): BVH build time and
//! incoherent closest-hit rays on the bundled scenes, the real Cornell box (from
//! `../shared`, when present) and a 1M-triangle soup; probes per second on the bundled
//! scenes at 256 / 1024 / 4096 rays per probe (one thread, their bake settings' bounces
//! and sky).

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_bake::{BakeConfig, Bvh, Scene, Triangle};
use irv_sh::glam::{Vec2, Vec3};

struct Rng(u64);

impl Rng {
    fn f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(1);
        (irv_bake::probe::hash64(self.0) >> 40) as f32 / (1u64 << 24) as f32
    }
    fn vec(&mut self) -> Vec3 {
        Vec3::new(self.f32(), self.f32(), self.f32())
    }
}

/// A million small triangles scattered through a 100 m cube (a dense, incoherent case).
fn soup(n: usize) -> Vec<Triangle> {
    let mut rng = Rng(7);
    (0..n)
        .map(|_| {
            let c = rng.vec() * 100.0;
            Triangle {
                p: [c, c + rng.vec() - 0.5, c + rng.vec() - 0.5],
                uv: [Vec2::ZERO; 3],
                material: 0,
            }
        })
        .collect()
}

fn rays(bounds_min: Vec3, bounds_max: Vec3, n: usize) -> Vec<(Vec3, Vec3)> {
    let mut rng = Rng(11);
    (0..n)
        .map(|_| {
            let o = bounds_min + (bounds_max - bounds_min) * rng.vec();
            let d = (rng.vec() * 2.0 - 1.0).normalize_or(Vec3::X);
            (o, d)
        })
        .collect()
}

fn tracer(c: &mut Criterion) {
    let mut scenes: Vec<(String, Vec<Triangle>)> = Vec::new();
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    for name in BUNDLED {
        let s = Scene::load(&assets.join(format!("{name}.gltf"))).expect("bundled scene");
        scenes.push((
            format!("{name} ({} triangles)", s.triangles.len()),
            s.triangles,
        ));
    }
    let cornell = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/scenes/cornell-vinc3r/cornellBox-2.80-Eevee-gltf.gltf");
    if let Ok(s) = Scene::load(&cornell) {
        scenes.push((
            format!("cornell box ({} triangles)", s.triangles.len()),
            s.triangles,
        ));
    }
    scenes.push(("soup (1M triangles)".into(), soup(1_000_000)));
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
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for t in tris {
            for p in t.p {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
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

const BUNDLED: [&str; 3] = ["cornell-box", "doorway-room", "open-yard"];

/// Whole probes: the integrator with its bounces, NEE and MIS, at the bake box's centre
/// region (probe positions spread over the box).
fn probes(c: &mut Criterion) {
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let mut g = c.benchmark_group("probes");
    g.sample_size(10);
    const PROBES: usize = 16;
    g.throughput(Throughput::Elements(PROBES as u64));
    for name in BUNDLED {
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
