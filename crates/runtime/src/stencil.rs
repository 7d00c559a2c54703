//! The weights a query combines: which samples, with what weight on their values and on
//! their gradients. Every mode is linear in the stored data, so a query is a stencil
//! (computed from the leaf's geometry, links and flags) applied to the coefficients.

use core::ops::Range;
use irv_format::VisibilityView;
use irv_format::layout::{LINK_ONE, Node, validity};

use irv_sh::glam::{Vec3, Vec4};

/// Most links of one leaf a query resolves (the ones whose tents can reach the point;
/// more only happen where neighbours are many levels finer, and the finest are dropped).
pub const MAX_LINKS: usize = 32;
/// Capacity of a [`Stencil`]: the eight corners plus [`MAX_LINKS`].
pub const MAX_STENCIL: usize = 8 + MAX_LINKS;

/// The samples a point is interpolated from and their weights (see
/// [`Volume::stencil`](crate::Volume::stencil)). The result is
/// `Σ weights[j] · value[j] + Σ gradient_weights[j] · ∇value[j]` over the first `len`
/// entries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StencilOf<const C: usize> {
    /// The leaf node.
    pub node: u32,
    /// Entries in use: the 8 corners first (octant order), then links.
    pub len: usize,
    /// Sample index of each entry.
    pub samples: [u32; C],
    /// Weight of each sample's value; invalid samples weigh 0. The weights of a valid
    /// neighbourhood sum to 1 (some may be negative where links correct a coarse cell).
    pub weights: [f32; C],
    /// Weight of each sample's gradient (∂/∂x, ∂/∂y, ∂/∂z); zero in modes that ignore
    /// gradients, and unused for samples that have none.
    pub gradient_weights: [Vec3; C],
    /// Whether any gradient weight may be non-zero (Taylor and tricubic).
    pub uses_gradients: bool,
}

/// What [`StencilOf::base`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Base {
    /// No sample may contribute: every weight is zero, and stays so.
    Empty,
    /// Some samples were dropped and the rest renormalised.
    Partial,
    /// Every sample contributes.
    AllValid,
}

/// The stencil [`Volume::stencil`](crate::Volume::stencil) returns.
pub type Stencil = StencilOf<MAX_STENCIL>;

/// The file the stencil builder reads (validity, positions, links, gradients).
pub(crate) type Inputs<'v> = irv_format::Volume<'v>;

/// Whether a sample with validity `flags` may contribute: valid, and neither dilated nor
/// unreachable unless `allow_dilated` (no other sample of the stencil has weight).
#[inline]
pub(crate) fn usable(flags: u8, allow_dilated: bool) -> bool {
    let fallback = validity::DILATED | validity::UNREACHABLE;
    flags & validity::VALID != 0 && (allow_dilated || flags & fallback == 0)
}

/// Bit `k` set when corner `k` of `node` stores gradients.
#[inline]
pub(crate) fn gradient_mask(file: &Inputs<'_>, node: &Node) -> u8 {
    let mut mask = 0u8;
    for (k, &s) in node.corners.iter().enumerate() {
        if file.gradient(s as usize).is_some() {
            mask |= 1 << k;
        }
    }
    mask
}

/// Trilinear weights of the eight corners (octant order) at local position `t`.
#[inline]
pub(crate) fn trilinear_all(t: Vec3) -> [f32; 8] {
    let (x0, y0, z0) = (1.0 - t.x, 1.0 - t.y, 1.0 - t.z);
    let xy = [x0 * y0, t.x * y0, x0 * t.y, t.x * t.y];
    [
        xy[0] * z0,
        xy[1] * z0,
        xy[2] * z0,
        xy[3] * z0,
        xy[0] * t.z,
        xy[1] * t.z,
        xy[2] * t.z,
        xy[3] * t.z,
    ]
}

/// The direct path's weights of a leaf's eight corners, for one point or for several in
/// the same leaf: what the corner kernels read.
pub(crate) trait CornerWeights {
    /// Points weighted: indices into the caller's results.
    fn points(&self) -> Range<usize>;
    /// Corner `c`'s weight on its value for point `j`.
    fn weight(&self, j: usize, c: usize) -> f32;
    /// Corner `c`'s weight on its gradient for point `j` (read only where gradients are
    /// used).
    fn step(&self, j: usize, c: usize) -> Vec3;
}

