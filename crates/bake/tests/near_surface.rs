//! Where objects go (issue 27): the doorway room's config-less bake read at points
//! 0.05–0.3 m from floors and both sides of its walls against `trace_points` at 65,536
//! rays; a 0.5 m grid, coarse enough for light to leak, with and without the visibility
//! lattices and with the sun baked and left to the renderer (read with its direct light
//! added as a renderer with exact shadows adds it); and the double-sided variant finding
//! the same probes inside geometry as the single-sided scene.

mod common;

use std::path::Path;
use std::sync::OnceLock;

use common::near_surface::{self, Group, GroupScore};
use irv_bake::control::BakeControl;
use irv_bake::trace::integrator::{DirectLight, Tracer};
use irv_bake::{BakeConfig, Bvh, Scene};
use irv_format::AlignedBytes;
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

fn doorway() -> (Scene, BakeConfig) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&dir.join("doorway-room.gltf")).unwrap();
    let own = BakeConfig::load(&dir.join("doorway-room.toml")).unwrap();
    // What `irv bake` does without a config, under the scene's sky.
    let config = BakeConfig {
        sky: own.sky.clone(),
        base_dir: own.base_dir.clone(),
        ..BakeConfig::default()
    };
    (scene, config)
}

/// A uniform 0.5 m grid (the config-less bake until the octree replaced it): its samples
/// stand on both sides of 0.2 m walls, so what the lattices and the runtime sun do shows.
fn coarse_grid(config: &BakeConfig) -> BakeConfig {
    let mut c = config.clone();
    c.grid.spacing = 0.5;
    c.octree.max_level = 0;
    c
}

/// The points and their reference for the doorway room's bake box, traced once for the
/// tests that read bakes there.
fn doorway_points(
    scene: &Scene,
    config: &BakeConfig,
    bvh: &Bvh,
    tracer: &Tracer<'_>,
) -> &'static (Vec<near_surface::NearPoint>, Vec<[Vec3; 6]>) {
    static POINTS: OnceLock<(Vec<near_surface::NearPoint>, Vec<[Vec3; 6]>)> = OnceLock::new();
    POINTS.get_or_init(|| trace_doorway_points(scene, config, bvh, tracer))
}

fn trace_doorway_points(
    scene: &Scene,
    config: &BakeConfig,
    bvh: &Bvh,
    tracer: &Tracer<'_>,
) -> (Vec<near_surface::NearPoint>, Vec<[Vec3; 6]>) {
    let (bounds, _) = config.bake_box(scene);
    let mut points =
        near_surface::near_surface_points(scene, bvh, tracer, bounds.min, bounds.max, 24, 7);
    points.extend(near_surface::open_space_points(
        bvh, tracer, bounds.min, bounds.max, 16, 11,
    ));
    let reference = near_surface::reference(tracer, &points, 65_536);
    near_surface::assign_sides(&mut points, &reference);
    (points, reference)
}

/// `config`'s bake read trilinearly at `points`, with the direct light it leaves to the
/// renderer added (exact shadows), scored against `reference`.
fn read_bake(
    scene: &Scene,
    config: &BakeConfig,
    bvh: &Bvh,
    points: &[near_surface::NearPoint],
    reference: &[[Vec3; 6]],
) -> Vec<(Group, GroupScore)> {
    let bake = irv_bake::bake(config, scene, BakeControl::default()).unwrap();
    assert_eq!(
        bake.volume().visibility.is_some(),
        config.validity.visibility
    );
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(bake.volume()).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let probe = config.grid_settings(config.sky().unwrap()).probe;
    let direct = Tracer::new(scene, bvh, &probe.sky, probe.path, 0x0e57).with_lights(probe.lights);
    let read: Vec<[Vec3; 6]> = points
        .iter()
        .zip(near_surface::runtime_direct(&direct, points))
        .map(|(p, d)| near_surface::axis_irradiance(&(vol.sample::<9>(p.p, Mode::Trilinear) + d)))
        .collect();
    near_surface::score(points, reference, &read, 0.05)
}

fn group(scores: &[(Group, GroupScore)], g: Group) -> GroupScore {
    match scores.iter().find(|(x, _)| *x == g) {
        Some((_, s)) => *s,
        None => panic!("no {} points: {scores:?}", g.name()),
    }
}

#[test]
fn visibility_keeps_the_sun_on_its_side_of_the_doorway_wall() {
    let (scene, config) = doorway();
    let grid = coarse_grid(&config);
    let bvh = Bvh::build(&scene.triangles);
    let probe = config.grid_settings(config.sky().unwrap()).probe;
    let tracer = Tracer::new(&scene, &bvh, &probe.sky, probe.path, 0x0e57);
    let (points, reference) = doorway_points(&scene, &config, &bvh, &tracer);
    let read = |visibility: bool| {
        let mut c = grid.clone();
        c.validity.visibility = visibility;
        read_bake(&scene, &c, &bvh, points, reference)
    };
    let (with, without) = (read(true), read(false));
    let dark = (
        group(&with, Group::DarkSide),
        group(&without, Group::DarkSide),
    );
    let wall = (group(&with, Group::Wall), group(&without, Group::Wall));
    let floor = (group(&with, Group::Floor), group(&without, Group::Floor));
    assert!(dark.0.points >= 4 && wall.0.points >= 4, "{with:?}");
    // Without lattices light leaks through the wall: several times the reference.
    assert!(dark.1.energy_ratio > 4.0, "{without:?}");
    assert!(wall.1.energy_ratio > 2.0, "{without:?}");
    // With them the excess on the dark side shrinks by at least four times, and the
    // walls and floor read their energy to 10 %.
    assert!(
        dark.0.energy_ratio - 1.0 < 0.25 * (dark.1.energy_ratio - 1.0),
        "dark side {} against {}",
        dark.0.energy_ratio,
        dark.1.energy_ratio
    );
    assert!((wall.0.energy_ratio - 1.0).abs() < 0.1, "{with:?}");
    assert!((floor.0.energy_ratio - 1.0).abs() < 0.1, "{with:?}");
    // Open space is not touched.
    let open = (group(&with, Group::Open), group(&without, Group::Open));
    assert_eq!(open.0, open.1);
}

