//! The path tracer against closed-form answers: the white furnace, the inverse square
//! law, a plane under a uniform sky, and the Monte Carlo convergence rate.

mod common;

use irv_bake::scene::Light;
use irv_bake::trace::probe::{PathSettings, ProbeSettings, Tracer};
use irv_bake::{Bvh, Scene, Sky};
use irv_sh::glam::Vec3;
use irv_sh::{ShRgbL1, basis};

const SQRT_PI: f64 = 1.772_453_850_905_516;

/// L0 coefficient of a constant radiance `l` (∫ Y00 = 2√π).
fn l0_of_constant(l: f64) -> f64 {
    2.0 * SQRT_PI * l
}

fn settings(rays: u32, bounces: u32, sky: Sky) -> ProbeSettings {
    ProbeSettings {
        rays,
        sky,
        seed: 3,
        path: PathSettings {
            bounces,
            ..Default::default()
        },
        ..Default::default()
    }
}

fn trace(scene: &Scene, s: &ProbeSettings, p: Vec3, probe: u64) -> ShRgbL1 {
    let bvh = Bvh::build(&scene.triangles);
    Tracer::new(scene, &bvh, &s.sky, s.path, s.seed)
        .trace_probe::<4>(p, probe, s.rays)
        .sh
}

/// Mean and standard error of the mean.
fn mean_and_error(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

#[test]
fn white_furnace_gives_the_geometric_series() {
    // Inside a closed diffuse enclosure of albedo a emitting E everywhere, the radiance
    // is E (1 + a + ... + a^B) after B bounces and E / (1 - a) in the limit, whatever the
    // enclosure's shape. 16 probes of 2048 rays at different points: the mean relative
    // error must be within 4 standard errors of zero (no bias) and under 1 %, and the
    // per-probe spread under 3 % (the estimator's variance stays tame).
    let (a, e) = (0.6f64, 1.5f64);
    let scene = common::furnace_box(
        Vec3::splat(-1.0),
        Vec3::new(2.0, 1.0, 1.5),
        a as f32,
        e as f32,
    );
    let bvh = Bvh::build(&scene.triangles);
    for bounces in [0u32, 1, 2, 5, 200] {
        let s = settings(2048, bounces, Sky::default());
        let tracer = Tracer::new(&scene, &bvh, &s.sky, s.path, s.seed);
        let series: f64 = (0..=bounces).map(|k| a.powi(k as i32)).sum::<f64>() * e;
        let want = l0_of_constant(series);
        let (mut err, mut lobes) = (Vec::new(), Vec::new());
        for probe in 0..16u64 {
            let p = Vec3::new(0.3, -0.2, 0.1) + Vec3::new(0.07, 0.05, -0.06) * probe as f32;
            let got = tracer.trace_probe::<4>(p, probe, s.rays).sh;
            err.push(got[0].x as f64 / want - 1.0);
            lobes.extend((1..4).map(|k| got[k].x as f64 / want));
        }
        let (m, se) = mean_and_error(&err);
        let spread = se * 4.0;
        println!("bounces {bounces:3}: mean relative error {m:+.2e} ± {se:.1e}");
        assert!(
            m.abs() <= 4.0 * se.max(1e-7) && m.abs() < 0.01,
            "bounces {bounces}: {m} ± {se}"
        );
        assert!(
            spread < 0.03,
            "bounces {bounces}: per-probe spread {spread}"
        );
        // Uniform radiance has no directional part.
        let (ml, sel) = mean_and_error(&lobes);
        assert!(
            ml.abs() <= 4.0 * sel.max(1e-7),
            "bounces {bounces}: lobes {ml} ± {sel}"
        );
    }
}

#[test]
fn a_point_light_in_empty_space_follows_the_inverse_square_law() {
    let light = Vec3::new(1.0, 2.0, -0.5);
    let intensity = 40.0f32;
    let mut scene = common::ground_plane(1.0, 0.0);
    scene.triangles.clear();
    scene.lights.push(Light::Point {
        position: light,
        intensity: Vec3::splat(intensity),
        range: None,
    });
    let s = settings(64, 3, Sky::default());
    for (i, d) in [0.5f32, 1.0, 2.0, 8.0, 100.0].into_iter().enumerate() {
        let dir = Vec3::new(0.3, -0.8, 0.52).normalize();
        let p = light + dir * d;
        let got = trace(&scene, &s, p, i as u64);
        // The delta of irradiance I/d² towards the light, projected exactly.
        let e = intensity as f64 / (d as f64 * d as f64);
        let y: [f32; 4] = basis::eval_basis_fixed(-dir);
        for k in 0..4 {
            let want = e * y[k] as f64;
            assert!(
                (got[k].x as f64 - want).abs() <= 1e-5 * e,
                "d {d}, coefficient {k}: {} vs {want}",
                got[k].x
            );
        }
    }
    // A wall between light and probe: nothing arrives.
    let mut walled = common::emitter_scene(4.0, 1.5);
    walled.materials[0].emissive = Vec3::ZERO;
    walled.materials[0].double_sided = true;
    walled.lights = scene.lights.clone();
    walled.lights[0] = Light::Point {
        position: Vec3::new(0.0, 3.0, 0.0),
        intensity: Vec3::splat(intensity),
        range: None,
    };
    let got = trace(&walled, &settings(64, 0, Sky::default()), Vec3::ZERO, 0);
    assert_eq!(got[0], Vec3::ZERO);
}

/// A probe at height `h` over a huge ground plane of albedo `a` under a sky of radiance
/// `l`: the sky above, the ground's `a·l` below (it sees only the sky), so
/// L0 = √π (1 + a) l and the y lobe √(3/4π) π (1 − a) l.
fn plane_under_sky(a: f64, l: f64, bounces_to_ground: bool) -> [f64; 2] {
    let ground = if bounces_to_ground { a * l } else { 0.0 };
    [
        SQRT_PI * (l + ground),
        (3.0 / (4.0 * std::f64::consts::PI)).sqrt() * std::f64::consts::PI * (l - ground),
    ]
}

#[test]
fn a_plane_under_a_uniform_sky_matches_the_analytic_field() {
    let (a, l) = (0.5f64, 2.0f64);
    let scene = common::ground_plane(4000.0, a as f32);
    let sky = Sky::Constant(Vec3::splat(l as f32));
    for bounces in [0u32, 1, 3] {
        let got = trace(
            &scene,
            &settings(4096, bounces, sky.clone()),
            Vec3::new(0.0, 1.0, 0.0),
            7,
        );
        let want = plane_under_sky(a, l, bounces > 0);
        for k in 0..2 {
            let rel = (got[[0, 1][k]].x as f64 - want[k]).abs() / want[0];
            println!(
                "bounces {bounces}, coefficient {k}: {:.5} vs {:.5} ({rel:.1e})",
                got[[0, 1][k]].x,
                want[k]
            );
            assert!(
                rel < 0.005,
                "bounces {bounces}, coefficient {k}: {} vs {}",
                got[k].x,
                want[k]
            );
        }
        // Symmetric about the vertical.
        assert!(got[2].x.abs() < 0.005 * want[0] as f32 && got[3].x.abs() < 0.005 * want[0] as f32);
    }
    // Irradiance: up π l, down π a l, sideways (π/2)(1 + a) l, here within the L1
    // truncation (the field is a step).
    let got = trace(&scene, &settings(4096, 1, sky), Vec3::new(0.0, 1.0, 0.0), 7);
    let up = got.irradiance(Vec3::Y).x as f64;
    let down = got.irradiance(-Vec3::Y).x as f64;
    let side = got.irradiance(Vec3::X).x as f64;
    let pi = std::f64::consts::PI;
    println!(
        "irradiance up {up:.4} (exact {:.4}), down {down:.4} ({:.4}), side {side:.4} ({:.4})",
        pi * l,
        pi * a * l,
        pi / 2.0 * (1.0 + a) * l
    );
    assert!((side - pi / 2.0 * (1.0 + a) * l).abs() < 0.01 * pi * l);
    assert!(up > down);
}

#[test]
fn error_falls_at_least_as_one_over_sqrt_n() {
    // The plane under a sky with one bounce: the ground's radiance is estimated by Monte
    // Carlo at every probe ray. RMS error of L0 over 64 probes (independent rotations and
    // random numbers) at N = 64 .. 4096 rays.
    let (a, l) = (0.5f64, 2.0f64);
    let scene = common::ground_plane(4000.0, a as f32);
    let bvh = Bvh::build(&scene.triangles);
    let sky = Sky::Constant(Vec3::splat(l as f32));
    let want = plane_under_sky(a, l, true)[0];
    let mut points = Vec::new();
    for n in [64u32, 256, 1024, 4096] {
        let s = settings(n, 1, sky.clone());
        let tracer = Tracer::new(&scene, &bvh, &s.sky, s.path, s.seed);
        let mut sq = 0.0;
        let probes = 64;
        for probe in 0..probes {
            let got = tracer.trace_probe::<1>(Vec3::new(0.0, 1.0, 0.0), probe, n);
            sq += (got.sh[0].x as f64 - want).powi(2);
        }
        let rms = (sq / probes as f64).sqrt() / want;
        println!("N {n:5}: relative RMS error {rms:.3e}");
        points.push(((n as f64).ln(), rms.ln()));
    }
    // Least-squares slope of log error against log N.
    let k = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / k, sy / k);
    let slope = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / points.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    println!("log-log slope {slope:.3} (1/sqrt(N) is -0.5)");
    // The slope's own uncertainty with 64 probes per point is about ±0.05.
    assert!(slope < -0.45, "slope {slope}");
}

