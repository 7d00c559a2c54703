//! Probes that see emitters directly, against the analytic solid angle of a rectangle.

mod common;

use common::emitter_scene;
use irv_bake::Bvh;
use irv_bake::control::BakeControl;
use irv_bake::trace::probe::{PathSettings, ProbeSettings, probe_radiance, probe_rotation};
use irv_sh::ShRgbL1;
use irv_sh::glam::Vec3;

#[test]
fn a_probe_sees_an_emitter_with_its_solid_angle() {
    let (w, h) = (1.0f32, 0.8f32);
    let scene = emitter_scene(w, h);
    let bvh = Bvh::build(&scene.triangles);
    // Solid angle of a w × w rectangle seen from distance h on its axis.
    let (a, d) = (w as f64, h as f64);
    let omega = 4.0 * ((a * a) / ((a * a + 4.0 * d * d) * (a * a + 4.0 * d * d)).sqrt()).asin();
    let want_l0 = omega / (2.0 * core::f64::consts::PI.sqrt());
    // What the probe sees directly: no light reflected off the emitter's front.
    let settings = ProbeSettings {
        rays: 16384,
        path: PathSettings {
            bounces: 0,
            ..Default::default()
        },
        ..Default::default()
    };
    let below: ShRgbL1 = probe_radiance(&scene, &bvh, Vec3::ZERO, 0, &settings);
    let got = below[0].x as f64;
    println!(
        "L0 {got:.5}, analytic {want_l0:.5}, relative error {:.2e}",
        (got - want_l0).abs() / want_l0
    );
    assert!((got - want_l0).abs() < 0.01 * want_l0, "{got} vs {want_l0}");
    assert_eq!(below[0].x, below[0].z, "grey emitter, grey result");
    // Symmetric about the y axis: the x and z lobes vanish, the y lobe points up.
    assert!(below[3].x.abs() < 0.01 * got as f32 && below[2].x.abs() < 0.01 * got as f32);
    assert!(below[1].x > 0.0);
    // From above, the emitter shows its back: single-sided, so nothing.
    let above: ShRgbL1 = probe_radiance(&scene, &bvh, Vec3::new(0.0, 2.0, 0.0), 0, &settings);
    assert_eq!(above[0], Vec3::ZERO);
    // The sky fills what the emitter does not cover.
    let sky = ProbeSettings {
        sky: irv_bake::Sky::Constant(Vec3::splat(2.0)),
        ..settings
    };
    let open: ShRgbL1 = probe_radiance(&scene, &bvh, Vec3::ZERO, 0, &sky);
    let want = 2.0 * (4.0 * core::f64::consts::PI - omega) / (2.0 * core::f64::consts::PI.sqrt())
        + want_l0;
    assert!((open[0].x as f64 - want).abs() < 0.01 * want);
}

#[test]
fn probe_results_are_deterministic_and_rotations_differ_per_probe() {
    let scene = emitter_scene(1.0, 0.8);
    let bvh = Bvh::build(&scene.triangles);
    let s = ProbeSettings {
        rays: 256,
        ..Default::default()
    };
    let a: ShRgbL1 = probe_radiance(&scene, &bvh, Vec3::ZERO, 5, &s);
    let b: ShRgbL1 = probe_radiance(&scene, &bvh, Vec3::ZERO, 5, &s);
    assert_eq!(a, b);
    let r5 = probe_rotation(0, 5);
    let r6 = probe_rotation(0, 6);
    assert!((r5 * Vec3::Z - r6 * Vec3::Z).length() > 1e-3);
    for r in [r5, r6] {
        assert!((r.determinant() - 1.0).abs() < 1e-5);
        assert!(
            (r * r.transpose() - irv_sh::glam::Mat3::IDENTITY)
                .abs()
                .to_cols_array()
                .iter()
                .all(|e| *e < 1e-5)
        );
    }
}

