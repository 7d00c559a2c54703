//! Prints the file sizes quoted in docs/FORMAT.md: `cargo run -p irv-format --example sizes`.
//!
//! Builds the talk's two scenes as real files (uniform: 17³ = 4913 samples on a 16³ root
//! grid; adaptive: 2301 samples, here on a 4³ root grid refined to 2,369 nodes), every
//! sample with gradients, in every encoding and at L2 and L5, and measures `to_bytes`.

use irv_format::layout::{NO_CHILD, Node, validity};
use irv_format::{Coefficients, Encoding, Gradients, Metadata, VolumeData, to_bytes};

fn scene(
    samples: usize,
    dims: [u32; 3],
    extra_nodes: usize,
    bands: u8,
    encoding: Encoding,
) -> VolumeData {
    let roots = (dims[0] * dims[1] * dims[2]) as usize;
    let leaf = |i: usize, level: u8| Node {
        first_child: NO_CHILD,
        corners: std::array::from_fn(|k| ((i * 8 + k) % samples) as u32),
        first_link: 0,
        link_count: 0,
        level,
        flags: 0,
        junctions: 0,
        visibility: [0; 3],
    };
    let mut nodes: Vec<Node> = (0..roots).map(|i| leaf(i, 0)).collect();
    // Refine roots in order until the node budget is spent (8 children each).
    let mut i = 0;
    while nodes.len() + 8 <= roots + extra_nodes {
        nodes[i].first_child = nodes.len() as u32;
        let level = nodes[i].level + 1;
        for k in 0..8 {
            nodes.push(leaf(i * 8 + k, level));
        }
        i += 1;
    }
    let nb = (bands as usize).pow(2);
    let values: Vec<f32> = (0..samples * nb * 3)
        .map(|k| if k % (nb * 3) < 3 { 1.0 } else { 0.01 })
        .collect();
    let (coefficients, _) = Coefficients::encode(&values, bands as u32, encoding);
    VolumeData {
        bounds_min: [0.0; 3],
        bounds_max: [16.0; 3],
        root_dims: dims,
        min_level: 0,
        max_level: 4,
        bands,
        nodes,
        links: Vec::new(),
        positions: vec![[1.0, 2.0, 3.0]; samples],
        coefficients,
        gradients: Some(Gradients {
            samples: (0..samples as u32).collect(),
            values: vec![0.001; samples * nb * 9],
        }),
        validity: vec![validity::VALID; samples],
        metadata: Metadata {
            generator: "irv-format sizes example".into(),
            scene_hash: "0".repeat(16),
            ..Default::default()
        },
        path: None,
        visibility: None,
    }
}

fn main() {
    println!("| scene | bands | encoding | file bytes | MB (10^6) | bytes per sample |");
    println!("|---|---|---|---|---|---|");
    for (name, samples, dims, extra) in [
        ("uniform 17³", 4913usize, [16u32, 16, 16], 0usize),
        ("adaptive", 2301, [4, 4, 4], 2305),
    ] {
        for bands in [3u8, 6] {
            for enc in Encoding::ALL {
                let v = scene(samples, dims, extra, bands, enc);
                let bytes = to_bytes(&v).expect("a valid volume").len();
                println!(
                    "| {name} ({samples} samples, {} nodes) | L{} | {} | {bytes} | {:.2} | {:.1} |",
                    v.nodes.len(),
                    bands - 1,
                    enc.name(),
                    bytes as f64 / 1e6,
                    bytes as f64 / samples as f64
                );
            }
        }
    }
}