#[test]
fn spot_and_directional_lights_follow_the_khr_falloff_and_shadows() {
    use std::f32::consts::PI;
    let mut scene = common::ground_plane(1.0, 0.0);
    scene.triangles.clear();
    // A spot at the origin pointing down −y, full inside 20°, zero outside 30°.
    scene.lights.push(Light::Spot {
        position: Vec3::ZERO,
        direction: -Vec3::Y,
        intensity: Vec3::splat(100.0),
        range: None,
        inner_cone: 20f32.to_radians(),
        outer_cone: 30f32.to_radians(),
    });
    let s = settings(16, 0, Sky::default());
    let at = |angle_deg: f32| {
        let a = angle_deg.to_radians();
        let p = Vec3::new(a.sin(), -a.cos(), 0.0) * 2.0;
        trace(&scene, &s, p, 0)[0].x as f64
    };
    let full = 100.0 / 4.0 * 0.5 / SQRT_PI; // I/d² · Y00
    assert!((at(10.0) - full).abs() < 1e-5 * full, "{}", at(10.0));
    assert_eq!(at(31.0), 0.0);
    // Between the cones: the spec's squared linear ramp in cos.
    let (ci, co) = ((20f32.to_radians()).cos(), (30f32.to_radians()).cos());
    let t = ((25f32.to_radians().cos() - co) / (ci - co)).clamp(0.0, 1.0);
    let want = full * (t * t) as f64;
    assert!(
        (at(25.0) - want).abs() < 1e-4 * full,
        "{} vs {want}",
        at(25.0)
    );

    // The sun over a ground plane: a probe above it gets the illuminance as a delta; a
    // probe below the (single-sided, but opaque both ways) plane gets nothing.
    let mut ground = common::ground_plane(10.0, 0.5);
    let dir = Vec3::new(0.3, -1.0, 0.2).normalize();
    ground.lights.push(Light::Directional {
        direction: dir,
        illuminance: Vec3::splat(1000.0),
    });
    let above = trace(
        &ground,
        &settings(64, 0, Sky::default()),
        Vec3::new(0.0, 1.0, 0.0),
        0,
    );
    let y: [f32; 4] = basis::eval_basis_fixed(-dir);
    assert!((above[0].x - 1000.0 * y[0]).abs() < 1e-3 * 1000.0 * y[0]);
    let below = trace(
        &ground,
        &settings(64, 0, Sky::default()),
        Vec3::new(0.0, -1.0, 0.0),
        0,
    );
    assert_eq!(below[0], Vec3::ZERO);
    // One bounce: the lit ground (albedo 0.5) has radiance a·E·cosθ/π everywhere, and a
    // probe just above it sees it fill the lower hemisphere: L0 of the bounce light alone
    // (one bounce minus direct) is √π times that radiance.
    let p = Vec3::new(0.0, 0.01, 0.0);
    let direct = trace(&ground, &settings(4096, 0, Sky::default()), p, 0);
    let bounced = trace(&ground, &settings(4096, 1, Sky::default()), p, 0);
    let radiance = 0.5 * 1000.0 * (-dir.y) as f64 / PI as f64;
    let got = (bounced[0].x - direct[0].x) as f64;
    let want = SQRT_PI * radiance;
    assert!((got - want).abs() < 0.01 * want, "{got} vs {want}");
}

