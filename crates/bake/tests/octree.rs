//! Adaptive octree bakes: the triangle–box test against polygon clipping, culling and
//! refinement on analytic fields (a constant sky, a point light), gradients and band
//! choice; and on the doorway room, where they refine, how accurate they are against the
//! reference tracer, and how many samples they save against a uniform grid.
//!
//! The accuracy measure here is written independently of the baker's: irradiance from
//! the runtime's trilinear interpolation against irradiance of `trace_points` (many
//! rays, other random numbers) in 26 directions, relative to the reference's mean.

mod common;

use common::accuracy::{Reference, errors, irradiance, mean, percentile};

use std::path::Path;
use std::sync::OnceLock;

use irv_bake::control::BakeControl;
use irv_bake::place::grid::GridSettings;
use irv_bake::place::octree::{OctreeBake, OctreeSettings, bake_octree};
use irv_bake::{Aabb, BakeConfig, Bvh, Scene, triangle_overlaps_box};
use irv_format::AlignedBytes;
use irv_format::layout::NO_CHILD;
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

struct Doorway {
    scene: Scene,
    bvh: Bvh,
    bounds: Aabb,
    settings: GridSettings,
}

fn doorway(rays: u32) -> Doorway {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&assets.join("doorway-room.gltf")).unwrap();
    let config = BakeConfig::load(&assets.join("doorway-room.toml")).unwrap();
    let bvh = Bvh::build(&scene.triangles);
    let (bounds, _) = config.bake_box(&scene);
    let mut settings = config.grid_settings(config.sky().unwrap());
    settings.spacing = 0.25;
    settings.probe.rays = rays;
    // The sunbeam's edge in the probes: the sharp change these tests refine at and score
    // against the whole reference.
    settings.probe.lights.directional = irv_bake::trace::integrator::DirectLight::Baked;
    Doorway {
        scene,
        bvh,
        bounds,
        settings,
    }
}

/// An octree bake that must succeed.
fn octree_bake(
    scene: &Scene,
    bvh: &Bvh,
    bounds: Aabb,
    grid: &GridSettings,
    octree: &OctreeSettings,
) -> OctreeBake {
    bake_octree(scene, bvh, bounds, grid, octree, BakeControl::default()).unwrap()
}

fn bake(d: &Doorway, octree: &OctreeSettings) -> OctreeBake {
    octree_bake(&d.scene, &d.bvh, d.bounds, &d.settings, octree)
}

/// Points in the open air of the bake box (not in or at the doorway wall), reproducible.
fn air_points(bounds: Aabb, n: usize) -> Vec<Vec3> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut out = Vec::new();
    while out.len() < n {
        let t = Vec3::new(next(), next(), next());
        let p = bounds.min + t * (bounds.max - bounds.min);
        if (3.9..4.3).contains(&p.z) {
            continue;
        }
        out.push(p);
    }
    out
}

fn reference(d: &Doorway, n: usize, rays: u32) -> Reference {
    let tracer = d.settings.probe.tracer(&d.scene, &d.bvh);
    Reference::trace(&tracer, air_points(d.bounds, n), rays)
}

/// Mean leaf level of the leaves whose centres satisfy `inside`, and how many there are.
fn leaf_levels(v: &irv_format::VolumeData, inside: impl Fn(Vec3) -> bool) -> (f32, usize) {
    let (mut sum, mut n) = (0usize, 0usize);
    for node in v.nodes.iter().filter(|n| n.first_child == NO_CHILD) {
        let lo = Vec3::from_array(v.positions[node.corners[0] as usize]);
        let hi = Vec3::from_array(v.positions[node.corners[7] as usize]);
        if inside((lo + hi) * 0.5) {
            sum += node.level as usize;
            n += 1;
        }
    }
    (sum as f32 / n.max(1) as f32, n)
}

fn threshold(p: Vec3) -> bool {
    (p.x - 3.0).abs() < 0.9 && (3.5..4.7).contains(&p.z) && p.y < 2.4
}

fn open_air(p: Vec3) -> bool {
    p.z > 5.0 && p.y > 0.8
}

fn near_inner_walls(p: Vec3) -> bool {
    p.z < 3.5 && (p.x < 0.4 || p.x > 5.6 || p.z < 0.4 || p.y < 0.4 || p.y > 2.6)
}

/// The doorway room's bakes, shared by the tests that look at them.
struct DoorwayBakes {
    uniform: OctreeBake,
    adaptive: OctreeBake,
    tolerance: f32,
    uniform_errors: Vec<f32>,
    adaptive_errors: Vec<f32>,
    weighted: OctreeBake,
    weighted_errors: Vec<f32>,
}

/// The weighted bake's tolerance: the doorway room's own while its probes held the sun (its
/// config's is 0.1 since, for the field without the sun's edge).
const WEIGHTED_TOLERANCE: f32 = 0.2;

