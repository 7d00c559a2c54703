//! PRT and path-sample benchmarks of the baker (`cargo xtask bench prt`): transfer bake
//! time per vertex for each kind on the bundled bowl (one thread), and the bytes of
//! path samples against the volume they replace on the bundled scenes.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_bake::control::BakeControl;
use irv_bake::place::grid::bake_grid;
use irv_bake::place::path::{PathSampleSettings, bake_path};
use irv_bake::prt::{TransferSettings, bake_transfer};
use irv_bake::scene::animation::AnimationPath;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::{BakeConfig, Bvh, Scene};
use irv_format::TransferKind;
use irv_sh::glam::Vec3;

fn assets() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

fn one_thread() -> BakeControl<'static> {
    BakeControl {
        threads: 1,
        ..BakeControl::default()
    }
}

fn transfer(c: &mut Criterion) {
    let meshes = irv_bake::load_object_meshes(&assets().join("objects/bowl.gltf")).expect("bowl");
    let vertices: usize = meshes.iter().map(|m| m.positions.len()).sum();
    let mut g = c.benchmark_group("transfer bake, bowl");
    g.sample_size(10);
    g.throughput(Throughput::Elements(vertices as u64));
    for (name, kind, rays, bounces) in [
        ("unshadowed", TransferKind::Unshadowed, 0, 0),
        ("shadowed 256 rays", TransferKind::Shadowed, 256, 0),
        (
            "interreflected 256 rays 1 bounce",
            TransferKind::Interreflected,
            256,
            1,
        ),
        (
            "interreflected 256 rays 2 bounces",
            TransferKind::Interreflected,
            256,
            2,
        ),
    ] {
        let s = TransferSettings {
            bands: 3,
            kind,
            bounces,
            rays,
            seed: 0,
        };
        g.bench_function(name, |b| {
            b.iter(|| black_box(bake_transfer(&meshes, &s, one_thread()).expect("bakes")))
        });
    }
    for bands in [4, 5] {
        let s = TransferSettings {
            bands,
            kind: TransferKind::Shadowed,
            bounces: 0,
            rays: 256,
            seed: 0,
        };
        g.bench_function(format!("shadowed 256 rays L{}", bands - 1), |b| {
            b.iter(|| black_box(bake_transfer(&meshes, &s, one_thread()).expect("bakes")))
        });
    }
    g.finish();
}

/// Not timed: what a path of samples costs in bytes against the volume it replaces (the
/// scene's own bake settings, uniform grid), for a walk across each scene's bake box.
fn path_bytes(_: &mut Criterion) {
    println!("\npath samples against the volume (bytes; L2, f32, gradients on both sides):");
    println!("| scene | volume samples | volume bytes | path samples | path bytes | ratio |");
    println!("|---|---|---|---|---|---|");
    for name in ["cornell-box", "doorway-room"] {
        let dir = assets().join("scenes");
        let scene = Scene::load(&dir.join(format!("{name}.gltf"))).expect("scene");
        let mut config = BakeConfig::load(&dir.join(format!("{name}.toml"))).expect("config");
        config.octree.max_level = 0;
        config.probes.rays = 16;
        config.probes.path.bounces = 0;
        config.grid.gradient_step = Some(0.25);
        let settings = config.grid_settings(config.sky().expect("sky"));
        let bvh = Bvh::build(&scene.triangles);
        let (bounds, _) = config.bake_box(&scene);
        let volume = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default())
            .expect("bakes")
            .volume;
        let volume_bytes = irv_format::to_bytes(&volume).expect("encodes").len();
        let inset = (bounds.max - bounds.min) * 0.2;
        let walk = AnimationPath::polyline(
            &[
                bounds.min + inset,
                bounds.max - inset * Vec3::new(1.0, 3.0, 1.0),
            ],
            10.0,
        )
        .expect("a path");
        let path_settings = PathSampleSettings {
            samples: 64,
            bands: 3,
            rays: 16,
            gradient_step: Some(0.1),
        };
        let tracer = settings.probe.tracer(&scene, &bvh);
        let mut with_path = volume.clone();
        with_path.path = Some(
            bake_path(
                &mut CpuBackend::new(&tracer).expect("valid inputs"),
                &bvh,
                &walk,
                &path_settings,
                BakeControl::default(),
            )
            .expect("bakes"),
        );
        let path_bytes = irv_format::to_bytes(&with_path).expect("encodes").len() - volume_bytes;
        println!(
            "| {name} | {} | {volume_bytes} | 64 | {path_bytes} | {:.1} % |",
            volume.positions.len(),
            100.0 * path_bytes as f64 / volume_bytes as f64
        );
    }
}

criterion_group!(benches, transfer, path_bytes);
criterion_main!(benches);
