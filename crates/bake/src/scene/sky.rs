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

/// The column and row of the equirectangular texel that holds `d`: the fast angles
/// where they are far enough from a texel edge to pick the same texel as the exact
/// ones, which decide the rest (so a lookup never depends on which path it took).
fn equirect_cell(d: Vec3, width: usize, height: usize) -> (usize, usize) {
    use core::f32::consts::PI;
    let y = d.y.clamp(-1.0, 1.0);
    let row = cell_clear_of_edges(
        fast_acos(y) * (height as f32 / PI),
        height,
        ANGLE_MARGIN * height as f32 / PI,
    );
    let column = cell_clear_of_edges(
        (fast_atan2(d.x, -d.z) / (2.0 * PI) + 0.5) * width as f32,
        width,
        ANGLE_MARGIN * width as f32 / (2.0 * PI),
    );
    match (column, row) {
        (Some(i), Some(j)) => (i, j),
        _ => equirect_cell_exact(d, width, height),
    }
}

fn equirect_cell_exact(d: Vec3, width: usize, height: usize) -> (usize, usize) {
    use core::f32::consts::PI;
    let theta = d.y.clamp(-1.0, 1.0).acos();
    let u = d.x.atan2(-d.z) / (2.0 * PI) + 0.5;
    (index(u - u.floor(), width), index(theta / PI, height))
}

/// How far, in radians, [`fast_acos`] and [`fast_atan2`] may be from the exact angles
/// (f32 `acos` and `atan2`) before a cell chosen from them could differ: well beyond
/// both their errors (their polynomials' and f32 rounding's), which the module's tests
/// bound.
pub(crate) const ANGLE_MARGIN: f32 = 1e-5;

/// `floor(x)` for a cell coordinate `x` of `n` cells, where `x` lies more than `margin`
/// from every cell edge and inside `[0, n)`; `None` otherwise (also for NaN).
pub(crate) fn cell_clear_of_edges(x: f32, n: usize, margin: f32) -> Option<usize> {
    if !(x >= margin && x < n as f32) {
        return None;
    }
    // Truncation is the floor here (x > 0), and `x - k` is exact below 2^23.
    let k = x as u32;
    let frac = x - k as f32;
    (frac >= margin && frac <= 1.0 - margin).then_some(k as usize)
}

/// `acos(x)` for `x` in `[-1, 1]` by Abramowitz and Stegun 4.4.46 (polynomial error
/// under 2e-8 rad), cheaper than `libm`'s `acosf` in an open scene's many sky lookups.
// The first coefficient is the fit's own, an ulp off π/2 in f32.
#[allow(clippy::approx_constant)]
pub(crate) fn fast_acos(x: f32) -> f32 {
    const A: [f32; 8] = [
        1.570_796_3,
        -0.214_598_8,
        0.088_978_99,
        -0.050_174_303,
        0.030_891_88,
        -0.017_088_126,
        0.006_670_09,
        -0.001_262_491_1,
    ];
    let a = x.abs();
    let mut p = A[7];
    for &c in A[..7].iter().rev() {
        p = p * a + c;
    }
    let r = (1.0 - a).max(0.0).sqrt() * p;
    if x < 0.0 {
        core::f32::consts::PI - r
    } else {
        r
    }
}

/// `atan2(y, x)` by Abramowitz and Stegun 4.4.49 on `[0, 1]` (polynomial error under
/// 2e-8 rad) and the octant's symmetries; NaN where both are zero, so that a caller
/// checking its cells with [`cell_clear_of_edges`] takes the exact path there.
pub(crate) fn fast_atan2(y: f32, x: f32) -> f32 {
    use core::f32::consts::{FRAC_PI_2, PI};
    const A: [f32; 8] = [
        -0.333_331_45,
        0.199_935_51,
        -0.142_089,
        0.106_562_64,
        -0.075_289_64,
        0.042_909_614,
        -0.016_165_737,
        0.002_866_225_7,
    ];
    let (ax, ay) = (x.abs(), y.abs());
    let z = ax.min(ay) / ax.max(ay);
    let z2 = z * z;
    let mut p = A[7];
    for &c in A[..7].iter().rev() {
        p = p * z2 + c;
    }
    let mut r = z + z * z2 * p;
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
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
            let (i, j) = equirect_cell(d, *width, *height);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn directions() -> Vec<Vec3> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let mut out: Vec<Vec3> = (0..300_000)
            .map(|_| Vec3::new(next(), next(), next()).normalize_or(Vec3::Y))
            .collect();
        out.extend([Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z]);
        out.extend([
            Vec3::new(-0.0, 0.0, 1.0),
            Vec3::new(0.0, -0.0, -1.0),
            Vec3::new(1.0, f32::NAN, 0.0),
        ]);
        out
    }

    #[test]
    fn fast_angles_stay_a_tenth_of_the_margin_from_the_exact_ones() {
        let mut worst = 0.0f64;
        for k in 0..=1_000_000 {
            let x = -1.0 + 2.0 * k as f32 / 1e6;
            worst = worst.max((fast_acos(x) as f64 - (x as f64).acos()).abs());
        }
        for d in directions().into_iter().filter(|d| d.is_finite()) {
            let exact = (d.x as f64).atan2(-d.z as f64);
            let mut e = (fast_atan2(d.x, -d.z) as f64 - exact).abs();
            // ±π are the same direction.
            e = e.min((e - 2.0 * core::f64::consts::PI).abs());
            worst = worst.max(e);
        }
        assert!(worst < ANGLE_MARGIN as f64 / 10.0, "{worst:e} rad");
    }

    #[test]
    fn equirect_cells_found_by_fast_angles_are_the_exact_ones() {
        use core::f32::consts::PI;
        for (w, h) in [(64, 32), (63, 31), (1024, 512), (8192, 4096), (1, 1)] {
            let mut dirs = directions();
            // On and beside the cell edges of both angles.
            for j in 0..=h.min(512) {
                let theta = PI * j as f32 / h as f32;
                for i in 0..=w.min(512) {
                    let phi = 2.0 * PI * (i as f32 / w as f32 - 0.5);
                    for off in [-1e-6f32, 0.0, 1e-6] {
                        let (t, p) = (theta + off, phi + off);
                        dirs.push(Vec3::new(t.sin() * p.sin(), t.cos(), -t.sin() * p.cos()));
                    }
                }
            }
            for d in dirs {
                assert_eq!(
                    equirect_cell(d, w, h),
                    equirect_cell_exact(d, w, h),
                    "{w}x{h} {d:?}"
                );
            }
        }
    }
}
