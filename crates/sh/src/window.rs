//! Windowing: damping high bands so a truncated expansion does not ring.
//!
//! A truncated SH expansion of a bright, small source (the sun, a window) rings: the
//! reconstructed irradiance dips below zero on the far side. Multiplying band `l` by a
//! window `w_l` trades sharpness for positivity (Sloan, *Deringing Spherical Harmonics*,
//! 2017; Filament's cmgen does the same). `width` is the band at which a window reaches
//! zero; `Window::hann(bands)` and `Window::lanczos(bands)` use the band count.

use glam::Vec3;

/// A per-band window.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Window {
    /// `w_l = 1`.
    None,
    /// `w_l = (1 + cos(π l / width)) / 2` for `l < width`, else 0.
    Hann {
        /// Band where the window reaches zero (> 0).
        width: f32,
    },
    /// `w_l = sinc(π l / width)` for `l < width`, else 0 (`sinc x = sin x / x`).
    Lanczos {
        /// Band where the window reaches zero (> 0).
        width: f32,
    },
}

impl Window {
    /// Hann window reaching zero at `l = bands`.
    pub fn hann(bands: usize) -> Self {
        Window::Hann {
            width: bands as f32,
        }
    }

    /// Lanczos window reaching zero at `l = bands`.
    pub fn lanczos(bands: usize) -> Self {
        Window::Lanczos {
            width: bands as f32,
        }
    }

    /// The factor of band `l`.
    pub fn factor(&self, l: usize) -> f32 {
        let lf = l as f64;
        match *self {
            Window::None => 1.0,
            Window::Hann { width } => {
                let w = width as f64;
                if w <= 0.0 || lf >= w {
                    if l == 0 { 1.0 } else { 0.0 }
                } else {
                    (0.5 * (1.0 + crate::math::cos(core::f64::consts::PI * lf / w))) as f32
                }
            }
            Window::Lanczos { width } => {
                let w = width as f64;
                if l == 0 {
                    1.0
                } else if w <= 0.0 || lf >= w {
                    0.0
                } else {
                    let x = core::f64::consts::PI * lf / w;
                    (crate::math::sin(x) / x) as f32
                }
            }
        }
    }

    /// Multiplies each band of `coeffs` (a square length) by its factor, in place.
    pub fn apply(&self, coeffs: &mut [Vec3]) {
        let mut l = 0;
        while (l + 1) * (l + 1) <= coeffs.len() {
            let f = self.factor(l);
            for c in &mut coeffs[l * l..(l + 1) * (l + 1)] {
                *c *= f;
            }
            l += 1;
        }
    }
}

#[cfg(feature = "alloc")]
pub use auto::{AutoWindow, auto_window, min_irradiance};

#[cfg(feature = "alloc")]
mod auto {
    use alloc::vec;
    use alloc::vec::Vec;

    use glam::{DVec3, Vec3};

    use super::Window;
    use crate::ShError;
    use crate::basis;
    use crate::project::spherical_fibonacci_f64;

