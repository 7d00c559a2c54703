//! Random but valid volumes for the format tests.
#![allow(dead_code, unreachable_pub)]

use irv_format::layout::{LINK_BITS, Link, NO_CHILD, Node, validity};
use irv_format::{
    Coefficients, Encoding, Gradients, Metadata, PathSamples, Visibility, VolumeData,
};

/// SplitMix64.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    pub fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Radiance coefficients of a plausible (non-negative) lighting: L0 in (0.1, 10), higher
/// coefficients within ±0.9 √(2l+1) L0 so the unorm8 encoding does not saturate.
pub fn random_coefficients(rng: &mut Rng, samples: usize, bands: u32) -> Vec<f32> {
    let nb = (bands * bands) as usize;
    let mut out = Vec::with_capacity(samples * nb * 3);
    for _ in 0..samples {
        let l0: [f32; 3] = std::array::from_fn(|_| 0.1 + 9.9 * rng.f32());
        for i in 0..nb {
            let l = (i as f32).sqrt().floor();
            for c in 0..3 {
                out.push(if i == 0 {
                    l0[c]
                } else {
                    (2.0 * rng.f32() - 1.0) * 0.9 * (2.0 * l + 1.0).sqrt() * l0[c]
                });
            }
        }
    }
    out
}

/// A random valid volume: a root grid, random subdivision, random corners and links.
pub fn volume(seed: u64, encoding: Encoding) -> VolumeData {
    let mut rng = Rng(seed);
    let dims = [
        1 + rng.below(3) as u32,
        1 + rng.below(2) as u32,
        1 + rng.below(2) as u32,
    ];
    let roots = (dims[0] * dims[1] * dims[2]) as usize;
    let bands = 1 + rng.below(5) as u8;
    let max_level = 1 + rng.below(3) as u8;
    let samples = 8 + rng.below(60) as usize;
    let mut nodes: Vec<Node> = (0..roots).map(|_| leaf(&mut rng, samples, 0)).collect();
    let mut i = 0;
    while i < nodes.len() && nodes.len() < 200 {
        if nodes[i].level < max_level && rng.below(3) == 0 {
            let first = nodes.len() as u32;
            nodes[i].first_child = first;
            let level = nodes[i].level + 1;
            for _ in 0..8 {
                nodes.push(leaf(&mut rng, samples, level));
            }
        }
        i += 1;
    }
    // Links on random leaves that could have finer neighbours: on the boundary, never a
    // corner, no deeper than the maximum level, sorted by depth.
    let mut links: Vec<Link> = Vec::new();
    for i in 0..nodes.len() {
        let level = nodes[i].level;
        if nodes[i].first_child != NO_CHILD || level >= max_level || rng.below(3) != 0 {
            continue;
        }
        let first = links.len();
        for _ in 0..1 + rng.below(4) {
            let depth = 1 + rng.below((max_level - level) as u64) as u32;
            let face = rng.below(3) as usize;
            let mut u = [0u32; 3];
            loop {
                for a in 0..3 {
                    u[a] = rng.below((1 << depth) + 1) as u32;
                }
                u[face] = if rng.below(2) == 0 { 0 } else { 1 << depth };
                if u.iter().any(|&c| c != 0 && c != 1 << depth) {
                    break;
                }
            }
            links.push(Link {
                sample: rng.below(samples as u64) as u32,
                local: u.map(|c| c << (LINK_BITS - depth)),
            });
        }
        links[first..].sort_by_key(|l| l.depth());
        nodes[i].first_link = first as u32;
        nodes[i].link_count = (links.len() - first) as u16;
    }
    let positions: Vec<[f32; 3]> = (0..samples)
        .map(|_| [rng.f32() * 10.0, rng.f32() * 3.0, rng.f32() * 5.0])
        .collect();
    let values = random_coefficients(&mut rng, samples, bands as u32);
    let (coefficients, _) = Coefficients::encode(&values, bands as u32, encoding);
    let gradients = (rng.below(2) == 0).then(|| {
        let chosen: Vec<u32> = (0..samples as u32).filter(|_| rng.below(3) == 0).collect();
        let per = (bands as usize).pow(2) * 9;
        Gradients {
            values: (0..chosen.len() * per).map(|_| rng.f32() - 0.5).collect(),
            samples: chosen,
        }
    });
    let path = (rng.below(2) == 0).then(|| {
        let count = 1 + rng.below(10) as usize;
        let pb = 1 + rng.below(3) as u32;
        let mut t = 0.0f32;
        PathSamples {
            bands: pb,
            times: (0..count)
                .map(|_| {
                    t += 0.1 + rng.f32();
                    t
                })
                .collect(),
            positions: (0..count)
                .map(|_| [rng.f32(), rng.f32(), rng.f32()])
                .collect(),
            coefficients: random_coefficients(&mut rng, count, pb),
            gradients: (rng.below(2) == 0).then(|| {
                (0..count * (pb * pb) as usize * 9)
                    .map(|_| rng.f32())
                    .collect()
            }),
        }
    });
    let mut metadata = Metadata {
        generator: "irv-format tests".into(),
        scene_hash: format!("{:016x}", rng.next()),
        ..Default::default()
    };
    metadata.settings.insert(
        "rays_per_probe".into(),
        serde_json::json!(256 + rng.below(1000)),
    );
    metadata
        .settings
        .insert("bounces".into(), serde_json::json!(rng.below(4)));
    let visibility = (rng.below(2) == 0).then(|| {
        let side = 1 + rng.below(4) as u8;
        let points = (side as usize + 1).pow(3);
        // Palettes of every index width: 0, 1, 2, 4 and 8 bits.
        let palette_size = [1, 2, 3, 5, 17, 40][rng.below(6) as usize];
        let palette: Vec<u8> = (0..palette_size).map(|_| rng.next() as u8).collect();
        Visibility {
            side,
            leaves: {
                let mut leaves = Vec::new();
                for i in 0..nodes.len() as u32 {
                    if nodes[i as usize].first_child == NO_CHILD && rng.below(3) == 0 {
                        let bytes = (0..points)
                            .map(|_| palette[rng.below(palette.len() as u64) as usize])
                            .collect();
                        leaves.push((i, bytes));
                    }
                }
                leaves
            },
        }
    });
    VolumeData {
        bounds_min: [-1.0, 0.0, -2.0],
        bounds_max: [9.0, 3.0, 3.0],
        root_dims: dims,
        min_level: 0,
        max_level,
        bands,
        nodes,
        links,
        positions,
        coefficients,
        gradients,
        validity: (0..samples)
            .map(|_| validity::VALID | (rng.next() as u8 & 0b1110))
            .collect(),
        metadata,
        path,
        visibility,
    }
}

fn leaf(rng: &mut Rng, samples: usize, level: u8) -> Node {
    Node {
        first_child: NO_CHILD,
        corners: std::array::from_fn(|_| rng.below(samples as u64) as u32),
        first_link: 0,
        link_count: 0,
        level,
        flags: (rng.next() & 1) as u8,
        junctions: rng.next() as u8,
        visibility: [0; 3],
    }
}
