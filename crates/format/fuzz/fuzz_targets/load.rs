//! Load + validate + walk every cell: any panic, out-of-bounds read or unbounded
//! allocation on any input is a bug. Run with `cargo xtask fuzz [--seconds N]`.
#![no_main]

use irv_format::layout::NO_CHILD;
use irv_format::{AlignedBytes, Volume};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    check(data);
    // Random mutations almost always break a CRC, which stops validation early; repair
    // the CRCs too so the mutations reach the structural checks behind them.
    if let Some(repaired) = repair_crcs(data) {
        check(&repaired);
    }
});

fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes(b[o..o + 4].try_into().unwrap())
}

fn u64_at(b: &[u8], o: usize) -> u64 {
    u64::from_le_bytes(b[o..o + 8].try_into().unwrap())
}

fn repair_crcs(data: &[u8]) -> Option<Vec<u8>> {
    let mut b = data.to_vec();
    if b.len() < 64 {
        return None;
    }
    let count = u32_at(&b, 24) as usize;
    let table_end = 64 + 32 * count.min(64);
    if table_end > b.len() {
        return None;
    }
    for e in (64..table_end).step_by(32) {
        let (off, len) = (u64_at(&b, e + 8), u64_at(&b, e + 16));
        if let Some(end) = off.checked_add(len).filter(|end| *end <= b.len() as u64) {
            let crc = irv_format::crc32c(&b[off as usize..end as usize]);
            b[e + 24..e + 28].copy_from_slice(&crc.to_le_bytes());
        }
    }
    let mut head = b[..28].to_vec();
    head.extend_from_slice(&b[32..table_end]);
    let crc = irv_format::crc32c(&head);
    b[28..32].copy_from_slice(&crc.to_le_bytes());
    Some(b)
}

fn check(data: &[u8]) {
    let bytes = AlignedBytes::copy_from(data);
    let Ok(v) = Volume::from_bytes(bytes.as_bytes()) else {
        return;
    };
    let per = (v.bands() * v.bands()) as usize * 3;
    let mut coeffs = vec![0.0f32; per];
    // Walk every node from the roots, touching corners, links and coefficients.
    let roots = v
        .record()
        .root_dims
        .iter()
        .map(|d| *d as usize)
        .product::<usize>();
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
        let links = &v.links()
            [node.first_link as usize..node.first_link as usize + node.link_count as usize];
        for l in links {
            assert!((l.sample as usize) < v.sample_count());
        }
        if node.first_child != NO_CHILD {
            stack.extend(node.first_child as usize..node.first_child as usize + 8);
        }
    }
    assert_eq!(
        visited,
        v.nodes().len(),
        "every node is reachable from a root"
    );
    let _ = irv_format::to_bytes(&v.to_owned_data());
}