#[test]
fn the_firefly_clamp_removes_and_reports_only_the_excess() {
    // A tiny, very bright emitter seen only after a bounce, inside a dim furnace room.
    let mut scene = common::furnace_box(Vec3::splat(-1.0), Vec3::splat(1.0), 0.5, 0.1);
    let mut hot = scene.materials[0].clone();
    hot.emissive = Vec3::splat(1.0e5);
    scene.materials.push(hot);
    let mut spark = common::emitter_scene(0.02, 0.99);
    for t in &mut spark.triangles {
        t.material = 1;
    }
    scene.triangles.extend(spark.triangles);
    let bvh = Bvh::build(&scene.triangles);
    let p = Vec3::new(0.0, -0.5, 0.0);
    let run = |clamp: Option<f32>| {
        let mut s = settings(1024, 2, Sky::default());
        s.path.firefly_clamp = clamp;
        Tracer::new(&scene, &bvh, &s.sky, s.path, s.seed).trace_probe::<1>(p, 0, s.rays)
    };
    let free = run(None);
    assert_eq!(free.clamped_energy, 0.0);
    let clamped = run(Some(1.0));
    assert!(clamped.clamped_energy > 0.0);
    assert!(clamped.sh[0].x < free.sh[0].x);
    // What was removed is exactly the L0 difference (luminance of a grey field × Y00).
    let removed = (free.sh[0].x - clamped.sh[0].x) as f64;
    let reported = clamped.clamped_energy * 0.5 / SQRT_PI;
    assert!(
        (removed - reported).abs() < 1e-3 * removed,
        "{removed} vs {reported}"
    );
    assert!((clamped.total_energy - free.total_energy).abs() < 1e-9 * free.total_energy);
    // A clamp above every ray's radiance changes nothing.
    let loose = run(Some(1.0e9));
    assert_eq!(loose.sh, free.sh);
}
