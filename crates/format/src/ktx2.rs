//! Writing KTX 2.0 textures (the Khronos container engines load directly): one
//! uncompressed 3D texture of RGBA float texels, the shape Bevy's irradiance volumes take
//! (`irv export bevy`). The layout is the KTX 2.0 specification's: the 12-byte identifier,
//! the header, the index, one level's entry, the data format descriptor (a basic block
//! for linear-light BT.709 RGBA floats), no key/value data, no supercompression, then the
//! texels, x fastest, then y, then z, at an offset aligned to the texel size.
//!
//! The writer is deterministic and checks its input: sizes in range, the texel count, and
//! (for half floats) values a half float holds.

use alloc::vec;
use alloc::vec::Vec;

use crate::FormatError;

/// The identifier every KTX 2.0 file starts with: `«KTX 20»\r\n\x1A\n`.
pub const KTX2_IDENTIFIER: [u8; 12] = [
    0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A,
];

/// The texel formats the writer encodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexelFormat {
    /// `VK_FORMAT_R16G16B16A16_SFLOAT`: half floats, 8 bytes a texel.
    Rgba16Float,
    /// `VK_FORMAT_R32G32B32A32_SFLOAT`: floats, 16 bytes a texel.
    Rgba32Float,
}

impl TexelFormat {
    /// The Vulkan format number the header stores.
    pub fn vk_format(self) -> u32 {
        match self {
            TexelFormat::Rgba16Float => 97,
            TexelFormat::Rgba32Float => 109,
        }
    }

    /// Bytes per channel (the header's `typeSize`).
    pub fn channel_bytes(self) -> u32 {
        match self {
            TexelFormat::Rgba16Float => 2,
            TexelFormat::Rgba32Float => 4,
        }
    }

    /// Bytes per texel.
    pub fn texel_bytes(self) -> u32 {
        4 * self.channel_bytes()
    }
}

/// Largest side the writer accepts (Vulkan's guaranteed minimum for 3D textures is 256;
/// devices commonly take 2048).
pub const MAX_SIDE: u32 = 16384;

/// Header (after the identifier), index and one level entry: 9·4 + 4·4 + 2·8 + 3·8 bytes.
const HEADER_BYTES: usize = 12 + 36 + 16 + 16 + 24;

/// The KTX 2.0 file of a `width × height × depth` texture of `texels` (x fastest, then y,
/// then z) in `format`.
pub fn texture_3d_to_ktx2(
    width: u32,
    height: u32,
    depth: u32,
    format: TexelFormat,
    texels: &[[f32; 4]],
) -> Result<Vec<u8>, FormatError> {
    for side in [width, height, depth] {
        if side == 0 || side > MAX_SIDE {
            return Err(FormatError::Texture {
                what: "each side must be 1 to 16384 texels",
            });
        }
    }
    let count = width as u64 * height as u64 * depth as u64;
    if texels.len() as u64 != count {
        return Err(FormatError::Texture {
            what: "the texel count is not width × height × depth",
        });
    }
    if texels.iter().flatten().any(|v| !v.is_finite()) {
        return Err(FormatError::Texture {
            what: "a texel is NaN or infinite",
        });
    }
    if format == TexelFormat::Rgba16Float && texels.iter().flatten().any(|v| v.abs() > 65504.0) {
        return Err(FormatError::Texture {
            what: "a texel is beyond a half float's range (65504): write rgba32f, or scale \
                   it down and raise the intensity",
        });
    }
    let dfd = data_format_descriptor(format);
    let dfd_offset = HEADER_BYTES;
    let texel = format.texel_bytes() as usize;
    // Level data aligned to lcm(texel size, 4), which is the texel size here.
    let data_offset = (dfd_offset + dfd.len()).div_ceil(texel) * texel;
    let data_bytes = count as usize * texel;
    let mut out = Vec::with_capacity(data_offset + data_bytes);
    out.extend_from_slice(&KTX2_IDENTIFIER);
    let u32s = [
        format.vk_format(),
        format.channel_bytes(),
        width,
        height,
        depth,
        0, // layerCount: not an array
        1, // faceCount
        1, // levelCount
        0, // supercompressionScheme: none
        dfd_offset as u32,
        dfd.len() as u32,
        0, // kvdByteOffset
        0, // kvdByteLength
    ];
    for v in u32s {
        out.extend_from_slice(&v.to_le_bytes());
    }
    // sgdByteOffset, sgdByteLength, then level 0: byteOffset, byteLength,
    // uncompressedByteLength.
    for v in [
        0u64,
        0,
        data_offset as u64,
        data_bytes as u64,
        data_bytes as u64,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    debug_assert_eq!(out.len(), HEADER_BYTES);
    out.extend_from_slice(&dfd);
    out.resize(data_offset, 0);
    for t in texels {
        for &c in t {
            match format {
                TexelFormat::Rgba16Float => {
                    out.extend_from_slice(&irv_sh::half::f32_to_f16_saturating(c).to_le_bytes())
                }
                TexelFormat::Rgba32Float => out.extend_from_slice(&c.to_le_bytes()),
            }
        }
    }
    Ok(out)
}

/// The data format descriptor: its total size, then one basic descriptor block (Khronos
/// Data Format 1.3, section 5) with a sample per channel, R, G, B, A.
fn data_format_descriptor(format: TexelFormat) -> Vec<u8> {
    const SAMPLES: u32 = 4;
    const MODEL_RGBSDA: u32 = 1;
    const PRIMARIES_BT709: u32 = 1;
    const TRANSFER_LINEAR: u32 = 1;
    // Channel type qualifiers: the value is a signed float.
    const SIGNED: u32 = 0x40;
    const FLOAT: u32 = 0x80;
    let block = 24 + 16 * SAMPLES;
    let bits = 8 * format.channel_bytes();
    let mut words: Vec<u32> = vec![
        4 + block,
        0,                 // vendor 0 (Khronos), descriptor type 0 (basic)
        2 | (block << 16), // version 2, block size
        MODEL_RGBSDA | (PRIMARIES_BT709 << 8) | (TRANSFER_LINEAR << 16), // flags 0: straight alpha
        0,                 // texel block 1 × 1 × 1 × 1 (each stored minus one)
        format.texel_bytes(), // bytes in plane 0
        0,                 // planes 4..7
    ];
    for (k, channel) in [0u32, 1, 2, 15].into_iter().enumerate() {
        let offset = k as u32 * bits;
        words.push(offset | ((bits - 1) << 16) | ((channel | SIGNED | FLOAT) << 24));
        words.push(0); // sample position
        // Lower and upper: -1.0 and 1.0, as the specification gives for float formats.
        words.push((-1.0f32).to_bits());
        words.push(1.0f32.to_bits());
    }
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}
