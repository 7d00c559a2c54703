//! The blend kernels (AVX2 intrinsics where the CPU has them, the portable loop
//! elsewhere) against a sum written out here: `Σ w·value + Σ d·∇value` over the
//! stencil's samples, with the coefficients decoded by the file reader one sample at a
//! time. Every band count the kernels special-case (1 to 7 bands read as 1 to 49
//! coefficients), every encoding, samples with and without gradients, leaves with and
//! without links and invalid corners, through `sample`, `sample_at_cursor` and
//! `sample_batch`.

use irv_format::layout::validity;
use irv_format::{AlignedBytes, Coefficients, Encoding, Gradients, Metadata, VolumeData, to_bytes};
use irv_runtime::{Cursor, Mode, Volume};
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

const MIN: Vec3 = Vec3::new(-1.0, 0.5, 2.0);
const DIMS: [u32; 3] = [2, 2, 1];
const ROOT_CELL: f32 = 1.5;

fn hash(k: u64) -> u64 {
    let mut h = k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

fn unit(k: u64) -> f32 {
    (hash(k) >> 40) as f32 / (1u64 << 24) as f32
}

/// A random octree (links between levels), rough values, and either gradients on every
/// sample and every sample valid (most leaves then take the direct path), or gradients on
/// two samples in three (the runtime finds them by rank), one sample in eleven invalid
/// and one in thirteen dilated.
fn volume(bands: u32, encoding: Encoding, every_gradient: bool) -> AlignedBytes {
    AlignedBytes::copy_from(&to_bytes(&volume_data(bands, encoding, every_gradient)).unwrap())
}

/// [`volume`]'s data, before it is written.
fn volume_data(bands: u32, encoding: Encoding, every_gradient: bool) -> VolumeData {
    let max = MIN + Vec3::new(DIMS[0] as f32, DIMS[1] as f32, DIMS[2] as f32) * ROOT_CELL;
    let tree = irv_format::build_octree(MIN.to_array(), max.to_array(), DIMS, 3, |l, m, _| {
        let key = (m[0] * 64.0) as i64 as u64 ^ ((m[1] * 64.0) as i64 as u64) << 20;
        l == 0 || hash(key ^ ((m[2] * 64.0) as i64 as u64) << 40 ^ l as u64) % 5 < 2
    })
    .unwrap();
    let n = tree.positions.len();
    let per = (bands * bands * 3) as usize;
    let values: Vec<f32> = (0..n * per).map(|k| 0.2 + unit(k as u64 * 3 + 1)).collect();
    let (coefficients, _) = Coefficients::encode(&values, bands, encoding);
    let chosen: Vec<u32> = (0..n as u32)
        .filter(|s| every_gradient || s % 3 != 0)
        .collect();
    let gradients = Gradients {
        values: (0..chosen.len() * per * 3)
            .map(|k| unit(k as u64 * 7 + 5) - 0.5)
            .collect(),
        samples: chosen,
    };
    let validity = (0..n)
        .map(|s| match s {
            _ if every_gradient => validity::VALID,
            s if s % 11 == 5 => 0,
            s if s % 13 == 7 => validity::VALID | validity::DILATED,
            _ => validity::VALID,
        })
        .collect();
    VolumeData {
        bounds_min: MIN.to_array(),
        bounds_max: max.to_array(),
        root_dims: DIMS,
        min_level: 0,
        max_level: 3,
        bands: bands as u8,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients,
        gradients: Some(gradients),
        validity,
        metadata: Metadata {
            generator: "kernel test".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    }
}

/// The stencil's sum, one sample at a time: what every kernel must compute.
fn reference<const N: usize>(vol: &Volume<'_>, p: Vec3, mode: Mode) -> ShRgb<N> {
    let file = vol.file();
    let nb = (file.bands() * file.bands()) as usize;
    let st = vol.stencil(p, mode);
    let mut out = ShRgb::<N>::ZERO;
    let mut values = vec![0.0f32; 3 * nb];
    for j in 0..st.len {
        let s = st.samples[j] as usize;
        assert!(file.sample_coefficients(s, &mut values));
        for i in 0..N.min(nb) {
            for c in 0..3 {
                out.coeffs[i][c] += st.weights[j] * values[3 * i + c];
            }
        }
        if let Some(g) = file.gradient(s).filter(|_| st.uses_gradients) {
            let d = st.gradient_weights[j];
            for i in 0..N.min(nb) {
                for c in 0..3 {
                    let k = 3 * i + c;
                    out.coeffs[i][c] += d.x * g[k] + d.y * g[3 * nb + k] + d.z * g[6 * nb + k];
                }
            }
        }
    }
    out
}

fn points() -> Vec<Vec3> {
    let size = Vec3::new(DIMS[0] as f32, DIMS[1] as f32, DIMS[2] as f32) * ROOT_CELL;
    let mut pts: Vec<Vec3> = (0..120)
        .map(|i| {
            let k = i as u64 * 3;
            MIN + Vec3::new(unit(k), unit(k + 1), unit(k + 2)) * size
        })
        .collect();
    // A walk (the cursor and the batch reuse leaves), and points outside.
    pts.extend(
        (0..150).map(|i| {
            MIN + Vec3::new(0.02, 0.4, 0.7) + Vec3::new(1.0, 0.4, 0.1) * (i as f32 * 0.018)
        }),
    );
    pts.extend([MIN - 1.0, MIN + size + 1.0]);
    pts
}

fn check<const N: usize>(vol: &Volume<'_>, label: &str) {
    let pts = points();
    let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        pts.iter().map(|p| p.x).collect(),
        pts.iter().map(|p| p.y).collect(),
        pts.iter().map(|p| p.z).collect(),
    );
    for mode in Mode::ALL {
        let mut batch = vec![ShRgb::<N>::ZERO; pts.len()];
        vol.sample_batch(&x, &y, &z, mode, &mut batch).unwrap();
        let mut cursor = Cursor::default();
        for (k, &p) in pts.iter().enumerate() {
            let want = reference::<N>(vol, p, mode);
            let got = [
                ("sample", vol.sample::<N>(p, mode)),
                ("cursor", vol.sample_at_cursor::<N>(&mut cursor, p, mode)),
                ("batch", batch[k]),
            ];
            for (how, got) in got {
                for i in 0..N {
                    let scale = 1.0 + want.coeffs[i].abs().max_element();
                    let err = (got.coeffs[i] - want.coeffs[i]).abs().max_element();
                    assert!(
                        err <= 2e-6 * scale,
                        "{label} N={N} {mode:?} {how} at {p}, coefficient {i}: {} vs {}",
                        got.coeffs[i],
                        want.coeffs[i]
                    );
                }
            }
        }
    }
}

fn check_all(vol: &Volume<'_>, label: &str) {
    check::<1>(vol, label);
    check::<3>(vol, label);
    check::<4>(vol, label);
    check::<9>(vol, label);
    check::<16>(vol, label);
    check::<25>(vol, label);
    check::<49>(vol, label);
}

#[test]
fn every_kernel_computes_the_stencil_sum() {
    for bands in [1, 2, 3, 4, 5, 7] {
        for encoding in Encoding::ALL {
            for every_gradient in [false, true] {
                let bytes = volume(bands, encoding, every_gradient);
                let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
                assert_eq!(vol.file().all_gradients().is_some(), every_gradient);
                let label = format!("{bands} bands {encoding:?}, every gradient {every_gradient}");
                check_all(&vol, &label);
                let portable = vol.clone().with_portable_kernel();
                check_all(&portable, &format!("{label}, portable"));
            }
        }
    }
}

/// `sample_batch` and `sample` at points of a slow walk, compared bit for bit where the
/// point is away from its leaf's faces (on a face the batch may keep the leaf the walk
/// came from, a different but equally valid stencil). Returns how many were compared.
fn batch_equals_sample<const N: usize>(vol: &Volume<'_>, pts: &[Vec3], mode: Mode) -> usize {
    let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        pts.iter().map(|p| p.x).collect(),
        pts.iter().map(|p| p.y).collect(),
        pts.iter().map(|p| p.z).collect(),
    );
    let mut batch = vec![ShRgb::<N>::ZERO; pts.len()];
    vol.sample_batch(&x, &y, &z, mode, &mut batch).unwrap();
    let mut compared = 0;
    for (k, &p) in pts.iter().enumerate() {
        let local = vol.locate(p).local;
        if local.min_element() > 1e-3 && local.max_element() < 1.0 - 1e-3 {
            assert_eq!(
                batch[k],
                vol.sample::<N>(p, mode),
                "N={N} {mode:?} at {p} (point {k})"
            );
            compared += 1;
        }
    }
    compared
}

