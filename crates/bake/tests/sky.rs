//! Environment lookups invert `irv_sh::project`'s texel directions for every layout, and
//! a probe under a half-lit sky matches the analytic SH.

use std::path::PathBuf;
use std::sync::Arc;

use irv_bake::scene::{Aabb, ImportReport};
use irv_bake::trace::probe::{ProbeSettings, probe_radiance};
use irv_bake::{Bvh, Scene, Sky};
use irv_sh::ShRgbL1;
use irv_sh::env::EnvMap;
use irv_sh::glam::Vec3;
use irv_sh::project::{angular_texel, cube_direction, equirect_texel};

/// A texel value that names the texel.
fn tag(k: usize) -> Vec3 {
    Vec3::new(k as f32, (k % 7) as f32, 1.0)
}

#[test]
fn lookups_return_the_texel_whose_centre_direction_is_asked() {
    let (w, h) = (64, 32);
    let eq = Sky::Map(Arc::new(EnvMap::Equirect {
        width: w,
        height: h,
        texels: (0..w * h).map(tag).collect(),
    }));
    for j in 0..h {
        for i in 0..w {
            let (d, _) = equirect_texel(w, h, i, j);
            assert_eq!(
                eq.radiance(d.as_vec3()),
                tag(j * w + i),
                "equirect ({i}, {j})"
            );
        }
    }
    let n = 16;
    let cube = Sky::Map(Arc::new(EnvMap::Cube {
        size: n,
        faces: std::array::from_fn(|f| (0..n * n).map(|k| tag(f * n * n + k)).collect()),
    }));
    let step = 2.0 / n as f64;
    for f in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let d = cube_direction(
                    f,
                    -1.0 + step * (i as f64 + 0.5),
                    -1.0 + step * (j as f64 + 0.5),
                );
                assert_eq!(
                    cube.radiance(d.normalize().as_vec3()),
                    tag(f * n * n + j * n + i),
                    "face {f} ({i}, {j})"
                );
            }
        }
    }
    let s = 33;
    let ang = Sky::Map(Arc::new(EnvMap::Angular {
        size: s,
        texels: (0..s * s).map(tag).collect(),
    }));
    let mut checked = 0;
    for j in 0..s {
        for i in 0..s {
            if let Some((d, _)) = angular_texel(s, i, j) {
                assert_eq!(
                    ang.radiance(d.as_vec3()),
                    tag(j * s + i),
                    "angular ({i}, {j})"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 700);
}

#[test]
fn a_probe_under_a_half_lit_sky() {
    // Radiance 1 from the upper hemisphere (y > 0), 0 below, and no geometry:
    // L00 = 2π · Y00 = √π; L1,-1 (the y lobe) = √(3/4π) · π; the x and z lobes vanish.
    let (w, h) = (256, 128);
    let texels = (0..w * h)
        .map(|k| if k / w < h / 2 { Vec3::ONE } else { Vec3::ZERO })
        .collect();
    let scene = Scene {
        path: PathBuf::from("sky only"),
        triangles: Vec::new(),
        materials: Vec::new(),
        textures: Vec::new(),
        lights: Vec::new(),
        bake_box: None,
        bounds: Aabb::EMPTY,
        cameras: Vec::new(),
        report: ImportReport::default(),
    };
    let settings = ProbeSettings {
        rays: 16384,
        sky: Sky::Map(Arc::new(EnvMap::Equirect {
            width: w,
            height: h,
            texels,
        })),
        seed: 1,
        ..Default::default()
    };
    let sh: ShRgbL1 = probe_radiance(&scene, &Bvh::build(&[]), Vec3::ZERO, 0, &settings);
    let pi = std::f32::consts::PI;
    assert!(
        (sh[0].x - pi.sqrt()).abs() < 2e-3 * pi.sqrt(),
        "{}",
        sh[0].x
    );
    let want_y = (3.0 / (4.0 * pi)).sqrt() * pi;
    assert!(
        (sh[1].x - want_y).abs() < 5e-3 * want_y,
        "{} vs {want_y}",
        sh[1].x
    );
    assert!(
        sh[2].x.abs() < 5e-3 && sh[3].x.abs() < 5e-3,
        "{} {}",
        sh[2].x,
        sh[3].x
    );
}
