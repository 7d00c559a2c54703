//! Criterion benchmarks of point queries (`cargo xtask bench runtime`, which also prints
//! the per-query table).
//!
//! Goals from issue 4 (one core): trilinear L2 <= 25 ns, Taylor <= 60 ns, tricubic
//! <= 200 ns per query; the batch API >= 2x the scalar throughput.
//!
//! Every volume has about 64³ leaves (~275 000 L2 samples with gradients, ~120 MB, far
//! larger than L2; `IRV_BENCH_SIDE=128` makes it ~950 MB for CPUs whose L3 holds the
//! default): at depth `d` the root grid has (64 / 2^d)³ cells, each
//! refined `d` times, and past depth 6 a single root is refined to depth `d` only in the
//! corner region that holds 64³ leaves of that depth. So the memory footprint stays the
//! same and the depth changes only the descent. Queries are 4096 random points in the
//! deepest region (cache-hostile) or a walk along a line there (coherent, like a moving
//! object). `batch ...` rows query the same points through `sample_batch`.
//! `IRV_BENCH_ENCODING=f16` stores the coefficients as half floats (gradients stay f32);
//! `IRV_BENCH_HUGEPAGES=1` (Linux) puts the query volumes' bytes in memory advised to use
//! transparent huge pages, as a game may allocate a large volume. `locate` is
//! compared with a linear scan over the leaves (`IRV_BENCH_SKIP_LOCATE=1` leaves it out);
//! `visibility` compares queries in leaves with visibility lattices with the same volume
//! without (`IRV_BENCH_SKIP_VISIBILITY=1` leaves it out).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use irv_format::layout::{NO_CHILD, validity};
use irv_format::{AlignedBytes, Coefficients, Encoding, Gradients, Metadata, VolumeData, to_bytes};
use irv_runtime::{Mode, Volume};
use irv_sh::ShRgbL2;
use irv_sh::glam::Vec3;

const SIDE: f32 = 64.0;
const QUERIES: usize = 4096;

/// Leaves of depth `depth` filling a cube of `leaves_per_axis` leaves at the minimum
/// corner of a 64 m volume (the whole volume when that fits).
fn volume(depth: u8, leaves_per_axis: u32) -> (VolumeData, f32) {
    let roots = (leaves_per_axis >> depth.min(6)).max(1);
    let region = SIDE * (leaves_per_axis as f32 / (roots << depth) as f32).min(1.0);
    let tree = irv_format::build_octree([0.0; 3], [SIDE; 3], [roots; 3], depth, |level, min, _| {
        level < depth && min.iter().all(|&m| m < region)
    })
    .unwrap();
    let samples = tree.positions.len();
    let values: Vec<f32> = (0..samples * 27)
        .map(|k| 0.2 + (k % 17) as f32 * 0.01)
        .collect();
    let (coefficients, _) = Coefficients::encode(&values, 3, encoding());
    let data = VolumeData {
        bounds_min: [0.0; 3],
        bounds_max: [SIDE; 3],
        root_dims: [roots; 3],
        min_level: 0,
        max_level: depth,
        bands: 3,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients,
        gradients: Some(Gradients {
            samples: (0..samples as u32).collect(),
            values: (0..samples * 81)
                .map(|k| 0.001 * (k % 7) as f32 - 0.003)
                .collect(),
        }),
        validity: vec![validity::VALID; samples],
        metadata: Metadata {
            generator: "bench".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    };
    (data, region)
}

fn random_points(region: f32, seed: u64) -> Vec<Vec3> {
    let mut s = seed;
    let mut r = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..QUERIES)
        .map(|_| Vec3::new(r(), r(), r()) * region * 0.999)
        .collect()
}

/// A walk along a line across the region: ~4 steps per leaf.
fn walk_points(region: f32) -> Vec<Vec3> {
    let dir = Vec3::new(1.0, 0.4, 0.2).normalize();
    let start = Vec3::splat(region * 0.05);
    let step = region * 0.9 / QUERIES as f32;
    (0..QUERIES)
        .map(|i| start + dir * (i as f32 * step))
        .collect()
}

const MODES: [(&str, Mode); 5] = [
    ("nearest", Mode::Nearest),
    ("trilinear", Mode::Trilinear),
    ("idw", Mode::InverseDistance),
    ("taylor", Mode::Taylor),
    ("tricubic", Mode::Tricubic),
];

