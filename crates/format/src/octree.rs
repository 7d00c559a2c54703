//! Building octrees and deriving their face/edge links and level junctions (writer side).
//!
//! [`build_octree`] refines a root grid top-down with shared corner samples. Whatever
//! built the tree, [`link_octree`] then finds, for every leaf, the samples of finer
//! neighbours on its faces and edges, and marks the corners where leaves of different
//! levels meet. Both are pure functions of the tree, so every writer gets them right the
//! same way.

use alloc::collections::BTreeMap;
use alloc::vec::Vec;

use crate::FormatError;
use crate::layout::{LINK_BITS, Link, NO_CHILD, Node, VolumeRecord};
use crate::read::{validate_octree, validate_record};
use crate::volume::VolumeData;

/// What [`link_octree`] found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkSummary {
    /// Leaf cells.
    pub leaves: usize,
    /// Links written (a sample hanging on `k` coarser leaves counts `k` times).
    pub links: usize,
    /// Leaves with at least one link.
    pub linked_leaves: usize,
    /// Distinct sample positions where leaves of different levels meet.
    pub junctions: usize,
}

/// Replaces `v.links` and every node's link range and junction bits with the ones the tree
/// implies. Corner samples must be shared: two leaves with a corner at the same position
/// must name the same sample (else [`FormatError::OctreeLinks`]); the tree itself must be
/// valid (the reader's structural checks run first). Runs in
/// O(samples · depth · 8) time.
pub fn link_octree(v: &mut VolumeData) -> Result<LinkSummary, FormatError> {
    let record = VolumeRecord {
        bounds_min: v.bounds_min,
        bounds_max: v.bounds_max,
        root_dims: v.root_dims,
        sample_count: u32::try_from(v.positions.len()).map_err(|_| FormatError::CountOverflow {
            what: "sample count",
        })?,
        min_level: v.min_level,
        max_level: v.max_level,
        bands: v.bands,
        encoding: 0,
        node_count: u32::try_from(v.nodes.len())
            .map_err(|_| FormatError::CountOverflow { what: "node count" })?,
        link_count: 0,
        reserved: [0; 3],
    };
    let (links, summary) = link_nodes(&record, &mut v.nodes)?;
    v.links = links;
    Ok(summary)
}

fn link_nodes(
    record: &VolumeRecord,
    nodes: &mut [Node],
) -> Result<(Vec<Link>, LinkSummary), FormatError> {
    for n in nodes.iter_mut() {
        n.first_link = 0;
        n.link_count = 0;
        n.junctions = 0;
    }
    validate_record(record)?;
    validate_octree(record, nodes, &[])?;

    // Integer geometry in units of the finest cell: a root cell is 2^max_level wide.
    let max_level = record.max_level as u32;
    let root = 1u64 << max_level;
    let dims = record.root_dims.map(|d| d as u64);
    let roots = (dims[0] * dims[1] * dims[2]) as usize;
    let mut mins = alloc::vec![[0u64; 3]; nodes.len()];
    for (i, m) in mins.iter_mut().enumerate().take(roots) {
        let i = i as u64;
        *m = [
            i % dims[0] * root,
            i / dims[0] % dims[1] * root,
            i / (dims[0] * dims[1]) * root,
        ];
    }
    let size = |level: u8| root >> level;
    for i in 0..nodes.len() {
        let n = nodes[i];
        if n.first_child != NO_CHILD {
            let half = size(n.level + 1);
            for k in 0..8 {
                mins[n.first_child as usize + k] = corner(mins[i], half, k);
            }
        }
    }

    // Every leaf corner: position, sample, leaf. Sorted by position, a corner shared by
    // several leaves is one run.
    let mut corners: Vec<([u64; 3], u32)> = Vec::new();
    let mut leaves = 0;
    for (i, n) in nodes.iter().enumerate() {
        if n.first_child == NO_CHILD {
            leaves += 1;
            for k in 0..8 {
                corners.push((corner(mins[i], size(n.level), k), n.corners[k]));
            }
        }
    }
    corners.sort_unstable();
    corners.dedup();
    for w in corners.windows(2) {
        if w[0].0 == w[1].0 {
            let node = locate(record, nodes, &mins, w[0].0, 0).unwrap_or(0);
            return Err(FormatError::OctreeLinks {
                node,
                what: "two leaves put different samples at one corner position",
            });
        }
    }

    let mut links: Vec<(u32, Link)> = Vec::new();
    let mut junction_at: Vec<bool> = Vec::with_capacity(corners.len());
    for &(p, sample) in &corners {
        // The leaves whose closure holds p: one per octant around it.
        let mut around = [u32::MAX; 8];
        for (d, slot) in around.iter_mut().enumerate() {
            if let Some(leaf) = locate(record, nodes, &mins, p, d) {
                *slot = leaf;
            }
        }
        let mut level = None;
        let mut junction = false;
        for (d, &leaf) in around.iter().enumerate() {
            if leaf == u32::MAX || around[..d].contains(&leaf) {
                continue;
            }
            let n = &nodes[leaf as usize];
            junction |= level.is_some_and(|l| l != n.level);
            level = Some(n.level);
            let (min, s) = (mins[leaf as usize], size(n.level));
            if (0..8).any(|k| corner(min, s, k) == p) {
                continue;
            }
            // On the boundary and not a corner: a finer neighbour's sample.
            let shift = LINK_BITS - (max_level - n.level as u32);
            let local = [0, 1, 2].map(|a| ((p[a] - min[a]) << shift) as u32);
            links.push((leaf, Link { sample, local }));
        }
        junction_at.push(junction);
    }
    links.sort_unstable_by_key(|(node, l)| (*node, l.depth(), l.local));

    let mut summary = LinkSummary {
        leaves,
        links: links.len(),
        ..Default::default()
    };
    summary.junctions = junction_at.iter().filter(|&&j| j).count();
    let mut start = 0;
    while start < links.len() {
        let node = links[start].0;
        let end = start
            + links[start..]
                .iter()
                .take_while(|(n, _)| *n == node)
                .count();
        let n = &mut nodes[node as usize];
        n.first_link = start as u32;
        n.link_count = u16::try_from(end - start).map_err(|_| FormatError::OctreeLinks {
            node,
            what: "more than 65535 links on one leaf",
        })?;
        summary.linked_leaves += 1;
        start = end;
    }
    let links = links.into_iter().map(|(_, l)| l).collect();
    for i in 0..nodes.len() {
        let n = nodes[i];
        if n.first_child != NO_CHILD {
            continue;
        }
        let mut bits = 0u8;
        for k in 0..8 {
            let p = corner(mins[i], size(n.level), k);
            // Every leaf corner is in the sorted list.
            if let Ok(j) = corners.binary_search_by(|c| c.0.cmp(&p))
                && junction_at[j]
            {
                bits |= 1 << k;
            }
        }
        nodes[i].junctions = bits;
    }
    Ok((links, summary))
}

