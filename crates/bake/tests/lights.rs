//! `[lights] directional`: a sun left to the renderer is exactly the delta each probe
//! leaves out, and the volume says so.

use std::path::Path;

use irv_bake::control::BakeControl;
use irv_bake::trace::integrator::{DirectLight, Tracer};
use irv_bake::{BakeConfig, Bvh, InvalidProbes, Scene};
use irv_format::RuntimeLight;
use irv_sh::glam::Vec3;

#[test]
fn a_sun_left_to_the_renderer_is_exactly_what_the_probes_leave_out() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let scene = Scene::load(&dir.join("doorway-room.gltf")).unwrap();
    let own = BakeConfig::load(&dir.join("doorway-room.toml")).unwrap();
    let mut config = BakeConfig {
        sky: own.sky.clone(),
        base_dir: own.base_dir.clone(),
        ..BakeConfig::default()
    };
    config.grid.spacing = 1.0;
    config.octree.max_level = 0;
    config.probes.rays = 64;
    // Every probe where it was placed: the two bakes hold the same positions.
    config.validity.invalid = InvalidProbes::Keep;
    let bake = |mode| {
        let mut c = config.clone();
        c.lights.directional = mode;
        irv_bake::bake(&c, &scene, BakeControl::default()).unwrap()
    };
    let (runtime, baked) = (bake(DirectLight::Runtime), bake(DirectLight::Baked));
    let (r, b) = (&runtime.grid().volume, &baked.grid().volume);
    assert_eq!(r.positions, b.positions);
    assert!(b.metadata.runtime_lights.is_empty());
    let [RuntimeLight::Directional { direction, .. }] = r.metadata.runtime_lights[..] else {
        panic!("{:?}", r.metadata.runtime_lights);
    };
    assert_eq!(
        Vec3::from_array(direction),
        match scene.lights[0] {
            irv_bake::Light::Directional { direction, .. } => direction,
            _ => panic!("the doorway room's light is its sun"),
        }
    );
    assert_eq!(r.metadata.settings["directional_lights"], "runtime");
    assert_eq!(b.metadata.settings["directional_lights"], "baked");

    let bvh = Bvh::build(&scene.triangles);
    let probe = config.grid_settings(config.sky().unwrap()).probe;
    let tracer =
        Tracer::new(&scene, &bvh, &probe.sky, probe.path, probe.seed).with_lights(probe.lights);
    let (mut with_sun, mut worst) = (0, 0.0f32);
    let (mut rs, mut bs) = ([0.0f32; 27], [0.0f32; 27]);
    for (i, p) in r.positions.iter().enumerate() {
        r.coefficients.decode_sample(3, i, &mut rs);
        b.coefficients.decode_sample(3, i, &mut bs);
        let delta = tracer.runtime_light_sh::<9>(Vec3::from_array(*p));
        if delta.coeffs[0].max_element() > 0.0 {
            with_sun += 1;
        }
        let scale = bs[..3].iter().fold(1.0f32, |m, v| m.max(v.abs()));
        for k in 0..9 {
            for c in 0..3 {
                let d = (bs[3 * k + c] - rs[3 * k + c] - delta.coeffs[k][c]).abs() / scale;
                worst = worst.max(d);
            }
        }
    }
    // Sunlit and shaded probes both, and each baked probe the runtime one plus its delta.
    assert!(
        with_sun > 0 && with_sun < r.positions.len(),
        "{with_sun} sunlit"
    );
    assert!(worst < 1e-5, "largest difference {worst} of a probe's L0");
}
