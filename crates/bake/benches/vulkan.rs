//! The Vulkan backend against the CPU backend on the same machine and scenes (`cargo
//! xtask bench vulkan`, which prints the table). Each iteration traces 32 probes of 256
//! rays at random points of a bundled scene's bake box, with its bake settings: the CPU
//! on every core (as `irv bake` runs it), Vulkan on the best device (`IRV_VULKAN_DEVICE`
//! picks one by name). Each scene twice: every ray its own path (the unbiased tracer),
//! and "cache", the bake's estimator, its radiance cache solved once before timing. Throughput is in rays (shadow rays included); the benchmark id's
//! parameter is rays per probe, so probes/s follow. Made to finish in well under five
//! minutes on a machine with a real GPU; without any Vulkan device only the CPU rows run.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use irv_bake::control::BakeControl;
use irv_bake::place::points::trace_points;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::trace::vulkan::{Gpu, GpuProbeTracer, VulkanOptions};
use irv_bake::{BakeConfig, Bvh, Scene};
use irv_sh::glam::Vec3;

const PROBES: usize = 32;
const RAYS: u32 = 256;

fn vulkan(c: &mut Criterion) {
    let gpu = match Gpu::new(&VulkanOptions {
        device: std::env::var("IRV_VULKAN_DEVICE").ok(),
        ..Default::default()
    }) {
        Ok(g) => {
            eprintln!("Vulkan device: {} ({:?})", g.info().name, g.info().kind);
            Some(std::sync::Arc::new(g))
        }
        Err(e) => {
            eprintln!("no Vulkan device ({e}): CPU rows only");
            None
        }
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!("CPU backend: {cores} threads");
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let mut g = c.benchmark_group("probes, vulkan vs cpu");
    g.sample_size(10);
    for name in ["cornell-box", "doorway-room", "open-yard"] {
        let scene = Scene::load(&assets.join(format!("{name}.gltf"))).expect("bundled scene");
        let config = BakeConfig::load(&assets.join(format!("{name}.toml"))).expect("config");
        let settings = config.grid_settings(config.sky().expect("sky"));
        let bvh = Bvh::build(&scene.triangles);
        let paths = settings.probe.tracer(&scene, &bvh);
        let cached = settings
            .probe
            .bake_tracer(&scene, &bvh, settings.spacing, BakeControl::default())
            .expect("cache solves");
        let (bounds, _) = config.bake_box(&scene);
        let mut s = 1u64;
        let mut r = move || {
            s = irv_bake::trace::probe::hash64(s);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let points: Vec<Vec3> = (0..PROBES)
            .map(|_| bounds.min + (bounds.max - bounds.min) * Vec3::new(r(), r(), r()))
            .collect();
        let ids: Vec<u64> = (0..PROBES as u64).collect();
        for (tracer, label) in [
            (&paths, name.to_owned()),
            (&cached, format!("{name} cache")),
        ] {
            let cpu_rays: u64 = points
                .iter()
                .zip(&ids)
                .map(|(p, &id)| tracer.trace_probe::<9>(*p, id, RAYS).rays_traced)
                .sum();
            g.throughput(Throughput::Elements(cpu_rays));
            g.bench_function(
                BenchmarkId::new(format!("{label} cpu"), cpu_rays / PROBES as u64),
                |b| {
                    b.iter(|| {
                        let control = BakeControl::default();
                        let mut cpu = CpuBackend::new(tracer).expect("valid inputs");
                        black_box(
                            trace_points(&mut cpu, &points, 3, RAYS, control).expect("traced"),
                        )
                    })
                },
            );
            if let Some(gpu) = &gpu {
                let device = GpuProbeTracer::new(gpu.clone(), tracer, &bvh).expect("scene uploads");
                // A first call sizes the dispatches.
                let (_, stats) = device
                    .trace_probes::<9>(&points, &ids, RAYS)
                    .expect("traced");
                g.throughput(Throughput::Elements(stats.rays));
                g.bench_function(
                    BenchmarkId::new(format!("{label} vulkan"), stats.rays / PROBES as u64),
                    |b| {
                        b.iter(|| {
                            black_box(
                                device
                                    .trace_probes::<9>(&points, &ids, RAYS)
                                    .expect("traced"),
                            )
                        })
                    },
                );
            }
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(3));
    targets = vulkan
}
criterion_main!(benches);
