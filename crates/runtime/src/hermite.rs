//! Tricubic Hermite weights on a unit cell: values and first derivatives at the corners
//! from the data, mixed derivatives (twists) estimated from the corner values. With exact
//! derivatives it reproduces every tricubic; with secants for missing gradients it
//! reproduces the trilinear interpolant.

use irv_sh::glam::Vec3;

/// 1D cubic Hermite basis at `t`: (value at 0, value at 1, slope at 0, slope at 1).
#[inline]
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
    pub(crate) fn new(t: Vec3) -> Self {
        Self {
            axes: [basis(t.x), basis(t.y), basis(t.z)],
        }
    }

    #[inline]
    fn value(&self, a: usize, c: usize) -> f32 {
        self.axes[a][c >> a & 1]
    }

    #[inline]
    fn slope(&self, a: usize, c: usize) -> f32 {
        self.axes[a][2 + (c >> a & 1)]
    }

    /// Weight of each corner's slope along x, y, z (local units: derivative × cell size).
    pub(crate) fn gradient_weights(&self, c: usize) -> Vec3 {
        let (vx, vy, vz) = (self.value(0, c), self.value(1, c), self.value(2, c));
        let (dx, dy, dz) = (self.slope(0, c), self.slope(1, c), self.slope(2, c));
        Vec3::new(dx * vy * vz, vx * dy * vz, vx * vy * dz)
    }

    /// Weight of each corner's value, twists included (they are differences of values).
    pub(crate) fn value_weights(&self) -> [f32; 8] {
        let mut w = [0.0f32; 8];
        let mut triple = 0.0;
        for c in 0..8 {
            let v = [self.value(0, c), self.value(1, c), self.value(2, c)];
            let d = [self.slope(0, c), self.slope(1, c), self.slope(2, c)];
            w[c] += v[0] * v[1] * v[2];
            // ∂²/∂a∂b at c ≈ the mixed difference over the face through c spanned by a, b.
            for (a, b, other) in [(0, 1, 2), (0, 2, 1), (1, 2, 0)] {
                let twist = d[a] * d[b] * v[other];
                let base = c & !(1 << a) & !(1 << b);
                w[base | 1 << a | 1 << b] += twist;
                w[base | 1 << a] -= twist;
                w[base | 1 << b] -= twist;
                w[base] += twist;
            }
            triple += d[0] * d[1] * d[2];
        }
        // ∂³/∂x∂y∂z ≈ the cell's alternating sum of corner values.
        for (k, wk) in w.iter_mut().enumerate() {
            let sign = if (3 - (k as u32).count_ones()).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            *wk += sign * triple;
        }
        w
    }
}
