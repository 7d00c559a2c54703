//! Half-float packing that saturates instead of overflowing to infinity.
//!
//! IEEE binary16 tops out at 65504; a plain conversion turns a bright sun into `Inf`,
//! which then poisons every interpolation. Here values beyond ±65504 clamp to ±65504,
//! NaN becomes 0 (and is counted), and rounding is to nearest, ties to even.

/// Largest finite half-float value.
pub const F16_MAX: f32 = 65504.0;
/// Smallest positive normal half-float value, 2^-14.
pub const F16_MIN_NORMAL: f32 = 6.103_515_6e-5;

/// Converts to binary16 bits, saturating at ±65504; NaN → +0.
pub fn f32_to_f16_saturating(x: f32) -> u16 {
    if x.is_nan() {
        return 0;
    }
    let x = x.clamp(-F16_MAX, F16_MAX);
    let bits = x.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let abs = bits & 0x7fff_ffff;
    if abs >= 0x3880_0000 {
        // Normal: rebias the exponent, round the 13 dropped mantissa bits.
        let exp = (abs >> 23) as i32 - 127 + 15;
        let mant = abs & 0x007f_ffff;
        let mut h = ((exp as u32) << 10) | (mant >> 13);
        let rem = mant & 0x1fff;
        if rem > 0x1000 || (rem == 0x1000 && (h & 1) == 1) {
            h += 1; // a carry into the exponent is the correct rounding
        }
        sign | h as u16
    } else if abs <= 0x3300_0000 {
        // At most half the smallest subnormal: rounds to zero (ties to even).
        sign
    } else {
        // Subnormal: value = m · 2^-24.
        let e = (abs >> 23) as i32;
        let mant = (abs & 0x007f_ffff) | 0x0080_0000;
        let shift = (126 - e) as u32;
        let mut m = mant >> shift;
        let rem = mant & ((1 << shift) - 1);
        let half = 1 << (shift - 1);
        if rem > half || (rem == half && (m & 1) == 1) {
            m += 1;
        }
        sign | m as u16
    }
}

/// Converts binary16 bits to f32 (exact).
///
/// Branch-free, so that loops over many halves vectorise: the exponent and mantissa bits
/// shifted into place read as an f32 2^112 times too small (subnormal halves as
/// subnormal f32s), which one exact multiplication by 2^112 corrects; infinities and NaNs
/// are selected separately.
#[inline]
pub fn f16_to_f32(h: u16) -> f32 {
    const TWO_POW_112: f32 = f32::from_bits((127 + 112) << 23);
    let sign = ((h & 0x8000) as u32) << 16;
    let magnitude = (h & 0x7fff) as u32;
    let finite = f32::from_bits(magnitude << 13) * TWO_POW_112;
    let special = 0x7f80_0000 | ((magnitude & 0x3ff) << 13);
    let bits = if magnitude >= 0x7c00 {
        special
    } else {
        finite.to_bits()
    };
    f32::from_bits(bits | sign)
}

/// What packing a slice cost.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HalfReport {
    /// Values beyond ±65504 (including ±Inf) that were clamped.
    pub saturated: usize,
    /// NaN inputs written as 0.
    pub nan: usize,
    /// Largest `|x - unpack(pack(x))|` over finite, unsaturated inputs.
    pub max_abs_error: f32,
    /// Largest relative error over inputs with `|x| >= F16_MIN_NORMAL` that did not
    /// saturate (at most 2^-11 ≈ 4.9e-4 by construction).
    pub max_rel_error: f32,
}

/// Packs `src` into `dst` (equal lengths; extra elements of either are ignored) and
/// reports the round-trip error.
pub fn pack_f16_slice(src: &[f32], dst: &mut [u16]) -> HalfReport {
    let mut r = HalfReport::default();
    for (x, h) in src.iter().zip(dst.iter_mut()) {
        *h = f32_to_f16_saturating(*x);
        if x.is_nan() {
            r.nan += 1;
        } else if x.abs() > F16_MAX {
            r.saturated += 1;
        } else {
            let err = (f16_to_f32(*h) - x).abs();
            r.max_abs_error = r.max_abs_error.max(err);
            if x.abs() >= F16_MIN_NORMAL {
                r.max_rel_error = r.max_rel_error.max(err / x.abs());
            }
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        assert_eq!(f32_to_f16_saturating(1.0), 0x3c00);
        assert_eq!(f32_to_f16_saturating(-2.0), 0xc000);
        assert_eq!(f32_to_f16_saturating(65504.0), 0x7bff);
        assert_eq!(f32_to_f16_saturating(1e9), 0x7bff);
        assert_eq!(f32_to_f16_saturating(f32::INFINITY), 0x7bff);
        assert_eq!(f32_to_f16_saturating(f32::NEG_INFINITY), 0xfbff);
        assert_eq!(f32_to_f16_saturating(f32::NAN), 0);
        assert_eq!(f32_to_f16_saturating(5.960_464_5e-8), 0x0001); // 2^-24
        assert_eq!(f32_to_f16_saturating(2.980_232_2e-8), 0x0000); // 2^-25: tie to even
        assert_eq!(f16_to_f32(0x0001), 5.960_464_5e-8);
        assert_eq!(f16_to_f32(0x3555), 0.333_251_95);
    }

    #[test]
    fn every_half_has_the_value_its_bits_define() {
        // Exhaustive, against the definition: (-1)^s 2^(e-15) (1 + m/1024), subnormals
        // 2^-14 (m/1024), e = 31 infinity or NaN (payload kept).
        for h in 0..=u16::MAX {
            let (s, e, m) = (h >> 15, ((h >> 10) & 0x1f) as i32, (h & 0x3ff) as f64);
            let got = f16_to_f32(h);
            if e == 31 {
                assert!(
                    if m == 0.0 {
                        got.is_infinite()
                    } else {
                        got.is_nan()
                    },
                    "{h:#06x}"
                );
                assert_eq!(got.to_bits() & 0x007f_ffff, ((h & 0x3ff) as u32) << 13);
                assert_eq!(got.is_sign_negative(), s == 1, "{h:#06x}");
                continue;
            }
            let magnitude = if e == 0 {
                2f64.powi(-14) * (m / 1024.0)
            } else {
                2f64.powi(e - 15) * (1.0 + m / 1024.0)
            };
            let want = if s == 1 { -magnitude } else { magnitude } as f32;
            assert_eq!(got.to_bits(), want.to_bits(), "{h:#06x}: {got} vs {want}");
        }
    }

    #[test]
    fn every_half_round_trips() {
        // Exhaustive: every finite half converts to f32 and back to itself.
        for h in 0..=u16::MAX {
            let exp = (h >> 10) & 0x1f;
            if exp == 0x1f {
                continue;
            }
            let f = f16_to_f32(h);
            let back = f32_to_f16_saturating(f);
            assert!(
                back == h || (f == 0.0 && back & 0x7fff == 0),
                "{h:#06x} -> {f} -> {back:#06x}"
            );
        }
    }
}
