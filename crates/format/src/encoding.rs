//! Coefficient encodings.
//!
//! | encoding | bytes per sample (B bands) | L2 | L5 | error bound per coefficient |
//! |---|---|---|---|---|
//! | `F32` | `12 B²` | 108 | 432 | exact |
//! | `F16` | `6 B²` | 54 | 216 | `2^-11` relative (normal range), saturates at ±65504 |
//! | `Unorm8` | `6 + 3 (B² - 1)` | 30 | 111 | L0 as f16; band `l` within `√(2l+1) L0 / 254` |
//!
//! `Unorm8` stores, per channel, the constant term `L0` as a half float and every higher
//! coefficient as a byte normalised by `√(2l+1) L0`: for a non-negative radiance
//! function `|L_lm| <= √(2l+1) L_00` (as `|Y_lm| <= √((2l+1)/4π)`), so the ratio lies in
//! [-1, 1]. Byte `q` decodes to `(q - 128)/127 · √(2l+1) L0`: zero is exact. Unity's
//! probe volumes and Unreal's volumetric lightmaps store L1/L2 the same way. Ratios
//! outside [-1, 1] (ringing, negative lobes) saturate and are counted.

use alloc::vec::Vec;

use irv_sh::half::{f16_to_f32, f32_to_f16_saturating};

/// How sample coefficients are stored (in a bake config: `"f32"`, `"f16"`, `"unorm8"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(u8)]
#[non_exhaustive]
pub enum Encoding {
    /// IEEE binary32.
    F32 = 0,
    /// IEEE binary16, saturating.
    F16 = 1,
    /// f16 L0 plus bytes normalised against it.
    Unorm8 = 2,
}

impl Encoding {
    /// Every encoding.
    pub const ALL: [Encoding; 3] = [Encoding::F32, Encoding::F16, Encoding::Unorm8];

    /// The encoding with this number.
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|e| *e as u8 == v)
    }

    /// Lower-case name (`f32`, `f16`, `unorm8`).
    pub fn name(self) -> &'static str {
        match self {
            Encoding::F32 => "f32",
            Encoding::F16 => "f16",
            Encoding::Unorm8 => "unorm8",
        }
    }

    /// Bytes of coefficients per sample for `bands` bands.
    pub fn bytes_per_sample(self, bands: u32) -> u64 {
        let n = (bands * bands) as u64;
        match self {
            Encoding::F32 => 12 * n,
            Encoding::F16 => 6 * n,
            Encoding::Unorm8 => 6 + 3 * (n - 1),
        }
    }
}

/// Encoded coefficients of every sample (`n` samples of `bands²` RGB coefficients).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Coefficients {
    /// `n · bands² · 3` floats, sample-major, then coefficient, then channel.
    F32(Vec<f32>),
    /// The same order as half-float bits.
    F16(Vec<u16>),
    /// Per sample 3 half-float L0 values, and per sample `(bands² - 1) · 3` bytes.
    Unorm8 {
        /// `n · 3` half-float bits.
        l0: Vec<u16>,
        /// `n · (bands² - 1) · 3` normalised bytes.
        rest: Vec<u8>,
    },
}

/// What encoding cost.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EncodeReport {
    /// Largest absolute error over all coefficients.
    pub max_abs_error: f32,
    /// Values that saturated (beyond ±65504 in f16 and in unorm8's L0, or a ratio
    /// beyond ±1 in unorm8).
    pub saturated: u64,
}

fn band_of(i: usize) -> usize {
    let mut l = 0;
    while (l + 1) * (l + 1) <= i {
        l += 1;
    }
    l
}

/// `√(2l+1)` for `l < 16` (the format's band limit), as a table so `no_std` needs no libm.
const SQRT_2L_PLUS_1: [f32; 16] = [
    1.0,
    1.732_050_8,
    2.236_068,
    2.645_751_3,
    3.0,
    3.316_624_8,
    3.605_551_2,
    3.872_983_4,
    4.123_105_6,
    4.358_899,
    4.582_576,
    4.795_831_5,
    5.0,
    5.196_152,
    5.385_164_8,
    5.567_764,
];

/// The normalisation `√(2l+1)` of coefficient index `i`.
pub(crate) fn unorm_scale(i: usize) -> f32 {
    SQRT_2L_PLUS_1[band_of(i).min(15)]
}

impl Coefficients {
    /// The encoding.
    pub fn encoding(&self) -> Encoding {
        match self {
            Coefficients::F32(_) => Encoding::F32,
            Coefficients::F16(_) => Encoding::F16,
            Coefficients::Unorm8 { .. } => Encoding::Unorm8,
        }
    }

