//! The blend `Σ w·value + Σ d·∇value` in AVX2 + FMA intrinsics (x86-64 with `std`, where
//! the CPU reports the features).
//!
//! A sample's `3N` floats are read as `ceil(3N / 8)` 8-float registers; when `3N` is not
//! a multiple of 8 the last register is loaded ending at the sample's last float, so it
//! overlaps the one before instead of reading past the sample or falling back to scalar
//! code (the overlapping lanes are computed twice, identically). Samples alternate
//! between two sets of accumulators, halving the dependency chain of the multiply-adds;
//! the sets are added at the end. Results are written through the caller's reference:
//! a returned value would be copied with loads that straddle these stores, which stalls
//! store forwarding.
//!
//! The kernel's layers are forced inline only without debug assertions (see the note at
//! the top of `lib.rs`); where they stay calls, each still runs with the CPU's features:
//! they are reached only through a `kernel::Avx2`, which exists only where the CPU
//! reports them.

use core::mem::MaybeUninit;

use core::arch::x86_64::{
    __m256, _CMP_GE_OQ, _CMP_LE_OQ, _mm_loadu_si128, _mm256_add_ps, _mm256_and_ps, _mm256_cmp_ps,
    _mm256_cvtph_ps, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_max_ps, _mm256_min_ps,
    _mm256_movemask_ps, _mm256_mul_ps, _mm256_set1_ps, _mm256_setzero_ps, _mm256_storeu_ps,
    _mm256_sub_ps,
};

use crate::Volume;
use crate::stencil::{CornerWeights, LANES, Lanes as PointLanes};
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

/// The most 8-float registers one sample's coefficients take: 19 for `N = 49` (L6, the
/// most bands a bake makes). Up to 8 (`N <= 21`, L3) both sets of accumulators fit the
/// sixteen AVX registers; beyond, the compiler keeps some of them on the stack.
pub(crate) const MAX_CHUNKS: usize = 19;

/// Whether the kernels take `N` coefficients: at least one full register (`3N >= 8`)
/// and at most [`MAX_CHUNKS`].
pub(crate) const fn supports(n: usize) -> bool {
    3 * n >= 8 && 3 * n <= 8 * MAX_CHUNKS
}

/// Where register `k` of a sample's `3N` floats starts.
#[inline(always)]
const fn offset(n: usize, k: usize) -> usize {
    let start = 8 * k;
    if start + 8 > 3 * n { 3 * n - 8 } else { start }
}

/// `out`'s coefficients as `[[f32; 3]; N]` (a `Vec3` is three `f32`, no padding).
#[inline(always)]
pub(crate) fn coefficients_mut<const N: usize>(out: &mut ShRgb<N>) -> &mut [[f32; 3]; N] {
    const { assert!(core::mem::size_of::<Vec3>() == 12) };
    // SAFETY: `Vec3` is `repr(C)` with three `f32` (glam without SIMD storage), checked
    // by size above; `[Vec3; N]` and `[[f32; 3]; N]` then have the same layout.
    unsafe { &mut *(out.coeffs.as_mut_ptr().cast::<[[f32; 3]; N]>()) }
}

/// Coefficient storage the kernel loads 8 floats at a time from.
pub(crate) trait Lanes: Copy {
    /// Floats stored.
    fn len(self) -> usize;
    /// The 8 floats from `at`.
    ///
    /// # Safety
    /// `at + 8 <= len()`, and the CPU has AVX2 (and F16C for halves).
    unsafe fn load(self, at: usize) -> __m256;
}

impl Lanes for &[f32] {
    #[inline(always)]
    fn len(self) -> usize {
        <[f32]>::len(self)
    }
    #[inline(always)]
    unsafe fn load(self, at: usize) -> __m256 {
        // SAFETY: the caller keeps `at + 8` within the slice.
        unsafe { _mm256_loadu_ps(self.as_ptr().add(at)) }
    }
}

/// binary16 coefficients, widened by F16C as they load.
#[derive(Clone, Copy)]
pub(crate) struct HalfLanes<'a>(pub(crate) &'a [u16]);

impl Lanes for HalfLanes<'_> {
    #[inline(always)]
    fn len(self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    unsafe fn load(self, at: usize) -> __m256 {
        // SAFETY: the caller keeps `at + 8` within the slice and checked F16C.
        unsafe { _mm256_cvtph_ps(_mm_loadu_si128(self.0.as_ptr().add(at).cast())) }
    }
}