#[test]
fn leaving_the_sun_to_the_renderer_keeps_its_shadow_edge_off_the_dark_side() {
    let (scene, config) = doorway();
    assert_eq!(config.lights.directional, DirectLight::Runtime);
    let bvh = Bvh::build(&scene.triangles);
    let probe = config.grid_settings(config.sky().unwrap()).probe;
    let tracer = Tracer::new(&scene, &bvh, &probe.sky, probe.path, 0x0e57);
    let (points, reference) = doorway_points(&scene, &config, &bvh, &tracer);
    let grid = coarse_grid(&config);
    let mut baked = grid.clone();
    baked.lights.directional = DirectLight::Baked;
    let (runtime, baked) = (
        read_bake(&scene, &grid, &bvh, points, reference),
        read_bake(&scene, &baked, &bvh, points, reference),
    );
    // Inside the room beside the doorway wall, probes in the sunbeam lit points in its
    // shadow; drawn by the renderer, the beam's edge is exact and the excess at least
    // halves, on the darkest points too.
    let dark = (
        group(&runtime, Group::DarkSide),
        group(&baked, Group::DarkSide),
    );
    assert!(dark.1.energy_ratio > 1.4, "{baked:?}");
    assert!(
        dark.0.energy_ratio - 1.0 < 0.5 * (dark.1.energy_ratio - 1.0),
        "dark side {} against {}",
        dark.0.energy_ratio,
        dark.1.energy_ratio
    );
    assert!(
        dark.0.max_point_ratio - 1.0 < 0.5 * (dark.1.max_point_ratio - 1.0),
        "{runtime:?} against {baked:?}"
    );
    for g in [Group::Floor, Group::Wall, Group::LitSide, Group::Open] {
        let (a, b) = (group(&runtime, g), group(&baked, g));
        assert!(
            a.mean_error <= b.mean_error * 1.05 + 0.01,
            "{}: {a:?} against {b:?}",
            g.name()
        );
    }
}

/// Issue 27's goals where they are absolute, on what `irv bake` does without a config: no
/// point on the dark side of a wall reads more than 1.3 × its reference, and every group
/// reads its energy to 10 %.
#[test]
fn the_config_less_bake_keeps_the_dark_side_dark_and_every_group_within_ten_percent() {
    let (scene, config) = doorway();
    assert!(config.octree_settings().is_some());
    let bvh = Bvh::build(&scene.triangles);
    let probe = config.grid_settings(config.sky().unwrap()).probe;
    let tracer = Tracer::new(&scene, &bvh, &probe.sky, probe.path, 0x0e57);
    let (points, reference) = doorway_points(&scene, &config, &bvh, &tracer);
    let scores = read_bake(&scene, &config, &bvh, points, reference);
    let dark = group(&scores, Group::DarkSide);
    assert!(dark.points >= 4, "{scores:?}");
    assert!(dark.max_point_ratio <= 1.3, "{scores:?}");
    for (g, s) in &scores {
        assert!((s.energy_ratio - 1.0).abs() <= 0.1, "{}: {s:?}", g.name());
    }
}

/// Validity reads a hit's winding, not its material's `doubleSided`: on a grid both bakes
/// hold the same samples and flags; in the octree (whose refinement follows the light,
/// and double-sided surfaces are lit on both sides) every position both trace has the
/// same flags, and as many samples are moved out of the walls.
#[test]
fn the_double_sided_doorway_room_finds_the_same_probes_inside_walls() {
    let (scene, config) = doorway();
    let mut double = scene.clone();
    for m in &mut double.materials {
        m.double_sided = true;
    }
    let bake = |c: &BakeConfig, s: &Scene| irv_bake::bake(c, s, BakeControl::default()).unwrap();
    // Both bakes of `c`, with as many samples moved, filled and left invalid.
    let pair = |c: &BakeConfig, least_relocated: usize| {
        let (single, double) = (bake(c, &scene), bake(c, &double));
        let (a, b) = (single.grid(), double.grid());
        assert!(a.relocated > least_relocated, "{} relocated", a.relocated);
        // Each moved sample says where it was traced (the lattices test segments there).
        assert_eq!(
            (a.traced_at.len(), b.traced_at.len()),
            (a.relocated, b.relocated)
        );
        assert_eq!(
            (a.relocated, a.dilated, a.invalid),
            (b.relocated, b.dilated, b.invalid)
        );
        (a.volume.clone(), b.volume.clone())
    };
    let (a, b) = pair(&coarse_grid(&config), 100);
    assert_eq!(a.validity, b.validity);
    assert_eq!(a.positions, b.positions);

    let (a, b) = pair(&config, 20);
    let flags = |v: &irv_format::VolumeData| {
        v.positions
            .iter()
            .map(|p| p.map(f32::to_bits))
            .zip(v.validity.iter().copied())
            .collect::<std::collections::HashMap<_, _>>()
    };
    let (fa, fb) = (flags(&a), flags(&b));
    let mut shared = 0;
    for (p, f) in &fa {
        if let Some(g) = fb.get(p) {
            assert_eq!(f, g, "{:?}", p.map(f32::from_bits));
            shared += 1;
        }
    }
    assert!(
        shared * 10 >= fa.len() * 9,
        "{shared} of {} shared",
        fa.len()
    );
}
