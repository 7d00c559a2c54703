//! The Vulkan backend on whatever device is here (lavapipe in CI) with the Khronos
//! validation layer on: any validation message fails the test. With `CI=true` a missing
//! device or layer is a failure; elsewhere the tests say so and stop.

mod common;

use irv_bake::trace::vulkan::{Gpu, GpuTracer, VulkanOptions};
use irv_bake::{Bvh, Scene};
use irv_sh::glam::Vec3;

fn gpu() -> Option<Gpu> {
    match Gpu::new(&VulkanOptions {
        validation: true,
        ..Default::default()
    }) {
        Ok(g) => Some(g),
        Err(e) => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true and no Vulkan device with validation (install mesa-vulkan-drivers \
                 vulkan-validationlayers): {e}"
            );
            eprintln!("skipping: {e}; CI=true makes this a failure");
            None
        }
    }
}

fn assert_no_validation_messages(gpu: &Gpu) {
    let m = gpu.validation_messages();
    assert!(m.is_empty(), "validation layer reported:\n{}", m.join("\n"));
}

struct Rng(u64);

impl Rng {
    fn f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(1);
        (irv_bake::trace::probe::hash64(self.0) >> 40) as f32 / (1u64 << 24) as f32
    }
}

#[test]
fn devices_are_listed_and_chosen_by_kind_or_name() {
    let Some(gpu) = gpu() else { return };
    let list = Gpu::list().unwrap();
    assert!(!list.is_empty());
    // The best kind comes first and is what `Gpu::new` picks by default.
    assert_eq!(gpu.info().kind, list[0].kind);
    let named = Gpu::new(&VulkanOptions {
        device: Some(list[0].name.clone()),
        validation: true,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(named.info().name, list[0].name);
    let missing = Gpu::new(&VulkanOptions {
        device: Some("no such device name".into()),
        ..Default::default()
    })
    .unwrap_err();
    assert!(
        missing.to_string().contains("no such device name"),
        "{missing}"
    );
    assert_no_validation_messages(&gpu);
    assert_no_validation_messages(&named);
}

#[test]
fn gpu_traversal_finds_the_cpu_hits() {
    let Some(gpu) = gpu() else { return };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut scenes = vec![Scene::load(&root.join("assets/scenes/cornell-box.gltf")).unwrap()];
    let shared = root.join("../shared/scenes/cornell-vinc3r/cornellBox-2.80-Eevee-gltf.gltf");
    if let Ok(s) = Scene::load(&shared) {
        scenes.push(s);
    }
    for scene in &scenes {
        let bvh = Bvh::build(&scene.triangles);
        let tracer = GpuTracer::new(&gpu, &bvh).unwrap();
        let (lo, hi) = (scene.bounds.min, scene.bounds.max);
        let mut rng = Rng(5);
        // More rays than one dispatch holds, so batching is exercised.
        let rays: Vec<(Vec3, Vec3, f32)> = (0..70_000)
            .map(|i| {
                let o = lo + (hi - lo) * Vec3::new(rng.f32(), rng.f32(), rng.f32());
                let d =
                    (Vec3::new(rng.f32(), rng.f32(), rng.f32()) * 2.0 - 1.0).normalize_or(Vec3::Y);
                // Every eighth ray is short, to check t_max.
                let t = if i % 8 == 0 { 0.5 } else { f32::INFINITY };
                (o, d, t)
            })
            .collect();
        let out = tracer.closest_hits(&rays).unwrap();
        assert_eq!(out.dispatches, 2, "70 000 rays in dispatches of 65 536");
        if let Some(t) = out.gpu_time {
            assert!(t.as_nanos() > 0, "{t:?}");
        }
        let got = out.hits;
        let mut differ = 0;
        for (k, ((o, d, t), g)) in rays.iter().zip(&got).enumerate() {
            let want = bvh.closest_hit(*o, *d, *t);
            match (want, g) {
                (None, None) => {}
                (Some(w), Some(g)) if w.triangle == g.triangle => {
                    assert!(
                        (w.t - g.t).abs() <= 1e-5 * w.t.max(1.0),
                        "ray {k}: {w:?} vs {g:?}"
                    );
                    assert!((w.b1 - g.b1).abs() < 1e-4 && (w.b2 - g.b2).abs() < 1e-4);
                }
                // The GPU may round a hit through an edge to the neighbour (no f64
                // fallback), or fuse multiply-adds differently: allowed only where the
                // distances agree.
                (Some(w), Some(g)) if (w.t - g.t).abs() <= 1e-5 * w.t.max(1.0) => differ += 1,
                (w, g) => panic!("ray {k} {o} {d} {t}: CPU {w:?}, GPU {g:?}"),
            }
        }
        println!(
            "{} rays, {differ} hit a different triangle at the same distance",
            rays.len()
        );
        // Edge cases are rare.
        assert!(
            differ * 1000 < rays.len(),
            "{differ} rays hit a different triangle"
        );
    }
    assert_no_validation_messages(&gpu);
}

#[test]
fn the_debug_messenger_canary_is_heard() {
    // The messenger the other tests rely on really records messages: one injected at
    // validation severity must show up (the layer itself is required at instance
    // creation, so its reports go through this same path).
    let Some(gpu) = gpu() else { return };
    assert_no_validation_messages(&gpu);
    gpu.inject_test_message();
    let m = gpu.validation_messages();
    assert!(m.iter().any(|m| m.contains("irv canary")), "{m:?}");
}

/// Both estimators: each ray tracing its own path, and the bake's (rays reading the
/// radiance cache, solved once on the CPU and uploaded).
#[test]
fn gpu_probes_agree_with_the_cpu_backend_on_every_bundled_scene() {
    use irv_bake::BakeConfig;
    use irv_bake::control::BakeControl;
    use irv_bake::trace::vulkan::GpuProbeTracer;
    let Some(gpu) = gpu() else { return };
    let gpu = std::sync::Arc::new(gpu);
    let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    for (name, cached) in ["cornell-box", "doorway-room", "open-yard"]
        .into_iter()
        .flat_map(|n| [(n, false), (n, true)])
    {
        let scene = Scene::load(&assets.join(format!("{name}.gltf"))).unwrap();
        let config = BakeConfig::load(&assets.join(format!("{name}.toml"))).unwrap();
        let settings = config.grid_settings(config.sky().unwrap());
        let bvh = Bvh::build(&scene.triangles);
        let tracer = if cached {
            let t = settings
                .probe
                .bake_tracer(&scene, &bvh, settings.spacing, BakeControl::default())
                .unwrap();
            assert!(
                t.cache().is_some(),
                "{name}: the bundled config bakes with a cache"
            );
            t
        } else {
            settings.probe.tracer(&scene, &bvh)
        };
        let name = format!("{name}{}", if cached { " (cache)" } else { "" });
        let device = GpuProbeTracer::new(gpu.clone(), &tracer, &bvh).unwrap();
        let (bounds, _) = config.bake_box(&scene);
        let mut rng = Rng(17);
        let positions: Vec<Vec3> = (0..24)
            .map(|_| {
                bounds.min + (bounds.max - bounds.min) * Vec3::new(rng.f32(), rng.f32(), rng.f32())
            })
            .collect();
        let ids: Vec<u64> = (0..positions.len() as u64).map(|i| i * 7 + 3).collect();
        let rays = 128;
        let (got, stats) = device.trace_probes::<9>(&positions, &ids, rays).unwrap();
        assert!(stats.rays >= positions.len() as u64 * rays as u64);
        let (mut identical, mut worst) = (0, 0.0f64);
        for (k, (p, &id)) in positions.iter().zip(&ids).enumerate() {
            let want = tracer.trace_probe::<9>(*p, id, rays);
            // The Monte Carlo standard error of L0 (per channel), from the CPU's own
            // per-ray radiance: the GPU must agree within 4 of them.
            let y0 = 0.5 / std::f64::consts::PI.sqrt();
            let w = 4.0 * std::f64::consts::PI / rays as f64;
            let samples: Vec<Vec3> = tracer
                .probe_directions(id, rays)
                .enumerate()
                .map(|(i, d)| match tracer.cache() {
                    Some(c) => tracer.cached_radiance(c, *p, d, rays).0,
                    None => tracer.radiance(*p, d, id, i as u32, rays).0,
                })
                .collect();
            for c in 0..3 {
                let v: Vec<f64> = samples
                    .iter()
                    .map(|s| s[c] as f64 * y0 * w * rays as f64)
                    .collect();
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0);
                let se = (var / v.len() as f64).sqrt();
                let (a, b) = (got[k].sh[0][c] as f64, want.sh[0][c] as f64);
                let diff = (a - b).abs();
                assert!(
                    diff <= 4.0 * se + 1e-5 * b.abs().max(1e-3),
                    "{name}, probe {id} at {p}, channel {c}: GPU {a} vs CPU {b} (MC standard error {se})"
                );
                if se > 0.0 {
                    worst = worst.max(diff / se);
                }
            }
            assert_eq!(
                got[k].back_face_fraction, want.back_face_fraction,
                "{name}, probe {id}"
            );
            // The noise from the device's reduction tree is the CPU's groups'.
            assert!(
                (got[k].noise - want.noise).abs() <= 1e-3 * want.noise + 1e-6,
                "{name}, probe {id}: noise {} on the device, {} on the CPU",
                got[k].noise,
                want.noise
            );
            if (0..9).all(|i| {
                (got[k].sh[i] - want.sh[i]).abs().max_element()
                    <= 1e-4 * want.sh[0].abs().max_element().max(1e-6)
            }) {
                identical += 1;
            }
        }
        println!(
            "{name}: {identical}/{} probes equal to 1e-4, worst L0 difference {worst:.2} standard errors, {} dispatches",
            positions.len(),
            stats.dispatches
        );
        // Same estimator and random numbers: most probes match to rounding. With the
        // cache a ray's radiance draws no random numbers on the device, so nearly all do.
        let least = if cached {
            positions.len() * 9 / 10
        } else {
            positions.len().div_ceil(2)
        };
        assert!(identical >= least, "{name}: only {identical} probes match");
    }
    assert_no_validation_messages(&gpu);
}

#[test]
fn a_lost_device_is_recreated_once_then_the_cpu_finishes() {
    use irv_bake::Backend;
    use irv_bake::control::BakeControl;
    use irv_bake::place::grid::{GridSettings, bake_grid};
    use irv_bake::trace::probe::{PathSettings, ProbeSettings};
    use irv_bake::trace::vulkan::SimulatedLoss;
    use std::sync::Arc;
    use std::sync::atomic::AtomicU32;
    // Only where a device exists (CI: lavapipe).
    if gpu().is_none() {
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let scene = Scene::load(&root.join("assets/scenes/cornell-box.gltf")).unwrap();
    let bvh = Bvh::build(&scene.triangles);
    let settings = GridSettings {
        spacing: 1.0,
        probe: ProbeSettings {
            rays: 64,
            path: PathSettings {
                bounces: 2,
                ..Default::default()
            },
            ..Default::default()
        },
        ..Default::default()
    };
    let bounds = scene.bake_box.unwrap();
    let cpu = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
    let bake = |sim: SimulatedLoss| {
        let options = irv_bake::trace::vulkan::VulkanOptions {
            simulate_loss: Some(sim),
            ..Default::default()
        };
        let settings = GridSettings {
            backend: Backend::Vulkan(options),
            ..settings.clone()
        };
        bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap()
    };

    // Lost once, at the second dispatch: recreated, the batch retried, all on the device.
    let once = bake(SimulatedLoss {
        countdown: Arc::new(AtomicU32::new(2)),
        every_device_at: None,
    });
    let w = once.warnings.join("\n");
    assert!(
        w.contains("recreated it and retried") && !w.contains("failed again"),
        "{w}"
    );
    assert!(
        once.backend.starts_with("vulkan (") && !once.backend.contains("cpu"),
        "{}",
        once.backend
    );
    assert_eq!(once.volume.validity, cpu.volume.validity);
    let close = once
        .volume
        .positions
        .iter()
        .enumerate()
        .filter(|(s, _)| {
            let (mut a, mut b) = ([0.0f32; 27], [0.0f32; 27]);
            once.volume.coefficients.decode_sample(3, *s, &mut a);
            cpu.volume.coefficients.decode_sample(3, *s, &mut b);
            let scale = b[..3].iter().fold(1e-3f32, |m, v| m.max(v.abs()));
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-3 * scale)
        })
        .count();
    assert!(
        close * 10 >= cpu.probes * 9,
        "{close} of {} probes agree",
        cpu.probes
    );

    // Every device lost at once: after the retry fails the CPU bakes everything, and the
    // file is the CPU bake's, bit for bit.
    let always = bake(SimulatedLoss {
        countdown: Arc::new(AtomicU32::new(0)),
        every_device_at: Some(1),
    });
    let w = always.warnings.join("\n");
    assert!(
        w.contains("failed again") && w.contains("baked on the CPU"),
        "{w}"
    );
    assert_eq!(
        irv_format::to_bytes(&always.volume).unwrap(),
        irv_format::to_bytes(&cpu.volume).unwrap()
    );
}

#[test]
fn an_octree_bake_on_the_device_builds_the_cpu_tree() {
    use irv_bake::Backend;
    use irv_bake::control::BakeControl;
    use irv_bake::place::octree::{OctreeSettings, bake_octree};
    if gpu().is_none() {
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let scene = Scene::load(&root.join("assets/scenes/doorway-room.gltf")).unwrap();
    let config = irv_bake::BakeConfig::load(&root.join("assets/scenes/doorway-room.toml")).unwrap();
    let bvh = Bvh::build(&scene.triangles);
    let (bounds, _) = config.bake_box(&scene);
    let mut settings = config.grid_settings(config.sky().unwrap());
    settings.spacing = 0.5;
    settings.probe.rays = 64;
    let octree = OctreeSettings {
        max_level: 2,
        tolerance: 0.2,
        ..Default::default()
    };
    let cpu = bake_octree(
        &scene,
        &bvh,
        bounds,
        &settings,
        &octree,
        BakeControl::default(),
    )
    .unwrap();
    let options = VulkanOptions {
        validation: true,
        ..Default::default()
    };
    let settings = irv_bake::GridSettings {
        backend: Backend::Vulkan(options),
        ..settings
    };
    let dev = bake_octree(
        &scene,
        &bvh,
        bounds,
        &settings,
        &octree,
        BakeControl::default(),
    )
    .unwrap();
    assert!(
        dev.bake.backend.starts_with("vulkan ("),
        "{}",
        dev.bake.backend
    );
    // The device's values agree with the CPU's to about 1e-4, so the refinement
    // decisions are the same but for cells within that of the tolerance.
    let (a, b) = (cpu.bake.probes as f64, dev.bake.probes as f64);
    assert!((a - b).abs() <= 0.02 * a, "{a} against {b} samples");
    let index: std::collections::HashMap<[u32; 3], usize> = cpu
        .bake
        .volume
        .positions
        .iter()
        .enumerate()
        .map(|(s, p)| (p.map(f32::to_bits), s))
        .collect();
    let (mut shared, mut close) = (0, 0);
    for (s, p) in dev.bake.volume.positions.iter().enumerate() {
        let Some(&t) = index.get(&p.map(f32::to_bits)) else {
            continue;
        };
        shared += 1;
        let (mut x, mut y) = ([0.0f32; 27], [0.0f32; 27]);
        dev.bake.volume.coefficients.decode_sample(3, s, &mut x);
        cpu.bake.volume.coefficients.decode_sample(3, t, &mut y);
        let scale = y[..3].iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        if x.iter().zip(&y).all(|(u, v)| (u - v).abs() <= 1e-3 * scale) {
            close += 1;
        }
    }
    assert!(
        close * 10 >= shared * 9 && shared as f64 >= 0.95 * a,
        "{close} of {shared} shared samples agree ({a} on the CPU)"
    );
}

/// The device counts a hit's side by winding as the CPU does: on the double-sided
/// variant of `common::solids_on_a_floor` it flags the same probes inside the solids.
#[test]
fn the_device_finds_probes_inside_double_sided_solids() {
    use irv_bake::Backend;
    use irv_bake::control::BakeControl;
    use irv_bake::fixup::{InvalidProbes, ValiditySettings};
    use irv_bake::place::grid::{GridSettings, bake_grid};
    use irv_bake::trace::probe::ProbeSettings;
    use irv_bake::trace::vulkan::VulkanOptions;
    if gpu().is_none() {
        return;
    }
    let mut scene = common::solids_on_a_floor();
    scene.materials[0].double_sided = true;
    let bvh = Bvh::build(&scene.triangles);
    let bounds = irv_bake::Aabb {
        min: Vec3::new(-0.375, 0.125, -0.375),
        max: Vec3::new(3.375, 1.125, 1.875),
    };
    let settings = GridSettings {
        spacing: 0.25,
        bands: 1,
        probe: ProbeSettings {
            rays: 64,
            sky: irv_bake::Sky::Constant(Vec3::ONE),
            ..Default::default()
        },
        validity: ValiditySettings {
            invalid: InvalidProbes::Keep,
            ..Default::default()
        },
        ..Default::default()
    };
    let cpu = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
    let device = GridSettings {
        backend: Backend::Vulkan(VulkanOptions {
            validation: true,
            ..Default::default()
        }),
        ..settings.clone()
    };
    let gpu = bake_grid(&scene, &bvh, bounds, &device, BakeControl::default()).unwrap();
    assert!(gpu.backend.starts_with("vulkan ("), "{}", gpu.backend);
    assert!(cpu.invalid >= 40, "{} invalid", cpu.invalid);
    assert_eq!(gpu.volume.validity, cpu.volume.validity);
}