/// `Σ w·value (+ Σ d·∇value)` over `samples` into `out`: `nb` coefficients stored per
/// sample, the first `N` read (`nb >= N`, [`supports`]`(N)`). Samples outside `all` or
/// with zero weight add nothing (indices are validated by the file; this keeps the reads
/// in bounds whatever).
///
/// # Safety
/// The CPU has AVX2 and FMA, and F16C when `L` is [`HalfLanes`].
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
pub(crate) unsafe fn blend<const N: usize, L: Lanes>(
    all: L,
    nb: usize,
    samples: &[u32],
    weights: &[f32],
    gradients: Option<(&Volume<'_>, &[Vec3])>,
    out: &mut [[f32; 3]; N],
) {
    // SAFETY: the caller's features.
    let (mut even, mut odd) = unsafe {
        (
            [_mm256_setzero_ps(); MAX_CHUNKS],
            [_mm256_setzero_ps(); MAX_CHUNKS],
        )
    };
    let len = samples.len().min(weights.len());
    let mut j = 0;
    // Pairs, so that each set is a fixed set of registers (choosing one at run time
    // would put both in memory).
    while j + 1 < len {
        // SAFETY: the caller's features; `add` keeps its reads in bounds.
        unsafe {
            add::<N, L>(&mut even, all, nb, samples[j], weights[j], gradients, j);
            add::<N, L>(
                &mut odd,
                all,
                nb,
                samples[j + 1],
                weights[j + 1],
                gradients,
                j + 1,
            );
        }
        j += 2;
    }
    if j < len {
        // SAFETY: as above.
        unsafe { add::<N, L>(&mut even, all, nb, samples[j], weights[j], gradients, j) };
    }
    let chunks = (3 * N).div_ceil(8);
    let flat = out.as_flattened_mut();
    for k in 0..chunks {
        // SAFETY: the caller's features; `offset(N, k) + 8 <= 3N`, the length of `flat`.
        unsafe {
            let sum = _mm256_add_ps(even[k], odd[k]);
            _mm256_storeu_ps(flat.as_mut_ptr().add(offset(N, k)), sum);
        }
    }
}

/// [`blend`] for callers not compiled with the features themselves.
///
/// # Safety
/// As [`blend`].
#[target_feature(enable = "avx2,fma,f16c,popcnt")]
pub(crate) unsafe fn blend_fused<const N: usize, L: Lanes>(
    all: L,
    nb: usize,
    samples: &[u32],
    weights: &[f32],
    gradients: Option<(&Volume<'_>, &[Vec3])>,
    out: &mut [[f32; 3]; N],
) {
    // SAFETY: the caller's promise, passed on.
    unsafe { blend::<N, L>(all, nb, samples, weights, gradients, out) }
}

/// One sample's `w·value + d·∇value` into `acc`.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn add<const N: usize, L: Lanes>(
    acc: &mut [__m256; MAX_CHUNKS],
    all: L,
    nb: usize,
    s: u32,
    w: f32,
    gradients: Option<(&Volume<'_>, &[Vec3])>,
    j: usize,
) {
    let stride = 3 * nb;
    let at = s as usize * stride;
    let value = (w != 0.0 && at + 3 * N <= all.len()).then_some(at);
    let gradient = gradients.and_then(|(vol, gw)| {
        let g = vol.gradient(s as usize)?;
        (g.len() >= 2 * stride + 3 * N).then_some((g.as_ptr(), *gw.get(j)?))
    });
    // SAFETY: the caller's features; `value` and `gradient` were checked to lie within
    // their arrays just above.
    unsafe { add_terms::<N, L>(acc, all, stride, value, w, gradient) }
}

/// The direct path's blend: a leaf's eight corners, every one valid, for one point or
/// several in the same leaf: `weights`' point `j` into `out[j]`, with gradients when
/// `gradients` gives the volume. `paired`: the gradient weights are Taylor's on a direct
/// leaf, equal and opposite along each axis, so the corners' gradient terms are blended
/// in pairs ([`paired_points`]) where every sample has gradients and `3N <= 64`. Bounds
/// are checked once for the largest corner index instead of per sample, and each
/// corner's terms are fixed at compile time (no per-sample tests of the weight or of the
/// gradient table's kind). Returns `false`, writing nothing, when a corner's data would
/// lie outside the arrays (never for a validated file).
///
/// # Safety
/// The CPU has AVX2 and FMA, and F16C when `L` is [`HalfLanes`]. (For speed, call it
/// from functions compiled with those features, into which it is inlined.)
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
pub(crate) unsafe fn blend_corners<const N: usize, L: Lanes, W: CornerWeights>(
    all: L,
    nb: usize,
    corners: &[u32; 8],
    weights: &W,
    gradients: Option<&Volume<'_>>,
    paired: bool,
    out: &mut [ShRgb<N>],
) -> bool {
    let stride = 3 * nb;
    let last = corners.iter().copied().max().unwrap_or(0) as usize;
    if (last + 1) * stride > all.len() || nb < N {
        return false;
    }
    // SAFETY (whole body): the caller's features; every corner's coefficients lie in
    // `all` (checked above) and every gradient pointer handed out below points at a
    // whole sample's `3 · stride` floats.
    unsafe {
        match gradients {
            None => points_with::<N, L, fn(u32) -> Option<*const f32>, W>(
                all, stride, corners, weights, None, out,
            ),
            Some(vol) => match vol.all_gradients {
                Some(g) if (last + 1) * 3 * stride <= g.len() => {
                    let base = g.as_ptr();
                    if paired && (3 * N).div_ceil(8) <= MAX_TABLE_CHUNKS {
                        paired_points::<N, L, W>(all, stride, corners, base, weights, out);
                        return true;
                    }
                    let gradient = |s: u32| Some(base.add(s as usize * 3 * stride));
                    points_with::<N, L, _, W>(all, stride, corners, weights, Some(&gradient), out)
                }
                _ => {
                    let gradient = |s: u32| {
                        vol.file
                            .gradient(s as usize)
                            .filter(|g| g.len() >= 3 * stride)
                            .map(|g| g.as_ptr())
                    };
                    points_with::<N, L, _, W>(all, stride, corners, weights, Some(&gradient), out)
                }
            },
        }
    }
    true
}

/// Where a leaf's corners' data lie, for [`corners_with`].
trait CornerData {
    /// Found before the blend, for several points (else found as each corner is read).
    const FOUND_ONCE: bool;
    /// Where corner `c`'s coefficients start in the coefficient array.
    fn value(&self, c: usize) -> usize;
    /// Corner `c`'s gradients (`None`: it has none).
    fn gradient(&self, c: usize) -> Option<*const f32>;
}

/// Corner data found where it is used: for a single point, whose corners are each read
/// once (finding them all first would only keep sixteen values live at once).
struct FoundOnUse<'a, G> {
    corners: &'a [u32; 8],
    stride: usize,
    gradient: Option<&'a G>,
}

impl<G: Fn(u32) -> Option<*const f32>> CornerData for FoundOnUse<'_, G> {
    const FOUND_ONCE: bool = false;
    #[inline(always)]
    fn value(&self, c: usize) -> usize {
        self.corners[c] as usize * self.stride
    }
    #[inline(always)]
    fn gradient(&self, c: usize) -> Option<*const f32> {
        self.gradient.and_then(|g| g(self.corners[c]))
    }
}