    /// What [`auto_window`] chose and found.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct AutoWindow {
        /// The window to apply ([`Window::None`] when no ringing below zero was found).
        pub window: Window,
        /// Minimum irradiance over the sphere and channels before windowing.
        pub min_before: f32,
        /// Minimum irradiance over the sphere and channels after windowing (>= 0 unless
        /// even the constant term is negative, which no window can fix).
        pub min_after: f32,
        /// Where `min_after` was found.
        pub min_direction: Vec3,
    }

    /// Minimum over the sphere and the three channels of the irradiance of `radiance`
    /// (a square number of coefficients), and where it is: a dense spherical Fibonacci
    /// search refined by local descent from the eight lowest points.
    pub fn min_irradiance(radiance: &[Vec3]) -> Result<(f32, Vec3), ShError> {
        let bands = basis::bands_of_count(radiance.len()).ok_or(ShError::NotSquare {
            count: radiance.len(),
        })?;
        let mut irr: Vec<DVec3> = radiance.iter().map(|c| c.as_dvec3()).collect();
        for l in 0..bands {
            let a = crate::convolve::clamped_cosine_zonal(l);
            for c in &mut irr[l * l..(l + 1) * (l + 1)] {
                *c *= a;
            }
        }
        let mut scratch = vec![0.0f64; irr.len()];
        let mut value = |d: DVec3| -> f64 {
            basis::eval_basis_f64(d, &mut scratch);
            let mut acc = DVec3::ZERO;
            for (c, y) in irr.iter().zip(&scratch) {
                acc += *c * *y;
            }
            acc.min_element()
        };
        // Enough points to resolve the lobes of band `bands - 1` several times over.
        let n = (64 * bands * bands).clamp(2048, 65536) as u32;
        let mut best: Vec<(f64, DVec3)> = Vec::with_capacity(9);
        for i in 0..n {
            let d = spherical_fibonacci_f64(i, n);
            let v = value(d);
            if best.len() < 8 || v < best[best.len() - 1].0 {
                best.push((v, d));
                best.sort_by(|a, b| a.0.total_cmp(&b.0));
                best.truncate(8);
            }
        }
        let mut overall = (f64::INFINITY, DVec3::Z);
        let spacing = crate::math::sqrt(4.0 * core::f64::consts::PI / n as f64);
        for (mut v, mut d) in best {
            let mut step = spacing;
            while step > 1e-7 {
                let (t1, t2) = tangents(d);
                let mut improved = false;
                for dir in [t1, -t1, t2, -t2] {
                    let cand = (d + dir * step).normalize();
                    let cv = value(cand);
                    if cv < v {
                        v = cv;
                        d = cand;
                        improved = true;
                    }
                }
                if !improved {
                    step *= 0.5;
                }
            }
            if v < overall.0 {
                overall = (v, d);
            }
        }
        Ok((overall.0 as f32, overall.1.as_vec3()))
    }

    fn tangents(d: DVec3) -> (DVec3, DVec3) {
        let a = if d.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
        let t1 = d.cross(a).normalize();
        (t1, d.cross(t1))
    }

    /// Finds the mildest Hann window (largest width) that keeps the reconstructed
    /// irradiance of `radiance` non-negative everywhere, by bisection on the width.
    pub fn auto_window(radiance: &[Vec3]) -> Result<AutoWindow, ShError> {
        let bands = basis::bands_of_count(radiance.len()).ok_or(ShError::NotSquare {
            count: radiance.len(),
        })?;
        let (min_before, dir_before) = min_irradiance(radiance)?;
        if min_before >= 0.0 {
            return Ok(AutoWindow {
                window: Window::None,
                min_before,
                min_after: min_before,
                min_direction: dir_before,
            });
        }
        let try_width = |w: f32| -> Result<(f32, Vec3), ShError> {
            let mut c = radiance.to_vec();
            Window::Hann { width: w }.apply(&mut c);
            min_irradiance(&c)
        };
        // Width <= 1 keeps only the constant term: the most a window can do.
        let (mut lo, mut hi) = (1.0f32, 64.0 * bands as f32);
        let (lo_min, lo_dir) = try_width(lo)?;
        if lo_min < 0.0 {
            return Ok(AutoWindow {
                window: Window::Hann { width: lo },
                min_before,
                min_after: lo_min,
                min_direction: lo_dir,
            });
        }
        let mut found = (lo_min, lo_dir);
        for _ in 0..24 {
            let mid = crate::math::sqrt((lo * hi) as f64) as f32;
            let (m, d) = try_width(mid)?;
            if m >= 0.0 {
                lo = mid;
                found = (m, d);
            } else {
                hi = mid;
            }
        }
        Ok(AutoWindow {
            window: Window::Hann { width: lo },
            min_before,
            min_after: found.0,
            min_direction: found.1,
        })
    }
}
