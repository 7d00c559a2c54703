//! Visibility lattices (`irv_format::Visibility`): per leaf that contains geometry,
//! which of its corners each point of a `(SIDE + 1)³` lattice sees, so the runtime never
//! blends light from a sample behind a surface. A point sees a corner when the segment
//! to where the corner's sample was traced (its position, or for a relocated sample the
//! point it was moved to, whose light its value holds) crosses no triangle; the lattice's
//! points on a face are the same for both leaves that share it, so neighbours agree.

use std::collections::HashMap;

use irv_format::VolumeData;
use irv_format::layout::NO_CHILD;
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::{BakeControl, parallel_map};

/// Lattice intervals per axis: 4, the least that does what exact segment tests do near
/// floors and both sides of walls on the bundled scenes (docs/BENCHMARKS.md).
pub(crate) const SIDE: u8 = 4;

/// Whether the segment from `a` to `b` crosses a surface (its ends excepted: a point on
/// a sample sees it).
pub(crate) fn blocked(bvh: &Bvh, a: Vec3, b: Vec3) -> bool {
    let d = b - a;
    let len = d.length();
    len > 1e-5 && bvh.any_hit(a, d / len, len * (1.0 - 1e-5))
}

/// Every leaf of `v` with its box: `(node, min, size)`.
fn leaves(v: &VolumeData) -> Vec<(u32, Vec3, Vec3)> {
    let min = Vec3::from_array(v.bounds_min);
    let dims = v.root_dims.map(|d| d as f32);
    let root = (Vec3::from_array(v.bounds_max) - min) / Vec3::from_array(dims);
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for z in 0..v.root_dims[2] {
        for y in 0..v.root_dims[1] {
            for x in 0..v.root_dims[0] {
                let i = x + v.root_dims[0] * (y + v.root_dims[1] * z);
                stack.push((
                    i,
                    min + root * Vec3::new(x as f32, y as f32, z as f32),
                    root,
                ));
            }
        }
    }
    while let Some((i, lo, size)) = stack.pop() {
        let Some(n) = v.nodes.get(i as usize) else {
            continue;
        };
        if n.first_child == NO_CHILD {
            out.push((i, lo, size));
            continue;
        }
        let half = size * 0.5;
        for o in 0..8u32 {
            let off = Vec3::new((o & 1) as f32, (o >> 1 & 1) as f32, (o >> 2 & 1) as f32);
            stack.push((n.first_child + o, lo + off * half, half));
        }
    }
    out.sort_by_key(|l| l.0);
    out
}

/// The lattices of every leaf of `v` that contains geometry, and how many there are.
pub(crate) fn lattices(
    v: &VolumeData,
    bvh: &Bvh,
    traced_at: &HashMap<u32, Vec3>,
    control: BakeControl<'_>,
) -> Result<irv_format::Visibility, BakeError> {
    let with_geometry: Vec<(u32, Vec3, Vec3)> = leaves(v)
        .into_iter()
        .filter(|(_, lo, size)| bvh.overlaps_box(*lo, *lo + *size))
        .collect();
    let n = SIDE as u32 + 1;
    let lattices = parallel_map(with_geometry.len(), control, "visibility", |k| {
        let (node, lo, size) = with_geometry[k];
        let corners = v.nodes[node as usize].corners.map(|c| {
            traced_at
                .get(&c)
                .copied()
                .unwrap_or_else(|| Vec3::from_array(v.positions[c as usize]))
        });
        let mut bytes = Vec::with_capacity((n * n * n) as usize);
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let at = lo + size * Vec3::new(x as f32, y as f32, z as f32) / SIDE as f32;
                    let mut b = 0u8;
                    for (c, q) in corners.iter().enumerate() {
                        if !blocked(bvh, at, *q) {
                            b |= 1 << c;
                        }
                    }
                    bytes.push(b);
                }
            }
        }
        ((node, bytes), 8 * (n * n * n) as u64)
    })?;
    Ok(irv_format::Visibility {
        side: SIDE,
        leaves: lattices,
    })
}
