//! Numerical stress cases for the baker (issue 9): volumes far from the origin, cells
//! from 1 mm to 1 km, thin walls, huge and tiny triangles, octrees at the deepest level
//! the baker allows. Each case states what it checks and the bound it holds.
//!
//! Most use the white furnace (a closed diffuse enclosure of albedo a emitting E, whose
//! radiance after B bounces is E·(1 + a + … + a^B) everywhere, whatever its shape and
//! size, `integrator.rs`): any ray that leaks out through a wall sees the black sky and
//! darkens it, any lost precision in placing hit points or probes shows as a bias.

mod common;

use irv_bake::control::BakeControl;
use irv_bake::place::grid::{GridSettings, bake_grid};
use irv_bake::place::octree::{OctreeSettings, bake_octree};
use irv_bake::trace::probe::{PathSettings, ProbeSettings};
use irv_bake::{Aabb, Bvh, Scene, Sky, Triangle};
use irv_format::AlignedBytes;
use irv_format::layout::validity;
use irv_runtime::{Mode, Volume};
use irv_sh::glam::{Vec2, Vec3};

use common::gltf::{QUAD, load};

const ALBEDO: f32 = 0.6;
const EMISSION: f32 = 1.5;
const BOUNCES: u32 = 2;
/// L0 of the furnace's radiance after `BOUNCES` bounces (`∫ Y00 = 2√π`).
const FURNACE_L0: f32 = 2.0 * 1.772_453_9 * EMISSION * (1.0 + ALBEDO + ALBEDO * ALBEDO);

fn settings(spacing: f32, rays: u32) -> GridSettings {
    GridSettings {
        spacing,
        bands: 3,
        probe: ProbeSettings {
            rays,
            sky: Sky::Constant(Vec3::ZERO),
            seed: 5,
            path: PathSettings {
                bounces: BOUNCES,
                // Roulette would only add variance to a test of bias.
                russian_roulette_from: BOUNCES + 1,
                firefly_clamp: None,
            },
            ..Default::default()
        },
        ..Default::default()
    }
}

fn moved(mut scene: Scene, by: Vec3) -> Scene {
    for t in &mut scene.triangles {
        for p in &mut t.p {
            *p += by;
        }
    }
    scene.bounds.min += by;
    scene.bounds.max += by;
    scene
}

/// Bakes a grid of `spacing` over `bounds` and returns each valid probe's L0 (red) over
/// the furnace's, with the count of probes marked invalid and the bake's warnings.
fn furnace_ratios(
    scene: &Scene,
    bounds: Aabb,
    spacing: f32,
    rays: u32,
) -> (Vec<f32>, usize, Vec<String>) {
    let bvh = Bvh::build(&scene.triangles);
    let bake = bake_grid(
        scene,
        &bvh,
        bounds,
        &settings(spacing, rays),
        BakeControl::default(),
    )
    .unwrap();
    let v = &bake.volume;
    let per = 3 * (v.bands as usize).pow(2);
    let mut coeffs = vec![0.0f32; per];
    let mut ratios = Vec::new();
    for s in 0..v.positions.len() {
        v.coefficients.decode_sample(v.bands as u32, s, &mut coeffs);
        assert!(
            coeffs.iter().all(|c| c.is_finite()),
            "probe {s}: {coeffs:?}"
        );
        if v.validity[s] == validity::VALID {
            ratios.push(coeffs[0] / FURNACE_L0);
        }
    }
    (ratios, bake.invalid, bake.warnings)
}

fn assert_furnace(name: &str, ratios: &[f32], tolerance: f32) {
    let mean = ratios.iter().sum::<f32>() / ratios.len() as f32;
    let worst = ratios
        .iter()
        .map(|r| (r - 1.0).abs())
        .fold(0.0f32, f32::max);
    println!(
        "{name}: {} probes, L0 / furnace mean {mean:.5}, worst {worst:.5}",
        ratios.len()
    );
    assert!(!ratios.is_empty(), "{name}: no valid probe");
    assert!(
        worst <= tolerance,
        "{name}: a probe's L0 is off the furnace's by {worst} (> {tolerance})"
    );
}