fn doorway_bakes() -> &'static DoorwayBakes {
    static BAKES: OnceLock<DoorwayBakes> = OnceLock::new();
    BAKES.get_or_init(|| {
        let d = doorway(1024);
        let r = reference(&d, 250, 16384);
        let tolerance = 0.08;
        // Per-cell tolerances, so that the tolerance bounds each cell's error.
        let adaptive_settings = OctreeSettings {
            max_level: 3,
            tolerance,
            volume_weight: false,
            ..Default::default()
        };
        // The uniform grid at the finest level: the same lattice, every cell refined.
        let uniform = bake(
            &d,
            &OctreeSettings {
                min_level: 3,
                ..adaptive_settings.clone()
            },
        );
        let adaptive = bake(&d, &adaptive_settings);
        // The default: tolerances weighted by the volume a cell covers.
        let weighted = bake(
            &d,
            &OctreeSettings {
                max_level: 3,
                tolerance: WEIGHTED_TOLERANCE,
                ..Default::default()
            },
        );
        let floor = adaptive_settings.error_floor;
        let uniform_errors = errors(&uniform.bake.volume, &r, floor);
        let adaptive_errors = errors(&adaptive.bake.volume, &r, floor);
        let weighted_errors = errors(&weighted.bake.volume, &r, floor);
        eprintln!(
            "doorway: uniform {} samples, error mean {:.4} p90 {:.4}; adaptive (tolerance {tolerance}) {} samples ({} traced), leaves {:?}, estimated {:.4} / {:.4}, error mean {:.4} p90 {:.4}",
            uniform.bake.probes,
            mean(&uniform_errors),
            percentile(&uniform_errors, 0.9),
            adaptive.bake.probes,
            adaptive.traced_samples,
            adaptive.leaves_per_level,
            adaptive.error_mean,
            adaptive.error_max,
            mean(&adaptive_errors),
            percentile(&adaptive_errors, 0.9),
        );
        DoorwayBakes {
            uniform,
            adaptive,
            weighted,
            tolerance,
            uniform_errors,
            adaptive_errors,
            weighted_errors,
        }
    })
}

#[test]
fn the_doorway_octree_refines_at_the_threshold_and_walls_and_stays_coarse_in_open_air() {
    let b = doorway_bakes();
    let v = &b.adaptive.bake.volume;
    let (at_threshold, n_threshold) = leaf_levels(v, threshold);
    let (at_walls, n_walls) = leaf_levels(v, near_inner_walls);
    let (in_air, n_air) = leaf_levels(v, open_air);
    eprintln!(
        "mean leaf level: threshold {at_threshold:.2} ({n_threshold} leaves), inner walls {at_walls:.2} ({n_walls}), open air {in_air:.2} ({n_air})"
    );
    assert!(at_threshold >= 2.5, "threshold {at_threshold}");
    assert!(at_walls >= 2.0, "walls {at_walls}");
    assert!(in_air <= 1.0, "open air {in_air}");
    // The finest cells are 0.24 m: the open air outside (2 x 1.2 x 5.8 m) would hold
    // hundreds of them.
    assert!(n_air <= 40, "{n_air} leaves in the open air");
}

#[test]
fn doorway_interpolation_error_against_the_reference_stays_within_the_tolerance() {
    let b = doorway_bakes();
    let p90 = percentile(&b.adaptive_errors, 0.9);
    assert!(
        p90 <= b.tolerance,
        "90th percentile {p90} over tolerance {}",
        b.tolerance
    );
    // The bake's own estimate is of the same kind (it is measured on points it traced).
    assert!(b.adaptive.error_max <= b.tolerance);
    assert!(b.adaptive.error_mean > 0.0);
}

#[test]
fn the_doorway_octree_matches_the_finest_grid_with_a_quarter_of_the_samples() {
    let b = doorway_bakes();
    let u = mean(&b.uniform_errors);
    let nu = b.uniform.bake.probes;
    for (name, bake, errors) in [
        ("per-cell tolerance", &b.adaptive, &b.adaptive_errors),
        ("volume-weighted", &b.weighted, &b.weighted_errors),
    ] {
        let (a, na) = (mean(errors), bake.bake.probes);
        eprintln!("uniform {nu} samples error {u:.4}; {name} {na} samples error {a:.4}");
        // Issue 28's goal: with the probes' noise gone (and a reference clean enough to
        // see the interpolation error under it), at most 1.1 x the grid's error.
        assert!(4 * na <= nu, "{name}: {na} samples against {nu}");
        assert!(a <= 1.1 * u, "{name}: error {a} against the grid's {u}");
    }
    // Weighting spends the samples where a cell's error reaches many query points: the
    // coarse cells in the open air are refined further than per-cell tolerances do.
    let in_air = |v| leaf_levels(v, open_air).0;
    assert!(
        in_air(&b.weighted.bake.volume) > in_air(&b.adaptive.bake.volume),
        "open air: weighted {} against per-cell {}",
        in_air(&b.weighted.bake.volume),
        in_air(&b.adaptive.bake.volume)
    );
}