/// One point's corner weights (octant order) and gradient weights.
pub(crate) struct PointWeights<'a> {
    pub(crate) w: &'a [f32; 8],
    pub(crate) d: &'a [Vec3; 8],
}

/// No gradient weights, for trilinear queries.
pub(crate) const NO_STEPS: [Vec3; 8] = [Vec3::ZERO; 8];

impl CornerWeights for PointWeights<'_> {
    #[inline(always)]
    fn points(&self) -> Range<usize> {
        0..1
    }
    #[inline(always)]
    fn weight(&self, _: usize, c: usize) -> f32 {
        self.w[c]
    }
    #[inline(always)]
    fn step(&self, _: usize, c: usize) -> Vec3 {
        self.d[c]
    }
}

/// Points a batch handles together ([`LaneWeights`]).
pub(crate) const LANES: usize = 8;

/// Lane `j` of each array is point `j`'s (structure of arrays, so that computing them
/// is a few vector instructions for all the points).
pub(crate) type Lanes<const K: usize> = [[f32; LANES]; K];

/// Corner weights of up to [`LANES`] points in one leaf, lane per point: `w[c][j]` and
/// `d[c][axis][j]`, the same values [`trilinear_all`] and [`taylor_weights`] give each
/// point. Only the lanes in `points` are blended.
pub(crate) struct LaneWeights<'a> {
    pub(crate) points: Range<usize>,
    pub(crate) w: &'a Lanes<8>,
    pub(crate) d: &'a [Lanes<3>; 8],
}

/// No gradient weights, for trilinear batches.
pub(crate) const NO_LANE_STEPS: [Lanes<3>; 8] = [[[0.0; LANES]; 3]; 8];

impl CornerWeights for LaneWeights<'_> {
    #[inline(always)]
    fn points(&self) -> Range<usize> {
        self.points.clone()
    }
    #[inline(always)]
    fn weight(&self, j: usize, c: usize) -> f32 {
        self.w[c][j]
    }
    #[inline(always)]
    fn step(&self, j: usize, c: usize) -> Vec3 {
        let d = &self.d[c];
        Vec3::new(d[0][j], d[1][j], d[2][j])
    }
}

/// [`trilinear_all`] for [`LANES`] points at local positions `t[axis][j]`: the same
/// operations lane by lane, so each point gets the same weights bit for bit.
#[inline(always)]
pub(crate) fn trilinear_lanes(t: &Lanes<3>) -> Lanes<8> {
    let [tx, ty, tz] = *t;
    let one = [1.0; LANES];
    let (x0, y0, z0) = (lanes_sub(one, tx), lanes_sub(one, ty), lanes_sub(one, tz));
    let xy = [
        lanes_mul(x0, y0),
        lanes_mul(tx, y0),
        lanes_mul(x0, ty),
        lanes_mul(tx, ty),
    ];
    let mut w = [[0.0; LANES]; 8];
    for k in 0..4 {
        w[k] = lanes_mul(xy[k], z0);
        w[k + 4] = lanes_mul(xy[k], tz);
    }
    w
}

/// `a − b` lane by lane (by value, so that the compiler sees no aliasing and emits one
/// vector instruction).
#[inline(always)]
pub(crate) fn lanes_sub(a: [f32; LANES], b: [f32; LANES]) -> [f32; LANES] {
    let mut o = [0.0; LANES];
    for j in 0..LANES {
        o[j] = a[j] - b[j];
    }
    o
}

/// `a · b` lane by lane.
#[inline(always)]
pub(crate) fn lanes_mul(a: [f32; LANES], b: [f32; LANES]) -> [f32; LANES] {
    let mut o = [0.0; LANES];
    for j in 0..LANES {
        o[j] = a[j] * b[j];
    }
    o
}

/// [`taylor_weights`] lane by lane: `d[c][axis][j] = w[c][j] · (p[axis][j] − corner c)`,
/// `p` the (clamped) points.
#[inline(always)]
pub(crate) fn taylor_lanes(w: &Lanes<8>, p: &Lanes<3>, corners: &[Vec3; 8]) -> [Lanes<3>; 8] {
    let mut d = [[[0.0; LANES]; 3]; 8];
    for c in 0..8 {
        for a in 0..3 {
            d[c][a] = lanes_mul(w[c], lanes_sub(p[a], [corners[c][a]; LANES]));
        }
    }
    d
}