/// The furnace's own Monte Carlo spread at 256 rays, 2 bounces: the per-probe relative
/// error of `integrator.rs`'s test is ~1 % at 2048 rays; the tolerances below allow 4 %
/// at 256 (√8 ≈ 2.8x the noise) plus nothing for geometry.
const FURNACE_TOLERANCE: f32 = 0.04;

#[test]
fn a_volume_1e5_m_from_the_origin_bakes_like_one_at_it() {
    // Checks: the same 3 m furnace room baked at the origin and 10^5 m away along a
    // diagonal, where f32 positions are quantised to 8 mm: ray origins offset in ULPs
    // must still stay inside the room, the watertight intersection must not let rays
    // through the shared edges of the walls' triangles.
    // Bound: every probe within the furnace tolerance, 4 % (Monte Carlo only: a leak
    // through a wall would darken the probes near it by the leaked fraction), no probe
    // marked invalid, and the far room's probes equal to the origin's within the same
    // tolerance. The offsets there are 2 m, which the bake reports as a warning (more
    // than 1/8 of the spacing: surfaces closer than that would leak, a room lower than
    // that); so does it at 10^6 m, where they are 16 m; at the origin it does not warn.
    let room = common::furnace_box(Vec3::ZERO, Vec3::new(3.0, 2.5, 4.0), ALBEDO, EMISSION);
    let inner = Aabb {
        min: Vec3::splat(0.25),
        max: Vec3::new(2.75, 2.25, 3.75),
    };
    let (near, invalid, warnings) = furnace_ratios(&room, inner, 0.5, 256);
    assert_eq!(invalid, 0);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_furnace("at the origin", &near, FURNACE_TOLERANCE);
    let far = |offset: f32| {
        let by = Vec3::new(offset, -offset, offset);
        let bounds = Aabb {
            min: inner.min + by,
            max: inner.max + by,
        };
        furnace_ratios(&moved(room.clone(), by), bounds, 0.5, 256)
    };
    let (ratios, invalid, warnings) = far(1e5);
    assert_eq!(invalid, 0, "probes marked invalid");
    assert_furnace("1e5 m away", &ratios, FURNACE_TOLERANCE);
    assert_eq!(ratios.len(), near.len(), "probe count");
    let worst = near
        .iter()
        .zip(&ratios)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst <= FURNACE_TOLERANCE,
        "probes differ from the origin's by {worst}"
    );
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("ray offsets are 2.00 m")),
        "{warnings:?}"
    );
    let (_, _, warnings) = far(1e6);
    println!("{}", warnings[0]);
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("ray offsets are 16.00 m")),
        "{warnings:?}"
    );
}

#[test]
fn cells_from_a_millimetre_to_a_kilometre() {
    // Checks: the furnace is scale-free, so a 1 cm room on a 1 mm grid, a 3 m room on
    // 0.5 m and a 10 km room on a 1 km grid must give the same L0: the grid layout, the
    // probe placement, the BVH and the ray offsets all work in relative terms.
    // Bound: each probe within the furnace tolerance (4 %), none invalid.
    for (size, spacing) in [(0.01f32, 0.001f32), (3.0, 0.5), (1e4, 1e3)] {
        let room = common::furnace_box(Vec3::ZERO, Vec3::splat(size), ALBEDO, EMISSION);
        // Half a cell in from each wall, a whole number of cells across (a hair less, so
        // rounding cannot add a layer of probes outside the room).
        let cells = (size / spacing).round() - 1.0;
        let inner = Aabb {
            min: Vec3::splat(spacing / 2.0),
            max: Vec3::splat(spacing / 2.0 + cells * spacing * (1.0 - 1e-5)),
        };
        let (r, invalid, _) = furnace_ratios(&room, inner, spacing, 256);
        assert_eq!(invalid, 0, "size {size}: probes marked invalid");
        assert_furnace(
            &format!("{size} m room, {spacing} m cells"),
            &r,
            FURNACE_TOLERANCE,
        );
    }
}