/// Clips a polygon to the half space `n · p <= d` (Sutherland–Hodgman).
fn clip(poly: &[Vec3], n: Vec3, d: f32) -> Vec<Vec3> {
    let mut out = Vec::new();
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let (da, db) = (n.dot(a) - d, n.dot(b) - d);
        if da <= 0.0 {
            out.push(a);
        }
        if (da < 0.0) != (db < 0.0) && da != db {
            out.push(a + (b - a) * (da / (da - db)));
        }
    }
    out
}

/// The triangle clipped to the box grown by `margin`: empty when they do not meet.
fn clipped(tri: [Vec3; 3], centre: Vec3, half: Vec3, margin: f32) -> Vec<Vec3> {
    let mut poly = tri.to_vec();
    for a in 0..3 {
        let mut n = Vec3::ZERO;
        n[a] = 1.0;
        for (sign, bound) in [(1.0, centre[a] + half[a]), (-1.0, -(centre[a] - half[a]))] {
            if !poly.is_empty() {
                poly = clip(&poly, n * sign, bound + margin);
            }
        }
    }
    poly
}

fn rng(mut state: u64) -> impl FnMut() -> f32 {
    move || {
        state = irv_bake::trace::integrator::hash64(state);
        (state >> 40) as f32 / (1u64 << 24) as f32
    }
}

#[test]
fn the_triangle_box_test_agrees_with_clipping() {
    let mut r = rng(7);
    let (mut overlaps, mut misses) = (0, 0);
    for _ in 0..20_000 {
        let mut v = || Vec3::new(r(), r(), r()) * 4.0 - 2.0;
        let tri = [v(), v(), v()];
        let centre = v() * 0.5;
        let half = Vec3::new(r(), r(), r()) * 0.8 + 0.05;
        let want = !clipped(tri, centre, half, 0.0).is_empty();
        // Within rounding of touching the answer is ambiguous either way: skip those.
        let meets = |margin: f32| !clipped(tri, centre, half, margin).is_empty();
        if meets(1e-4) != want || meets(-1e-4) != want {
            continue;
        }
        assert_eq!(
            triangle_overlaps_box(tri, centre, half),
            want,
            "{tri:?} against {centre} ± {half}"
        );
        if want {
            overlaps += 1;
        } else {
            misses += 1;
        }
    }
    // Both answers are exercised often.
    assert!(overlaps > 2000 && misses > 2000, "{overlaps} / {misses}");
}

#[test]
fn bvh_box_queries_agree_with_brute_force() {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&assets.join("open-yard.gltf")).unwrap();
    let bvh = Bvh::build(&scene.triangles);
    let mut r = rng(11);
    let mut hits = 0;
    for _ in 0..3000 {
        let c = Vec3::new(r() * 40.0 - 20.0, r() * 6.0 - 0.5, r() * 40.0 - 20.0);
        let half = Vec3::new(r(), r(), r()) * 1.5 + 0.01;
        let brute = scene
            .triangles
            .iter()
            .any(|t| triangle_overlaps_box(t.p, c, half));
        assert_eq!(bvh.overlaps_box(c - half, c + half), brute, "{c} ± {half}");
        hits += brute as usize;
    }
    assert!(hits > 300, "{hits}");
}

fn settings(rays: u32, bounces: u32, sky: Vec3) -> GridSettings {
    GridSettings {
        spacing: 0.25,
        bands: 3,
        probe: irv_bake::trace::probe::ProbeSettings {
            rays,
            sky: irv_bake::Sky::Constant(sky),
            path: irv_bake::trace::integrator::PathSettings {
                bounces,
                ..Default::default()
            },
            ..Default::default()
        },
        ..Default::default()
    }
}

#[test]
fn a_constant_field_is_culled_back_to_its_root_cells() {
    // A ground plane 1 km below a 2 m box under a constant sky: the lighting is the same
    // everywhere in the box. The depth heuristic (any finite depth) makes the bake look
    // down to the finest level; the error test finds nothing and culling removes it all.
    let mut scene = common::ground_plane(40_000.0, 0.5);
    for t in &mut scene.triangles {
        for p in &mut t.p {
            p.y -= 1000.0;
        }
    }
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(2.0),
    };
    let grid = settings(64, 1, Vec3::new(1.0, 1.5, 2.0));
    let octree = OctreeSettings {
        max_level: 3,
        depth_ratio: 1e9,
        gradient_threshold: 0.0,
        ..Default::default()
    };
    let run = |octree: &OctreeSettings| octree_bake(&scene, &bvh, bounds, &grid, octree);
    let culled = run(&octree);
    // Root cells of 0.25 m × 8 = 2 m: one root cell.
    assert_eq!(culled.bake.volume.root_dims, [1, 1, 1]);
    assert_eq!(culled.leaves_per_level, vec![1, 0, 0, 0]);
    assert_eq!(culled.bake.probes, 8);
    // Everything down to level 3 (0.25 m) was looked at: 9³ lattice points.
    assert_eq!(culled.traced_samples, 9 * 9 * 9);
    assert!(culled.error_max < 1e-3, "{}", culled.error_max);
    let kept = run(&OctreeSettings {
        cull: false,
        ..octree.clone()
    });
    assert_eq!(kept.leaves_per_level, vec![0, 0, 0, 512]);
    assert_eq!(kept.bake.probes, 9 * 9 * 9);
    // min_level holds the tree down however uniform the field.
    let held = run(&OctreeSettings {
        min_level: 2,
        ..octree
    });
    assert_eq!(held.leaves_per_level, vec![0, 0, 64, 0]);
}

