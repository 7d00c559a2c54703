//! Culling, bottom-up, and the final tree: a refined cell whose children are all leaves
//! and whose own error test passed loses them; the kept tree is rebuilt by the format's
//! builder (shared corners, Morton order, links and junctions).

use std::collections::BTreeSet;

use irv_format::build_octree;
use irv_format::layout::{Link, NO_CHILD, Node};

use crate::BakeError;
use crate::scene::Aabb;

use super::OctreeSettings;
use super::lattice::{Cell, Store, corner};

/// The kept tree and where its samples come from.
pub(super) struct Tree {
    /// The nodes, with the geometry flag set on cells holding geometry.
    pub(super) nodes: Vec<Node>,
    /// The face and edge links.
    pub(super) links: Vec<Link>,
    /// Sample positions.
    pub(super) positions: Vec<[f32; 3]>,
    /// Each sample's lattice point.
    pub(super) keys: Vec<[u32; 3]>,
    /// Each sample's index in the store.
    pub(super) sample_of: Vec<usize>,
    /// The cells kept, by index.
    pub(super) kept_cells: Vec<usize>,
}

/// Culls `cells` (when the settings say so; never those `keep` names) and builds the
/// tree over `bounds`.
pub(super) fn cull_and_build(
    cells: &mut [Cell],
    store: &Store,
    octree: &OctreeSettings,
    bounds: Aabb,
    dims: [u32; 3],
    step: [f64; 3],
    keep: impl Fn(&Cell) -> bool,
) -> Result<Tree, BakeError> {
    let bad = |what: String| BakeError::settings(what);
    let levels = octree.max_level;
    let fine = 1u32 << levels;
    let bmin = bounds.min.to_array().map(|v| v as f64);
    let bmax = bounds.max.to_array();
    // 3. Culling, bottom-up (children come after their parents).
    if octree.cull {
        for c in (0..cells.len()).rev() {
            let cell = cells[c];
            if cell.first_child == NO_CHILD || cell.level < octree.min_level {
                continue;
            }
            let f = cell.first_child as usize;
            let leaves = (f..f + 8).all(|k| cells[k].first_child == NO_CHILD);
            if leaves
                && cell.error <= octree.threshold(cell.level, cell.near_surface)
                && !keep(&cell)
            {
                cells[c].first_child = NO_CHILD;
            }
        }
    }
    // The final tree, rebuilt by the format's builder (shared corners, Morton order,
    // links and junctions) from the set of refined cells.
    let mut refined: BTreeSet<(u8, [u32; 3])> = BTreeSet::new();
    let mut geometry_cells: BTreeSet<(u8, [u32; 3])> = BTreeSet::new();
    let mut stack: Vec<usize> = (0..(dims[0] * dims[1] * dims[2]) as usize).collect();
    let mut kept_cells: Vec<usize> = Vec::new();
    while let Some(c) = stack.pop() {
        let cell = cells[c];
        kept_cells.push(c);
        if cell.geometry {
            geometry_cells.insert((cell.level, cell.min));
        }
        if cell.first_child != NO_CHILD {
            refined.insert((cell.level, cell.min));
            stack.extend(cell.first_child as usize..cell.first_child as usize + 8);
        }
    }
    let lattice_of = |p: [f32; 3]| -> [u32; 3] {
        [0, 1, 2].map(|a| ((p[a] as f64 - bmin[a]) / step[a]).round() as u32)
    };
    let tree = build_octree(
        bounds.min.to_array(),
        bmax,
        dims,
        levels,
        |level, min, _| refined.contains(&(level, lattice_of(min))),
    )
    .map_err(|e| bad(format!("octree layout: {e}")))?;
    let mut nodes = tree.nodes;
    // Node minimums, to set the geometry flag.
    let mut mins = vec![[0u32; 3]; nodes.len()];
    for (i, m) in mins
        .iter_mut()
        .enumerate()
        .take((dims[0] * dims[1] * dims[2]) as usize)
    {
        let i = i as u32;
        *m = [
            i % dims[0] * fine,
            i / dims[0] % dims[1] * fine,
            i / (dims[0] * dims[1]) * fine,
        ];
    }
    for i in 0..nodes.len() {
        let n = nodes[i];
        if n.first_child != NO_CHILD {
            let half = (fine >> n.level) / 2;
            for k in 0..8 {
                mins[n.first_child as usize + k] = corner(mins[i], half, k);
            }
        }
        if geometry_cells.contains(&(n.level, mins[i])) {
            nodes[i].flags |= 1;
        }
    }
    let keys: Vec<[u32; 3]> = tree.positions.iter().map(|&p| lattice_of(p)).collect();
    let sample_of: Vec<usize> = keys
        .iter()
        .map(|k| {
            store
                .index
                .get(k)
                .map(|&s| s as usize)
                .ok_or_else(|| bad(format!("octree sample {k:?} was never traced")))
        })
        .collect::<Result<_, _>>()?;
    Ok(Tree {
        nodes,
        links: tree.links,
        positions: tree.positions,
        keys,
        sample_of,
        kept_cells,
    })
}