/// Corner data found once for several points in one leaf (a batch's run).
struct Found {
    value: [usize; 8],
    gradient: [Option<*const f32>; 8],
}

impl CornerData for Found {
    const FOUND_ONCE: bool = true;
    #[inline(always)]
    fn value(&self, c: usize) -> usize {
        self.value[c]
    }
    #[inline(always)]
    fn gradient(&self, c: usize) -> Option<*const f32> {
        self.gradient[c]
    }
}

/// [`corners_with`] for each of `weights`' points, into `out` at the same index.
///
/// # Safety
/// As [`blend_corners`], whose checks it relies on.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn points_with<
    const N: usize,
    L: Lanes,
    G: Fn(u32) -> Option<*const f32>,
    W: CornerWeights,
>(
    all: L,
    stride: usize,
    corners: &[u32; 8],
    weights: &W,
    gradient: Option<&G>,
    out: &mut [ShRgb<N>],
) {
    let on_use = FoundOnUse {
        corners,
        stride,
        gradient,
    };
    let points = weights.points();
    if points.len() > 1 {
        // (A loop, not `array::map`, which is called out of line.)
        let mut found = Found {
            value: [0; 8],
            gradient: [None; 8],
        };
        for c in 0..8 {
            found.value[c] = on_use.value(c);
            found.gradient[c] = on_use.gradient(c);
        }
        for j in points {
            let Some(out) = out.get_mut(j) else { break };
            let out = coefficients_mut(out);
            // SAFETY: as the caller's.
            unsafe { corners_with::<N, L, W, _>(all, stride, &found, weights, j, out) }
        }
    } else {
        for j in points {
            let Some(out) = out.get_mut(j) else { break };
            let out = coefficients_mut(out);
            // SAFETY: as the caller's.
            unsafe { corners_with::<N, L, W, _>(all, stride, &on_use, weights, j, out) }
        }
    }
}

