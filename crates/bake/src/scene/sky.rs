//! What rays that escape the scene see: a constant colour or an environment map
//! (equirectangular, cube or angular, as `irv-sh` loads them), in cd/m².

use std::sync::Arc;

use irv_sh::env::EnvMap;
use irv_sh::glam::Vec3;

/// Radiance arriving from outside the scene.
#[derive(Clone, Debug, PartialEq)]
pub enum Sky {
    /// The same in every direction.
    Constant(Vec3),
    /// An environment map, looked up at the nearest texel (glTF frame: +Y up; the map's
    /// directions as `irv_sh::project` defines them).
    Map(Arc<EnvMap>),
}

impl Default for Sky {
    fn default() -> Self {
        Sky::Constant(Vec3::ZERO)
    }
}

impl Sky {
    /// Radiance along unit direction `d`.
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        match self {
            Sky::Constant(c) => *c,
            Sky::Map(map) => lookup(map, d),
        }
    }
}

fn index(x: f32, n: usize) -> usize {
    ((x * n as f32) as usize).min(n.saturating_sub(1))
}

/// The texel of `map` whose solid angle holds `d` (the inverse of the texel directions in
/// `irv_sh::project`).
fn lookup(map: &EnvMap, d: Vec3) -> Vec3 {
    use core::f32::consts::PI;
    match map {
        EnvMap::Equirect {
            width,
            height,
            texels,
        } => {
            let theta = d.y.clamp(-1.0, 1.0).acos();
            let phi = d.x.atan2(-d.z);
            let u = phi / (2.0 * PI) + 0.5;
            let i = index(u - u.floor(), *width);
            let j = index(theta / PI, *height);
            texels.get(j * width + i).copied().unwrap_or(Vec3::ZERO)
        }
        EnvMap::Cube { size, faces } => {
            let a = d.abs();
            let (face, s, t) = if a.x >= a.y && a.x >= a.z {
                if d.x > 0.0 {
                    (0, -d.z / a.x, -d.y / a.x)
                } else {
                    (1, d.z / a.x, -d.y / a.x)
                }
            } else if a.y >= a.z {
                if d.y > 0.0 {
                    (2, d.x / a.y, d.z / a.y)
                } else {
                    (3, d.x / a.y, -d.z / a.y)
                }
            } else if d.z > 0.0 {
                (4, d.x / a.z, -d.y / a.z)
            } else {
                (5, -d.x / a.z, -d.y / a.z)
            };
            let i = index(0.5 * (s + 1.0), *size);
            let j = index(0.5 * (t + 1.0), *size);
            faces[face].get(j * size + i).copied().unwrap_or(Vec3::ZERO)
        }
        EnvMap::Angular { size, texels } => {
            let theta = (-d.z).clamp(-1.0, 1.0).acos();
            let r = theta / PI;
            let len = (d.x * d.x + d.y * d.y).sqrt();
            let (u, v) = if len > 0.0 {
                (r * d.x / len, r * d.y / len)
            } else {
                (0.0, 0.0)
            };
            let i = index(0.5 * (u + 1.0), *size);
            let j = index(0.5 * (1.0 - v), *size);
            texels.get(j * size + i).copied().unwrap_or(Vec3::ZERO)
        }
        // A layout added to irv-sh later: nothing until it is taught here.
        _ => Vec3::ZERO,
    }
}
