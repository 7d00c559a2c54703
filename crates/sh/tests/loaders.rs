//! Loader robustness: every malformed input is a clear error naming the file, never a
//! panic, and never a silently wrong map.

mod common;

use std::path::{Path, PathBuf};

use common::shared_dir;
use irv_sh::ShError;
use irv_sh::env::{self, EnvLayout, EnvMap};
use irv_sh::glam::Vec3;

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("irv-sh-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A legacy-header DDS cube map, RGBA32F (D3DFMT_A32B32G32R32F = 116), one mip.
fn dds_rgba32f(size: u32, texel: impl Fn(usize, usize) -> [f32; 4]) -> Vec<u8> {
    let mut h = vec![0u8; 128];
    h[0..4].copy_from_slice(b"DDS ");
    let put = |h: &mut Vec<u8>, at: usize, v: u32| h[at..at + 4].copy_from_slice(&v.to_le_bytes());
    put(&mut h, 4, 124);
    put(&mut h, 8, 0x1007 | 0x20000);
    put(&mut h, 12, size);
    put(&mut h, 16, size);
    put(&mut h, 28, 1);
    put(&mut h, 76, 32);
    put(&mut h, 80, 0x4); // DDPF_FOURCC
    put(&mut h, 84, 116);
    put(&mut h, 108, 0x1008);
    put(&mut h, 112, 0x200 | 0xFC00);
    for face in 0..6 {
        for k in 0..(size * size) as usize {
            for v in texel(face, k) {
                h.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    h
}

fn expect_decode_error(path: &Path, layout: EnvLayout, needle: &str) {
    match env::load(path, layout) {
        Err(e @ ShError::Decode { .. }) | Err(e @ ShError::NonFinite { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains(&path.display().to_string()),
                "message must name the file: {msg}"
            );
            assert!(msg.contains(needle), "message must say `{needle}`: {msg}");
        }
        Err(other) => panic!("{}: wrong error kind: {other}", path.display()),
        Ok(_) => panic!("{}: malformed input was accepted", path.display()),
    }
}

#[test]
fn a_written_dds_round_trips() {
    let dir = temp_dir("dds");
    let p = dir.join("ok.dds");
    std::fs::write(&p, dds_rgba32f(4, |f, k| [f as f32, k as f32, 0.5, 1.0])).unwrap();
    let EnvMap::Cube { size, faces } = env::load(&p, EnvLayout::Auto).unwrap() else {
        panic!("not a cube")
    };
    assert_eq!(size, 4);
    assert_eq!(faces[3][7], Vec3::new(3.0, 7.0, 0.5));
}

#[test]
fn truncated_and_corrupt_cube_maps_are_errors() {
    let dir = temp_dir("corrupt");
    let real = std::fs::read(shared_dir().join("envmaps/rnl-cube.dds")).unwrap();
    for (name, bytes, needle) in [
        ("empty.dds", Vec::new(), "the file is empty"),
        ("header-only.dds", real[..100].to_vec(), "truncated"),
        ("half.dds", real[..real.len() / 2].to_vec(), "truncated"),
        (
            "magic.dds",
            [b"XXXX".as_slice(), &real[4..]].concat(),
            "bad magic",
        ),
        (
            "ktx.ktx2",
            b"not a ktx file at all".to_vec(),
            "bad identifier",
        ),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, &bytes).unwrap();
        expect_decode_error(&p, EnvLayout::Auto, needle);
    }
    // Zero size and absurd sizes in an otherwise valid header.
    let mut zero = dds_rgba32f(2, |_, _| [1.0; 4]);
    zero[12..16].copy_from_slice(&0u32.to_le_bytes());
    zero[16..20].copy_from_slice(&0u32.to_le_bytes());
    std::fs::write(dir.join("zero.dds"), &zero).unwrap();
    expect_decode_error(&dir.join("zero.dds"), EnvLayout::Auto, "zero size");
    let mut huge = dds_rgba32f(2, |_, _| [1.0; 4]);
    huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    huge[16..20].copy_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(dir.join("huge.dds"), &huge).unwrap();
    expect_decode_error(&dir.join("huge.dds"), EnvLayout::Auto, "exceeds the limit");
    let mut rect = dds_rgba32f(2, |_, _| [1.0; 4]);
    rect[12..16].copy_from_slice(&3u32.to_le_bytes());
    std::fs::write(dir.join("rect.dds"), &rect).unwrap();
    expect_decode_error(&dir.join("rect.dds"), EnvLayout::Auto, "square");
}

#[test]
fn non_finite_texels_are_reported_with_their_position() {
    let dir = temp_dir("nan");
    let p = dir.join("nan.dds");
    std::fs::write(
        &p,
        dds_rgba32f(4, |f, k| {
            if f == 2 && k == 9 {
                [f32::NAN, 0.0, 0.0, 1.0]
            } else {
                [1.0; 4]
            }
        }),
    )
    .unwrap();
    match env::load(&p, EnvLayout::Auto) {
        Err(ShError::NonFinite { count, first, .. }) => {
            assert_eq!(count, 1);
            assert_eq!(first, (2, 1, 2), "face 2, column 1, row 2");
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
    let p = dir.join("inf.dds");
    std::fs::write(&p, dds_rgba32f(2, |_, _| [f32::INFINITY, 0.0, 0.0, 1.0])).unwrap();
    expect_decode_error(&p, EnvLayout::Auto, "24 texel(s) are NaN or infinite");
}

#[test]
fn images_of_the_wrong_shape_or_kind_are_errors() {
    let dir = temp_dir("shape");
    let odd = dir.join("odd.hdr");
    let px = vec![image::Rgb([1.0f32, 1.0, 1.0]); 30 * 7];
    image::codecs::hdr::HdrEncoder::new(std::fs::File::create(&odd).unwrap())
        .encode(&px, 30, 7)
        .unwrap();
    expect_decode_error(&odd, EnvLayout::Auto, "neither 2:1");
    expect_decode_error(&odd, EnvLayout::Angular, "must be square");
    assert!(matches!(
        env::load(&odd, EnvLayout::Equirect),
        Ok(EnvMap::Equirect {
            width: 30,
            height: 7,
            ..
        })
    ));
    expect_decode_error(&odd, EnvLayout::Cube, "cube map must be");
    let text = dir.join("notes.hdr");
    std::fs::write(&text, "these are not pixels").unwrap();
    expect_decode_error(&text, EnvLayout::Auto, "");
    match env::load(&dir.join("missing.hdr"), EnvLayout::Auto) {
        Err(e @ ShError::Io { .. }) => assert!(e.to_string().contains("missing.hdr")),
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

#[test]
fn cube_faces_must_agree_in_size() {
    let dir = temp_dir("faces");
    let mut paths: [PathBuf; 6] = Default::default();
    for (k, p) in paths.iter_mut().enumerate() {
        *p = dir.join(format!("face{k}.png"));
        let s = if k == 4 { 8 } else { 16 };
        image::RgbImage::from_pixel(s, s, image::Rgb([200, 100, 50]))
            .save(&*p)
            .unwrap();
    }
    match env::load_faces(&paths) {
        Err(e @ ShError::Decode { .. }) => {
            let m = e.to_string();
            assert!(
                m.contains("face4.png") && m.contains("+Z") && m.contains("8x8"),
                "{m}"
            );
        }
        other => panic!("expected a face-size error, got {other:?}"),
    }
    // Equal faces load, and 8-bit faces are decoded from sRGB to linear.
    image::RgbImage::from_pixel(16, 16, image::Rgb([200, 100, 50]))
        .save(&paths[4])
        .unwrap();
    let EnvMap::Cube { faces, .. } = env::load_faces(&paths).unwrap() else {
        panic!("not a cube")
    };
    let want = ((200.0f32 / 255.0 + 0.055) / 1.055).powf(2.4);
    assert!((faces[0][0].x - want).abs() < 1e-6);
}

#[test]
fn exr_maps_load_as_linear_float_and_reject_nan() {
    let dir = temp_dir("exr");
    let (w, h) = (16u32, 8u32);
    let mut img = image::Rgb32FImage::from_fn(w, h, |x, y| {
        image::Rgb([x as f32 * 0.5, y as f32 * 2.0, 1e4])
    });
    let ok = dir.join("ok.exr");
    img.save(&ok).unwrap();
    let EnvMap::Equirect {
        width,
        height,
        texels,
    } = env::load(&ok, EnvLayout::Auto).unwrap()
    else {
        panic!("a 2:1 EXR is equirectangular")
    };
    assert_eq!((width, height), (16, 8));
    // Float images are linear: no sRGB decoding, values above 1 kept.
    assert_eq!(texels[3 * 16 + 5], Vec3::new(2.5, 6.0, 1e4));
    img.put_pixel(7, 2, image::Rgb([f32::NAN, 0.0, 0.0]));
    let bad = dir.join("nan.exr");
    img.save(&bad).unwrap();
    expect_decode_error(&bad, EnvLayout::Auto, "NaN or infinite");
}

/// The same cube in a DX10-header DDS (DXGI_FORMAT_R16G16B16A16_FLOAT = 10) and a legacy
/// one (D3DFMT_A16B16G16R16F = 113) decode identically.
#[test]
fn dds_dx10_header_and_half_floats() {
    let dir = temp_dir("dx10");
    let size = 4u32;
    let half = |v: f32| irv_sh::half::f32_to_f16_saturating(v).to_le_bytes();
    let mut legacy = vec![0u8; 128];
    let mut dx10 = vec![0u8; 148];
    let put = |h: &mut Vec<u8>, at: usize, v: u32| h[at..at + 4].copy_from_slice(&v.to_le_bytes());
    for h in [&mut legacy, &mut dx10] {
        h[0..4].copy_from_slice(b"DDS ");
        put(h, 4, 124);
        put(h, 12, size);
        put(h, 16, size);
        put(h, 28, 1);
        put(h, 76, 32);
        put(h, 80, 0x4);
        put(h, 112, 0x200 | 0xFC00);
    }
    put(&mut legacy, 84, 113);
    put(&mut dx10, 84, u32::from_le_bytes(*b"DX10"));
    put(&mut dx10, 128, 10); // DXGI_FORMAT_R16G16B16A16_FLOAT
    put(&mut dx10, 132, 3); // TEXTURE2D
    put(&mut dx10, 136, 0x4); // TEXTURECUBE
    put(&mut dx10, 140, 1); // one cube
    for face in 0..6 {
        for k in 0..(size * size) as usize {
            for v in [face as f32 + 0.25, k as f32, 0.5, 1.0] {
                legacy.extend_from_slice(&half(v));
                dx10.extend_from_slice(&half(v));
            }
        }
    }
    let (a, b) = (dir.join("legacy.dds"), dir.join("dx10.dds"));
    std::fs::write(&a, &legacy).unwrap();
    std::fs::write(&b, &dx10).unwrap();
    let (ma, mb) = (
        env::load(&a, EnvLayout::Auto).unwrap(),
        env::load(&b, EnvLayout::Auto).unwrap(),
    );
    assert_eq!(ma, mb);
    let EnvMap::Cube { faces, .. } = ma else {
        panic!("not a cube")
    };
    assert_eq!(faces[5][15], Vec3::new(5.25, 15.0, 0.5));
    // A DX10 file that is not a cube is refused.
    put(&mut dx10, 136, 0);
    std::fs::write(&b, &dx10).unwrap();
    expect_decode_error(&b, EnvLayout::Auto, "not a cube map");
}