/// [`blend_corners`] for point `j`, the corners resolved.
///
/// # Safety
/// As [`blend_corners`], whose checks it relies on.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn corners_with<const N: usize, L: Lanes, W: CornerWeights, D: CornerData>(
    all: L,
    stride: usize,
    data: &D,
    weights: &W,
    j: usize,
    out: &mut [[f32; 3]; N],
) {
    let chunks = (3 * N).div_ceil(8);
    // SAFETY (whole body): as the caller's.
    unsafe {
        let (mut even, mut odd) = (
            [_mm256_setzero_ps(); MAX_CHUNKS],
            [_mm256_setzero_ps(); MAX_CHUNKS],
        );
        // Corners alternate between fixed sets of accumulators (a set chosen by index
        // would live in memory). With data found once for several points the corners
        // are spelled out (the compiler does not unroll the loop, and would reload each
        // corner's data and weights through an index); for one point the loop came out
        // fewer instructions (`cargo xtask bench instructions`).
        if D::FOUND_ONCE {
            corner::<N, L, W, D>(&mut even, all, stride, data, weights, j, 0);
            corner::<N, L, W, D>(&mut odd, all, stride, data, weights, j, 1);
            corner::<N, L, W, D>(&mut even, all, stride, data, weights, j, 2);
            corner::<N, L, W, D>(&mut odd, all, stride, data, weights, j, 3);
            corner::<N, L, W, D>(&mut even, all, stride, data, weights, j, 4);
            corner::<N, L, W, D>(&mut odd, all, stride, data, weights, j, 5);
            corner::<N, L, W, D>(&mut even, all, stride, data, weights, j, 6);
            corner::<N, L, W, D>(&mut odd, all, stride, data, weights, j, 7);
        } else {
            for c in (0..8).step_by(2) {
                corner::<N, L, W, D>(&mut even, all, stride, data, weights, j, c);
                corner::<N, L, W, D>(&mut odd, all, stride, data, weights, j, c + 1);
            }
        }
        let flat = out.as_flattened_mut();
        for k in 0..chunks {
            let sum = _mm256_add_ps(even[k], odd[k]);
            _mm256_storeu_ps(flat.as_mut_ptr().add(offset(N, k)), sum);
        }
    }
}

/// Corner `c`'s `w·value + d·∇value` for point `j` into `acc`.
///
/// # Safety
/// As [`blend_corners`], whose checks it relies on.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn corner<const N: usize, L: Lanes, W: CornerWeights, D: CornerData>(
    acc: &mut [__m256; MAX_CHUNKS],
    all: L,
    stride: usize,
    data: &D,
    weights: &W,
    j: usize,
    c: usize,
) {
    let g = data.gradient(c).map(|g| (g, weights.step(j, c)));
    let at = data.value(c);
    // SAFETY: as the caller's.
    unsafe { add_terms::<N, L>(acc, all, stride, Some(at), weights.weight(j, c), g) }
}

