//! The visibility section: what the writer packs (index widths by palette size), reads
//! back byte for byte, and what it refuses.

mod common;

use irv_format::{AlignedBytes, Encoding, Visibility, Volume, VolumeData, to_bytes};

/// A volume of one root leaf, or of eight leaves under it when `split`.
fn base(split: bool) -> VolumeData {
    let v = irv_format::build_octree([0.0; 3], [1.0; 3], [1, 1, 1], 1, |level, _, _| {
        split && level == 0
    })
    .unwrap();
    let n = v.positions.len();
    let mut data = common::volume(1, Encoding::F32);
    data.root_dims = [1, 1, 1];
    data.bounds_min = [0.0; 3];
    data.bounds_max = [1.0; 3];
    data.max_level = 1;
    data.nodes = v.nodes;
    data.links = v.links;
    data.positions = v.positions;
    let (c, _) = irv_format::Coefficients::encode(&vec![0.5; n * 3], 1, Encoding::F32);
    data.bands = 1;
    data.coefficients = c;
    data.gradients = None;
    data.validity = vec![1; n];
    data
}

#[test]
fn lattices_pack_to_the_fewest_index_bits_and_read_back() {
    let mut v = base(true);
    let points = 27;
    // Leaves 1..=8 (node 0 is the root), palettes of 1, 2, 3, 5, 17 and 27 bytes.
    let sizes = [1usize, 2, 3, 5, 17, 27];
    v.visibility = Some(Visibility {
        side: 2,
        leaves: sizes
            .iter()
            .enumerate()
            .map(|(k, &s)| {
                let bytes = (0..points).map(|p| (p % s) as u8 * 7).collect();
                (1 + k as u32, bytes)
            })
            .collect(),
    });
    let bytes = AlignedBytes::copy_from(&to_bytes(&v).unwrap());
    let file = Volume::from_bytes(bytes.as_bytes()).unwrap();
    assert_eq!(file.version(), (1, 1));
    let vis = file.visibility().unwrap();
    let bits: Vec<u8> = vis.entries.iter().map(|e| e.index_bits).collect();
    assert_eq!(bits, [0, 1, 2, 4, 8, 8]);
    for (k, (node, lattice)) in v.visibility.as_ref().unwrap().leaves.iter().enumerate() {
        let e = file.nodes()[*node as usize].visibility_entry().unwrap();
        assert_eq!(e, k as u32);
        for (p, &b) in lattice.iter().enumerate() {
            assert_eq!(vis.byte(e, p), b, "leaf {node}, point {p}");
        }
        // Neighbours read together, the runtime's way, read the same.
        let view = vis.lattice(e).unwrap();
        assert_eq!(view.uniform().is_some(), bits[k] == 0, "leaf {node}");
        for p in 0..points - 1 {
            assert_eq!(
                view.pair(p),
                [lattice[p], lattice[p + 1]],
                "leaf {node}, point {p}"
            );
        }
    }
    // Leaves without an entry, and the root, have none.
    assert!(file.nodes()[0].visibility_entry().is_none());
    assert!(file.nodes()[7].visibility_entry().is_none());
    assert_eq!(file.to_owned_data(), v);
}

#[test]
fn the_writer_refuses_what_a_reader_would() {
    type Leaves = Vec<(u32, Vec<u8>)>;
    let cases: [(&str, u8, Leaves); 5] = [
        ("side 0", 0, vec![(1, vec![0xff; 1])]),
        ("side 9", 9, vec![(1, vec![0xff; 1000])]),
        ("inner node", 1, vec![(0, vec![0xff; 8])]),
        ("wrong size", 1, vec![(1, vec![0xff; 9])]),
        ("twice", 1, vec![(1, vec![0xff; 8]), (1, vec![0; 8])]),
    ];
    for (what, side, leaves) in cases {
        let mut v = base(true);
        v.visibility = Some(Visibility { side, leaves });
        let e = to_bytes(&v).unwrap_err();
        assert_eq!(e.code(), 25, "{what}: {e}");
    }
}