/// L0 of a probe on the axis of a `w × w` emitter at height `h` under the bake's
/// estimator (rays and the probe's own light samples) and the analytic value.
fn bake_l0(w: f32, h: f32, rays: u32, probe: u64, per_ray: f32) -> (f64, f64) {
    let scene = emitter_scene(w, h);
    let bvh = Bvh::build(&scene.triangles);
    let (a, d) = (w as f64, h as f64);
    let omega = 4.0 * ((a * a) / ((a * a + 4.0 * d * d) * (a * a + 4.0 * d * d)).sqrt()).asin();
    let settings = ProbeSettings {
        rays,
        light_samples_per_ray: per_ray,
        path: PathSettings {
            bounces: 0,
            ..Default::default()
        },
        ..Default::default()
    };
    let sh: ShRgbL1 = settings
        .bake_tracer(&scene, &bvh, 0.5, BakeControl::default())
        .unwrap()
        .trace_probe(Vec3::ZERO, probe, rays)
        .sh;
    (sh[0].x as f64, omega / (2.0 * core::f64::consts::PI.sqrt()))
}

#[test]
fn light_samples_at_the_probe_find_a_small_emitter_that_few_rays_hit() {
    // A 0.2 m lamp 0.8 m up covers 0.06 sr: about five of 1024 evenly spread rays.
    let mut worst_rays: f64 = 0.0;
    for probe in 0..8 {
        let (with, want) = bake_l0(0.2, 0.8, 1024, probe, 0.25);
        let (without, _) = bake_l0(0.2, 0.8, 1024, probe, 0.0);
        let err = (with - want).abs() / want;
        assert!(err < 0.01, "probe {probe}: {with} vs {want} ({err:.4})");
        worst_rays = worst_rays.max((without - want).abs() / want);
    }
    // What the light samples bring: rays alone are off by more than 10 % somewhere.
    assert!(worst_rays > 0.1, "rays alone: worst {worst_rays:.3}");
}

#[test]
fn light_samples_and_rays_together_are_unbiased_for_a_large_emitter() {
    // A lamp covering a third of the lower hemisphere: rays and light samples both see it
    // and share it by their weights, which must sum to one in every direction.
    let n = 64;
    let (mut sum, mut want) = (0.0, 0.0);
    for probe in 0..n {
        let (got, w) = bake_l0(2.0, 0.5, 64, probe, 1.0);
        sum += got;
        want = w;
    }
    let mean = sum / n as f64;
    assert!(
        (mean - want).abs() < 0.005 * want,
        "mean over {n} probes {mean} vs {want}"
    );
}

#[test]
fn the_radiance_cache_holds_a_furnace_exactly() {
    // A closed box glowing Le with albedo ρ: every ray sees Le (1 + ρ + ... + ρ^B) after B
    // bounces, whatever it hits; the cache's records must hold E = π Le (1 + ... + ρ^(B-1)).
    let (albedo, emission, bounces) = (0.5f32, 1.0f32, 3u32);
    let scene = common::furnace_box(Vec3::ZERO, Vec3::splat(4.0), albedo, emission);
    let bvh = Bvh::build(&scene.triangles);
    let settings = ProbeSettings {
        rays: 256,
        path: PathSettings {
            bounces,
            ..Default::default()
        },
        ..Default::default()
    };
    let tracer = settings
        .bake_tracer(&scene, &bvh, 0.5, BakeControl::default())
        .unwrap();
    let stats = tracer.cache().expect("a cache").stats();
    assert!(stats.records > 100 && stats.unusable == 0, "{stats:?}");
    assert_eq!(stats.passes, bounces);
    let sum: f32 = (0..=bounces).map(|b| albedo.powi(b as i32)).sum();
    let want = 2.0 * core::f32::consts::PI.sqrt() * emission * sum;
    for (probe, p) in [
        Vec3::splat(2.0),
        Vec3::new(0.3, 3.5, 1.0),
        Vec3::new(3.9, 0.2, 3.0),
    ]
    .into_iter()
    .enumerate()
    {
        let sh: ShRgbL1 = tracer.trace_probe(p, probe as u64, settings.rays).sh;
        let err = (sh[0].x - want).abs() / want;
        assert!(
            err < 0.005,
            "probe at {p}: {} vs {want} ({err:.4})",
            sh[0].x
        );
    }
}

