//! Lighting along an animation path: the samples a volume file's path section holds
//! (`irv bake` with a `[path]` config), read in place. A scripted object looks its
//! lighting up by time instead of by position, from a fraction of a volume's memory.

use irv_format::PathView;
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::ObjectLighting;

/// The path samples of a volume file.
#[derive(Clone, Copy, Debug)]
pub struct PathLighting<'a> {
    view: PathView<'a>,
    per: usize,
}

impl<'a> PathLighting<'a> {
    /// The file's path samples; `None` when it has none.
    pub fn new(file: &irv_format::Volume<'a>) -> Option<Self> {
        Self::from_view(file.path()?)
    }

    /// From a path-samples view; `None` when it holds no samples.
    pub fn from_view(view: PathView<'a>) -> Option<Self> {
        if view.times.is_empty() {
            return None;
        }
        Some(Self {
            view,
            per: (view.bands * view.bands) as usize * 3,
        })
    }

    /// Number of samples.
    pub fn sample_count(&self) -> usize {
        self.view.times.len()
    }

    /// SH bands per sample.
    pub fn bands(&self) -> u32 {
        self.view.bands
    }

    /// First and last sample time (seconds).
    pub fn span(&self) -> (f32, f32) {
        let t = self.view.times;
        (t[0], t[t.len() - 1])
    }

    /// Whether samples carry gradients (offsets from the path extrapolate with them).
    pub fn has_gradients(&self) -> bool {
        self.view.gradients.is_some()
    }

    /// The samples around `t` and the weight of the second: times outside the span (and
    /// NaN) clamp to its ends.
    #[inline]
    fn bracket(&self, t: f32) -> (usize, usize, f32) {
        let times = self.view.times;
        let (t0, t1) = self.span();
        // NaN lands on the first sample.
        if t.is_nan() || t <= t0 {
            return (0, 0, 0.0);
        }
        if t >= t1 {
            return (times.len() - 1, times.len() - 1, 0.0);
        }
        // times[k - 1] <= t < times[k], 1 <= k < len.
        let k = times.partition_point(|&x| x <= t);
        let (a, b) = (times[k - 1], times[k]);
        (k - 1, k, ((t - a) / (b - a)).clamp(0.0, 1.0))
    }

    /// The position on the path at `t` (linear between samples).
    pub fn position(&self, t: f32) -> Vec3 {
        let (a, b, w) = self.bracket(t);
        let p = self.view.positions;
        Vec3::from_array(p[a]).lerp(Vec3::from_array(p[b]), w)
    }

    fn blend<const N: usize>(values: &[f32], per: usize, a: usize, b: usize, w: f32) -> ShRgb<N> {
        let mut out = ShRgb::<N>::ZERO;
        let n = N.min(per / 3);
        let (va, vb) = (
            &values[a * per..a * per + per],
            &values[b * per..b * per + per],
        );
        for i in 0..n {
            let x = Vec3::new(va[3 * i], va[3 * i + 1], va[3 * i + 2]);
            let y = Vec3::new(vb[3 * i], vb[3 * i + 1], vb[3 * i + 2]);
            out.coeffs[i] = x.lerp(y, w);
        }
        out
    }

    /// Radiance SH on the path at time `t`: linear in time between the two samples
    /// around it. Bands beyond the file's are zero.
    pub fn sample<const N: usize>(&self, t: f32) -> ShRgb<N> {
        let (a, b, w) = self.bracket(t);
        Self::blend(self.view.coefficients, self.per, a, b, w)
    }

    /// The gradient `[∂/∂x, ∂/∂y, ∂/∂z]` at `t` (zero without gradients).
    pub fn gradient<const N: usize>(&self, t: f32) -> [ShRgb<N>; 3] {
        let Some(g) = self.view.gradients else {
            return [ShRgb::ZERO; 3];
        };
        let (a, b, w) = self.bracket(t);
        let nb = self.per / 3;
        // Per sample one block per axis, laid out like the coefficients.
        let axis = |k: usize| {
            let slice = |s: usize| {
                &g[s * 3 * self.per + k * self.per..s * 3 * self.per + (k + 1) * self.per]
            };
            let mut out = ShRgb::<N>::ZERO;
            let (ga, gb) = (slice(a), slice(b));
            for i in 0..N.min(nb) {
                let x = Vec3::new(ga[3 * i], ga[3 * i + 1], ga[3 * i + 2]);
                let y = Vec3::new(gb[3 * i], gb[3 * i + 1], gb[3 * i + 2]);
                out.coeffs[i] = x.lerp(y, w);
            }
            out
        };
        [axis(0), axis(1), axis(2)]
    }

    /// [`sample`](Self::sample) for a point `offset` from the path: first-order Taylor
    /// extrapolation with the interpolated gradient (the path value without gradients).
    pub fn sample_offset<const N: usize>(&self, t: f32, offset: Vec3) -> ShRgb<N> {
        let mut out = self.sample::<N>(t);
        if self.view.gradients.is_some() && offset.is_finite() {
            let g = self.gradient::<N>(t);
            for a in 0..3 {
                out += g[a] * offset[a];
            }
        }
        out
    }

    /// What [`crate::Volume::object_lighting`] gives, from the path: the SH at the
    /// object's centroid (`offset` from the path at `t`) and the gradient, for per-vertex
    /// extrapolation or PRT.
    pub fn object_lighting<const N: usize>(&self, t: f32, offset: Vec3) -> ObjectLighting<N> {
        let offset = if offset.is_finite() {
            offset
        } else {
            Vec3::ZERO
        };
        // The gradient once, for both the extrapolation and the result.
        let gradient = self.gradient::<N>(t);
        let mut sh = self.sample::<N>(t);
        for a in 0..3 {
            sh += gradient[a] * offset[a];
        }
        ObjectLighting {
            centroid: self.position(t) + offset,
            sh,
            gradient,
        }
    }
}
