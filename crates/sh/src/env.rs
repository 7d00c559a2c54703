//! Loading environment maps from files (feature `image`).
//!
//! | input | layout |
//! |---|---|
//! | `.hdr` (Radiance RGBE), `.exr`, `.png` | equirectangular (2:1) or, with [`EnvLayout::Angular`], an angular light probe (square) |
//! | six face images | cube map, Vulkan face order +X, -X, +Y, -Y, +Z, -Z |
//! | `.dds` | cube map, RGBA16F or RGBA32F (legacy or DX10 header), mip 0 of each face |
//! | `.ktx2` | cube map, `VK_FORMAT_R16G16B16A16_SFLOAT` or `R32G32B32A32_SFLOAT`, no supercompression |
//!
//! Texel orientation is as [`crate::project`] documents. 8- and 16-bit images are taken
//! as sRGB-encoded and decoded to linear; float images as linear. Every texel is checked
//! finite, and every size, offset and count in a DDS or KTX2 header is checked against the
//! file length with overflow-checked arithmetic before any texel is read.

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::ShError;
use crate::coeffs::ShRgbVec;
use crate::half::f16_to_f32;
use crate::project::{
    AngularImage, CubeImage, EquirectImage, project_angular_bands, project_cube_bands,
    project_equirect_bands,
};

/// How to interpret a single 2D image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum EnvLayout {
    /// By file kind and shape: DDS/KTX2 are cube maps, 2:1 images equirectangular, square
    /// images angular light probes.
    #[default]
    Auto,
    /// Equirectangular (any aspect ratio accepted when named explicitly).
    Equirect,
    /// Angular light-probe map (square).
    Angular,
    /// A cube map file (DDS or KTX2).
    Cube,
}

/// A decoded environment map in linear RGB.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum EnvMap {
    /// Equirectangular: `width * height` texels.
    Equirect {
        /// Width in texels.
        width: usize,
        /// Height in texels.
        height: usize,
        /// Texels, row-major from the top.
        texels: Vec<Vec3>,
    },
    /// Cube map: six `size * size` faces in Vulkan order.
    Cube {
        /// Face size in texels.
        size: usize,
        /// Faces +X, -X, +Y, -Y, +Z, -Z.
        faces: [Vec<Vec3>; 6],
    },
    /// Angular light probe: `size * size` texels.
    Angular {
        /// Width and height in texels.
        size: usize,
        /// Texels, row-major from the top.
        texels: Vec<Vec3>,
    },
}

impl EnvMap {
    /// Projects the map into `bands` bands of radiance SH.
    pub fn project(&self, bands: usize) -> Result<ShRgbVec, ShError> {
        match self {
            EnvMap::Equirect {
                width,
                height,
                texels,
            } => project_equirect_bands(
                &EquirectImage {
                    width: *width,
                    height: *height,
                    texels,
                },
                bands,
            ),
            EnvMap::Cube { size, faces } => project_cube_bands(
                &CubeImage {
                    size: *size,
                    faces: [
                        &faces[0], &faces[1], &faces[2], &faces[3], &faces[4], &faces[5],
                    ],
                },
                bands,
            ),
            EnvMap::Angular { size, texels } => project_angular_bands(
                &AngularImage {
                    size: *size,
                    texels,
                },
                bands,
            ),
        }
    }

    /// Texel count.
    pub fn texel_count(&self) -> usize {
        match self {
            EnvMap::Equirect { texels, .. } | EnvMap::Angular { texels, .. } => texels.len(),
            EnvMap::Cube { faces, .. } => faces.iter().map(Vec::len).sum(),
        }
    }
}