/// A point light of intensity `i` at `light` over an empty volume: each sample's SH is
/// the delta `i/d²` towards the light, exactly (0 bounces, no geometry).
fn point_light(light: Vec3, i: f32) -> Scene {
    let mut scene = common::emitter_scene(1.0, 1.0);
    scene.triangles.clear();
    scene.lights.push(irv_bake::scene::Light::Point {
        position: light,
        intensity: Vec3::splat(i),
        range: None,
    });
    scene
}

/// Relative RMS irradiance error over 26 directions against the analytic delta.
fn analytic_error(vol: &Volume<'_>, p: Vec3, light: Vec3, i: f32, mode: Mode) -> f32 {
    let to = light - p;
    let basis = irv_sh::basis::eval_basis_fixed::<9>(to.normalize());
    let mut want = [Vec3::ZERO; 9];
    for (k, w) in want.iter_mut().enumerate() {
        *w = Vec3::splat(i / to.length_squared() * basis[k]);
    }
    let want = irradiance(&want);
    let got = irradiance(&vol.sample::<9>(p, mode).coeffs);
    let mean = want.iter().map(|v| v.x).sum::<f32>() / 26.0;
    let sq = got
        .iter()
        .zip(&want)
        .map(|(g, w)| (g.x - w.x).powi(2))
        .sum::<f32>()
        / 26.0;
    sq.sqrt() / mean
}

fn unit_box() -> Aabb {
    Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(2.0),
    }
}

#[test]
fn a_point_light_is_refined_near_the_light_and_interpolated_within_the_tolerance() {
    // A 4 m box, the light 2 m above it: 1/d² changes 4x from bottom to top.
    let light = Vec3::new(2.0, 6.0, 2.0);
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(4.0),
    };
    let scene = point_light(light, 50.0);
    let bvh = Bvh::build(&scene.triangles);
    let tolerance = 0.06;
    // Per-cell tolerances: the tolerance bounds each cell's error.
    let octree = OctreeSettings {
        max_level: 4,
        tolerance,
        volume_weight: false,
        error_floor: 0.0,
        ..Default::default()
    };
    let grid = settings(16, 0, Vec3::ZERO);
    let o = octree_bake(&scene, &bvh, bounds, &grid, &octree);
    let v = &o.bake.volume;
    let (top, _) = leaf_levels(v, |p| p.y > 3.0);
    let (bottom, _) = leaf_levels(v, |p| p.y < 1.0);
    eprintln!(
        "point light: {} samples, leaves {:?}, mean level top {top:.2}, bottom {bottom:.2}",
        o.bake.probes, o.leaves_per_level
    );
    assert!(top >= bottom + 1.0, "top {top}, bottom {bottom}");
    assert!(o.bake.probes < 17 * 17 * 17 / 2, "{}", o.bake.probes);
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(v).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let mut r = rng(5);
    let e: Vec<f32> = (0..2000)
        .map(|_| {
            let p = Vec3::new(r(), r(), r()) * 4.0;
            analytic_error(&vol, p, light, 50.0, Mode::Trilinear)
        })
        .collect();
    eprintln!(
        "error against the analytic field: mean {:.4}, p90 {:.4}, max {:.4}",
        mean(&e),
        percentile(&e, 0.9),
        percentile(&e, 1.0)
    );
    assert!(
        percentile(&e, 0.9) <= tolerance,
        "p90 {}",
        percentile(&e, 0.9)
    );
    assert!(mean(&e) <= 0.5 * tolerance, "mean {}", mean(&e));
}