fn corner(min: [u64; 3], size: u64, k: usize) -> [u64; 3] {
    [0, 1, 2].map(|a| min[a] + ((k >> a) as u64 & 1) * size)
}

/// The leaf holding the point just off `p` towards octant `d` (bit set: +, clear: −),
/// or `None` outside the root grid.
fn locate(
    record: &VolumeRecord,
    nodes: &[Node],
    mins: &[[u64; 3]],
    p: [u64; 3],
    d: usize,
) -> Option<u32> {
    let root = 1u64 << record.max_level;
    let mut c = [0u64; 3];
    let mut r = [0u64; 3];
    for a in 0..3 {
        c[a] = if d >> a & 1 == 1 {
            p[a]
        } else {
            p[a].checked_sub(1)?
        };
        r[a] = c[a] / root;
        if r[a] >= record.root_dims[a] as u64 {
            return None;
        }
    }
    let dims = record.root_dims.map(|d| d as u64);
    let mut node = (r[0] + dims[0] * (r[1] + dims[1] * r[2])) as usize;
    loop {
        let n = &nodes[node];
        if n.first_child == NO_CHILD {
            return Some(node as u32);
        }
        let half = root >> (n.level + 1);
        let m = mins[node];
        let octant: usize = (0..3).map(|a| ((c[a] >= m[a] + half) as usize) << a).sum();
        node = n.first_child as usize + octant;
    }
}

/// An octree with shared corner samples, as [`build_octree`] makes it.
#[derive(Clone, Debug, PartialEq)]
pub struct BuiltOctree {
    /// Nodes in the file's order (roots first, children after parents), links and
    /// junctions filled in.
    pub nodes: Vec<Node>,
    /// The links the nodes refer to.
    pub links: Vec<Link>,
    /// One position per distinct corner, in Morton order of position (for locality).
    pub positions: Vec<[f32; 3]>,
    /// What [`link_octree`] found.
    pub summary: LinkSummary,
}