/// `w·value + d·∇value` of one sample into `acc`: its coefficients at `value` in `all`
/// where given, its gradients at `gradient`'s pointer (three axis blocks `stride` apart,
/// laid out like the coefficients) where given.
///
/// # Safety
/// The caller's features; `value + 3N <= all.len()`, and the gradient pointer covers
/// `2 · stride + 3N` floats.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn add_terms<const N: usize, L: Lanes>(
    acc: &mut [__m256; MAX_CHUNKS],
    all: L,
    stride: usize,
    value: Option<usize>,
    w: f32,
    gradient: Option<(*const f32, Vec3)>,
) {
    let chunks = (3 * N).div_ceil(8);
    // SAFETY (whole body): the caller's promises; `offset(N, k) + 8 <= 3N`.
    unsafe {
        let wv = _mm256_set1_ps(w);
        match gradient {
            Some((g, d)) => {
                // The sample's whole term first, then one add into the accumulator, so
                // the accumulators' dependency chains stay one add per sample (four
                // multiply-adds straight into the accumulator are fewer instructions but
                // measured slower in batches: the chains bound them).
                let (dx, dy, dz) = (
                    _mm256_set1_ps(d.x),
                    _mm256_set1_ps(d.y),
                    _mm256_set1_ps(d.z),
                );
                for k in 0..chunks {
                    let o = offset(N, k);
                    let x = _mm256_loadu_ps(g.add(o));
                    let mut t = match value {
                        Some(at) => _mm256_fmadd_ps(dx, x, _mm256_mul_ps(wv, all.load(at + o))),
                        None => _mm256_mul_ps(dx, x),
                    };
                    t = _mm256_fmadd_ps(dy, _mm256_loadu_ps(g.add(stride + o)), t);
                    t = _mm256_fmadd_ps(dz, _mm256_loadu_ps(g.add(2 * stride + o)), t);
                    acc[k] = _mm256_add_ps(acc[k], t);
                }
            }
            None => {
                if let Some(at) = value {
                    for k in 0..chunks {
                        acc[k] = _mm256_fmadd_ps(wv, all.load(at + offset(N, k)), acc[k]);
                    }
                }
            }
        }
    }
}

// A batch block's lane arithmetic (`Volume::sample_batch`) in AVX registers. The array
// versions (`Volume::within_lanes`, `stencil::trilinear_lanes`, `stencil::taylor_lanes`)
// vectorise poorly: the compiler splits the three axes' arrays into misaligned 4- and
// 8-float pieces with shuffles between them. These do the same IEEE operations in the
// same order lane by lane, so the values are bit for bit the same.

const _: () = assert!(LANES == 8, "one AVX register per lane array");

/// Points `start..start + 8` of a batch, clamped to `[min, max]` per axis as
/// `f32::max(lo).min(hi)` does (a NaN coordinate becomes `lo`); `None` when fewer points
/// are left.
///
/// # Safety
/// The CPU has AVX.
#[inline(always)]
pub(crate) unsafe fn block_points(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    start: usize,
    min: Vec3,
    max: Vec3,
) -> Option<[__m256; 3]> {
    let (x, y, z) = (
        x.get(start..start + LANES)?,
        y.get(start..start + LANES)?,
        z.get(start..start + LANES)?,
    );
    // SAFETY: the caller's features; each slice holds the 8 floats read.
    unsafe {
        let clamp = |c: &[f32], a: usize| {
            // `max_ps` returns its second operand where either is NaN.
            let lo = _mm256_max_ps(_mm256_loadu_ps(c.as_ptr()), _mm256_set1_ps(min[a]));
            _mm256_min_ps(lo, _mm256_set1_ps(max[a]))
        };
        Some([clamp(x, 0), clamp(y, 1), clamp(z, 2)])
    }
}

/// `Volume::within_lanes` on clamped points: their local coordinates `p · inv · scale −
/// cell` (after `p − min`) when every lane lies in `[0, 1]` on every axis (NaN is
/// outside).
///
/// # Safety
/// The CPU has AVX.
#[inline(always)]
pub(crate) unsafe fn block_within(
    p: &[__m256; 3],
    min: Vec3,
    inv_root_cell: Vec3,
    scale: f32,
    cell: Vec3,
) -> Option<PointLanes<3>> {
    // SAFETY: the caller's features; each store writes one 8-float array.
    unsafe {
        let (zero, one) = (_mm256_setzero_ps(), _mm256_set1_ps(1.0));
        let mut local = [[0.0; LANES]; 3];
        // Every lane true (0 ≤ 1); each axis then ands in its two bounds.
        let mut inside = _mm256_cmp_ps::<_CMP_LE_OQ>(zero, one);
        for a in 0..3 {
            let g = _mm256_mul_ps(
                _mm256_sub_ps(p[a], _mm256_set1_ps(min[a])),
                _mm256_set1_ps(inv_root_cell[a]),
            );
            let t = _mm256_sub_ps(
                _mm256_mul_ps(g, _mm256_set1_ps(scale)),
                _mm256_set1_ps(cell[a]),
            );
            inside = _mm256_and_ps(inside, _mm256_cmp_ps::<_CMP_GE_OQ>(t, zero));
            inside = _mm256_and_ps(inside, _mm256_cmp_ps::<_CMP_LE_OQ>(t, one));
            _mm256_storeu_ps(local[a].as_mut_ptr(), t);
        }
        (_mm256_movemask_ps(inside) == 0xff).then_some(local)
    }
}

