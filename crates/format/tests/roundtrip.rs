//! Write → read → write is bit-identical; encodings stay within their stated bounds.

mod common;

use irv_format::{AlignedBytes, Coefficients, Encoding, Volume, to_bytes};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn write_read_write_is_bit_identical(seed in any::<u64>(), enc in 0usize..3) {
        let encoding = Encoding::ALL[enc];
        let v = common::volume(seed, encoding);
        let bytes = to_bytes(&v).unwrap();
        prop_assert_eq!(&to_bytes(&v).unwrap(), &bytes, "the writer must be deterministic");
        let aligned = AlignedBytes::copy_from(&bytes);
        let vol = Volume::from_bytes(aligned.as_bytes()).unwrap();
        prop_assert_eq!(vol.sample_count(), v.positions.len());
        prop_assert_eq!(vol.encoding(), encoding);
        let back = vol.to_owned_data();
        prop_assert_eq!(&back, &v);
        prop_assert_eq!(to_bytes(&back).unwrap(), bytes);
    }

    #[test]
    fn encodings_stay_within_their_bounds(seed in any::<u64>(), bands in 1u32..6) {
        let mut rng = common::Rng(seed);
        let samples = 16;
        let values = common::random_coefficients(&mut rng, samples, bands);
        let per = (bands * bands) as usize * 3;
        for encoding in [Encoding::F16, Encoding::Unorm8] {
            let (c, report) = Coefficients::encode(&values, bands, encoding);
            prop_assert_eq!(report.saturated, 0);
            let mut out = vec![0.0f32; per];
            for s in 0..samples {
                c.decode_sample(bands, s, &mut out);
                for (k, (got, want)) in out.iter().zip(&values[s * per..(s + 1) * per]).enumerate() {
                    let (i, ch) = (k / 3, k % 3);
                    let l = (i as f32).sqrt().floor();
                    let l0 = values[s * per + ch];
                    // The bounds docs/FORMAT.md states.
                    let bound = match encoding {
                        Encoding::F16 => want.abs() * 2f32.powi(-11) + 6e-8,
                        _ if i == 0 => l0 * 2f32.powi(-11),
                        // Byte step plus the f16 error of L0 carried through the scale.
                        _ => (2.0 * l + 1.0).sqrt() * l0 * (1.0 / 254.0 + 2f32.powi(-11)) * 1.0001,
                    };
                    prop_assert!((got - want).abs() <= bound,
                        "{:?} sample {} coefficient {} channel {}: {} vs {} (bound {})", encoding, s, i, ch, got, want, bound);
                }
            }
        }
    }
}

/// The runtime's per-coefficient path agrees with the whole-sample decode, bit for bit,
/// in every encoding.
#[test]
fn one_coefficient_decodes_as_the_whole_sample_does() {
    for seed in 0..20 {
        for encoding in Encoding::ALL {
            let v = common::volume(seed, encoding);
            let bytes = AlignedBytes::copy_from(&to_bytes(&v).unwrap());
            let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
            let nb = (v.bands as usize).pow(2);
            let mut full = vec![0.0f32; nb * 3];
            for s in 0..vol.sample_count() {
                assert!(vol.sample_coefficients(s, &mut full));
                for i in 0..nb {
                    let c = vol.coefficient(s, i).unwrap();
                    assert_eq!(
                        c,
                        [full[3 * i], full[3 * i + 1], full[3 * i + 2]],
                        "{encoding:?} sample {s} coefficient {i}"
                    );
                }
                assert!(vol.coefficient(s, nb).is_none());
            }
            assert!(vol.coefficient(vol.sample_count(), 0).is_none());
        }
    }
}

#[test]
fn misaligned_input_is_refused_and_aligned_copy_loads() {
    let bytes = to_bytes(&common::volume(7, Encoding::F32)).unwrap();
    // One byte into a 16-aligned buffer is misaligned by construction.
    let mut padded = vec![0u8; bytes.len() + 1];
    padded[1..].copy_from_slice(&bytes);
    let storage = AlignedBytes::copy_from(&padded);
    let view = &storage.as_bytes()[1..];
    assert_eq!(Volume::from_bytes(view).unwrap_err().code(), 7);
    assert!(Volume::from_bytes(AlignedBytes::copy_from(view).as_bytes()).is_ok());
}