/// Depths to run: `IRV_BENCH_DEPTHS=0,4` limits them (building each volume takes a few
/// seconds, whatever criterion's filter says).
fn depths() -> Vec<u8> {
    match std::env::var("IRV_BENCH_DEPTHS") {
        Ok(v) => v.split(',').filter_map(|d| d.trim().parse().ok()).collect(),
        Err(_) => (0..=8).collect(),
    }
}

/// A query volume's bytes: on the heap, or with `IRV_BENCH_HUGEPAGES=1` (Linux) in an
/// anonymous mapping advised to use transparent huge pages (2 MiB pages spare most of
/// the page walks of random points over a volume far larger than the TLB covers).
enum VolumeBytes {
    Heap(AlignedBytes),
    #[cfg(target_os = "linux")]
    HugePages(memmap2::MmapMut),
}

impl VolumeBytes {
    fn new(bytes: &[u8]) -> Self {
        #[cfg(target_os = "linux")]
        if std::env::var("IRV_BENCH_HUGEPAGES").is_ok_and(|v| v == "1") {
            let mut map = memmap2::MmapMut::map_anon(bytes.len()).expect("an anonymous mapping");
            // Before the first touch, so that the pages are huge from the start
            // (`/sys/kernel/mm/transparent_hugepage/enabled` must not be `never`).
            map.advise(memmap2::Advice::HugePage)
                .expect("madvise(MADV_HUGEPAGE)");
            map.copy_from_slice(bytes);
            return Self::HugePages(map);
        }
        Self::Heap(AlignedBytes::copy_from(bytes))
    }

    fn as_bytes(&self) -> &[u8] {
        match self {
            Self::Heap(b) => b.as_bytes(),
            // Page-aligned, so 16-byte aligned as the reader needs.
            #[cfg(target_os = "linux")]
            Self::HugePages(m) => m,
        }
    }
}

/// Coefficient encoding of the query volumes: `IRV_BENCH_ENCODING=f16` (f32 by default;
/// 8-bit has no fast kernel).
fn encoding() -> Encoding {
    match std::env::var("IRV_BENCH_ENCODING").as_deref() {
        Ok("f16") => Encoding::F16,
        Ok("f32") | Err(_) => Encoding::F32,
        Ok(other) => panic!("IRV_BENCH_ENCODING={other}: f32 or f16"),
    }
}

