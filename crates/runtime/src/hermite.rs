//! Tricubic Hermite on a unit cell: values and first derivatives at the corners from the
//! data, mixed derivatives (twists) estimated by differences of the corner values. With
//! secants for every slope that interpolant is exactly trilinear, and it is linear in its
//! data, so it is the trilinear blend plus the slope basis times (slope − secant): only
//! the slope basis is needed here. With exact derivatives it reproduces cubics along the
//! axes and trilinear cross terms.

use irv_sh::glam::Vec3;

/// 1D cubic Hermite basis at `t`: (value at 0, value at 1, slope at 0, slope at 1).
#[inline(always)]
fn basis(t: f32) -> [f32; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    [
        2.0 * t3 - 3.0 * t2 + 1.0,
        3.0 * t2 - 2.0 * t3,
        t3 - 2.0 * t2 + t,
        t3 - t2,
    ]
}

/// The per-corner products of the 1D bases at one local position.
pub(crate) struct Hermite {
    /// Per axis: the value basis of the low and high end, then the slope basis.
    axes: [[f32; 4]; 3],
}

impl Hermite {
    #[inline(always)]
    pub(crate) fn new(t: Vec3) -> Self {
        Self {
            axes: [basis(t.x), basis(t.y), basis(t.z)],
        }
    }

    #[inline(always)]
    fn value(&self, a: usize, c: usize) -> f32 {
        self.axes[a][c >> a & 1]
    }

    #[inline(always)]
    fn slope(&self, a: usize, c: usize) -> f32 {
        self.axes[a][2 + (c >> a & 1)]
    }

    /// Weight of each corner's slope along x, y, z (local units: derivative × cell size).
    #[inline(always)]
    pub(crate) fn gradient_weights(&self, c: usize) -> Vec3 {
        let (vx, vy, vz) = (self.value(0, c), self.value(1, c), self.value(2, c));
        let (dx, dy, dz) = (self.slope(0, c), self.slope(1, c), self.slope(2, c));
        Vec3::new(dx * vy * vz, vx * dy * vz, vx * vy * dz)
    }
}