/// Taylor's gradient weights of a leaf's corners: each corner's trilinear weight times
/// its offset to `p`, the first-order step from the corner to the point.
#[inline(always)]
pub(crate) fn taylor_weights(w: &[f32; 8], p: Vec3, corners: &[Vec3; 8]) -> [Vec3; 8] {
    let mut gw = [Vec3::ZERO; 8];
    for k in 0..8 {
        gw[k] = w[k] * (p - corners[k]);
    }
    gw
}

/// A link's tent at local position `t`: 1 at the link, 0 one finer-cell away.
#[inline]
fn tent(t: Vec3, at: Vec3, inv_width: f32) -> f32 {
    let d = (Vec3::ONE - (t - at).abs() * inv_width).max(Vec3::ZERO);
    d.x * d.y * d.z
}

impl<const C: usize> StencilOf<C> {
    /// The base stencil in leaf `node` at local `t`: the corners' trilinear weights
    /// corrected by the links, each corner's scaled by its visibility from `t` where the
    /// leaf has a lattice, over the samples that may contribute, which a mode then turns
    /// into its own (`mode/`). Also the least visibility of a corner (1 without a
    /// lattice), which tricubic blends its correction by.
    pub(crate) fn base(
        inputs: &Inputs<'_>,
        node_index: u32,
        node: &Node,
        t: Vec3,
    ) -> (Self, Base, f32) {
        let mut s = StencilOf {
            node: node_index,
            len: 8,
            samples: [0; C],
            weights: [0.0; C],
            gradient_weights: [Vec3::ZERO; C],
            uses_gradients: false,
        };
        s.samples[..8].copy_from_slice(&node.corners);
        s.weights[..8].copy_from_slice(&trilinear_all(t));
        // The lattice says which corners the point sees, not which links: a link counts
        // as visible as the corners around it (their visibility blended trilinearly at
        // the link), so no light comes through a link from behind a surface, and on the
        // face a link lies on, where those corners are seen, it is whole, as in the
        // finer neighbour.
        let visibility = leaf_visibility(inputs, node, t);
        if C > 8 && node.link_count > 0 {
            s.add_links(inputs, node, t, visibility.as_ref());
        }
        // A surface between the point and a corner removes that corner's weight, in
        // proportion to the lattice points around the point that do not see it. Where
        // the point sees no weighted corner (inside a wall) the weights stay as they are.
        let mut least_visible = 1.0f32;
        let mut scaled = false;
        let corners: &[f32; 8] = s.weights[..8].try_into().unwrap_or(&[0.0; 8]);
        if let Some((seen, least, _)) = visibility.and_then(|v| scaled_by(&v, corners)) {
            s.weights[..8].copy_from_slice(&seen);
            least_visible = least;
            scaled = true;
        }
        // Invalid samples never contribute: drop them and renormalise the rest. Dilated
        // samples (inside geometry, filled from neighbours on both sides of a wall) are
        // used only where no traced sample carries weight: otherwise a room's cells
        // would blend in the light from the far side of its walls.
        let flags = inputs.validity();
        let traced = (0..s.len)
            .filter(|&j| usable(flags[s.samples[j] as usize], false))
            .map(|j| s.weights[j])
            .sum::<f32>();
        let allow_dilated = traced <= 1e-6;
        let mut total = 0.0;
        let mut all_valid = true;
        for j in 0..s.len {
            if !usable(flags[s.samples[j] as usize], allow_dilated) {
                s.weights[j] = 0.0;
                all_valid = false;
            }
            total += s.weights[j];
        }
        if !all_valid || scaled {
            if total > 1e-6 {
                let inv = 1.0 / total;
                s.weights[..s.len].iter_mut().for_each(|w| *w *= inv);
            } else {
                s.weights = [0.0; C];
                return (s, Base::Empty, 0.0);
            }
        }
        let base = if all_valid {
            Base::AllValid
        } else {
            Base::Partial
        };
        (s, base, least_visible)
    }