/// `surface_tolerance` holds the cells near geometry to their own bound: over a small
/// tile under a point light (the field exact above the tile, which shadows only what is
/// under it) the error falls to about that bound, while a loose `tolerance` keeps the
/// rest of the volume coarse.
#[test]
fn the_surface_tolerance_refines_beside_geometry() {
    let light = Vec3::new(1.1, 2.3, 1.1);
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(4.0),
    };
    let mut scene = point_light(light, 50.0);
    scene.triangles = common::emitter_scene(0.3, 0.3).triangles;
    for t in &mut scene.triangles {
        for p in &mut t.p {
            *p += Vec3::new(1.1, 0.0, 1.1);
        }
    }
    scene.materials[0].emissive = Vec3::ZERO;
    let bvh = Bvh::build(&scene.triangles);
    let grid = settings(16, 0, Vec3::ZERO);
    let bake = |surface_tolerance| {
        let octree = OctreeSettings {
            max_level: 4,
            tolerance: 0.3,
            volume_weight: false,
            error_floor: 0.0,
            surface_tolerance,
            // Only the error tests: cells holding the tile are not forced deeper.
            geometry: false,
            ..Default::default()
        };
        let o = octree_bake(&scene, &bvh, bounds, &grid, &octree);
        let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(&o.bake.volume).unwrap());
        (o, bytes)
    };
    let surface_tolerance = 0.03;
    let (plain, plain_bytes) = bake(None);
    let (near, near_bytes) = bake(Some(surface_tolerance));
    // Beside the tile, within half a metre of its edge and above its plane (out of its
    // shadow), and in the air far from it.
    let mut r = rng(11);
    let (lo, hi) = (Vec3::new(1.3, 0.35, 0.95), Vec3::new(1.8, 0.85, 1.25));
    let beside: Vec<Vec3> = (0..400)
        .map(|_| lo + (hi - lo) * Vec3::new(r(), r(), r()))
        .collect();
    let air: Vec<Vec3> = (0..400)
        .map(|_| Vec3::new(2.5 + 1.5 * r(), 2.5 + 1.5 * r(), 2.5 + 1.5 * r()))
        .collect();
    let errors = |bytes: &AlignedBytes, points: &[Vec3]| -> Vec<f32> {
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        points
            .iter()
            .map(|&p| analytic_error(&vol, p, light, 50.0, Mode::Trilinear))
            .collect()
    };
    let (plain_beside, near_beside) = (errors(&plain_bytes, &beside), errors(&near_bytes, &beside));
    let (plain_air, near_air) = (errors(&plain_bytes, &air), errors(&near_bytes, &air));
    let (level_plain, _) = leaf_levels(&plain.bake.volume, |p| {
        p.cmpge(lo).all() && p.cmple(hi).all()
    });
    let (level_near, _) = leaf_levels(&near.bake.volume, |p| {
        p.cmpge(lo).all() && p.cmple(hi).all()
    });
    eprintln!(
        "tile: {} samples plain, {} with the surface tolerance; leaf level beside the tile {level_plain:.2} / {level_near:.2}; error there mean {:.4} / {:.4}, max {:.4} / {:.4}; in the air mean {:.4} / {:.4}",
        plain.bake.probes,
        near.bake.probes,
        mean(&plain_beside),
        mean(&near_beside),
        percentile(&plain_beside, 1.0),
        percentile(&near_beside, 1.0),
        mean(&plain_air),
        mean(&near_air),
    );
    assert!(
        level_near >= level_plain + 0.5,
        "{level_near} against {level_plain}"
    );
    assert!(
        mean(&near_beside) <= surface_tolerance,
        "mean {} beside the tile",
        mean(&near_beside)
    );
    assert!(mean(&near_beside) < 0.5 * mean(&plain_beside));
    // Away from the tile the loose tolerance still holds sway.
    assert!(mean(&near_air) > 0.5 * mean(&plain_air));
    assert!(near.bake.probes < 17 * 17 * 17 / 2, "{}", near.bake.probes);
}