fn decode_err(path: &Path, message: impl Into<String>) -> ShError {
    ShError::Decode {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn io_err(path: &Path, source: std::io::Error) -> ShError {
    ShError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Loads one environment file (see the module docs for what each kind must hold).
pub fn load(path: &Path, layout: EnvLayout) -> Result<EnvMap, ShError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let is_cube_file = ext == "dds" || ext == "ktx2";
    match (layout, is_cube_file) {
        (EnvLayout::Cube, false) => {
            return Err(decode_err(
                path,
                "a cube map must be a .dds or .ktx2 file (or six face images)",
            ));
        }
        (EnvLayout::Equirect | EnvLayout::Angular, true) => {
            return Err(decode_err(
                path,
                "this file holds a cube map; use --layout cube or auto",
            ));
        }
        _ => {}
    }
    if is_cube_file {
        let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
        if bytes.is_empty() {
            return Err(decode_err(path, "the file is empty"));
        }
        let (size, faces) = if ext == "dds" {
            parse_dds(path, &bytes)?
        } else {
            parse_ktx2(path, &bytes)?
        };
        check_finite(path, &faces)?;
        return Ok(EnvMap::Cube { size, faces });
    }
    let (width, height, texels) = load_image(path)?;
    let layout = match layout {
        EnvLayout::Auto if width == 2 * height => EnvLayout::Equirect,
        EnvLayout::Auto if width == height => EnvLayout::Angular,
        EnvLayout::Auto => {
            return Err(decode_err(
                path,
                format!(
                    "a {width}x{height} image is neither 2:1 (equirectangular) nor square (angular); \
                     name the layout with --layout"
                ),
            ));
        }
        other => other,
    };
    match layout {
        EnvLayout::Angular if width != height => Err(decode_err(
            path,
            format!("an angular light probe must be square, this image is {width}x{height}"),
        )),
        EnvLayout::Angular => Ok(EnvMap::Angular {
            size: width,
            texels,
        }),
        _ => Ok(EnvMap::Equirect {
            width,
            height,
            texels,
        }),
    }
}

/// Loads six face images (+X, -X, +Y, -Y, +Z, -Z) into a cube map.
pub fn load_faces(paths: &[PathBuf; 6]) -> Result<EnvMap, ShError> {
    let mut faces: [Vec<Vec3>; 6] = Default::default();
    let mut size = 0;
    for (k, p) in paths.iter().enumerate() {
        let (w, h, texels) = load_image(p)?;
        if w != h {
            return Err(decode_err(
                p,
                format!("cube face {} must be square, it is {w}x{h}", FACE_NAMES[k]),
            ));
        }
        if k == 0 {
            size = w;
        } else if w != size {
            return Err(decode_err(
                p,
                format!(
                    "cube face {} is {w}x{w} but face +X is {size}x{size}",
                    FACE_NAMES[k]
                ),
            ));
        }
        faces[k] = texels;
    }
    Ok(EnvMap::Cube { size, faces })
}

/// Face names in storage order.
pub const FACE_NAMES: [&str; 6] = ["+X", "-X", "+Y", "-Y", "+Z", "-Z"];

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn load_image(path: &Path) -> Result<(usize, usize, Vec<Vec3>), ShError> {
    let len = std::fs::metadata(path).map_err(|e| io_err(path, e))?.len();
    if len == 0 {
        return Err(decode_err(path, "the file is empty"));
    }
    let reader = image::ImageReader::open(path).map_err(|e| io_err(path, e))?;
    let reader = reader.with_guessed_format().map_err(|e| io_err(path, e))?;
    if reader.format().is_none() {
        return Err(decode_err(
            path,
            "not an image format irv reads (.hdr, .exr, .png, .dds, .ktx2)",
        ));
    }
    // The file opened and its length is known: a read error now means malformed data.
    let img = reader
        .decode()
        .map_err(|e| decode_err(path, format!("not a valid image: {e}")))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return Err(decode_err(path, "the image has zero size"));
    }
    let is_float = matches!(
        img.color(),
        image::ColorType::Rgb32F | image::ColorType::Rgba32F
    );
    let rgb = img.into_rgb32f();
    let mut texels: Vec<Vec3> = rgb.pixels().map(|p| Vec3::from_array(p.0)).collect();
    if !is_float {
        for t in &mut texels {
            *t = Vec3::new(
                srgb_to_linear(t.x),
                srgb_to_linear(t.y),
                srgb_to_linear(t.z),
            );
        }
    }
    check_finite(path, core::slice::from_ref(&texels))?;
    Ok((w, h, texels))
}

fn check_finite(path: &Path, faces: &[Vec<Vec3>]) -> Result<(), ShError> {
    let mut count = 0;
    let mut first = None;
    for (f, texels) in faces.iter().enumerate() {
        for (i, t) in texels.iter().enumerate() {
            if !t.is_finite() {
                count += 1;
                first.get_or_insert((f, i));
            }
        }
    }
    match first {
        None => Ok(()),
        Some((f, i)) => {
            let side = (faces[f].len() as f64).sqrt() as usize;
            // Faces are square; single images report a flat index as (column, row 0)
            // unless they are square too.
            let (x, y) = if side * side == faces[f].len() && side > 0 {
                (i % side, i / side)
            } else {
                (i, 0)
            };
            Err(ShError::NonFinite {
                path: path.to_path_buf(),
                count,
                first: (f, x, y),
            })
        }
    }
}

/// Texel encodings found in cube-map containers.
#[derive(Clone, Copy)]
enum TexelFormat {
    Rgba16F,
    Rgba32F,
}

impl TexelFormat {
    fn bytes(self) -> usize {
        match self {
            TexelFormat::Rgba16F => 8,
            TexelFormat::Rgba32F => 16,
        }
    }

    fn decode(self, b: &[u8]) -> Vec3 {
        match self {
            TexelFormat::Rgba16F => {
                let h = |i: usize| f16_to_f32(u16::from_le_bytes([b[2 * i], b[2 * i + 1]]));
                Vec3::new(h(0), h(1), h(2))
            }
            TexelFormat::Rgba32F => {
                let f = |i: usize| {
                    f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
                };
                Vec3::new(f(0), f(1), f(2))
            }
        }
    }
}

/// Bounds-checked little-endian reads.
struct Bytes<'a> {
    path: &'a Path,
    data: &'a [u8],
}