    /// Hierarchical correction by the leaf's links (the talk's "samples on the faces of
    /// subdivided neighbours"). Every sample carries a tent function at its own grid
    /// level, scaled by its surplus over the interpolation of the coarser levels; the sum
    /// is continuous everywhere and interpolates every sample. Inside this leaf it is the
    /// trilinear blend of the corners plus the tents of the links, with surpluses that
    /// resolve coarse to fine; here the same linear map is applied transposed, fine to
    /// coarse, to get one weight per sample.
    fn add_links(&mut self, inputs: &Inputs<'_>, node: &Node, t: Vec3, seen: Option<&[f32; 8]>) {
        let first = node.first_link as usize;
        let links = &inputs.links()[first..first + node.link_count as usize];
        // Candidates: a chain of corrections from p to a link of depth d stays within
        // twice its tent, so nothing farther can get a weight.
        let mut at = [Vec3::ZERO; MAX_LINKS];
        let mut inv_width = [0.0f32; MAX_LINKS];
        let mut n = 0;
        for l in links {
            let width = 1.0 / (1u32 << l.depth()) as f32;
            let u = Vec3::new(l.local[0] as f32, l.local[1] as f32, l.local[2] as f32)
                * (1.0 / LINK_ONE as f32);
            if (t - u).abs().max_element() >= 2.0 * width
                || inputs.validity()[l.sample as usize] & validity::VALID == 0
            {
                continue;
            }
            if n == MAX_LINKS || self.len == C {
                break;
            }
            at[n] = u;
            inv_width[n] = 1.0 / width;
            self.samples[self.len] = l.sample;
            let visible = seen.map_or(1.0, |v| {
                trilinear_all(u)
                    .iter()
                    .zip(v)
                    .map(|(w, v)| w * v)
                    .sum::<f32>()
            });
            self.weights[self.len] = visible * tent(t, u, 1.0 / width);
            self.len += 1;
            n += 1;
        }
        // Links are sorted by depth: walk fine to coarse, pushing each weight onto the
        // coarser links and the corners that the surplus subtracts.
        for j in (0..n).rev() {
            let beta = self.weights[8 + j];
            if beta == 0.0 {
                continue;
            }
            for k in 0..j {
                if inv_width[k] < inv_width[j] {
                    self.weights[8 + k] -= beta * tent(at[j], at[k], inv_width[k]);
                }
            }
            let corners = trilinear_all(at[j]);
            for c in 0..8 {
                self.weights[c] -= beta * corners[c];
            }
        }
    }
}

/// World positions of a leaf's corners.
#[inline]
pub(crate) fn corner_positions(positions: &[[f32; 3]], node: &Node) -> [Vec3; 8] {
    // A loop, not `array::map`, which is left as a call in the query's hot path.
    let mut out = [Vec3::ZERO; 8];
    for (o, &s) in out.iter_mut().zip(&node.corners) {
        *o = Vec3::from_array(positions[s as usize]);
    }
    out
}

/// The visibility of a leaf's eight corners at local position `t`: the bits of the
/// lattice points around `t` (entry `entry` of `vis`) blended trilinearly. Where those
/// points agree the blend is their bits exactly (the common case: a cell of the lattice
/// a surface does not cross), so it is skipped; `None` where every corner is visible.
#[inline(always)]
pub(crate) fn corner_visibility(vis: &VisibilityView<'_>, entry: u32, t: Vec3) -> Option<[f32; 8]> {
    let lattice = vis.lattice(entry)?;
    let (bytes, f) = match lattice.uniform() {
        Some(b) => ([b; 8], Vec3::ZERO),
        None => {
            let side = vis.side.max(1);
            let n = side as usize + 1;
            let g = t.clamp(Vec3::ZERO, Vec3::ONE) * side as f32;
            let cell = g.floor().min(Vec3::splat((side - 1) as f32));
            // The first point's index, exact in f32 (at most 9³): one conversion, not three.
            let first = ((cell.z * n as f32 + cell.y) * n as f32 + cell.x) as usize;
            let mut bytes = [0u8; 8];
            for (o, b) in bytes.chunks_exact_mut(2).enumerate() {
                b.copy_from_slice(&lattice.pair(first + (o >> 1) * n * n + (o & 1) * n));
            }
            (bytes, g - cell)
        }
    };
    let every = bytes.iter().fold(0xff, |a, &b| a & b);
    let some = bytes.iter().fold(0, |a, &b| a | b);
    if every == 0xff {
        return None;
    }
    if every == some {
        return Some(bit_lanes(every));
    }
    let (mut lo, mut hi) = (Vec4::ZERO, Vec4::ZERO);
    for (&w, b) in trilinear_all(f).iter().zip(bytes) {
        lo += w * NIBBLE[(b & 15) as usize];
        hi += w * NIBBLE[(b >> 4) as usize];
    }
    let mut v = [0.0f32; 8];
    v[..4].copy_from_slice(&lo.to_array());
    v[4..].copy_from_slice(&hi.to_array());
    Some(v)
}