#[test]
fn octree_gradients_are_shared_stored_where_they_help_and_make_tricubic_better() {
    let light = Vec3::new(1.0, 2.6, 1.0);
    let scene = point_light(light, 50.0);
    let bvh = Bvh::build(&scene.triangles);
    let octree = OctreeSettings {
        max_level: 2,
        tolerance: 0.05,
        error_floor: 0.0,
        ..Default::default()
    };
    let mut grid = settings(16, 0, Vec3::ZERO);
    // h = the cell size: most ± evaluations are lattice neighbours, already traced.
    grid.gradient_step = Some(1.0);
    let o = octree_bake(&scene, &bvh, unit_box(), &grid, &octree);
    eprintln!(
        "gradients: {} stored, {} dropped, {} evaluations shared",
        o.gradient_samples, o.gradients_dropped, o.gradient_shared
    );
    let g = o.bake.volume.gradients.as_ref().expect("gradients");
    assert_eq!(g.samples.len(), o.gradient_samples);
    let evaluations = 6 * (o.gradient_samples + o.gradients_dropped);
    assert!(
        2 * o.gradient_shared > evaluations,
        "{} of {evaluations}",
        o.gradient_shared
    );
    // A small step: the gradients approach the analytic ones.
    grid.gradient_step = Some(0.05);
    let o = octree_bake(&scene, &bvh, unit_box(), &grid, &octree);
    let v = &o.bake.volume;
    let g = v.gradients.as_ref().expect("gradients");
    assert!(
        o.gradient_samples > 0 && o.gradients_dropped > 0,
        "{} / {}",
        o.gradient_samples,
        o.gradients_dropped
    );
    let y00 = 0.5 / std::f32::consts::PI.sqrt();
    for (k, &s) in g.samples.iter().enumerate() {
        let p = Vec3::from_array(v.positions[s as usize]);
        let to = light - p;
        let d2 = to.length_squared();
        let want = to * (2.0 * 50.0 * y00 / (d2 * d2));
        for axis in 0..3 {
            let got = g.values[k * 81 + (axis * 9) * 3];
            assert!(
                (got - want[axis]).abs() <= 0.02 * want.length(),
                "sample {s} at {p}, axis {axis}: {got} vs {}",
                want[axis]
            );
        }
    }
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(v).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let mut r = rng(6);
    let (mut tri, mut cubic) = (0.0, 0.0);
    for _ in 0..1000 {
        let p = Vec3::new(r(), r(), r()) * 2.0;
        tri += analytic_error(&vol, p, light, 50.0, Mode::Trilinear);
        cubic += analytic_error(&vol, p, light, 50.0, Mode::Tricubic);
    }
    eprintln!(
        "mean error: trilinear {:.4}, tricubic {:.4}",
        tri / 1000.0,
        cubic / 1000.0
    );
    assert!(cubic < 0.7 * tri, "tricubic {cubic} vs trilinear {tri}");
}

#[test]
fn the_band_count_follows_the_target_error() {
    let run = |scene: &Scene, target: Option<f32>| {
        let bvh = Bvh::build(&scene.triangles);
        let octree = OctreeSettings {
            max_level: 1,
            band_target: target,
            ..Default::default()
        };
        let grid = settings(64, 0, Vec3::ONE);
        octree_bake(scene, &bvh, unit_box(), &grid, &octree)
    };
    // A constant sky has nothing above L0.
    let mut sky = common::emitter_scene(1.0, 100.0);
    sky.triangles.clear();
    let o = run(&sky, Some(0.01));
    // (What is left above L0 is the 64-direction quadrature's error.)
    assert!(o.band_errors[0] < 0.005, "{:?}", o.band_errors);
    assert_eq!(o.bake.volume.bands, 1);
    assert_eq!(o.baked_bands, 3);
    // A point light (and the sky) is a delta: every band matters, L1 most.
    let light = point_light(Vec3::new(1.0, 2.6, 1.0), 50.0);
    let o = run(&light, None);
    let e = &o.band_errors;
    assert!(e[0] > e[1] && e[1] > e[2] && e[2] == 0.0, "{e:?}");
    assert_eq!(o.bake.volume.bands, 3);
    let loose = run(&light, Some(e[1] * 1.01));
    assert_eq!(loose.bake.volume.bands, 2);
    assert_eq!(
        loose.bake.volume.coefficients.sample_count(2),
        loose.bake.probes
    );
}

#[test]
fn each_heuristic_refines_on_its_own_threshold() {
    // A point light 2 m above a 4 m box; the error test is switched off by a huge
    // tolerance and culling, so only the heuristic under test refines.
    let light = Vec3::new(2.0, 6.0, 2.0);
    let scene = point_light(light, 50.0);
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(4.0),
    };
    let grid = settings(16, 0, Vec3::ZERO);
    let quiet = OctreeSettings {
        max_level: 3,
        tolerance: 1e6,
        error_floor: 0.0,
        geometry: false,
        depth_ratio: 0.0,
        gradient_threshold: 0.0,
        cull: false,
        ..Default::default()
    };
    let run = |o: &OctreeSettings| octree_bake(&scene, &bvh, bounds, &grid, o);
    assert_eq!(run(&quiet).leaves_per_level, vec![8, 0, 0, 0]);
    // Irradiance changes across an edge: large near the light, small far from it. A
    // threshold between the two refines the top and leaves the bottom coarse.
    let o = run(&OctreeSettings {
        gradient_threshold: 0.3,
        ..quiet.clone()
    });
    let v = &o.bake.volume;
    let (top, _) = leaf_levels(v, |p| p.y > 3.0);
    let (bottom, _) = leaf_levels(v, |p| p.y < 1.0);
    assert!(top > bottom, "edge change: top {top}, bottom {bottom}");
    let o = run(&OctreeSettings {
        gradient_threshold: 100.0,
        ..quiet.clone()
    });
    assert_eq!(o.leaves_per_level, vec![8, 0, 0, 0]);
    // A floor slab inside the box: only the cells it crosses are refined.
    let mut floor = common::ground_plane(3.0, 0.5);
    for t in &mut floor.triangles {
        for p in &mut t.p {
            *p += Vec3::new(2.0, 1.3, 2.0);
        }
    }
    floor.lights = scene.lights.clone();
    let floor_bvh = Bvh::build(&floor.triangles);
    let o = octree_bake(
        &floor,
        &floor_bvh,
        bounds,
        &grid,
        &OctreeSettings {
            geometry: true,
            ..quiet.clone()
        },
    );
    let v = &o.bake.volume;
    let (at, n_at) = leaf_levels(v, |p| {
        (p.y - 1.3).abs() < 0.25 && (p.x - 2.0).abs() < 1.3 && (p.z - 2.0).abs() < 1.3
    });
    let (away, _) = leaf_levels(v, |p| p.y > 3.0);
    assert!(
        n_at > 0 && at == 3.0 && away == 0.0,
        "geometry: at {at} ({n_at}), away {away}"
    );
    assert!(v.nodes.iter().any(|n| n.flags & 1 != 0));
    // Harmonic mean depth: below 1x the cell size only near the slab.
    let o = octree_bake(
        &floor,
        &floor_bvh,
        bounds,
        &grid,
        &OctreeSettings {
            depth_ratio: 1.0,
            ..quiet
        },
    );
    let v = &o.bake.volume;
    let (near, _) = leaf_levels(v, |p| {
        (p.y - 1.3).abs() < 0.5 && (p.x - 2.0).abs() < 1.0 && (p.z - 2.0).abs() < 1.0
    });
    let (far, _) = leaf_levels(v, |p| p.y > 3.0);
    assert!(near > far, "depth: near {near}, far {far}");
}

