//! Grid bakes: the written volume loads, reproduces its probes through the runtime, and
//! marks probes inside closed geometry invalid.

mod common;

use irv_bake::Backend;
use irv_bake::control::BakeControl;
use irv_bake::fixup::{InvalidProbes, ValiditySettings};
use irv_bake::place::grid::{GridSettings, bake_grid};
use irv_bake::trace::probe::{ProbeSettings, trace_probe};
use irv_bake::{Aabb, Bvh};
use irv_format::AlignedBytes;
use irv_format::layout::validity;
use irv_runtime::{Mode, Volume};
use irv_sh::ShRgbL2;
use irv_sh::glam::Vec3;

#[test]
fn a_grid_bake_round_trips_through_the_runtime() {
    let scene = common::emitter_scene(1.0, 1.5);
    let bvh = Bvh::build(&scene.triangles);
    let settings = GridSettings {
        spacing: 0.5,
        bands: 3,
        probe: ProbeSettings {
            rays: 512,
            sky: irv_bake::Sky::Constant(Vec3::new(0.1, 0.2, 0.3)),
            seed: 9,
            ..Default::default()
        },
        ..Default::default()
    };
    let bounds = Aabb {
        min: Vec3::new(-1.0, 0.0, -1.0),
        max: Vec3::new(1.0, 1.2, 1.0),
    };
    let bake = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
    // 1.2 m in y rounds up to 3 cells of 0.5 m: 5 x 4 x 5 probes.
    assert_eq!(bake.probes, 5 * 4 * 5);
    assert_eq!(bake.invalid, 0);
    // An emitter overhead: dropping L1 costs most, dropping nothing costs nothing.
    let e = &bake.band_errors;
    assert!(
        e.len() == 3 && e[0] > e[1] && e[1] > 0.0 && e[2] == 0.0,
        "{e:?}"
    );
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(&bake.volume).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    assert_eq!(vol.file().metadata().settings["rays_per_probe"], 512);
    // The bake's estimator: the probe's own light samples and the radiance cache.
    let tracer = settings
        .probe
        .bake_tracer(&scene, &bvh, settings.spacing, BakeControl::default())
        .unwrap();
    assert!(tracer.cache().is_some());
    for (s, p) in vol.file().positions().iter().enumerate() {
        let p = Vec3::from_array(*p);
        let want: ShRgbL2 = tracer.trace_probe(p, s as u64, settings.probe.rays).sh;
        // At a probe, nearest and trilinear return that probe exactly.
        assert_eq!(vol.sample::<9>(p, Mode::Nearest), want, "probe {s} at {p}");
        let tri = vol.sample::<9>(p, Mode::Trilinear);
        for i in 0..9 {
            assert!((tri[i] - want[i]).abs().max_element() < 1e-6);
        }
    }
    // The emitter is overhead: upward-facing irradiance exceeds downward-facing.
    let up = vol.irradiance(Vec3::new(0.0, 1.0, 0.0), Vec3::Y, Mode::Trilinear);
    let down = vol.irradiance(Vec3::new(0.0, 1.0, 0.0), -Vec3::Y, Mode::Trilinear);
    assert!(up.x > 2.0 * down.x, "{up} vs {down}");
}

#[test]
fn probes_inside_closed_geometry_are_invalid() {
    // A closed box from (0.3, 0.3, 0.3) to (1.7, 1.7, 1.7) in a 2 m grid of 0.5 m: the
    // probes strictly inside see only back faces.
    let scene = common::closed_box(Vec3::splat(0.3), Vec3::splat(1.7));
    let bvh = Bvh::build(&scene.triangles);
    let settings = GridSettings {
        spacing: 0.5,
        bands: 2,
        probe: ProbeSettings {
            rays: 256,
            ..Default::default()
        },
        validity: ValiditySettings {
            invalid: InvalidProbes::Keep,
            ..Default::default()
        },
        ..Default::default()
    };
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(2.0),
    };
    let bake = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
    let inside = |p: [f32; 3]| p.iter().all(|&c| c > 0.3 && c < 1.7);
    let mut n_inside = 0;
    for (p, f) in bake.volume.positions.iter().zip(&bake.volume.validity) {
        if inside(*p) {
            n_inside += 1;
            assert_eq!(*f, validity::INSIDE_GEOMETRY, "{p:?}");
        } else {
            assert_eq!(*f, validity::VALID, "{p:?}");
        }
    }
    assert_eq!(n_inside, 27);
    assert_eq!(bake.invalid, 27);
}

