//! SH gradients by differences of probes traced at `± reach` along each axis, one-sided
//! where a surface lies between the sample and one side.

use irv_sh::glam::Vec3;

use crate::accel::Bvh;

/// Whether a gradient's probe at `p + dir·reach` sees the same space as `p`: nothing lies
/// between them. One behind a wall (a thin one, or the box's own) lies in other light,
/// and a central difference across it is a garbage gradient.
pub(crate) fn usable_side(bvh: &Bvh, p: Vec3, dir: Vec3, reach: f32) -> bool {
    !bvh.any_hit(p, dir, reach)
}

/// Appends one axis of a gradient from the probes at `+reach` and `−reach` (those that
/// [`usable_side`] kept) and the sample's own value `me`: central where both sides are
/// usable, one-sided where one is, zero where neither is.
pub(crate) fn difference(
    out: &mut Vec<f32>,
    plus: Option<&[f32]>,
    minus: Option<&[f32]>,
    me: &[f32],
    reach: f32,
) {
    match (plus, minus) {
        (Some(a), Some(b)) => out.extend(a.iter().zip(b).map(|(a, b)| (a - b) / (2.0 * reach))),
        (Some(a), None) => out.extend(a.iter().zip(me).map(|(a, m)| (a - m) / reach)),
        (None, Some(b)) => out.extend(me.iter().zip(b).map(|(m, b)| (m - b) / reach)),
        (None, None) => out.extend(me.iter().map(|_| 0.0)),
    }
}