/// Leaves per axis of the query volumes: `IRV_BENCH_SIDE=16` makes them small enough for
/// the L2 cache (64 by default, ~120 MB).
fn leaves_per_axis() -> u32 {
    std::env::var("IRV_BENCH_SIDE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64)
}

fn queries(c: &mut Criterion) {
    for depth in depths() {
        let (data, region) = volume(depth, leaves_per_axis());
        let bytes = VolumeBytes::new(&to_bytes(&data).unwrap());
        drop(data);
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        let mut g = c.benchmark_group(format!("query L2 depth {depth}"));
        g.throughput(Throughput::Elements(QUERIES as u64));
        for (name, pts) in [
            ("random", random_points(region, 1)),
            ("walk", walk_points(region)),
        ] {
            for (mname, mode) in MODES {
                g.bench_function(format!("{mname} {name}"), |b| {
                    b.iter(|| {
                        let mut acc = Vec3::ZERO;
                        for p in pts.iter() {
                            acc += vol.sample::<9>(black_box(*p), mode).coeffs[4];
                        }
                        black_box(acc)
                    })
                });
            }
            // One object walking: its cursor skips the descent while it stays in a leaf.
            for (mname, mode) in [
                ("cursor trilinear", Mode::Trilinear),
                ("cursor taylor", Mode::Taylor),
                ("cursor tricubic", Mode::Tricubic),
            ] {
                g.bench_function(format!("{mname} {name}"), |b| {
                    b.iter(|| {
                        let mut cursor = irv_runtime::Cursor::default();
                        let mut acc = Vec3::ZERO;
                        for p in pts.iter() {
                            acc += vol
                                .sample_at_cursor::<9>(&mut cursor, black_box(*p), mode)
                                .coeffs[4];
                        }
                        black_box(acc)
                    })
                });
            }
            if depth == 0 && name == "random" {
                memory_floor(&mut g, &vol, &pts);
            }
            let x: Vec<f32> = pts.iter().map(|p| p.x).collect();
            let y: Vec<f32> = pts.iter().map(|p| p.y).collect();
            let z: Vec<f32> = pts.iter().map(|p| p.z).collect();
            let mut out = vec![ShRgbL2::ZERO; QUERIES];
            for (mname, mode) in [
                ("batch trilinear", Mode::Trilinear),
                ("batch taylor", Mode::Taylor),
            ] {
                g.bench_function(format!("{mname} {name}"), |b| {
                    b.iter(|| {
                        vol.sample_batch(black_box(&x), &y, &z, mode, &mut out)
                            .unwrap();
                        black_box(out[7].coeffs[4])
                    })
                });
            }
        }
        g.finish();
        if depth == 0 {
            // The blend alone: stencils prepared up front, only `apply` timed.
            let mut g = c.benchmark_group("apply L2");
            g.throughput(Throughput::Elements(QUERIES as u64));
            for (mname, mode) in [("trilinear", Mode::Trilinear), ("taylor", Mode::Taylor)] {
                let stencils: Vec<_> = walk_points(region)
                    .iter()
                    .map(|p| vol.stencil(*p, mode))
                    .collect();
                g.bench_function(format!("{mname} walk"), |b| {
                    b.iter(|| {
                        let mut acc = Vec3::ZERO;
                        for st in &stencils {
                            acc += vol
                                .apply::<9, { irv_runtime::MAX_STENCIL }>(black_box(st))
                                .coeffs[4];
                        }
                        black_box(acc)
                    })
                });
            }
            g.finish();
        }
    }
}

/// What the queries at random points `pts` must read from memory and nothing else: every
/// cache line of their eight corners' coefficients (`floor trilinear`) and also of the
/// corners' gradients (`floor taylor`), or one line per corner (`floor line`), the corners
/// found before timing, no descent, no weights, no blend: on random points over a volume
/// larger than the caches, the time the memory system needs for the data a query blends,
/// with this layout. (Random points only: on a walk the data is in cache and such a loop
/// times its own loads.)
fn memory_floor(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    vol: &Volume<'_>,
    pts: &[Vec3],
) {
    let file = vol.file();
    let nb = (file.bands() * file.bands()) as usize;
    // The coefficients' bytes, f32 or f16, so one loop reads either encoding's lines.
    let (values, per_sample) = match (file.all_coefficients_f32(), file.all_coefficients_f16()) {
        (Some(v), _) => (bytemuck::cast_slice::<f32, u8>(v), 3 * nb * 4),
        (None, Some(h)) => (bytemuck::cast_slice::<u16, u8>(h), 3 * nb * 2),
        (None, None) => panic!("the bench volumes are f32 or f16"),
    };
    let gradients: &[u8] = bytemuck::cast_slice(
        file.all_gradients()
            .expect("every bench sample has gradients"),
    );
    let corners: Vec<[u32; 8]> = pts
        .iter()
        .map(|p| {
            let st = vol.stencil(*p, Mode::Trilinear);
            // Depth 0 volumes have no links: every stencil is the leaf's eight corners.
            assert_eq!(st.len, 8, "a link-free leaf's stencil");
            core::array::from_fn(|k| st.samples[k])
        })
        .collect();
    // One byte per 64-byte line and the last one, so every line is read.
    fn touch(data: &[u8]) -> u32 {
        let mut acc = data[data.len() - 1] as u32;
        for b in data.iter().step_by(64) {
            acc = acc.wrapping_add(*b as u32);
        }
        acc
    }
    // One line per corner (the one holding its first coefficient): what any layout that
    // stores each sample once must read at the least, however small its samples.
    g.bench_function("floor line random", |b| {
        b.iter(|| {
            let mut acc = [0u32; 8];
            for c in black_box(&corners) {
                for k in 0..8 {
                    acc[k] = acc[k].wrapping_add(values[c[k] as usize * per_sample] as u32);
                }
            }
            black_box(acc)
        })
    });
    for (mname, with_gradients) in [("floor trilinear", false), ("floor taylor", true)] {
        g.bench_function(format!("{mname} random"), |b| {
            b.iter(|| {
                // One sum per corner: eight independent chains, so the adds do not
                // bound the loads.
                let mut acc = [0u32; 8];
                for c in black_box(&corners) {
                    for k in 0..8 {
                        let s = c[k] as usize;
                        acc[k] =
                            acc[k].wrapping_add(touch(&values[s * per_sample..][..per_sample]));
                        if with_gradients {
                            let g = &gradients[s * 36 * nb..][..36 * nb];
                            acc[k] = acc[k].wrapping_add(touch(g));
                        }
                    }
                }
                black_box(acc)
            })
        });
    }
}

/// Point location: the octree's descent against a linear scan over the leaves, on
/// uniform trees of 8³ to 64³ leaves (a single root refined 3 to 6 times).
fn locate(c: &mut Criterion) {
    // `cargo xtask bench instructions` runs single query rows under valgrind, where
    // building these trees would take minutes.
    if std::env::var_os("IRV_BENCH_SKIP_LOCATE").is_some() {
        return;
    }
    let mut g = c.benchmark_group("locate");
    g.throughput(Throughput::Elements(256));
    for depth in 3..=6u8 {
        let (data, region) = volume(depth, 1 << depth);
        let bytes = AlignedBytes::copy_from(&to_bytes(&data).unwrap());
        drop(data);
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        let pts = &random_points(region, 2)[..256];
        // Leaf boxes for the scan, from the file's own positions (corner 0 and 7).
        let nodes = vol.file().nodes();
        let positions = vol.file().positions();
        let boxes: Vec<(u32, Vec3, Vec3)> = (0..nodes.len())
            .filter(|&i| nodes[i].first_child == NO_CHILD)
            .map(|i| {
                let n = &nodes[i];
                (
                    i as u32,
                    Vec3::from_array(positions[n.corners[0] as usize]),
                    Vec3::from_array(positions[n.corners[7] as usize]),
                )
            })
            .collect();
        let leaves = boxes.len();
        g.bench_with_input(BenchmarkId::new("octree", leaves), &pts, |b, pts| {
            b.iter(|| {
                let mut acc = 0u32;
                for p in pts.iter() {
                    acc = acc.wrapping_add(vol.locate(black_box(*p)).node);
                }
                black_box(acc)
            })
        });
        g.bench_with_input(BenchmarkId::new("linear scan", leaves), &pts, |b, pts| {
            b.iter(|| {
                let mut acc = 0u32;
                for p in pts.iter() {
                    let p = black_box(*p);
                    let hit = boxes
                        .iter()
                        .find(|(_, lo, hi)| p.cmpge(*lo).all() && p.cmplt(*hi).all());
                    acc = acc.wrapping_add(hit.map_or(0, |h| h.0));
                }
                black_box(acc)
            })
        });
    }
    g.finish();
}

/// Visibility lattices (issue 27's budget: at most 1.5 × plain trilinear): the depth-0
/// volume with a lattice on every leaf, each cut by a wall (a third of its points see the
/// x-min corners, a third the x-max ones, the middle plane none), so every query takes
/// the lattice's stencil path, against the same volume without lattices. The worst case:
/// a bake gives lattices only to the leaves that contain geometry.
fn visibility(c: &mut Criterion) {
    if std::env::var_os("IRV_BENCH_SKIP_VISIBILITY").is_some() {
        return;
    }
    let (mut data, region) = volume(0, leaves_per_axis());
    let plain = VolumeBytes::new(&to_bytes(&data).unwrap());
    let lattice: Vec<u8> = (0..125)
        .map(|p| match p % 5 {
            0 | 1 => 0b0101_0101,
            2 => 0,
            _ => 0b1010_1010,
        })
        .collect();
    let leaves: Vec<(u32, Vec<u8>)> = (0..data.nodes.len() as u32)
        .filter(|&i| data.nodes[i as usize].first_child == NO_CHILD)
        .map(|i| (i, lattice.clone()))
        .collect();
    data.visibility = Some(irv_format::Visibility { side: 4, leaves });
    let with = VolumeBytes::new(&to_bytes(&data).unwrap());
    drop(data);
    let volumes = [
        (
            "without lattices",
            Volume::from_bytes(plain.as_bytes()).unwrap(),
        ),
        (
            "every leaf a lattice",
            Volume::from_bytes(with.as_bytes()).unwrap(),
        ),
    ];
    let mut g = c.benchmark_group("visibility L2 depth 0");
    g.throughput(Throughput::Elements(QUERIES as u64));
    for (name, pts) in [
        ("random", random_points(region, 1)),
        ("walk", walk_points(region)),
    ] {
        for (vname, vol) in &volumes {
            for (mname, mode) in [("trilinear", Mode::Trilinear), ("taylor", Mode::Taylor)] {
                g.bench_function(format!("{mname} {name}, {vname}"), |b| {
                    b.iter(|| {
                        let mut acc = Vec3::ZERO;
                        for p in pts.iter() {
                            acc += vol.sample::<9>(black_box(*p), mode).coeffs[4];
                        }
                        black_box(acc)
                    })
                });
            }
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(std::time::Duration::from_millis(300))
        .measurement_time(std::time::Duration::from_millis(800));
    targets = queries, locate, visibility
}
criterion_main!(benches);