#[test]
fn absurd_settings_are_errors() {
    let scene = common::emitter_scene(1.0, 1.5);
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(1000.0),
    };
    let msg = |s: GridSettings| {
        bake_grid(&scene, &bvh, bounds, &s, BakeControl::default())
            .unwrap_err()
            .to_string()
    };
    let tiny = GridSettings {
        spacing: 0.01,
        ..Default::default()
    };
    assert!(msg(tiny).contains("raise the spacing"));
    // Billions of cells per axis: the probe count saturates instead of overflowing.
    let absurd = GridSettings {
        spacing: 1e-7,
        ..Default::default()
    };
    assert!(msg(absurd).contains("raise the spacing"));
    let nan = GridSettings {
        spacing: f32::NAN,
        ..Default::default()
    };
    assert!(msg(nan).contains("positive length"));
    let bands = GridSettings {
        bands: 9,
        ..Default::default()
    };
    assert!(msg(bands).contains("bands 9"));
    let step = GridSettings {
        gradient_step: Some(2.0),
        ..Default::default()
    };
    assert!(msg(step).contains("gradient step 2"));
}

#[test]
fn output_is_bit_identical_for_any_thread_count() {
    // A furnace-like room with an emitter and bounces, so paths are long and varied.
    let mut scene = common::furnace_box(Vec3::splat(-1.0), Vec3::splat(1.0), 0.7, 0.0);
    scene
        .triangles
        .extend(common::emitter_scene(0.6, 0.9).triangles);
    scene.materials[0].emissive = Vec3::ZERO;
    let mut emitter = scene.materials[0].clone();
    emitter.emissive = Vec3::splat(5.0);
    scene.materials.push(emitter);
    let n = scene.triangles.len();
    scene.triangles[n - 2].material = 1;
    scene.triangles[n - 1].material = 1;
    let bvh = Bvh::build(&scene.triangles);
    let settings = GridSettings {
        spacing: 0.4,
        bands: 3,
        probe: ProbeSettings {
            rays: 64,
            ..Default::default()
        },
        ..Default::default()
    };
    let bounds = Aabb {
        min: Vec3::splat(-0.9),
        max: Vec3::splat(0.8),
    };
    let bake = |threads| {
        let control = BakeControl {
            threads,
            ..Default::default()
        };
        irv_format::to_bytes(
            &bake_grid(&scene, &bvh, bounds, &settings, control)
                .unwrap()
                .volume,
        )
        .unwrap()
    };
    let one = bake(1);
    assert_eq!(one, bake(2), "1 vs 2 threads");
    assert_eq!(one, bake(3), "1 vs 3 threads");
}

