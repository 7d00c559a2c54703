//! `[probes] noise_target`: probes whose own noise is above it are traced again with
//! more rays, on grids and octrees, and come closer to a many-ray bake of the same
//! samples; the others are left bit for bit as they were.

mod common;

use irv_bake::control::BakeControl;
use irv_bake::place::grid::{GridBake, GridSettings, bake_grid};
use irv_bake::place::octree::{OctreeSettings, bake_octree};
use irv_bake::trace::probe::ProbeSettings;
use irv_bake::{Aabb, Bvh};
use irv_format::layout::validity;
use irv_sh::glam::Vec3;

#[test]
fn probes_over_the_noise_target_are_traced_again_and_come_closer() {
    // Two solids on a floor under a uniform sky, at 64 rays: probes in their shadows
    // and beside them are the noisy ones. The reference: the same grid at 8192 rays.
    let scene = common::solids_on_a_floor();
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::new(-0.5, 0.05, -0.5),
        max: Vec3::new(3.5, 2.05, 2.5),
    };
    let run = |rays: u32, noise_target: Option<f32>| {
        let settings = under_sky(0.5, rays, noise_target);
        bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap()
    };
    let (plain, targeted, reference) = (run(64, None), run(64, Some(0.31)), run(8192, None));
    let n = plain.probes;
    assert!(
        targeted.noisy.samples > 0 && targeted.noisy.samples < n / 2,
        "{} of {n} traced again",
        targeted.noisy.samples
    );
    assert_eq!(targeted.noisy.rays, 256);
    assert_eq!(plain.noisy, Default::default());
    // The others bit for bit as without a target; the ones traced again nearer the
    // reference.
    let (changed, before, after) = compare(&plain, &targeted, &reference);
    assert_eq!(changed, targeted.noisy.samples, "{:?}", targeted.noisy);
    assert!(after < 0.25 * before, "squared error {before} -> {after}");
    assert!(
        targeted.noise.max < plain.noise.max,
        "noise max {} -> {}",
        plain.noise.max,
        targeted.noise.max
    );
}

#[test]
fn a_noise_target_needs_a_positive_value_and_more_rays() {
    let scene = common::ground_plane(4.0, 0.5);
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::new(-1.0, 0.1, -1.0),
        max: Vec3::new(1.0, 1.0, 1.0),
    };
    for (target, more, wants) in [
        (0.0, None, "noise_target"),
        (f32::NAN, None, "noise_target"),
        (0.1, Some(64), "noisy_probe_rays"),
    ] {
        let settings = GridSettings {
            spacing: 0.5,
            probe: ProbeSettings {
                rays: 64,
                noise_target: Some(target),
                noisy_probe_rays: more,
                ..Default::default()
            },
            ..Default::default()
        };
        let e = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap_err();
        assert!(e.to_string().contains(wants), "{e}");
    }
}

#[test]
fn octree_samples_over_the_noise_target_are_traced_again() {
    // Solids on a floor under a uniform sky at 64 rays; the reference traces the same
    // layout (its error tests at 64 rays, as the others') at 8192.
    let scene = common::solids_on_a_floor();
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::new(-0.5, 0.05, -0.5),
        max: Vec3::new(3.5, 2.05, 3.5),
    };
    let octree = OctreeSettings {
        max_level: 1,
        tolerance: 0.2,
        test_rays: Some(64),
        ..Default::default()
    };
    let run = |rays: u32, noise_target: Option<f32>| {
        let grid = under_sky(0.25, rays, noise_target);
        bake_octree(&scene, &bvh, bounds, &grid, &octree, BakeControl::default())
            .unwrap()
            .bake
    };
    let (plain, targeted, reference) = (run(64, None), run(64, Some(0.31)), run(8192, None));
    assert_eq!(plain.volume.positions, targeted.volume.positions);
    assert_eq!(plain.volume.positions, reference.volume.positions);
    let n = plain.volume.positions.len();
    assert!(
        targeted.noisy.samples > 0 && targeted.noisy.samples < n / 2,
        "{} of {n}",
        targeted.noisy.samples
    );
    let (changed, before, after) = compare(&plain, &targeted, &reference);
    assert_eq!(changed, targeted.noisy.samples);
    assert!(after < 0.25 * before, "squared error {before} -> {after}");
    assert!(targeted.noise.max < plain.noise.max);
}

/// Over the samples not filled from neighbours (whose neighbours may have been traced
/// again): how many differ between `plain` and `targeted`, and the squared error of
/// those, before and after, against `reference` (only where all three traced the
/// sample where it stands: a moved probe goes where its own rays found the nearest
/// back face, which differs between ray counts).
fn compare(plain: &GridBake, targeted: &GridBake, reference: &GridBake) -> (usize, f64, f64) {
    let coeffs = |b: &GridBake, s: usize| {
        let mut c = [0.0f32; 27];
        b.volume.coefficients.decode_sample(3, s, &mut c);
        c
    };
    let (mut changed, mut before, mut after) = (0, 0.0f64, 0.0f64);
    for s in 0..plain.volume.positions.len() {
        if targeted.volume.validity[s] & validity::DILATED != 0 {
            continue;
        }
        let (a, b, r) = (coeffs(plain, s), coeffs(targeted, s), coeffs(reference, s));
        if a == b {
            continue;
        }
        changed += 1;
        if [plain, targeted, reference]
            .iter()
            .any(|b| b.volume.validity[s] != validity::VALID)
        {
            continue;
        }
        let error = |c: &[f32; 27]| {
            c.iter()
                .zip(&r)
                .map(|(x, y)| ((x - y) as f64).powi(2))
                .sum::<f64>()
        };
        before += error(&a);
        after += error(&b);
    }
    (changed, before, after)
}

/// L2 probes of `rays` rays at `spacing` under a uniform white sky.
fn under_sky(spacing: f32, rays: u32, noise_target: Option<f32>) -> GridSettings {
    GridSettings {
        spacing,
        bands: 3,
        probe: ProbeSettings {
            rays,
            noise_target,
            sky: irv_bake::Sky::Constant(Vec3::ONE),
            ..Default::default()
        },
        ..Default::default()
    }
}