impl Bytes<'_> {
    fn u32(&self, at: usize) -> Result<u32, ShError> {
        let s = self.slice(at, 4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }

    fn u64(&self, at: usize) -> Result<u64, ShError> {
        let s = self.slice(at, 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }

    fn slice(&self, at: usize, len: usize) -> Result<&[u8], ShError> {
        let end = at
            .checked_add(len)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| {
                decode_err(
                    self.path,
                    format!(
                        "truncated: needs {len} bytes at offset {at}, the file has {}",
                        self.data.len()
                    ),
                )
            })?;
        Ok(&self.data[at..end])
    }
}

/// Largest cube face accepted (16384², the largest texture GPUs sample): bounds allocation.
const MAX_FACE: usize = 16384;

fn read_faces(
    b: &Bytes<'_>,
    size: usize,
    format: TexelFormat,
    face_offset: impl Fn(usize) -> Result<usize, ShError>,
) -> Result<[Vec<Vec3>; 6], ShError> {
    let face_bytes = size
        .checked_mul(size)
        .and_then(|n| n.checked_mul(format.bytes()))
        .ok_or_else(|| decode_err(b.path, "face size overflows"))?;
    let mut faces: [Vec<Vec3>; 6] = Default::default();
    for (k, face) in faces.iter_mut().enumerate() {
        let data = b.slice(face_offset(k)?, face_bytes)?;
        *face = data
            .chunks_exact(format.bytes())
            .map(|t| format.decode(t))
            .collect();
    }
    Ok(faces)
}

fn check_face_size(path: &Path, width: u32, height: u32) -> Result<usize, ShError> {
    if width == 0 || height == 0 {
        return Err(decode_err(path, "the cube map has zero size"));
    }
    if width != height {
        return Err(decode_err(
            path,
            format!("cube faces must be square, these are {width}x{height}"),
        ));
    }
    let size = width as usize;
    if size > MAX_FACE {
        return Err(decode_err(
            path,
            format!("cube face size {size} exceeds the limit of {MAX_FACE}"),
        ));
    }
    Ok(size)
}

