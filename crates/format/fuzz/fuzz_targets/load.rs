//! Load + validate + walk every cell: any panic, out-of-bounds read or unbounded
//! allocation on any input is a bug. Run with `cargo xtask fuzz [--seconds N]`.
#![no_main]

use irv_format::layout::NO_CHILD;
use irv_format::{AlignedBytes, Volume};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let bytes = AlignedBytes::copy_from(data);
    let Ok(v) = Volume::from_bytes(bytes.as_bytes()) else { return };
    let per = (v.bands() * v.bands()) as usize * 3;
    let mut coeffs = vec![0.0f32; per];
    // Walk every node from the roots, touching corners, links and coefficients.
    let roots = v.record().root_dims.iter().map(|d| *d as usize).product::<usize>();
    let mut stack: Vec<usize> = (0..roots).collect();
    let mut visited = 0usize;
    while let Some(i) = stack.pop() {
        visited += 1;
        assert!(visited <= v.nodes().len(), "a validated octree is a forest");
        let node = &v.nodes()[i];
        for &c in &node.corners {
            assert!(v.sample_coefficients(c as usize, &mut coeffs));
            assert!(coeffs.iter().all(|x| x.is_finite()));
            let _ = v.gradient(c as usize);
        }
        let links = &v.links()[node.first_link as usize..node.first_link as usize + node.link_count as usize];
        for l in links {
            assert!((l.sample as usize) < v.sample_count());
        }
        if node.first_child != NO_CHILD {
            stack.extend(node.first_child as usize..node.first_child as usize + 8);
        }
    }
    assert_eq!(visited, v.nodes().len(), "every node is reachable from a root");
    let _ = irv_format::to_bytes(&v.to_owned_data());
});