#[test]
fn the_radiance_cache_keeps_the_sky_out_of_a_closed_room_on_a_shared_ground() {
    // No light gets into the room, so a probe inside must read nothing; but the ground's
    // two triangles, and their records 1 m apart, run on under the walls into the sunlit
    // ground outside, which lookups near the walls inside would interpolate (and records
    // straddling a wall would gather from) if walls did not cut the records' lattice.
    let scene = common::room_on_ground();
    let bvh = Bvh::build(&scene.triangles);
    let mut settings = ProbeSettings {
        rays: 1024,
        sky: irv_bake::Sky::Constant(Vec3::ONE),
        path: PathSettings {
            bounces: 2,
            ..Default::default()
        },
        ..Default::default()
    };
    settings.cache.texel = 2.0;
    let tracer = settings
        .bake_tracer(&scene, &bvh, 0.5, BakeControl::default())
        .unwrap();
    let stats = tracer.cache().expect("a cache").stats();
    assert!(stats.walled > 0, "{stats:?}");
    let l0 = |p: Vec3| -> f32 {
        let sh: ShRgbL1 = tracer.trace_probe(p, 0, settings.rays).sh;
        sh[0].x
    };
    let outside = l0(Vec3::new(-3.0, 0.3, 1.5));
    for p in [
        Vec3::new(1.5, 0.3, 1.5),
        Vec3::new(0.25, 0.1, 1.5),
        Vec3::new(2.8, 0.2, 2.8),
    ] {
        let inside = l0(p);
        assert!(
            inside.abs() < 1e-3 * outside,
            "inside at {p}: L0 {inside} against {outside} outside"
        );
    }
}

/// The RMS irradiance over the sphere (lux, luminance, bands 0–2) of the difference of
/// two L2 radiance estimates: what `ProbeResult::noise` is the standard error of.
fn irradiance_rms_difference(a: &irv_sh::ShRgbL2, b: &irv_sh::ShRgbL2) -> f64 {
    use core::f64::consts::PI;
    let luminance = |c: Vec3| 0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64;
    let zonal = [PI, 2.0 * PI / 3.0, PI / 4.0];
    let sum: f64 = (0..9)
        .map(|k| {
            let l = (k as f64).sqrt() as usize;
            (zonal[l] * luminance(a[k] - b[k])).powi(2)
        })
        .sum();
    (sum / (4.0 * PI)).sqrt()
}

/// Each probe's own standard error bounds its error against a converged estimate, and
/// not loosely: over 24 points of the Cornell box, the mean squared error at 256 rays
/// over the mean estimated variance is between 0.1 and 1 (the estimate is at most
/// √10 ≈ 3.2× the actual error, never below it on average), for the unbiased path
/// tracer and for the bake's estimator (against itself at 16,384 rays: the cache's
/// noise, shared by both, is not the probe's). The groups are coarser sets than the
/// whole, so they see less of its stratification: an upper estimate by design.
#[test]
fn each_probe_knows_its_own_noise() {
    use irv_bake::{BakeConfig, Scene};
    let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&assets.join("cornell-box.gltf")).unwrap();
    let config = BakeConfig::load(&assets.join("cornell-box.toml")).unwrap();
    let settings = config.grid_settings(config.sky().unwrap());
    let bvh = Bvh::build(&scene.triangles);
    let (bounds, _) = config.bake_box(&scene);
    let paths = settings.probe.tracer(&scene, &bvh);
    let cached = settings
        .probe
        .bake_tracer(&scene, &bvh, settings.spacing, BakeControl::default())
        .unwrap();
    for (name, tracer) in [("paths", &paths), ("cache + lights", &cached)] {
        let (mut err2, mut var, mut fine_noise) = (0.0f64, 0.0f64, 0.0f64);
        let points = 24;
        for i in 0..points {
            let t = |k: u32| ((i * 3 + k) as f32 * 0.618_034 + 0.25).fract();
            let p = bounds.min + (bounds.max - bounds.min) * Vec3::new(t(0), t(1), t(2));
            let probe = 100 + i as u64;
            let coarse = tracer.trace_probe::<9>(p, probe, 256);
            let fine = tracer.trace_probe::<9>(p, probe, 16384);
            err2 += irradiance_rms_difference(&coarse.sh, &fine.sh).powi(2);
            var += (coarse.noise as f64).powi(2);
            fine_noise += fine.noise as f64 / coarse.noise.max(1e-12) as f64;
        }
        let ratio = err2 / var;
        let fine_noise = fine_noise / points as f64;
        println!(
            "{name}: mean squared error / mean estimated variance {ratio:.3}; noise at 16384 rays {fine_noise:.3} x that at 256"
        );
        assert!((0.1..=1.0).contains(&ratio), "{name}: {ratio}");
        // 64× the rays: at least 8× less noise (1/√N), more where stratification pays.
        assert!(fine_noise < 0.2, "{name}: {fine_noise}");
    }
}
