//! The KTX2 writer: the header and level layout it promises, and inputs it refuses with
//! code 27 (the `irv export bevy` test decodes its files with the `ktx2` crate).

use irv_format::FormatError;
use irv_format::ktx2::{KTX2_IDENTIFIER, TexelFormat, texture_3d_to_ktx2};

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

#[test]
fn a_texture_is_laid_out_as_the_specification_says() {
    let texels: Vec<[f32; 4]> = (0..2 * 3 * 4).map(|i| [i as f32, 0.5, -1.0, 1.0]).collect();
    for format in [TexelFormat::Rgba16Float, TexelFormat::Rgba32Float] {
        let b = texture_3d_to_ktx2(2, 3, 4, format, &texels).unwrap();
        assert_eq!(b[..12], KTX2_IDENTIFIER);
        assert_eq!(u32_at(&b, 12), format.vk_format());
        assert_eq!(u32_at(&b, 16), format.channel_bytes());
        assert_eq!([u32_at(&b, 20), u32_at(&b, 24), u32_at(&b, 28)], [2, 3, 4]);
        // No layers, one face, one level, no supercompression.
        assert_eq!(
            [
                u32_at(&b, 32),
                u32_at(&b, 36),
                u32_at(&b, 40),
                u32_at(&b, 44)
            ],
            [0, 1, 1, 0]
        );
        let (dfd_at, dfd_len) = (u32_at(&b, 48) as usize, u32_at(&b, 52) as usize);
        assert_eq!(u32_at(&b, dfd_at) as usize, dfd_len);
        let (level_at, level_len) = (u64_at(&b, 80) as usize, u64_at(&b, 88) as usize);
        assert_eq!(level_at % format.texel_bytes() as usize, 0);
        assert!(level_at >= dfd_at + dfd_len);
        assert_eq!(level_len, texels.len() * format.texel_bytes() as usize);
        assert_eq!(b.len(), level_at + level_len);
        // Texel 5's red, the first channel of the sixth texel.
        let at = level_at + 5 * format.texel_bytes() as usize;
        let red = match format {
            TexelFormat::Rgba16Float => {
                irv_sh::half::f16_to_f32(u16::from_le_bytes([b[at], b[at + 1]]))
            }
            TexelFormat::Rgba32Float => f32::from_le_bytes(b[at..at + 4].try_into().unwrap()),
        };
        assert_eq!(red, 5.0);
    }
}

#[test]
fn textures_it_cannot_encode_are_refused_with_code_27() {
    let one = [[1.0f32; 4]];
    let half = TexelFormat::Rgba16Float;
    // (width, height, depth, format, texels)
    type Case = (u32, u32, u32, TexelFormat, Vec<[f32; 4]>);
    let cases: [Case; 5] = [
        (0, 1, 1, half, vec![]),
        (1, 1, 20000, half, vec![[0.0; 4]; 20000]),
        (2, 1, 1, half, one.to_vec()),
        (1, 1, 1, half, vec![[f32::NAN, 0.0, 0.0, 1.0]]),
        (1, 1, 1, half, vec![[70000.0, 0.0, 0.0, 1.0]]),
    ];
    for (w, h, d, f, t) in cases {
        let e = texture_3d_to_ktx2(w, h, d, f, &t).unwrap_err();
        assert!(matches!(e, FormatError::Texture { .. }), "{e}");
        assert_eq!(e.code(), 27);
    }
    // Beyond a half float is fine in floats.
    texture_3d_to_ktx2(
        1,
        1,
        1,
        TexelFormat::Rgba32Float,
        &[[70000.0, 0.0, 0.0, 1.0]],
    )
    .unwrap();
}