/// `stencil::trilinear_lanes`: the corners' trilinear weights at local positions `t`.
///
/// # Safety
/// The CPU has AVX.
#[inline(always)]
pub(crate) unsafe fn block_trilinear(t: &PointLanes<3>) -> PointLanes<8> {
    // SAFETY: the caller's features; each load and store covers one 8-float array.
    unsafe {
        let one = _mm256_set1_ps(1.0);
        let (tx, ty, tz) = (
            _mm256_loadu_ps(t[0].as_ptr()),
            _mm256_loadu_ps(t[1].as_ptr()),
            _mm256_loadu_ps(t[2].as_ptr()),
        );
        let (x0, y0, z0) = (
            _mm256_sub_ps(one, tx),
            _mm256_sub_ps(one, ty),
            _mm256_sub_ps(one, tz),
        );
        let xy = [
            _mm256_mul_ps(x0, y0),
            _mm256_mul_ps(tx, y0),
            _mm256_mul_ps(x0, ty),
            _mm256_mul_ps(tx, ty),
        ];
        let mut w = [[0.0; LANES]; 8];
        for k in 0..4 {
            _mm256_storeu_ps(w[k].as_mut_ptr(), _mm256_mul_ps(xy[k], z0));
            _mm256_storeu_ps(w[k + 4].as_mut_ptr(), _mm256_mul_ps(xy[k], tz));
        }
        w
    }
}

/// `stencil::taylor_lanes`: `d[c][axis] = w[c] · (p[axis] − corner c)`, `p` clamped.
///
/// # Safety
/// The CPU has AVX.
#[inline(always)]
pub(crate) unsafe fn block_taylor(
    w: &PointLanes<8>,
    p: &[__m256; 3],
    corners: &[Vec3; 8],
) -> [PointLanes<3>; 8] {
    // SAFETY: the caller's features; each load and store covers one 8-float array.
    unsafe {
        let mut d = [[[0.0; LANES]; 3]; 8];
        for c in 0..8 {
            let wc = _mm256_loadu_ps(w[c].as_ptr());
            for a in 0..3 {
                let step = _mm256_sub_ps(p[a], _mm256_set1_ps(corners[c][a]));
                _mm256_storeu_ps(d[c][a].as_mut_ptr(), _mm256_mul_ps(wc, step));
            }
        }
        d
    }
}

// Taylor on a leaf whose corners sit on its cell's corners, corners in pairs. Along axis
// `a`, the two corners of a pair (lower `l`, upper `h`, the other two coordinates alike)
// have gradient weights `w_l · (p_a − x_l)` and `w_h · (p_a − x_h)` that are equal and
// opposite (the trilinear weights' factors along `a` are `1 − u` and `u`, the steps
// `u · size` and `(u − 1) · size`), so the pair's two gradient terms are one:
// `w_l · (p_a − x_l) · (∇_a value_l − ∇_a value_h)`. Eight values and twelve differences:
// 20 terms of `3N` floats instead of 32. A batch run puts the 20 terms in a table once
// and blends two points per pass over it, so that each load of the table feeds both; a
// single point computes the differences as it reads them. Both add the same terms in the
// same order into one set of accumulators, so they agree bit for bit. One set, because
// two points' accumulators at four registers each then fit the sixteen registers and
// the eight independent chains keep both FMA pipes busy; two sets spill
// (`docs/BENCHMARKS.md`, "Taylor's corners in pairs").

/// Corner pairs along each axis, (lower, upper), corners in octant order `x + 2y + 4z`.
const AXIS_PAIRS: [[(usize, usize); 4]; 3] = [
    [(0, 1), (2, 3), (4, 5), (6, 7)],
    [(0, 2), (1, 3), (4, 6), (5, 7)],
    [(0, 4), (1, 5), (2, 6), (3, 7)],
];

/// Terms of the paired blend: the eight values, then axis `a`'s four differences at
/// `8 + 4a + i` (pair `AXIS_PAIRS[a][i]`).
const PAIRED_TERMS: usize = 20;