/// Two rooms side by side along x: a lit furnace for x < 0 and a dark room (albedo
/// `ALBEDO`, no emission) for x > `gap`, each closed by its own single-sided walls
/// facing in; the wall between them is two sheets `gap` apart (0: back to back).
fn two_rooms(gap: f32) -> Scene {
    let mut lit = common::furnace_box(
        Vec3::new(-2.0, 0.0, 0.0),
        Vec3::new(0.0, 2.0, 2.0),
        ALBEDO,
        EMISSION,
    );
    let dark = common::furnace_box(
        Vec3::new(gap, 0.0, 0.0),
        Vec3::new(gap + 2.0, 2.0, 2.0),
        ALBEDO,
        0.0,
    );
    let m = lit.materials.len() as u32;
    lit.materials.extend(dark.materials);
    lit.triangles
        .extend(dark.triangles.into_iter().map(|t| Triangle {
            material: t.material + m,
            ..t
        }));
    lit.bounds.max.x = gap + 2.0;
    lit
}

#[test]
fn thin_walls_do_not_leak() {
    // Checks: light from a lit room does not reach the room next door through a wall of
    // two sheets 1 mm, 1 µm and 0 apart. The dark room emits nothing and sees the lit
    // room only through the wall, so every path into it that carries light is a leak:
    // camera rays slipping between the sheets, bounce rays started on the wrong side of
    // a sheet, shadow rays of next-event estimation passing the wall at grazing angles.
    // Bound: exactly zero in the dark room (every probe, every coefficient), while the
    // lit room's probes meet the furnace tolerance; probes right at the wall (5 mm from
    // it) included.
    for gap in [1e-3f32, 1e-6, 0.0] {
        let scene = two_rooms(gap);
        let bvh = Bvh::build(&scene.triangles);
        let s = settings(0.25, 256);
        let bake = bake_grid(
            &scene,
            &bvh,
            // Whole cells inside both rooms; one probe layer 5 mm from the wall, in the
            // dark room (4 mm from its sheet when the gap is 1 mm).
            Aabb {
                min: Vec3::new(-1.995, 0.005, 0.005),
                max: Vec3::new(1.755, 1.755, 1.755),
            },
            &GridSettings { spacing: 0.25, ..s },
            BakeControl::default(),
        )
        .unwrap();
        let v = &bake.volume;
        let mut c = vec![0.0f32; 27];
        let (mut dark, mut lit) = (0, Vec::new());
        for (s, p) in v.positions.iter().enumerate() {
            v.coefficients.decode_sample(3, s, &mut c);
            if p[0] > gap {
                assert!(
                    c.iter().all(|x| *x == 0.0),
                    "gap {gap}: dark-room probe {s} at {p:?} sees light: {:?}",
                    &c[..3]
                );
                dark += 1;
            } else if p[0] < 0.0 && v.validity[s] == validity::VALID {
                lit.push(c[0] / FURNACE_L0);
            }
        }
        println!("gap {gap:e}: {dark} dark probes all zero");
        assert!(dark > 50);
        assert_furnace(&format!("lit room, gap {gap:e}"), &lit, FURNACE_TOLERANCE);
    }
}