fn parse_dds(path: &Path, data: &[u8]) -> Result<(usize, [Vec<Vec3>; 6]), ShError> {
    let b = Bytes { path, data };
    if b.slice(0, 4)? != b"DDS " {
        return Err(decode_err(path, "not a DDS file (bad magic)"));
    }
    if b.u32(4)? != 124 {
        return Err(decode_err(path, "DDS header size is not 124"));
    }
    let height = b.u32(12)?;
    let width = b.u32(16)?;
    let mips = b.u32(28)?.max(1) as usize;
    let four_cc = b.u32(84)?;
    let caps2 = b.u32(112)?;
    const DX10: u32 = u32::from_le_bytes(*b"DX10");
    let (format, data_start, is_cube) = if four_cc == DX10 {
        let dxgi = b.u32(128)?;
        let misc = b.u32(136)?;
        let array = b.u32(140)?;
        let format = match dxgi {
            10 => TexelFormat::Rgba16F,
            2 => TexelFormat::Rgba32F,
            other => {
                return Err(decode_err(
                    path,
                    format!(
                        "DXGI format {other} is not supported (use R16G16B16A16_FLOAT or R32G32B32A32_FLOAT)"
                    ),
                ));
            }
        };
        if array > 1 {
            return Err(decode_err(
                path,
                format!("cube map arrays ({array} cubes) are not supported"),
            ));
        }
        (format, 148, misc & 0x4 != 0)
    } else {
        let format = match four_cc {
            113 => TexelFormat::Rgba16F,
            116 => TexelFormat::Rgba32F,
            other => {
                return Err(decode_err(
                    path,
                    format!(
                        "DDS pixel format {other:#x} is not supported (use A16B16G16R16F or A32B32G32R32F)"
                    ),
                ));
            }
        };
        (format, 128, caps2 & 0x200 != 0)
    };
    if !is_cube {
        return Err(decode_err(path, "the DDS file is not a cube map"));
    }
    if four_cc != DX10 && caps2 & 0xFC00 != 0xFC00 {
        return Err(decode_err(
            path,
            "the DDS cube map does not hold all six faces",
        ));
    }
    let size = check_face_size(path, width, height)?;
    if mips > 32 {
        return Err(decode_err(
            path,
            format!("{mips} mip levels is more than a texture can have"),
        ));
    }
    // Each face is stored with its whole mip chain before the next face.
    let mut face_stride = 0usize;
    for level in 0..mips {
        let s = (size >> level).max(1);
        face_stride = face_stride
            .checked_add(s * s * format.bytes())
            .ok_or_else(|| decode_err(path, "mip chain size overflows"))?;
    }
    let faces = read_faces(&b, size, format, |k| {
        face_stride
            .checked_mul(k)
            .and_then(|o| o.checked_add(data_start))
            .ok_or_else(|| decode_err(path, "face offset overflows"))
    })?;
    Ok((size, faces))
}

fn parse_ktx2(path: &Path, data: &[u8]) -> Result<(usize, [Vec<Vec3>; 6]), ShError> {
    const MAGIC: [u8; 12] = [
        0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB, b'\r', b'\n', 0x1A, b'\n',
    ];
    let b = Bytes { path, data };
    if b.slice(0, 12)? != MAGIC {
        return Err(decode_err(path, "not a KTX2 file (bad identifier)"));
    }
    let vk_format = b.u32(12)?;
    let width = b.u32(20)?;
    let height = b.u32(24)?;
    let depth = b.u32(28)?;
    let layers = b.u32(32)?;
    let faces = b.u32(36)?;
    let supercompression = b.u32(44)?;
    let format = match vk_format {
        97 => TexelFormat::Rgba16F,
        109 => TexelFormat::Rgba32F,
        other => {
            return Err(decode_err(
                path,
                format!(
                    "vkFormat {other} is not supported (use R16G16B16A16_SFLOAT or R32G32B32A32_SFLOAT)"
                ),
            ));
        }
    };
    if faces != 6 {
        return Err(decode_err(
            path,
            format!("the KTX2 file has {faces} face(s), a cube map has 6"),
        ));
    }
    if depth != 0 || layers > 1 {
        return Err(decode_err(
            path,
            "3D textures and cube map arrays are not supported",
        ));
    }
    if supercompression != 0 {
        return Err(decode_err(
            path,
            format!("supercompression scheme {supercompression} is not supported"),
        ));
    }
    let size = check_face_size(path, width, height)?;
    // Level index starts at byte 80; level 0 is the first entry.
    let offset =
        usize::try_from(b.u64(80)?).map_err(|_| decode_err(path, "level offset too large"))?;
    let length =
        usize::try_from(b.u64(88)?).map_err(|_| decode_err(path, "level length too large"))?;
    let face_bytes = size * size * format.bytes();
    if length < 6 * face_bytes {
        return Err(decode_err(
            path,
            format!(
                "level 0 holds {length} bytes, six {size}x{size} faces need {}",
                6 * face_bytes
            ),
        ));
    }
    let faces = read_faces(&b, size, format, |k| {
        offset
            .checked_add(k * face_bytes)
            .ok_or_else(|| decode_err(path, "face offset overflows"))
    })?;
    Ok((size, faces))
}