#[test]
fn probes_inside_geometry_are_relocated_or_dilated() {
    // A solid block from (0.3, 0.3, 0.3) to (1.7, 1.7, 1.7) under a sky: probes 0.2 m
    // inside are moved out through the nearest face (limit 0.25 m); the centre probe,
    // 0.7 m deep, cannot be and is filled from its relocated neighbours.
    let scene = common::closed_box(Vec3::splat(0.3), Vec3::splat(1.7));
    let bvh = Bvh::build(&scene.triangles);
    let settings = |invalid| GridSettings {
        spacing: 0.5,
        bands: 2,
        probe: ProbeSettings {
            rays: 256,
            sky: irv_bake::Sky::Constant(Vec3::ONE),
            ..Default::default()
        },
        validity: ValiditySettings {
            invalid,
            ..Default::default()
        },
        ..Default::default()
    };
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::splat(2.0),
    };
    let run = |invalid| {
        bake_grid(
            &scene,
            &bvh,
            bounds,
            &settings(invalid),
            BakeControl::default(),
        )
        .unwrap()
    };
    let centre = |p: &[f32; 3]| p.iter().all(|&c| c == 1.0);
    let inside = |p: &[f32; 3]| p.iter().all(|&c| c > 0.3 && c < 1.7);

    let both = run(InvalidProbes::RelocateThenDilate);
    assert_eq!((both.relocated, both.dilated, both.invalid), (26, 1, 0));
    let mut sh = [0.0f32; 12];
    for (s, (p, f)) in both
        .volume
        .positions
        .iter()
        .zip(&both.volume.validity)
        .enumerate()
    {
        let want = if centre(p) {
            validity::VALID | validity::DILATED
        } else if inside(p) {
            validity::VALID | validity::RELOCATED
        } else {
            validity::VALID
        };
        assert_eq!(*f, want, "{p:?}");
        // Relocated probes see the sky around the block: positive L0.
        both.volume.coefficients.decode_sample(2, s, &mut sh);
        assert!(!inside(p) || sh[0] > 0.1, "{p:?}: {}", sh[0]);
        // Where it was traced: out of the block, within the 0.25 m limit; the others
        // where they stand.
        match both.traced_at.get(&(s as u32)) {
            Some(at) => {
                assert_eq!(want, validity::VALID | validity::RELOCATED, "{p:?}");
                assert!(!inside(&at.to_array()), "{p:?} traced at {at}");
                assert!(
                    at.distance(Vec3::from_array(*p)) <= 0.25 + 1e-4,
                    "{p:?}: {at}"
                );
            }
            None => assert_ne!(want, validity::VALID | validity::RELOCATED, "{p:?}"),
        }
    }
    assert_eq!(both.traced_at.len(), both.relocated);

    let relocate = run(InvalidProbes::Relocate);
    assert_eq!(
        (relocate.relocated, relocate.dilated, relocate.invalid),
        (26, 0, 1)
    );
    let dilate = run(InvalidProbes::Dilate);
    // 27 inside: the 26 next to the outside are filled in the first pass, the centre in
    // the second.
    assert_eq!(
        (dilate.relocated, dilate.dilated, dilate.invalid),
        (0, 27, 0)
    );
}

