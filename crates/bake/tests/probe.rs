//! Probes that see emitters directly, against the analytic solid angle of a rectangle.

mod common;

use common::emitter_scene;
use irv_bake::Bvh;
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