#[test]
fn bad_octree_settings_are_errors_not_panics() {
    let scene = point_light(Vec3::new(0.0, 5.0, 0.0), 1.0);
    let bvh = Bvh::build(&scene.triangles);
    let grid = settings(4, 0, Vec3::ZERO);
    let huge = Aabb {
        min: Vec3::splat(-1e6),
        max: Vec3::splat(1e6),
    };
    let cases = [
        (
            unit_box(),
            OctreeSettings {
                max_level: 0,
                ..Default::default()
            },
            "max_level",
        ),
        (
            unit_box(),
            OctreeSettings {
                max_level: 9,
                ..Default::default()
            },
            "max_level",
        ),
        (
            unit_box(),
            OctreeSettings {
                min_level: 4,
                max_level: 3,
                ..Default::default()
            },
            "min_level",
        ),
        (
            unit_box(),
            OctreeSettings {
                tolerance: 0.0,
                ..Default::default()
            },
            "tolerance",
        ),
        (
            unit_box(),
            OctreeSettings {
                error_floor: f32::NAN,
                ..Default::default()
            },
            "error_floor",
        ),
        (
            huge,
            OctreeSettings {
                max_level: 1,
                ..Default::default()
            },
            "raise the spacing",
        ),
    ];
    for (bounds, octree, want) in cases {
        let e = bake_octree(&scene, &bvh, bounds, &grid, &octree, BakeControl::default())
            .err()
            .unwrap_or_else(|| panic!("{octree:?} was accepted"));
        assert!(e.to_string().contains(want), "{e} should mention {want}");
    }
}

/// A noisy bake (rays tracing their own paths, 32 of them, at 0.5 m): with the noise
/// margin the error test stops refining what only the samples' noise makes differ, so
/// the tree is smaller at the same tolerance, and the bake reports that noise.
#[test]
fn the_noise_margin_leaves_noise_unrefined() {
    let mut d = doorway(32);
    d.settings.spacing = 0.5;
    d.settings.probe.cache.enabled = false;
    d.settings.probe.light_samples_per_ray = 0.0;
    let with = |noise_margin: f32| {
        bake(
            &d,
            &OctreeSettings {
                max_level: 2,
                tolerance: 0.05,
                gradient_threshold: 0.0,
                noise_margin,
                ..Default::default()
            },
        )
    };
    let (plain, margin) = (with(0.0), with(1.0));
    eprintln!(
        "noisy doorway: {} samples without the margin, {} with; noise mean {:.4} max {:.4}; error beyond noise mean {:.4}, plain {:.4}",
        plain.bake.probes,
        margin.bake.probes,
        margin.bake.noise.mean,
        margin.bake.noise.max,
        margin.error_mean,
        plain.error_mean
    );
    assert!(margin.bake.noise.mean > 0.01, "{:?}", margin.bake.noise);
    assert!(
        margin.bake.probes * 10 < plain.bake.probes * 9,
        "{} against {} samples",
        margin.bake.probes,
        plain.bake.probes
    );
    assert!(margin.error_mean < plain.error_mean);
}