/// Builds an octree over `root_dims` root cells spanning the bounds, splitting a cell
/// when `refine(level, min, size)` says so (never past `max_level`), with one sample per
/// distinct corner position (numbered in Morton order), then links it. Positions are
/// computed in f64 from the integer lattice, so shared corners are bit-identical.
pub fn build_octree(
    bounds_min: [f32; 3],
    bounds_max: [f32; 3],
    root_dims: [u32; 3],
    max_level: u8,
    mut refine: impl FnMut(u8, [f32; 3], [f32; 3]) -> bool,
) -> Result<BuiltOctree, FormatError> {
    let mut record = VolumeRecord {
        bounds_min,
        bounds_max,
        root_dims,
        sample_count: 0,
        min_level: 0,
        max_level,
        bands: 1,
        encoding: 0,
        node_count: u32::MAX,
        link_count: 0,
        reserved: [0; 3],
    };
    validate_record(&record)?;
    let roots = root_dims.iter().map(|&d| d as u64).product::<u64>();
    let cell = 1u64 << max_level;
    let lattice_step: [f64; 3] = [0, 1, 2].map(|a| {
        (bounds_max[a] as f64 - bounds_min[a] as f64) / (root_dims[a] as f64 * cell as f64)
    });
    let world = |p: [u64; 3]| {
        [0, 1, 2].map(|a| (bounds_min[a] as f64 + p[a] as f64 * lattice_step[a]) as f32)
    };
    let mut sample_of: BTreeMap<[u64; 3], u32> = BTreeMap::new();
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut sample_at = |p: [u64; 3]| -> Result<u32, FormatError> {
        if let Some(&s) = sample_of.get(&p) {
            return Ok(s);
        }
        let s = u32::try_from(positions.len()).map_err(|_| FormatError::CountOverflow {
            what: "sample count",
        })?;
        positions.push(world(p));
        sample_of.insert(p, s);
        Ok(s)
    };
    let mut nodes: Vec<Node> = Vec::new();
    let mut mins: Vec<[u64; 3]> = Vec::new();
    let leaf = |corners: [u32; 8], level: u8| Node {
        first_child: NO_CHILD,
        corners,
        first_link: 0,
        link_count: 0,
        level,
        flags: 0,
        junctions: 0,
        visibility: [0; 3],
    };
    for r in 0..roots {
        let d = root_dims.map(|d| d as u64);
        let min = [
            r % d[0] * cell,
            r / d[0] % d[1] * cell,
            r / (d[0] * d[1]) * cell,
        ];
        let mut corners = [0u32; 8];
        for (k, c) in corners.iter_mut().enumerate() {
            *c = sample_at(corner(min, cell, k))?;
        }
        nodes.push(leaf(corners, 0));
        mins.push(min);
    }
    let mut i = 0;
    while i < nodes.len() {
        let level = nodes[i].level;
        let size = cell >> level;
        let min = mins[i];
        if level < max_level
            && refine(
                level,
                world(min),
                [0, 1, 2].map(|a| (size as f64 * lattice_step[a]) as f32),
            )
        {
            nodes[i].first_child = u32::try_from(nodes.len())
                .map_err(|_| FormatError::CountOverflow { what: "node count" })?;
            for k in 0..8 {
                let cmin = corner(min, size / 2, k);
                let mut corners = [0u32; 8];
                for (c, s) in corners.iter_mut().enumerate() {
                    *s = sample_at(corner(cmin, size / 2, c))?;
                }
                nodes.push(leaf(corners, level + 1));
                mins.push(cmin);
            }
        }
        i += 1;
    }
    // Renumber the samples in Morton order of their lattice positions: the corners of a
    // cell, and of neighbouring cells, then sit close together in memory, which is what
    // a query walking through the volume touches (first-use order puts y and z
    // neighbours whole rows apart, and on large grids those strides alias in the cache).
    let mut order: Vec<(u128, u32)> = sample_of.iter().map(|(p, &s)| (morton(*p), s)).collect();
    order.sort_unstable();
    let mut renumber = alloc::vec![0u32; positions.len()];
    for (new, &(_, old)) in order.iter().enumerate() {
        renumber[old as usize] = new as u32;
    }
    let mut sorted = alloc::vec![[0.0f32; 3]; positions.len()];
    for (old, p) in positions.iter().enumerate() {
        sorted[renumber[old] as usize] = *p;
    }
    let positions = sorted;
    for n in &mut nodes {
        for c in &mut n.corners {
            *c = renumber[*c as usize];
        }
    }
    record.sample_count = positions.len() as u32;
    record.node_count = nodes.len() as u32;
    let (links, summary) = link_nodes(&record, &mut nodes)?;
    Ok(BuiltOctree {
        nodes,
        links,
        positions,
        summary,
    })
}

/// Interleaves the bits of three lattice coordinates (x lowest), 42 bits each.
fn morton(p: [u64; 3]) -> u128 {
    let mut code = 0u128;
    for bit in 0..42 {
        for (a, &c) in p.iter().enumerate() {
            code |= ((c >> bit & 1) as u128) << (3 * bit + a);
        }
    }
    code
}