#[test]
fn gradients_are_found_by_rank() {
    let v = (0..50)
        .map(|s| common::volume(s, Encoding::F32))
        .find(|v| v.gradients.as_ref().is_some_and(|g| g.samples.len() > 2))
        .unwrap();
    let bytes = AlignedBytes::copy_from(&to_bytes(&v).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let g = v.gradients.as_ref().unwrap();
    let per = (v.bands as usize).pow(2) * 9;
    for s in 0..v.positions.len() as u32 {
        match g.samples.iter().position(|x| *x == s) {
            Some(k) => assert_eq!(
                vol.gradient(s as usize).unwrap(),
                &g.values[k * per..(k + 1) * per]
            ),
            None => assert!(vol.gradient(s as usize).is_none()),
        }
    }
}

#[test]
fn all_gradients_only_when_every_sample_has_them() {
    let mut v = (0..50)
        .map(|s| common::volume(s, Encoding::F32))
        .find(|v| v.gradients.as_ref().is_some_and(|g| g.samples.len() > 2))
        .unwrap();
    let per = (v.bands as usize).pow(2) * 9;
    let n = v.positions.len();
    let partial = AlignedBytes::copy_from(&to_bytes(&v).unwrap());
    let partial_vol = Volume::from_bytes(partial.as_bytes()).unwrap();
    assert_eq!(
        partial_vol.all_gradients().is_some(),
        partial_vol.gradient_count() == n
    );
    // Every sample: sample s's gradients at s * per.
    v.gradients = Some(irv_format::Gradients {
        samples: (0..n as u32).collect(),
        values: (0..n * per).map(|k| k as f32).collect(),
    });
    let bytes = AlignedBytes::copy_from(&to_bytes(&v).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let all = vol.all_gradients().unwrap();
    assert_eq!(all.len(), n * per);
    for s in 0..n {
        assert_eq!(&all[s * per..(s + 1) * per], vol.gradient(s).unwrap());
        assert_eq!(all[s * per], (s * per) as f32);
    }
}

#[test]
fn gradient_lists_out_of_order_are_refused() {
    let v = (0..50)
        .map(|s| common::volume(s, Encoding::F32))
        .find(|v| v.gradients.as_ref().is_some_and(|g| g.samples.len() > 2))
        .unwrap();
    for change in [
        |s: &mut Vec<u32>| s.swap(0, 1),
        |s: &mut Vec<u32>| s[1] = s[0],
    ] {
        let mut bad = v.clone();
        change(&mut bad.gradients.as_mut().unwrap().samples);
        let err = to_bytes(&bad).unwrap_err();
        assert_eq!(err.code(), 13, "{err}");
        assert!(err.to_string().contains("strictly increasing"), "{err}");
    }
}

#[test]
fn atomic_write_replaces_the_file_and_leaves_no_temporaries() {
    let dir = std::env::temp_dir().join(format!("irv-format-atomic-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("v.irv");
    let a = common::volume(1, Encoding::F16);
    let b = common::volume(2, Encoding::Unorm8);
    irv_format::write_atomic(&path, &a).unwrap();
    irv_format::write_atomic(&path, &b).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), to_bytes(&b).unwrap());
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "temporaries left behind: {names:?}");
    // A target that cannot be replaced (a directory) fails cleanly and keeps nothing.
    let blocked = dir.join("blocked.irv");
    std::fs::create_dir_all(blocked.join("inside")).unwrap();
    let err = irv_format::write_atomic(&blocked, &a).unwrap_err();
    assert_eq!(err.code(), 21);
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(feature = "mmap")]
#[test]
fn memory_mapped_files_validate_in_place() {
    let dir = std::env::temp_dir().join(format!("irv-format-mmap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.irv");
    let v = common::volume(11, Encoding::Unorm8);
    irv_format::write_atomic(&path, &v).unwrap();
    let map = irv_format::map_file(&path).unwrap();
    let vol = Volume::from_bytes(&map).unwrap();
    assert_eq!(vol.to_owned_data(), v);
    drop(map);
    std::fs::remove_dir_all(&dir).ok();
}
