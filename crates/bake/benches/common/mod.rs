//! What the tracer benchmarks share: the scenes and the incoherent rays.
#![allow(dead_code, unreachable_pub)]

use std::path::PathBuf;

use irv_bake::{Scene, Triangle};
use irv_sh::glam::{Vec2, Vec3};

pub struct Rng(pub u64);

impl Rng {
    pub fn f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(1);
        (irv_bake::trace::probe::hash64(self.0) >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn vec(&mut self) -> Vec3 {
        Vec3::new(self.f32(), self.f32(), self.f32())
    }
}

/// A million small triangles scattered through a 100 m cube (a dense, incoherent case).
pub fn soup(n: usize) -> Vec<Triangle> {
    let mut rng = Rng(7);
    (0..n)
        .map(|_| {
            let c = rng.vec() * 100.0;
            Triangle {
                p: [c, c + rng.vec() - 0.5, c + rng.vec() - 0.5],
                uv: [Vec2::ZERO; 3],
                material: 0,
            }
        })
        .collect()
}

pub fn rays(bounds_min: Vec3, bounds_max: Vec3, n: usize) -> Vec<(Vec3, Vec3)> {
    let mut rng = Rng(11);
    (0..n)
        .map(|_| {
            let o = bounds_min + (bounds_max - bounds_min) * rng.vec();
            let d = (rng.vec() * 2.0 - 1.0).normalize_or(Vec3::X);
            (o, d)
        })
        .collect()
}

/// The bundled scenes.
pub const BUNDLED: [&str; 3] = ["cornell-box", "doorway-room", "open-yard"];

/// The bundled scenes, the real Cornell box (from `../shared`, when present) and the
/// 1M-triangle soup, each named with its triangle count.
pub fn scenes() -> Vec<(String, Vec<Triangle>)> {
    let mut scenes = Vec::new();
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    for name in BUNDLED {
        let s = Scene::load(&assets.join(format!("{name}.gltf"))).expect("bundled scene");
        scenes.push((
            format!("{name} ({} triangles)", s.triangles.len()),
            s.triangles,
        ));
    }
    let cornell = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/scenes/cornell-vinc3r/cornellBox-2.80-Eevee-gltf.gltf");
    if let Ok(s) = Scene::load(&cornell) {
        scenes.push((
            format!("cornell box ({} triangles)", s.triangles.len()),
            s.triangles,
        ));
    }
    scenes.push(("soup (1M triangles)".into(), soup(1_000_000)));
    scenes
}

/// The bounds of `tris`.
pub fn bounds(tris: &[Triangle]) -> (Vec3, Vec3) {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for t in tris {
        for p in t.p {
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    (lo, hi)
}