/// Bit `k` of a nibble as lane `k`: a lattice byte's corners as weights without a branch
/// per bit (which corners a lattice point sees is data, not a pattern).
const NIBBLE: [Vec4; 16] = {
    let mut out = [Vec4::ZERO; 16];
    let mut n = 0;
    while n < 16 {
        out[n] = Vec4::new(
            (n & 1) as f32,
            (n >> 1 & 1) as f32,
            (n >> 2 & 1) as f32,
            (n >> 3 & 1) as f32,
        );
        n += 1;
    }
    out
};

/// Bit `k` of `b` as corner `k`'s visibility.
#[inline]
fn bit_lanes(b: u8) -> [f32; 8] {
    let mut v = [0.0f32; 8];
    v[..4].copy_from_slice(&NIBBLE[(b & 15) as usize].to_array());
    v[4..].copy_from_slice(&NIBBLE[(b >> 4) as usize].to_array());
    v
}

/// The corner weights `w` at `t` scaled by the corners' visibility where `node` has a
/// lattice (not renormalised), the least visibility and their sum; `None` where it has none, every
/// corner is fully visible, or the visible weight is at most 1e-6 (inside a wall): the
/// weights then stay as they are. The one rule the stencil, the direct paths and the
/// WGSL module share.
#[inline(always)]
fn visibility_scaled(
    inputs: &Inputs<'_>,
    node: &Node,
    t: Vec3,
    w: &[f32; 8],
) -> Option<([f32; 8], f32, f32)> {
    scaled_by(&leaf_visibility(inputs, node, t)?, w)
}

/// The visibility of `node`'s corners at `t` where it has a lattice that hides some.
#[inline(always)]
fn leaf_visibility(inputs: &Inputs<'_>, node: &Node, t: Vec3) -> Option<[f32; 8]> {
    let entry = node.visibility_entry()?;
    corner_visibility(&inputs.visibility()?, entry, t)
}

#[inline(always)]
fn least_of(v: &[f32; 8]) -> f32 {
    v.iter().copied().fold(1.0f32, f32::min)
}

/// [`visibility_scaled`]'s rule for corner visibility `v`.
#[inline(always)]
fn scaled_by(v: &[f32; 8], w: &[f32; 8]) -> Option<([f32; 8], f32, f32)> {
    let least = least_of(v);
    let mut out = [0.0f32; 8];
    let mut seen = 0.0;
    for c in 0..8 {
        out[c] = w[c] * v[c];
        seen += out[c];
    }
    (least < 1.0 && seen > 1e-6).then_some((out, least, seen))
}

/// A direct leaf's trilinear weights `w` scaled by the corners' visibility at `t` and
/// renormalised, as the base stencil does for a leaf with a lattice ([`visibility_scaled`]
/// says where), and the least visibility, which tricubic fades by.
#[inline(always)]
pub(crate) fn visible_corner_weights(
    inputs: &Inputs<'_>,
    node: &Node,
    t: Vec3,
    w: &[f32; 8],
) -> Option<([f32; 8], f32)> {
    let (mut out, least, seen) = visibility_scaled(inputs, node, t, w)?;
    let inv = 1.0 / seen;
    for o in &mut out {
        *o *= inv;
    }
    Some((out, least))
}

/// Trilinear weights at `t`, scaled by the corners' visibility where the leaf has a
/// lattice: the direct paths' corner weights for trilinear and Taylor.
#[inline(always)]
pub(crate) fn visible_trilinear(inputs: &Inputs<'_>, node: &Node, t: Vec3) -> [f32; 8] {
    let w = trilinear_all(t);
    visible_corner_weights(inputs, node, t, &w).map_or(w, |(w, _)| w)
}