#[test]
fn the_cornell_octree_refines_at_the_blocks_lamp_and_floor_not_in_the_air() {
    // The scene's own layout (`assets/scenes/cornell-box.toml`) at fewer rays: with the
    // radiance cache and light samples their noise is small next to the lighting.
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&assets.join("cornell-box.gltf")).unwrap();
    let config = BakeConfig::load(&assets.join("cornell-box.toml")).unwrap();
    let bvh = Bvh::build(&scene.triangles);
    let (bounds, _) = config.bake_box(&scene);
    let mut settings = config.grid_settings(config.sky().unwrap());
    settings.probe.rays = 256;
    let octree = config
        .octree_settings()
        .expect("the Cornell box bakes an octree");
    let o = octree_bake(&scene, &bvh, bounds, &settings, &octree);
    let v = &o.bake.volume;
    // The two blocks stand on the floor in the middle (the taller 3.3 m high) and cast
    // the scene's shadows; above them, under the ceiling lamp, the light is smooth.
    let (blocks, n_blocks) = leaf_levels(v, |p| {
        p.y < 3.3 && (1.0..4.5).contains(&p.x) && (0.5..4.7).contains(&p.z)
    });
    let (above, n_above) = leaf_levels(v, |p| p.y > 4.0);
    // Under the lamp (the bake box's top 0.5 m, which ends short of the ceiling) and
    // over the floor (its shadows) the light changes within a cell; in the air above the
    // blocks, away from walls and lamp, it does not.
    let (lo, hi) = (bounds.min, bounds.max);
    let (lamp, n_lamp) = leaf_levels(v, |p| {
        hi.y - p.y < 0.5 && (p.x - 2.78).abs() < 0.8 && (p.z - 2.78).abs() < 0.8
    });
    let (floor, n_floor) = leaf_levels(v, |p| p.y - lo.y < 0.35);
    let (air, n_air) = leaf_levels(v, |p| {
        let wall = (p - lo).min_element().min((hi - p).min_element());
        p.y > 3.5 && wall > 0.8
    });
    eprintln!(
        "cornell: mean leaf level under the lamp {lamp:.2} ({n_lamp}), on the floor {floor:.2} ({n_floor}), in the air above the blocks {air:.2} ({n_air})"
    );
    assert!(lamp >= air + 0.5, "lamp {lamp}, air {air}");
    assert!(floor >= air + 0.5, "floor {floor}, air {air}");
    eprintln!(
        "cornell: {} samples, leaves {:?}; mean leaf level at the blocks {blocks:.2} ({n_blocks}), above them {above:.2} ({n_above})",
        o.bake.probes, o.leaves_per_level
    );
    assert!(blocks >= above + 0.5, "blocks {blocks}, above {above}");
    // Not everywhere: under a third of the finest grid's samples (the same lattice).
    let fine = 1u32 << octree.max_level;
    let finest: u32 = (0..3)
        .map(|a| (bounds.max[a] - bounds.min[a]) / (settings.spacing * fine as f32))
        .map(|cells| cells.round() as u32 * fine + 1)
        .product();
    assert!(
        3 * o.bake.probes < finest as usize,
        "{} of {finest}",
        o.bake.probes
    );
}

#[test]
fn error_tests_at_fewer_rays_keep_samples_traced_at_the_probes_rays() {
    // A box with a near point light: the light changes enough to refine.
    let scene = point_light(Vec3::new(1.0, 2.6, 1.0), 50.0);
    let bvh = Bvh::build(&scene.triangles);
    let grid = settings(64, 0, Vec3::ZERO);
    let bake = |test_rays| {
        let octree = OctreeSettings {
            max_level: 2,
            tolerance: 0.05,
            test_rays,
            ..Default::default()
        };
        octree_bake(&scene, &bvh, unit_box(), &grid, &octree)
    };
    let (once, twice) = (bake(None), bake(Some(16)));
    let coefficients = |o: &OctreeBake| match &o.bake.volume.coefficients {
        irv_format::Coefficients::F32(c) => c.clone(),
        _ => panic!("f32 coefficients"),
    };
    let width = 27;
    let once_at: std::collections::HashMap<[u32; 3], usize> = once
        .bake
        .volume
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| (p.map(f32::to_bits), i))
        .collect();
    let (a, b) = (coefficients(&once), coefficients(&twice));
    let mut same = 0;
    for (j, p) in twice.bake.volume.positions.iter().enumerate() {
        let Some(&i) = once_at.get(&p.map(f32::to_bits)) else {
            continue;
        };
        // Samples traced where they stand (not moved, not filled in).
        if once.bake.volume.validity[i] != irv_format::layout::validity::VALID
            || twice.bake.volume.validity[j] != irv_format::layout::validity::VALID
        {
            continue;
        }
        assert_eq!(
            a[i * width..(i + 1) * width],
            b[j * width..(j + 1) * width],
            "sample at {p:?}"
        );
        same += 1;
    }
    assert!(same > 50, "{same} samples in common");
}
