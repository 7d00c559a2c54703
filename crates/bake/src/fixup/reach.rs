//! Samples nobody can reach: a bake box from the scene's bounds puts samples under floor
//! slabs and outside outer walls, where no light arrives. Samples are joined along their
//! leaves' edges where the segment between them crosses no surface (samples traced where
//! they stand: not relocated, not dilated); a group of joined samples none of which
//! received any light, in a volume where others did, is cut off from where objects go.
//! Its samples are flagged `UNREACHABLE`, which the runtime blends only where no other
//! sample carries weight (as dilated ones), so they cannot darken the inside next to a
//! wall or a floor.

use irv_format::VolumeData;
use irv_format::layout::{NO_CHILD, validity};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::{BakeControl, parallel_map};
use crate::fixup::visibility::blocked;

/// A group of joined samples that received no light, flagged `UNREACHABLE`.
#[derive(Clone, Debug, PartialEq)]
pub struct UnreachableRegion {
    /// Samples in the group.
    pub samples: usize,
    /// The box around their positions.
    pub min: Vec3,
    /// The box around their positions.
    pub max: Vec3,
}

/// A sample traced where it stands: valid, neither filled in from neighbours nor
/// relocated (traced elsewhere: the visibility lattices keep it from the side of a
/// surface it does not stand on, and a dark value there may be only the noise of a few
/// rays in a dim corner).
fn traced(flags: u8) -> bool {
    flags & validity::VALID != 0 && flags & (validity::DILATED | validity::RELOCATED) == 0
}

fn root(parent: &mut [u32], mut s: u32) -> u32 {
    while parent[s as usize] != s {
        let up = parent[parent[s as usize] as usize];
        parent[s as usize] = up;
        s = up;
    }
    s
}

/// Flags the samples of `v` nobody can reach (see the module) and returns their groups,
/// largest first. Nothing is flagged where no sample received light.
pub(crate) fn flag_unreachable(
    v: &mut VolumeData,
    bvh: &Bvh,
    control: BakeControl<'_>,
) -> Result<Vec<UnreachableRegion>, BakeError> {
    let n = v.positions.len();
    let stride = v.bands as usize * v.bands as usize * 3;
    let mut values = vec![0.0f32; stride];
    let joined: Vec<bool> = (0..n)
        .map(|s| v.validity.get(s).is_some_and(|&f| traced(f)))
        .collect();
    // A joined sample that received light.
    let lit: Vec<bool> = (0..n)
        .map(|s| {
            joined[s] && {
                v.coefficients.decode_sample(v.bands as u32, s, &mut values);
                values.iter().any(|&c| c != 0.0)
            }
        })
        .collect();
    if !lit.contains(&true) {
        return Ok(Vec::new());
    }
    // Each leaf's twelve edges, between traced samples, once.
    let mut edges: Vec<(u32, u32)> = Vec::new();
    for node in v.nodes.iter().filter(|n| n.first_child == NO_CHILD) {
        for c in 0..8 {
            for axis in [1, 2, 4] {
                if c & axis == 0 {
                    let (a, b) = (node.corners[c], node.corners[c | axis]);
                    let usable = |s: u32| joined.get(s as usize) == Some(&true);
                    if a != b && usable(a) && usable(b) {
                        edges.push((a.min(b), a.max(b)));
                    }
                }
            }
        }
    }
    edges.sort_unstable();
    edges.dedup();
    let position = |s: u32| Vec3::from_array(v.positions[s as usize]);
    let open = parallel_map(edges.len(), control, "reachability", |k| {
        let (a, b) = edges[k];
        (!blocked(bvh, position(a), position(b)), 1)
    })?;
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for (&(a, b), open) in edges.iter().zip(open) {
        if open {
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
    let mut group_lit = vec![false; n];
    for s in 0..n as u32 {
        if lit[s as usize] {
            let r = root(&mut parent, s);
            group_lit[r as usize] = true;
        }
    }
    let mut regions: std::collections::BTreeMap<u32, UnreachableRegion> = Default::default();
    for s in 0..n as u32 {
        if !joined[s as usize] {
            continue;
        }
        let r = root(&mut parent, s);
        if group_lit[r as usize] {
            continue;
        }
        v.validity[s as usize] |= validity::UNREACHABLE;
        let p = position(s);
        let region = regions.entry(r).or_insert(UnreachableRegion {
            samples: 0,
            min: p,
            max: p,
        });
        region.samples += 1;
        region.min = region.min.min(p);
        region.max = region.max.max(p);
    }
    let mut out: Vec<UnreachableRegion> = regions.into_values().collect();
    out.sort_by_key(|r| std::cmp::Reverse(r.samples));
    Ok(out)
}