/// A closed box from `min` to `max`, faces pointing in, each face split into `n × n`
/// squares of two triangles.
fn tessellated_furnace(min: Vec3, max: Vec3, n: usize) -> Scene {
    let mut s = common::furnace_box(min, max, ALBEDO, EMISSION);
    let faces: Vec<Triangle> = std::mem::take(&mut s.triangles);
    for pair in faces.chunks(2) {
        // Each face is (a, c, b), (a, d, c) after the inward flip; rebuild its corners.
        let (a, c, b) = (pair[0].p[0], pair[0].p[1], pair[0].p[2]);
        let d = pair[1].p[1];
        let at = |i: usize, j: usize| {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            a + (b - a) * u + (d - a) * v + (c - b - d + a) * (u * v)
        };
        for i in 0..n {
            for j in 0..n {
                let (p00, p10, p11, p01) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                s.triangles.push(Triangle {
                    p: [p00, p11, p10],
                    uv: [Vec2::ZERO; 3],
                    material: 0,
                });
                s.triangles.push(Triangle {
                    p: [p00, p01, p11],
                    uv: [Vec2::ZERO; 3],
                    material: 0,
                });
            }
        }
    }
    s
}

#[test]
fn huge_and_tiny_triangles() {
    // Checks: a 1 mm furnace whose walls are 120 000 triangles of 10 µm (a BVH of tiny,
    // numerous leaves, every hit near many edges), and a 20 km furnace of twelve
    // triangles 20 km across (hit points far from every vertex), each with a probe set
    // across its inside.
    // Bound: the furnace tolerance (4 %) at every probe, and the tessellated walls'
    // winding is what the test meant (the tessellated furnace's triangles face in: the
    // probe sees front faces, else every probe would be invalid).
    let tiny = tessellated_furnace(Vec3::ZERO, Vec3::splat(1e-3), 100);
    assert_eq!(tiny.triangles.len(), 120_000);
    let area = |t: &Triangle| 0.5 * (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).length();
    assert!(
        tiny.triangles
            .iter()
            .all(|t| (area(t) - 5e-11).abs() < 1e-12)
    );
    let (r, invalid, _) = furnace_ratios(
        &tiny,
        Aabb {
            min: Vec3::splat(1e-4),
            max: Vec3::splat(9e-4),
        },
        2e-4,
        256,
    );
    assert_eq!(invalid, 0);
    assert_furnace("1 mm furnace of 10 µm triangles", &r, FURNACE_TOLERANCE);
    let huge = common::furnace_box(Vec3::splat(-1e4), Vec3::splat(1e4), ALBEDO, EMISSION);
    let (r, invalid, _) = furnace_ratios(
        &huge,
        Aabb {
            min: Vec3::splat(-9e3),
            max: Vec3::splat(9e3),
        },
        4.5e3,
        256,
    );
    assert_eq!(invalid, 0);
    assert_furnace("20 km furnace of 12 triangles", &r, FURNACE_TOLERANCE);
}