/// The most 8-float registers of a term the paired blend takes (`3N <= 64`, `N <= 21`):
/// the table's size. Beyond, the corners are blended one by one.
const MAX_TABLE_CHUNKS: usize = 8;

/// Registers of each point's accumulators per pass over the table.
const PASS_CHUNKS: usize = 4;

/// Point `j`'s weight on term `t` of the paired blend (`t` a constant where called, so
/// that this folds to one load).
#[inline(always)]
fn term_weight<W: CornerWeights>(weights: &W, j: usize, t: usize) -> f32 {
    if t < 8 {
        weights.weight(j, t)
    } else {
        let (a, i) = ((t - 8) / 4, (t - 8) % 4);
        weights.step(j, AXIS_PAIRS[a][i].0)[a]
    }
}

/// `$call` for each paired term, `$t` bound to a constant, spelled out: the compiler
/// does not unroll such loops, and would look each term's data and weight up through an
/// index. A macro calling a function per term, because closures are not inlined through
/// it (many times the instructions per query) and bodies written inline give every copy
/// its own stack slots in unoptimised builds.
macro_rules! each_term {
    (|$t:ident| $call:expr) => {
        each_term!(@ $t $call; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19)
    };
    (@ $t:ident $call:expr; $($n:literal)*) => {
        $({
            const $t: usize = $n;
            $call;
        })*
    };
}

/// Term `T` of point `j`'s paired blend into `acc`, the difference computed as it is
/// read.
///
/// # Safety
/// As [`paired_points`]; `value` and `gradient` are the leaf's corners'.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn point_term<const N: usize, L: Lanes, W: CornerWeights, const T: usize>(
    all: L,
    stride: usize,
    value: &[usize; 8],
    gradient: &[*const f32; 8],
    weights: &W,
    j: usize,
    acc: &mut [__m256; MAX_TABLE_CHUNKS],
) {
    // SAFETY: as the caller's.
    unsafe {
        let w = _mm256_set1_ps(term_weight(weights, j, T));
        for k in 0..(3 * N).div_ceil(8) {
            let x = paired_term::<N, L>(all, stride, value, gradient, T, k);
            acc[k] = _mm256_fmadd_ps(w, x, acc[k]);
        }
    }
}

/// Term `T`'s registers into the table at `at`.
///
/// # Safety
/// As [`paired_points`]; `at` holds [`PAIRED_TERMS`] × [`MAX_TABLE_CHUNKS`] registers.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn fill_term<const N: usize, L: Lanes, const T: usize>(
    all: L,
    stride: usize,
    value: &[usize; 8],
    gradient: &[*const f32; 8],
    at: *mut __m256,
) {
    // SAFETY: as the caller's.
    unsafe {
        for k in 0..(3 * N).div_ceil(8) {
            let x = paired_term::<N, L>(all, stride, value, gradient, T, k);
            at.add(T * MAX_TABLE_CHUNKS + k).write(x);
        }
    }
}

/// Term `T` of `points`' paired blends from the table, registers `first..first + width`,
/// into `acc`.
///
/// # Safety
/// As [`table_points`]; `width <= PASS_CHUNKS`.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn table_term<const N: usize, W: CornerWeights, const P: usize, const T: usize>(
    table: *const __m256,
    weights: &W,
    points: &[usize; P],
    first: usize,
    width: usize,
    acc: &mut [[__m256; PASS_CHUNKS]; P],
) {
    // SAFETY: as the caller's.
    unsafe {
        for p in 0..P {
            let w = _mm256_set1_ps(term_weight(weights, points[p], T));
            for k in 0..width {
                let x = table.add(T * MAX_TABLE_CHUNKS + first + k).read();
                acc[p][k] = _mm256_fmadd_ps(w, x, acc[p][k]);
            }
        }
    }
}

/// Term `t`'s register `k` of a paired blend: corner `t`'s value, or for `t >= 8` the
/// difference of pair `t − 8`'s gradients along its axis.
///
/// # Safety
/// As [`paired_points`]; `value` and `gradient` are the leaf's corners'.
#[inline(always)]
unsafe fn paired_term<const N: usize, L: Lanes>(
    all: L,
    stride: usize,
    value: &[usize; 8],
    gradient: &[*const f32; 8],
    t: usize,
    k: usize,
) -> __m256 {
    let o = offset(N, k);
    // SAFETY: as the caller's.
    unsafe {
        if t < 8 {
            all.load(value[t] + o)
        } else {
            let (a, i) = ((t - 8) / 4, (t - 8) % 4);
            let (l, h) = AXIS_PAIRS[a][i];
            let o = a * stride + o;
            _mm256_sub_ps(
                _mm256_loadu_ps(gradient[l].add(o)),
                _mm256_loadu_ps(gradient[h].add(o)),
            )
        }
    }
}

