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
    /// One factor per band, as [`auto_window`] fits them (bands beyond the array: 0).
    PerBand {
        /// `w_0 .. w_15`.
        factors: [f32; PER_BAND],
    },
}

/// Bands a [`Window::PerBand`] holds (the format's limit).
pub const PER_BAND: usize = 16;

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
            Window::PerBand { factors } => factors.get(l).copied().unwrap_or(0.0),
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

    /// The window closest to none that keeps the reconstructed irradiance of `radiance`
    /// non-negative everywhere: one factor per band, `w_0 = 1`, minimising the
    /// irradiance energy removed, `Σ_l (1 − w_l)² Â_l² Σ_m |c_lm|²`. The set of factors
    /// with non-negative irradiance is convex (an intersection of half-spaces, one per
    /// direction and channel), so this is a convex quadratic programme: solved by
    /// cutting planes (each round adds the constraints at the current minimum that
    /// [`min_irradiance`] finds) and Hildreth's dual coordinate ascent, then shrunk
    /// towards the constant term by the least amount that makes the minimum ≥ 0.
    ///
    /// Against the mildest Hann window (one parameter): for a directional light at L2,
    /// Hann must halve L1 and drop L2, 0.5 of the light's irradiance wrong facing it;
    /// these factors (≈ 0.85, 0.95) stay within 0.12 of it, near the 0.094 that L2
    /// truncation costs unwindowed.
    pub fn auto_window(radiance: &[Vec3]) -> Result<AutoWindow, ShError> {
        let bands = basis::bands_of_count(radiance.len()).ok_or(ShError::NotSquare {
            count: radiance.len(),
        })?;
        let (min_before, dir_before) = min_irradiance(radiance)?;
        if min_before >= 0.0 || bands == 1 {
            return Ok(AutoWindow {
                window: Window::None,
                min_before,
                min_after: min_before,
                min_direction: dir_before,
            });
        }
        let bands = bands.min(super::PER_BAND);
        let zonal: Vec<f64> = (0..bands)
            .map(crate::convolve::clamped_cosine_zonal)
            .collect();
        // Weight of band l in the objective (+ a little, so bands without energy stay
        // defined and the programme strictly convex).
        let energy: Vec<f64> = (0..bands)
            .map(|l| {
                radiance[l * l..(l + 1) * (l + 1)]
                    .iter()
                    .map(|c| c.as_dvec3().length_squared())
                    .sum::<f64>()
                    * zonal[l]
                    * zonal[l]
            })
            .collect();
        let total: f64 = energy.iter().sum();
        let h: Vec<f64> = energy[1..]
            .iter()
            .map(|e| e + 1e-9 * total + f64::MIN_POSITIVE)
            .collect();
        let windowed = |w: &[f64]| -> Vec<Vec3> {
            let mut c = radiance.to_vec();
            for l in 0..bands {
                let f = if l == 0 { 1.0 } else { w[l - 1] };
                for x in &mut c[l * l..(l + 1) * (l + 1)] {
                    *x = (x.as_dvec3() * f).as_vec3();
                }
            }
            for x in &mut c[bands * bands..] {
                *x = Vec3::ZERO;
            }
            c
        };
        // Constraints `g·u <= e` on u = w − 1 (per band l >= 1): the box, then one per
        // direction and channel as the cutting planes find them.
        let d = bands - 1;
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for l in 0..d {
            let mut g = vec![0.0; d];
            g[l] = 1.0;
            rows.push((g.clone(), 0.0)); // w_l <= 1
            g[l] = -1.0;
            rows.push((g, 1.0)); // w_l >= 0
        }
        let mut scratch = vec![0.0f64; bands * bands];
        let mut add_direction = |rows: &mut Vec<(Vec<f64>, f64)>, n: DVec3| {
            basis::eval_basis_f64(n, &mut scratch);
            for ch in 0..3 {
                // Irradiance of band l at n in this channel.
                let band = |l: usize| -> f64 {
                    (l * l..(l + 1) * (l + 1))
                        .map(|i| radiance[i].as_dvec3()[ch] * scratch[i])
                        .sum::<f64>()
                        * zonal[l]
                };
                let g: Vec<f64> = (1..bands).map(band).collect();
                // g0 + Σ g_l (u_l + 1) >= 0  <=>  −g·u <= g0 + Σ g_l.
                let e = band(0) + g.iter().sum::<f64>();
                rows.push((g.iter().map(|x| -x).collect(), e));
            }
        };
        add_direction(&mut rows, dir_before.as_dvec3());
        let mut u = vec![0.0f64; d];
        let mut lambda: Vec<f64> = Vec::new();
        let scale = (radiance[0].as_dvec3().max_element() * zonal[0] * 0.282_094_791_773_878_14)
            .abs()
            .max(f64::MIN_POSITIVE);
        for _round in 0..64 {
            lambda.resize(rows.len(), 0.0);
            // Hildreth: coordinate ascent on the dual of min Σ h u² s.t. g·u <= e, with
            // u = −H⁻¹ Gᵀ λ / 2 kept up to date.
            for _sweep in 0..400 {
                let mut moved = 0.0f64;
                for (k, (g, e)) in rows.iter().enumerate() {
                    let q: f64 = g.iter().zip(&h).map(|(g, h)| g * g / (2.0 * h)).sum();
                    if q <= 0.0 {
                        continue;
                    }
                    let gu: f64 = g.iter().zip(&u).map(|(g, u)| g * u).sum();
                    let next = (lambda[k] + (gu - e) / q).max(0.0);
                    let step = next - lambda[k];
                    if step != 0.0 {
                        lambda[k] = next;
                        for ((u, g), h) in u.iter_mut().zip(g).zip(&h) {
                            *u -= step * g / (2.0 * h);
                        }
                        moved = moved.max(step.abs() * q);
                    }
                }
                if moved <= 1e-12 * scale {
                    break;
                }
            }
            let w: Vec<f64> = u.iter().map(|u| (1.0 + u).clamp(0.0, 1.0)).collect();
            let (m, n) = min_irradiance(&windowed(&w))?;
            if m as f64 >= -1e-7 * scale {
                break;
            }
            add_direction(&mut rows, n.as_dvec3());
        }
        let mut w: Vec<f64> = u.iter().map(|u| (1.0 + u).clamp(0.0, 1.0)).collect();
        // The minimum is concave in the factors and equals the constant term's, m0, at
        // w = 0: shrinking w by t = m0 / (m0 − m) makes it >= 0.
        let (mut found, mut dir) = min_irradiance(&windowed(&w))?;
        let (m0, d0) = min_irradiance(&windowed(&vec![0.0; d]))?;
        if found < 0.0 {
            if m0 <= 0.0 {
                w.iter_mut().for_each(|w| *w = 0.0);
                (found, dir) = (m0, d0);
            } else {
                let t = m0 as f64 / (m0 as f64 - found as f64) * (1.0 - 1e-6);
                w.iter_mut().for_each(|w| *w *= t);
                (found, dir) = min_irradiance(&windowed(&w))?;
            }
        }
        let mut factors = [0.0f32; super::PER_BAND];
        factors[0] = 1.0;
        for (f, w) in factors[1..].iter_mut().zip(&w) {
            *f = *w as f32;
        }
        Ok(AutoWindow {
            window: Window::PerBand { factors },
            min_before,
            min_after: found,
            min_direction: dir,
        })
    }
}