    /// Encodes `values` (`n · bands² · 3` floats, finite) and reports the error.
    pub fn encode(values: &[f32], bands: u32, encoding: Encoding) -> (Self, EncodeReport) {
        let per = (bands * bands) as usize * 3;
        let mut report = EncodeReport::default();
        let coeffs = match encoding {
            Encoding::F32 => Coefficients::F32(values.to_vec()),
            Encoding::F16 => {
                let mut out = Vec::with_capacity(values.len());
                for v in values {
                    let h = f32_to_f16_saturating(*v);
                    if v.abs() > irv_sh::half::F16_MAX {
                        report.saturated += 1;
                    }
                    report.max_abs_error = report.max_abs_error.max((f16_to_f32(h) - v).abs());
                    out.push(h);
                }
                Coefficients::F16(out)
            }
            Encoding::Unorm8 => {
                let n = values.len().checked_div(per).unwrap_or(0);
                let mut l0 = Vec::with_capacity(n * 3);
                let mut rest = Vec::with_capacity(n * (per - 3));
                for s in values.chunks_exact(per) {
                    let base: [f32; 3] = core::array::from_fn(|c| {
                        let h = f32_to_f16_saturating(s[c]);
                        if s[c].abs() > irv_sh::half::F16_MAX {
                            report.saturated += 1;
                        }
                        l0.push(h);
                        report.max_abs_error =
                            report.max_abs_error.max((f16_to_f32(h) - s[c]).abs());
                        f16_to_f32(h)
                    });
                    for (k, v) in s[3..].iter().enumerate() {
                        let (i, c) = (1 + k / 3, k % 3);
                        let scale = if base[c] > 0.0 {
                            unorm_scale(i) * base[c]
                        } else {
                            0.0
                        };
                        let r = if scale > 0.0 { v / scale } else { 0.0 };
                        if r.abs() > 1.0 || (scale == 0.0 && *v != 0.0) {
                            report.saturated += 1;
                        }
                        // x + 128.5 is in [1.5, 255.5]: truncation rounds half up.
                        let q = (r.clamp(-1.0, 1.0) * 127.0 + 128.5) as u8;
                        rest.push(q);
                        let back = (q as f32 - 128.0) / 127.0 * scale;
                        if r.abs() <= 1.0 {
                            report.max_abs_error = report.max_abs_error.max((back - v).abs());
                        }
                    }
                }
                Coefficients::Unorm8 { l0, rest }
            }
        };
        (coeffs, report)
    }

    /// Decodes sample `s` into `out` (`bands² · 3` floats).
    pub fn decode_sample(&self, bands: u32, s: usize, out: &mut [f32]) {
        decode_sample(self.raw(), bands, s, out)
    }

    /// Number of samples held.
    pub fn sample_count(&self, bands: u32) -> usize {
        let per = (bands * bands) as usize * 3;
        match self {
            Coefficients::F32(v) => v.len() / per.max(1),
            Coefficients::F16(v) => v.len() / per.max(1),
            Coefficients::Unorm8 { l0, .. } => l0.len() / 3,
        }
    }

    pub(crate) fn raw(&self) -> RawCoefficients<'_> {
        match self {
            Coefficients::F32(v) => RawCoefficients::F32(v),
            Coefficients::F16(v) => RawCoefficients::F16(v),
            Coefficients::Unorm8 { l0, rest } => RawCoefficients::Unorm8 { l0, rest },
        }
    }
}

/// Borrowed coefficients, as stored in a file or in [`Coefficients`].
#[derive(Clone, Copy, Debug)]
pub(crate) enum RawCoefficients<'a> {
    F32(&'a [f32]),
    F16(&'a [u16]),
    Unorm8 { l0: &'a [u16], rest: &'a [u8] },
}

/// Decodes the first `min(out.len(), bands² · 3)` floats of sample `s` (a prefix: the
/// lowest bands), so a caller wanting fewer bands decodes no more than it uses.
#[inline]
pub(crate) fn decode_sample(raw: RawCoefficients<'_>, bands: u32, s: usize, out: &mut [f32]) {
    let per = (bands * bands) as usize * 3;
    let n = out.len().min(per);
    let out = &mut out[..n];
    match raw {
        RawCoefficients::F32(v) => out.copy_from_slice(&v[s * per..s * per + n]),
        RawCoefficients::F16(v) => {
            for (o, h) in out.iter_mut().zip(&v[s * per..s * per + n]) {
                *o = f16_to_f32(*h);
            }
        }
        RawCoefficients::Unorm8 { l0, rest } => {
            let base: [f32; 3] = core::array::from_fn(|c| f16_to_f32(l0[s * 3 + c]));
            let head = n.min(3);
            out[..head].copy_from_slice(&base[..head]);
            let stride = per - 3;
            for (k, q) in rest[s * stride..s * stride + (n - head)].iter().enumerate() {
                let (i, c) = (1 + k / 3, k % 3);
                let scale = if base[c] > 0.0 {
                    unorm_scale(i) * base[c]
                } else {
                    0.0
                };
                out[3 + k] = (*q as f32 - 128.0) / 127.0 * scale;
            }
        }
    }
}