#[test]
fn baked_gradients_match_the_analytic_field_and_make_tricubic_accurate() {
    // A point light over an empty volume: every probe's SH is the exact projection of
    // the delta I/d² towards the light, so the gradients have a closed form:
    // ∂L0/∂p = Y00 · I · 2 (l − p) / d⁴.
    let mut scene = common::emitter_scene(1.0, 1.0);
    scene.triangles.clear();
    let light = Vec3::new(0.7, 3.0, 0.4);
    let intensity = 100.0f32;
    scene.lights.push(point_light(light, intensity));
    let bvh = Bvh::build(&scene.triangles);
    let settings = direct_light_gradients(0.1);
    let bounds = Aabb {
        min: Vec3::ZERO,
        max: Vec3::new(2.0, 1.5, 2.0),
    };
    let bake = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
    let g = bake.volume.gradients.as_ref().expect("gradients baked");
    assert_eq!(g.samples.len(), bake.probes);
    let y00 = 0.5 / std::f32::consts::PI.sqrt();
    for (k, &s) in g.samples.iter().enumerate() {
        let p = Vec3::from_array(bake.volume.positions[s as usize]);
        let to = light - p;
        let d2 = to.length_squared();
        let want = to * (2.0 * intensity * y00 / (d2 * d2));
        for axis in 0..3 {
            // ∂/∂axis of coefficient 0, red channel.
            let got = g.values[k * 81 + (axis * 9) * 3];
            assert!(
                (got - want[axis]).abs() <= 0.01 * want.length(),
                "probe {s} at {p}, axis {axis}: {got} vs {}",
                want[axis]
            );
        }
    }
    // With exact-enough gradients tricubic Hermite beats trilinear by far on this
    // smooth field (Taylor's first-order error is trilinear's with the sign flipped).
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(&bake.volume).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let (mut tri, mut cubic) = (0.0f64, 0.0f64);
    let mut state = 9u64;
    for _ in 0..500 {
        let mut r = || {
            state = irv_bake::trace::probe::hash64(state);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let p = Vec3::new(r() * 2.0, r() * 1.5, r() * 2.0);
        let want = intensity / (light - p).length_squared() * y00;
        tri += (vol.sample::<9>(p, Mode::Trilinear)[0].x - want).abs() as f64;
        cubic += (vol.sample::<9>(p, Mode::Tricubic)[0].x - want).abs() as f64;
    }
    println!(
        "mean |error| of L0: trilinear {:.3e}, tricubic {:.3e}",
        tri / 500.0,
        cubic / 500.0
    );
    assert!(cubic < 0.25 * tri, "tricubic {cubic} vs trilinear {tri}");
}

#[test]
fn l6_bakes_project_exactly_and_stay_on_the_cpu() {
    // Up to 7 bands (L6) bake on the CPU; the Vulkan kernel holds 25 coefficients, so a
    // bake asking for it at 6 or 7 bands says so and traces on the CPU.
    // Checks: a point light in empty space projects to exactly E·Y(−d) in all 49
    // coefficients (the delta's expansion, analytic), and the band errors cover 7 bands.
    use irv_bake::scene::Light;
    let light = Vec3::new(0.3, 2.0, -0.4);
    let mut scene = common::ground_plane(1.0, 0.0);
    scene.triangles.clear();
    scene.lights.push(Light::Point {
        position: light,
        intensity: Vec3::splat(10.0),
        range: None,
    });
    let bvh = Bvh::build(&scene.triangles);
    let s = ProbeSettings {
        rays: 16,
        ..Default::default()
    };
    let p = Vec3::new(-0.2, 0.5, 0.1);
    let got = trace_probe::<49>(&scene, &bvh, p, 0, &s).sh;
    let to = light - p;
    let e = 10.0 / to.length_squared();
    let y: [f32; 49] = irv_sh::basis::eval_basis_fixed(to.normalize());
    for k in 0..49 {
        assert!(
            (got[k].x - e * y[k]).abs() <= 1e-5 * e,
            "coefficient {k}: {} vs {}",
            got[k].x,
            e * y[k]
        );
    }
    let gpu = irv_bake::trace::vulkan::VulkanOptions::default();
    let bake = bake_grid(
        &common::emitter_scene(1.0, 1.5),
        &Bvh::build(&common::emitter_scene(1.0, 1.5).triangles),
        Aabb {
            min: Vec3::new(-0.5, 0.0, -0.5),
            max: Vec3::new(0.5, 1.0, 0.5),
        },
        &GridSettings {
            spacing: 0.5,
            bands: 7,
            probe: ProbeSettings {
                rays: 64,
                ..Default::default()
            },
            backend: Backend::Vulkan(gpu),
            ..Default::default()
        },
        BakeControl::default(),
    )
    .unwrap();
    assert_eq!(bake.volume.bands, 7);
    assert_eq!(bake.band_errors.len(), 7);
    assert!(
        bake.warnings
            .iter()
            .any(|w| w.contains("at most 5 bands (L4); baking 7 on the CPU")),
        "{:?}",
        bake.warnings
    );
    assert!(bake.backend.starts_with("cpu"), "{}", bake.backend);
}

#[test]
fn gradients_do_not_difference_across_a_wall() {
    // A point light at x < 0 and a double-sided wall at x = 0.2: the probes at x = 0 have
    // their +x gradient probe (h = 0.25) behind the wall, in shadow. A central difference
    // would put the shadow's edge into their gradient; the bake must use the one-sided
    // difference towards −x instead, which for the light's smooth field is within the
    // one-sided scheme's error O(h) of the analytic ∂L0/∂x = Y00 · I · 2 (l − p)ₓ / d⁴.
    let mut scene = common::emitter_scene(1.0, 1.0);
    scene.triangles.clear();
    let wall = common::emitter_scene(20.0, 0.0);
    // The emitter scene's square lies in y = h, facing down: turn it into the plane
    // x = 0.2 (y → x), double-sided and dark, its front (by winding) towards the probes:
    // validity goes by winding, so a plane's back side counts as the inside of a solid.
    scene.triangles = wall
        .triangles
        .iter()
        .map(|t| {
            let mut t = *t;
            for p in &mut t.p {
                *p = Vec3::new(0.2, p.x, p.z);
            }
            t.p.swap(1, 2);
            t
        })
        .collect();
    scene.materials[0].emissive = Vec3::ZERO;
    scene.materials[0].base_color = irv_sh::glam::Vec4::new(0.0, 0.0, 0.0, 1.0);
    scene.materials[0].double_sided = true;
    let light = Vec3::new(-2.0, 0.5, 0.3);
    let intensity = 100.0f32;
    scene.lights.push(point_light(light, intensity));
    let bvh = Bvh::build(&scene.triangles);
    let settings = direct_light_gradients(0.5);
    let bounds = Aabb {
        min: Vec3::new(-1.0, 0.0, 0.0),
        max: Vec3::new(0.0, 1.0, 1.0),
    };
    let bake = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
    let g = bake.volume.gradients.as_ref().expect("gradients baked");
    let y00 = 0.5 / std::f32::consts::PI.sqrt();
    let mut checked = 0;
    for (k, &s) in g.samples.iter().enumerate() {
        let p = Vec3::from_array(bake.volume.positions[s as usize]);
        let to = light - p;
        let d2 = to.length_squared();
        let want = to.x * (2.0 * intensity * y00 / (d2 * d2));
        let got = g.values[k * 81];
        // One-sided over h = 0.25 at ~2 m from the light: the second derivative's
        // term, h/2 · |∂²L0/∂x²| ≈ h · 3/d · |∂L0/∂x|, about 40 %.
        assert!(
            (got - want).abs() <= 0.4 * want.abs(),
            "probe at {p}: ∂L0/∂x {got} vs {want}"
        );
        if p.x == 0.0 {
            checked += 1;
        }
    }
    assert!(checked > 0, "probes beside the wall were checked");
}

/// Direct light only, 16 rays, L2, gradients at `step` of the 0.5 m spacing: what the
/// gradient tests bake (their point light's field has a closed form).
fn direct_light_gradients(step: f32) -> GridSettings {
    GridSettings {
        spacing: 0.5,
        bands: 3,
        probe: ProbeSettings {
            rays: 16,
            path: irv_bake::trace::probe::PathSettings {
                bounces: 0,
                ..Default::default()
            },
            ..Default::default()
        },
        gradient_step: Some(step),
        ..Default::default()
    }
}

fn point_light(position: Vec3, intensity: f32) -> irv_bake::scene::Light {
    irv_bake::scene::Light::Point {
        position,
        intensity: Vec3::splat(intensity),
        range: None,
    }
}

/// Which probes count as inside geometry depends on the triangles' winding, not on the
/// material's `doubleSided`: a closed block and an open-bottomed box on a floor flag the
/// same probes whether the scene is single- or double-sided.
#[test]
fn probes_inside_solids_are_found_however_the_material_is_flagged() {
    let inside = |p: Vec3| {
        [common::SOLID_BLOCK, common::OPEN_BOX]
            .iter()
            .any(|(min, max)| p.cmpgt(*min).all() && p.cmplt(*max).all())
    };
    // Probes at odd multiples of 0.125 m: none on a face.
    let bounds = Aabb {
        min: Vec3::new(-0.375, 0.125, -0.375),
        max: Vec3::new(3.375, 1.625, 1.875),
    };
    let settings = |invalid| GridSettings {
        spacing: 0.25,
        bands: 1,
        probe: ProbeSettings {
            rays: 128,
            sky: irv_bake::Sky::Constant(Vec3::ONE),
            ..Default::default()
        },
        validity: ValiditySettings {
            invalid,
            ..Default::default()
        },
        ..Default::default()
    };
    let run = |double_sided: bool, invalid| {
        let mut scene = common::solids_on_a_floor();
        scene.materials[0].double_sided = double_sided;
        let bvh = Bvh::build(&scene.triangles);
        bake_grid(
            &scene,
            &bvh,
            bounds,
            &settings(invalid),
            BakeControl::default(),
        )
        .unwrap()
    };
    let kept = run(false, InvalidProbes::Keep);
    let expected = kept
        .volume
        .positions
        .iter()
        .filter(|p| inside(Vec3::from_array(**p)))
        .count();
    assert!(expected >= 50, "{expected} probes inside the solids");
    for (p, f) in kept.volume.positions.iter().zip(&kept.volume.validity) {
        let want = !inside(Vec3::from_array(*p));
        assert_eq!(f & validity::VALID != 0, want, "{p:?} single-sided");
    }
    assert_eq!(kept.invalid, expected);
    let double = run(true, InvalidProbes::Keep);
    assert_eq!(double.volume.validity, kept.volume.validity, "double-sided");
    assert_eq!(double.invalid, expected);

    // Relocation and dilation do the same for both.
    let single = run(false, InvalidProbes::RelocateThenDilate);
    let double = run(true, InvalidProbes::RelocateThenDilate);
    assert_eq!(single.volume.validity, double.volume.validity);
    assert_eq!(single.volume.positions, double.volume.positions);
    assert_eq!(
        (single.relocated, single.dilated, single.invalid),
        (double.relocated, double.dilated, double.invalid)
    );
    assert_eq!(single.relocated + single.dilated + single.invalid, expected);
    assert!(single.relocated > 0 && single.invalid == 0, "{single:?}");
}

/// With `validity.visibility` the file says which corners each part of a leaf sees: on
/// the dark side of a wall lit from the other, the runtime reads almost none of the
/// light the lit side's probes hold, and without it much of it.
#[test]
fn visibility_keeps_light_on_its_side_of_a_wall() {
    use irv_bake::scene::{Alpha, Material};
    use irv_sh::glam::Vec4;
    // A wall slab at x in [0.95, 1.2]; an emitter at x = 0.2 facing it; no sky.
    let mut scene = common::closed_box(Vec3::new(0.95, -1.0, -1.0), Vec3::new(1.2, 3.0, 3.0));
    scene.materials.push(Material {
        name: "lamp".into(),
        base_color: Vec4::ONE,
        base_color_texture: None,
        emissive: Vec3::splat(5.0),
        emissive_texture: None,
        double_sided: false,
        alpha: Alpha::Opaque,
    });
    let q = |y: f32, z: f32| Vec3::new(0.2, y, z);
    // Counter-clockwise seen from +x: the front faces the wall.
    for tri in [
        [q(-1.0, -1.0), q(3.0, -1.0), q(3.0, 3.0)],
        [q(-1.0, -1.0), q(3.0, 3.0), q(-1.0, 3.0)],
    ] {
        scene.triangles.push(irv_bake::Triangle {
            p: tri,
            uv: [irv_sh::glam::Vec2::ZERO; 3],
            material: 1,
        });
    }
    let bvh = Bvh::build(&scene.triangles);
    let bounds = Aabb {
        min: Vec3::new(0.25, 0.25, 0.25),
        max: Vec3::new(1.75, 1.75, 1.75),
    };
    let bake = |visibility: bool| {
        let settings = GridSettings {
            spacing: 0.5,
            bands: 3,
            probe: ProbeSettings {
                rays: 256,
                ..Default::default()
            },
            validity: ValiditySettings {
                visibility,
                ..Default::default()
            },
            ..Default::default()
        };
        let b = bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap();
        AlignedBytes::copy_from(&irv_format::to_bytes(&b.volume).unwrap())
    };
    let (with, without) = (bake(true), bake(false));
    let with = Volume::from_bytes(with.as_bytes()).unwrap();
    let without = Volume::from_bytes(without.as_bytes()).unwrap();
    let vis = with.file().visibility().expect("a visibility section");
    // Only the leaves the wall passes through (x in [0.75, 1.25]) have lattices.
    assert_eq!(vis.entries.len(), 9);
    assert!(without.file().visibility().is_none());
    let lit = |v: &Volume<'_>, p: Vec3| v.irradiance(p, Vec3::NEG_X, Mode::Trilinear).x;
    let mut dark_side = (0.0, 0.0);
    for (y, z) in [(0.5, 0.5), (1.0, 1.3), (1.4, 0.8)] {
        // 1 cm behind the wall, in a cell whose far corners are on the lit side.
        let p = Vec3::new(1.21, y, z);
        dark_side.0 += lit(&with, p);
        dark_side.1 += lit(&without, p);
        // The lit side reads its light either way.
        let l = Vec3::new(0.8, y, z);
        assert!(lit(&with, l) > 0.5 * lit(&without, l), "{l}");
    }
    assert!(
        dark_side.1 > 0.1 && dark_side.0 < 0.05 * dark_side.1,
        "dark side with visibility {}, without {}",
        dark_side.0,
        dark_side.1
    );
}

#[test]
fn samples_walled_off_from_the_light_are_flagged_and_not_blended() {
    // A closed, lamp-lit room in a bake box 0.85 m larger on every side, no sky: the
    // samples outside its walls, floor and ceiling receive no light and no segment joins
    // them to the inside. The grid (0.5 m from the box's corner) puts samples 0.15 m
    // outside the slabs' outer faces and 0.15 m inside the room, so the cells next to
    // the floor and the walls reach outside.
    let scene = common::lit_shell();
    let bvh = Bvh::build(&scene.triangles);
    let (lo, hi) = common::SHELL_ROOM;
    let bounds = Aabb {
        min: lo - Vec3::splat(0.85),
        max: hi + Vec3::splat(0.85),
    };
    let bake = |unreachable: bool| {
        let settings = GridSettings {
            spacing: 0.5,
            bands: 3,
            probe: ProbeSettings {
                rays: 256,
                ..Default::default()
            },
            validity: ValiditySettings {
                unreachable,
                // The flags alone, without the lattices that also hide the outside.
                visibility: false,
                ..Default::default()
            },
            ..Default::default()
        };
        bake_grid(&scene, &bvh, bounds, &settings, BakeControl::default()).unwrap()
    };
    let (flagged, plain) = (bake(true), bake(false));
    let outer = |p: Vec3| {
        let w = common::SHELL_WALL;
        p.cmplt(lo - Vec3::splat(w)).any() || p.cmpgt(hi + Vec3::splat(w)).any()
    };
    let v = &flagged.volume;
    let traced = |f: u8| f & (validity::VALID | validity::DILATED | validity::RELOCATED) == 1;
    let outside: Vec<usize> = (0..v.positions.len())
        .filter(|&s| traced(v.validity[s]) && outer(Vec3::from_array(v.positions[s])))
        .collect();
    let marked: Vec<usize> = (0..v.positions.len())
        .filter(|&s| v.validity[s] & validity::UNREACHABLE != 0)
        .collect();
    // Every sample beyond the slabs' outer faces that was traced where it stands, and
    // only those, in one group spanning the box.
    assert!(outside.len() > 200, "{} outside", outside.len());
    assert_eq!(marked, outside);
    assert_eq!(flagged.unreachable.len(), 1, "{:?}", flagged.unreachable);
    let region = &flagged.unreachable[0];
    assert_eq!(region.samples, outside.len());
    assert_eq!(region.min, bounds.min);
    assert_eq!(region.max, Vec3::from_array(v.bounds_max));
    assert!(plain.unreachable.is_empty());
    assert!(
        plain
            .volume
            .validity
            .iter()
            .all(|f| f & validity::UNREACHABLE == 0)
    );

    // Queries inside, next to the floor and the walls, whose cells reach outside: no
    // flagged sample carries weight, and they read brighter than with the outside
    // blended in.
    let with = AlignedBytes::copy_from(&irv_format::to_bytes(&flagged.volume).unwrap());
    let without = AlignedBytes::copy_from(&irv_format::to_bytes(&plain.volume).unwrap());
    let with = Volume::from_bytes(with.as_bytes()).unwrap();
    let without = Volume::from_bytes(without.as_bytes()).unwrap();
    let points = [
        Vec3::new(1.3, 0.05, 1.6),
        Vec3::new(0.05, 1.2, 1.4),
        Vec3::new(1.7, 1.1, 0.05),
    ];
    for p in points {
        let st = with.stencil(p, Mode::Trilinear);
        let weighted_outside = (0..st.len)
            .filter(|&j| st.weights[j] != 0.0)
            .any(|j| marked.contains(&(st.samples[j] as usize)));
        assert!(!weighted_outside, "{p}: a flagged sample has weight");
        let e = |v: &Volume<'_>| v.irradiance(p, Vec3::Y, Mode::Trilinear).x;
        assert!(
            e(&with) > 1.2 * e(&without),
            "{p}: {} against {}",
            e(&with),
            e(&without)
        );
    }
}