#[test]
fn an_octree_at_the_deepest_level_stays_finite_and_located() {
    // Checks: an adaptive bake refined to the baker's deepest level (8; the format allows
    // 20, which the runtime's stress test covers) around a 1 cm triangle in a furnace:
    // the geometry heuristic must refine the cells holding it down to level 8 (cells of
    // 3 m / 2^8 ≈ 1.2 cm), every sample is finite, and the runtime locates points in the
    // finest cells to leaves of level 8 that contain them.
    // Bound: samples within 8 % of the furnace (its 4 % at 256 rays, doubled for 64;
    // the small triangle has the walls' material on both sides, so the furnace still
    // holds), level-8 leaves present.
    let mut scene = common::furnace_box(Vec3::ZERO, Vec3::splat(4.0), ALBEDO, EMISSION);
    let c = Vec3::new(1.7, 2.1, 1.9);
    // Both windings, so both sides are front faces and the furnace still holds.
    let (b, d) = (
        c + Vec3::new(0.01, 0.0, 0.0),
        c + Vec3::new(0.0, 0.01, 0.004),
    );
    for p in [[c, b, d], [c, d, b]] {
        scene.triangles.push(Triangle {
            p,
            uv: [Vec2::ZERO; 3],
            material: 0,
        });
    }
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::splat(0.5),
        max: Vec3::splat(3.5),
    };
    let octree = OctreeSettings {
        max_level: irv_bake::place::octree::MAX_LEVELS,
        geometry: true,
        // The furnace is constant: culling would rightly fold every refined cell back.
        cull: false,
        ..Default::default()
    };
    let bake = bake_octree(
        &scene,
        &bvh,
        bounds,
        &settings(3.0 / 256.0, 64),
        &octree,
        BakeControl::default(),
    )
    .unwrap();
    println!("leaves per level: {:?}", bake.leaves_per_level);
    assert_eq!(bake.leaves_per_level.len(), 9);
    assert!(bake.leaves_per_level[8] > 0, "{:?}", bake.leaves_per_level);
    let v = &bake.bake.volume;
    let mut coeffs = vec![0.0f32; 3 * (v.bands as usize).pow(2)];
    let mut ratios = Vec::new();
    for s in 0..v.positions.len() {
        v.coefficients.decode_sample(v.bands as u32, s, &mut coeffs);
        assert!(coeffs.iter().all(|c| c.is_finite()), "sample {s}");
        if v.validity[s] == validity::VALID {
            ratios.push(coeffs[0] / FURNACE_L0);
        }
    }
    assert_furnace("level-8 octree", &ratios, 2.0 * FURNACE_TOLERANCE);
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(v).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let mut deepest = 0;
    for k in 0..200 {
        let p = c + Vec3::new(0.003, 0.004, 0.001) + Vec3::splat((k as f32 / 200.0 - 0.5) * 0.004);
        let leaf = vol.locate(p);
        let node = vol.file().nodes()[leaf.node as usize];
        assert!(
            p.cmpge(leaf.min - 1e-6).all() && p.cmple(leaf.min + leaf.size + 1e-6).all(),
            "{p} outside its leaf {leaf:?}"
        );
        deepest = deepest.max(node.level);
        let sh = vol.sample::<9>(p, Mode::Tricubic);
        assert!(sh.coeffs.iter().all(|c| c.is_finite()));
    }
    assert_eq!(
        deepest, 8,
        "points at the small triangle resolve to level-8 leaves"
    );
}