#[test]
fn corners_off_their_cells_keep_taylor_exact() {
    // Checks: a file may store a leaf's corner samples away from the cell's corners (the
    // format does not forbid it; the octree builder never does it). Taylor extrapolates
    // each from where it is stored, so the direct path's paired blend, which relies on
    // the corners' steps being equal and opposite, must not run there: every kernel
    // still computes the stencil's sum with every third sample moved by a few percent
    // of a finest cell.
    for bands in [3, 5] {
        let mut data = volume_data(bands, Encoding::F32, true);
        for (s, p) in data.positions.iter_mut().enumerate() {
            if s % 3 == 1 {
                p[0] += 0.004;
                p[1] -= 0.007;
                p[2] += 0.003;
            }
        }
        let bytes = AlignedBytes::copy_from(&to_bytes(&data).unwrap());
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        let label = format!("{bands} bands, corners off their cells");
        check_all(&vol, &label);
        check_all(
            &vol.clone().with_portable_kernel(),
            &format!("{label}, portable"),
        );
    }
}

#[test]
fn batch_blocks_give_single_queries_bit_for_bit() {
    // Checks: along a slow walk most batch blocks lie wholly in one leaf and are weighted
    // lane by lane (several points at once); every point away from its leaf's faces gets
    // exactly what `sample` gives it (the same weights and the same summation order),
    // for both encodings the kernels read, two band counts and the fused and portable
    // kernels. The walk crosses leaves of every level, so blocks split into runs too.
    let pts: Vec<Vec3> = (0..2000)
        .map(|i| MIN + Vec3::new(0.05, 0.3, 0.6) + Vec3::new(1.0, 0.35, 0.1) * (i as f32 * 0.0014))
        .collect();
    for (bands, encoding) in [(3, Encoding::F32), (3, Encoding::F16), (7, Encoding::F32)] {
        let bytes = volume(bands, encoding, true);
        let fused = Volume::from_bytes(bytes.as_bytes()).unwrap();
        for vol in [fused.clone(), fused.with_portable_kernel()] {
            for mode in [Mode::Trilinear, Mode::Taylor] {
                let compared = [
                    batch_equals_sample::<9>(&vol, &pts, mode),
                    batch_equals_sample::<49>(&vol, &pts, mode),
                ];
                // Most points are interior: the comparison is not vacuous.
                for c in compared {
                    assert!(
                        c > pts.len() * 9 / 10,
                        "{bands} bands {encoding:?}: {c} compared"
                    );
                }
            }
        }
    }
}

/// The stack a thread gives every query in [`queries_fit_a_small_stack`]: what a game's
/// worker or fiber might have (Rust's own threads get 2 MiB).
const SMALL_STACK: usize = 64 * 1024;

#[test]
fn queries_fit_a_small_stack() {
    // Checks: every query entry point, mode and kernel path of the test above runs on a
    // thread with a small stack. `cargo xtask test` also runs this unoptimised, where
    // inlined kernels once gave `sample_batch` a 2.3 MB frame and overflowed a 2 MiB
    // thread (optimised builds share the inlined copies' stack slots and need ~5 KB).
    std::thread::Builder::new()
        .stack_size(SMALL_STACK)
        .spawn(|| {
            for bands in [3, 7] {
                for encoding in [Encoding::F32, Encoding::F16] {
                    for every_gradient in [false, true] {
                        let bytes = volume(bands, encoding, every_gradient);
                        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
                        let label = format!("{bands} bands {encoding:?}, small stack");
                        check::<9>(&vol, &label);
                        check::<49>(&vol, &label);
                        check::<49>(&vol.with_portable_kernel(), &label);
                    }
                }
            }
        })
        .unwrap()
        .join()
        .unwrap();
}