/// Taylor's paired blend of a leaf's corners for `weights`' points into `out` (every
/// corner has gradients, from `gradients`, the sample-major array of them).
///
/// # Safety
/// As [`blend_corners`], whose checks it relies on; `ceil(3N / 8) <= MAX_TABLE_CHUNKS`.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn paired_points<const N: usize, L: Lanes, W: CornerWeights>(
    all: L,
    stride: usize,
    corners: &[u32; 8],
    gradients: *const f32,
    weights: &W,
    out: &mut [ShRgb<N>],
) {
    let chunks = (3 * N).div_ceil(8);
    let points = weights.points();
    // SAFETY (whole body): as the caller's.
    unsafe {
        let mut value = [0usize; 8];
        let mut gradient = [gradients; 8];
        for c in 0..8 {
            value[c] = corners[c] as usize * stride;
            gradient[c] = gradients.add(corners[c] as usize * 3 * stride);
        }
        if points.len() < 2 {
            for j in points {
                let Some(out) = out.get_mut(j) else { break };
                let flat = coefficients_mut(out).as_flattened_mut().as_mut_ptr();
                let mut acc = [_mm256_setzero_ps(); MAX_TABLE_CHUNKS];
                each_term!(|T| point_term::<N, L, W, { T }>(
                    all, stride, &value, &gradient, weights, j, &mut acc
                ));
                for k in 0..chunks {
                    _mm256_storeu_ps(flat.add(offset(N, k)), acc[k]);
                }
            }
            return;
        }
        // Only the registers used are written (zeroing the whole table would cost more
        // than filling it) and read.
        let mut table = MaybeUninit::<[[__m256; MAX_TABLE_CHUNKS]; PAIRED_TERMS]>::uninit();
        let at = table.as_mut_ptr().cast::<__m256>();
        each_term!(|T| fill_term::<N, L, { T }>(all, stride, &value, &gradient, at));
        let table = at.cast_const();
        let mut j = points.start;
        while j + 1 < points.end && j + 1 < out.len() {
            let (a, b) = out.split_at_mut(j + 1);
            let outs = [
                coefficients_mut(&mut a[j]).as_flattened_mut().as_mut_ptr(),
                coefficients_mut(&mut b[0]).as_flattened_mut().as_mut_ptr(),
            ];
            table_points::<N, W, 2>(table, weights, [j, j + 1], outs);
            j += 2;
        }
        if j < points.end
            && let Some(out) = out.get_mut(j)
        {
            let outs = [coefficients_mut(out).as_flattened_mut().as_mut_ptr()];
            table_points::<N, W, 1>(table, weights, [j], outs);
        }
    }
}

/// `P` points' paired blends from a filled table into the `3N` floats at each of `outs`,
/// [`PASS_CHUNKS`] registers of every point per pass.
///
/// # Safety
/// The CPU has AVX2 and FMA; `table` holds the first `ceil(3N / 8)` registers of every
/// term; each of `outs` points at `3N` writable floats.
#[cfg_attr(not(debug_assertions), inline(always))]
#[cfg_attr(debug_assertions, inline)]
unsafe fn table_points<const N: usize, W: CornerWeights, const P: usize>(
    table: *const __m256,
    weights: &W,
    points: [usize; P],
    outs: [*mut f32; P],
) {
    let chunks = (3 * N).div_ceil(8);
    // SAFETY (whole body): as the caller's.
    unsafe {
        for first in (0..chunks).step_by(PASS_CHUNKS) {
            let width = (chunks - first).min(PASS_CHUNKS);
            let mut acc = [[_mm256_setzero_ps(); PASS_CHUNKS]; P];
            each_term!(|T| table_term::<N, W, P, { T }>(
                table, weights, &points, first, width, &mut acc
            ));
            for p in 0..P {
                for k in 0..width {
                    _mm256_storeu_ps(outs[p].add(offset(N, first + k)), acc[p][k]);
                }
            }
        }
    }
}