/// A one-quad glTF with its primitive on material 0, given as JSON.
fn with_material(material: &str, extra: &str) -> String {
    common::gltf::gltf(
        &QUAD,
        &[0, 1, 2, 0, 2, 3],
        "",
        &format!(r#", "materials": [{material}]{extra}"#),
        None,
    )
    .replace(r#""indices": 1}"#, r#""indices": 1, "material": 0}"#)
}

#[test]
fn non_finite_inputs_are_errors_or_reported() {
    // Checks: NaN or infinity anywhere a scene can carry it ends in an error that names
    // the item, or (texture coordinates only) in a counted replacement; never a panic,
    // never a NaN probe. JSON has no NaN, so infinities come from numbers beyond f32
    // (1e39); binary buffers carry NaN and infinity directly.
    let msg = |r: Result<Scene, irv_bake::BakeError>| r.expect_err("must be an error").to_string();
    // Positions: NaN and infinity in the buffer.
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut q = QUAD;
        q[7] = bad;
        let m = msg(load(&common::gltf::gltf(&q, &[0, 1, 2], "", "", None)));
        assert!(
            m.contains("vertex 2") && m.contains("NaN or infinite"),
            "{m}"
        );
    }
    // Node transforms.
    for node in [
        r#", "translation": [1e39, 0, 0]"#,
        r#", "scale": [1, 1e39, 1]"#,
    ] {
        let m = msg(load(&common::gltf::gltf(&QUAD, &[0, 1, 2], node, "", None)));
        assert!(m.contains("NaN or infinite"), "{node}: {m}");
    }
    // Material colour and emission, and the emissive strength extension.
    for material in [
        r#"{"name": "m", "pbrMetallicRoughness": {"baseColorFactor": [1e39, 1, 1, 1]}}"#,
        r#"{"name": "m", "emissiveFactor": [1, 1e39, 1]}"#,
        r#"{"name": "m", "emissiveFactor": [1, 1, 1], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 1e39}}}"#,
    ] {
        let m = msg(load(&with_material(material, "")));
        assert!(
            m.contains("material m") && m.contains("NaN or infinite"),
            "{material}: {m}"
        );
    }
    // Lights.
    let light = |l: &str| {
        common::gltf::gltf(&QUAD, &[0, 1, 2], "", &format!(
            r#", "extensionsUsed": ["KHR_lights_punctual"], "extensions": {{"KHR_lights_punctual": {{"lights": [{l}]}}}}"#
        ), None)
        .replace(r#""name": "n0"}"#, r#""name": "n0", "extensions": {"KHR_lights_punctual": {"light": 0}}}"#)
    };
    for l in [
        r#"{"type": "point", "intensity": 1e39}"#,
        r#"{"type": "directional", "color": [1e39, 1, 1]}"#,
    ] {
        let m = msg(load(&light(l)));
        assert!(
            m.contains("light on node n0") && m.contains("NaN or infinite"),
            "{l}: {m}"
        );
    }
    // Texture coordinates: replaced by (0, 0) and counted (the shape is sound).
    let uvs = [f32::NAN, 0.0, 1.0, f32::INFINITY, 0.5, 0.5, 1.0, 1.0];
    let scene = load(&common::gltf::gltf_with_uvs(
        &QUAD,
        &uvs,
        &[0, 1, 2, 0, 2, 3],
        "",
        "",
        None,
    ))
    .unwrap();
    assert_eq!(scene.report.non_finite_texcoords, 2);
    assert!(
        scene
            .triangles
            .iter()
            .all(|t| t.uv.iter().all(|uv| uv.is_finite()))
    );
    assert_eq!(scene.triangles.len(), 2);
    // Scenes and skies built in code (no importer in between) are checked by the bakes.
    let good = common::furnace_box(Vec3::ZERO, Vec3::ONE, ALBEDO, EMISSION);
    let bounds = Aabb {
        min: Vec3::splat(0.25),
        max: Vec3::splat(0.75),
    };
    let bake_err = |scene: &Scene, sky: Sky| {
        let bvh = Bvh::build(&scene.triangles);
        let mut s = settings(0.25, 16);
        s.probe.sky = sky;
        bake_grid(scene, &bvh, bounds, &s, BakeControl::default())
            .expect_err("must be an error")
            .to_string()
    };
    let mut s = good.clone();
    s.materials[0].emissive.y = f32::NAN;
    assert!(bake_err(&s, Sky::default()).contains("material surface colour or emission"));
    let mut s = good.clone();
    s.triangles[3].p[1].z = f32::INFINITY;
    assert!(bake_err(&s, Sky::default()).contains("triangle 3"));
    let mut s = good.clone();
    s.lights.push(irv_bake::Light::Point {
        position: Vec3::splat(0.5),
        intensity: Vec3::new(1.0, f32::NAN, 1.0),
        range: None,
    });
    assert!(bake_err(&s, Sky::default()).contains("light 0"));
    assert!(bake_err(&good, Sky::Constant(Vec3::new(0.0, f32::INFINITY, 0.0))).contains("sky"));
    let mut texels = vec![Vec3::ONE; 8 * 4];
    texels[9] = Vec3::splat(f32::NAN);
    let map = irv_sh::env::EnvMap::Equirect {
        width: 8,
        height: 4,
        texels,
    };
    assert!(bake_err(&good, Sky::Map(std::sync::Arc::new(map))).contains("sky"));
}

mod random_scenes {
    use super::*;
    use proptest::prelude::*;

    /// A random glTF: up to 12 triangles at one of five scales (1 mm to 100 km, some
    /// vertices repeated so that degenerate triangles occur), a node transform that may
    /// mirror, squash to zero or move far out, a material with emission up to 10^4 nits,
    /// and a point, spot or directional light of up to 10^6.
    fn scene_text() -> impl Strategy<Value = String> {
        let scale = prop::sample::select(vec![1e-3f32, 1.0, 30.0, 1e3, 1e5]);
        (
            scale,
            prop::collection::vec(-1.0f32..1.0, 9..=36),
            prop::collection::vec(0u32..12, 3..=36),
            (
                prop::array::uniform3(-1e3f32..1e3),
                prop::sample::select(vec![1.0f32, -1.0, 0.0, 1e-6, 1e4]),
            ),
            (prop::array::uniform3(0.0f32..1.0), prop::array::uniform3(0.0f32..1e4)),
            (0usize..4, 0.0f32..1e6, 0.0f32..1.6),
        )
            .prop_map(|(s, xyz, idx, (t, k), (base, emissive), (light, power, cone))| {
                let positions: Vec<f32> = xyz.iter().map(|v| v * s).collect();
                let vertices = positions.len() as u32 / 3;
                let indices: Vec<u32> = idx
                    .chunks_exact(3)
                    .flatten()
                    .map(|i| i % vertices)
                    .collect();
                let node = format!(
                    r#", "translation": [{}, {}, {}], "scale": [{k}, 1, {}]"#,
                    t[0], t[1], t[2], k.abs().max(1e-3)
                );
                let light = match light {
                    0 => String::new(),
                    1 => format!(r#"{{"type": "point", "intensity": {power}}}"#),
                    2 => format!(
                        r#"{{"type": "spot", "intensity": {power}, "spot": {{"innerConeAngle": {}, "outerConeAngle": {cone}}}}}"#,
                        cone * 0.5
                    ),
                    _ => format!(r#"{{"type": "directional", "intensity": {power}}}"#),
                };
                let lights = if light.is_empty() {
                    String::new()
                } else {
                    format!(
                        r#", "extensionsUsed": ["KHR_lights_punctual"], "extensions": {{"KHR_lights_punctual": {{"lights": [{light}]}}}}"#
                    )
                };
                let material = format!(
                    r#", "materials": [{{"name": "m", "pbrMetallicRoughness": {{"baseColorFactor": [{}, {}, {}, 1]}}, "emissiveFactor": [{}, {}, {}]}}]"#,
                    base[0], base[1], base[2], emissive[0], emissive[1], emissive[2]
                );
                let mut text = common::gltf::gltf(&positions, &indices, &node, &(material + &lights), None)
                    .replace(r#""indices": 1}"#, r#""indices": 1, "material": 0}"#);
                if !light.is_empty() {
                    text = text.replace(
                        r#""name": "n0","#,
                        r#""name": "n0", "extensions": {"KHR_lights_punctual": {"light": 0}},"#,
                    );
                }
                text
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// Checks: any such file imports to a scene or to an error (never a panic), and a
        /// scene bakes (a grid of at most 4³ probes over its padded bounds, 16 rays, two
        /// bounces, a sky) to finite coefficients only, or to an error.
        #[test]
        fn random_gltf_scenes_bake_finite_or_fail_cleanly(text in scene_text()) {
            let Ok(scene) = load(&text) else { return Ok(()) };
            let extent = scene.bounds.max - scene.bounds.min;
            let pad = Vec3::splat(extent.max_element() * 0.05 + 1e-3);
            let bounds = Aabb { min: scene.bounds.min - pad, max: scene.bounds.max + pad };
            let mut s = settings((bounds.max - bounds.min).max_element() / 3.0, 16);
            s.probe.sky = Sky::Constant(Vec3::new(0.2, 0.3, 0.5));
            let bvh = Bvh::build(&scene.triangles);
            if let Ok(bake) = bake_grid(&scene, &bvh, bounds, &s, BakeControl::default()) {
                let v = &bake.volume;
                let mut c = vec![0.0f32; 3 * (v.bands as usize).pow(2)];
                for i in 0..v.positions.len() {
                    v.coefficients.decode_sample(v.bands as u32, i, &mut c);
                    prop_assert!(c.iter().all(|x| x.is_finite()), "probe {}: {:?}", i, c);
                }
            }
        }
    }
}
