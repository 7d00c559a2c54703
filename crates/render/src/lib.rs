//! wgpu rendering for irv volumes: see what a bake did.
//!
//! - [`GpuVolume`]: a volume uploaded as the storage buffers that
//!   `shaders/irv_sample.wgsl` ([`IRV_SAMPLE_WGSL`]) reads, so a wgpu engine evaluates
//!   irradiance per pixel exactly as `irv-runtime` does on the CPU (checked on random
//!   points by `tests/wgsl_agreement.rs`).
//! - [`Renderer`]: headless frames (lavapipe is enough) of a static [`Mesh`] shaded per
//!   pixel from the volume, moving [`Object`]s lit per vertex from their centroid (the
//!   talk's demo) or per pixel, and the debug [`View`]s: probes, cells by level,
//!   validity, a slice showing irradiance or its error against a reference. Every
//!   [`Image`] comes back with its linear radiance and the objects' coverage, which the
//!   tests and `irv render --stats` read. [`Renderer::with_format`] and
//!   [`Renderer::draw`] put the same frame into a target of the caller's (a window's
//!   surface, an engine's frame) instead. [`Renderer::tiled`] lights the scene from
//!   several volumes, each in its own box ([`Tile`]: the tiles of a tiled bake).

use std::fmt;

mod camera;
pub mod debug;
mod mesh;
mod renderer;

pub use camera::Camera;
pub use debug::{Slice, SliceShows};
pub use mesh::Mesh;
pub use renderer::{
    FrameSettings, Gpu, Image, Object, ObjectShading, RENDER_WGSL, Renderer, Sun, Tile, ToneMap,
    View,
};
/// The wgpu the renderer is built on, so that callers drawing into their own targets use
/// the same version.
pub use wgpu;

use irv_runtime::Volume;
use wgpu::util::DeviceExt;

/// The WGSL module: `irv_sample_l2`, `irv_irradiance`, `irv_object_irradiance` and the
/// bindings of group 0 (documented at the top of the file).
pub const IRV_SAMPLE_WGSL: &str = irv_runtime::WGSL;

/// Errors of the render crate.
#[derive(Debug)]
#[non_exhaustive]
pub enum RenderError {
    /// A buffer would exceed what the device allows for one storage binding.
    BufferTooLarge {
        /// Which buffer.
        what: &'static str,
        /// Its size.
        bytes: u64,
        /// The device's `max_storage_buffer_binding_size`.
        limit: u64,
    },
    /// No GPU adapter (not even a software one such as lavapipe).
    NoAdapter(String),
    /// The adapter refused to open a device.
    Device(String),
    /// wgpu reported an error (validation, device loss, mapping).
    Gpu(String),
    /// A frame's settings cannot be rendered (image size, camera, exposure, objects).
    BadSettings(String),
    /// Writing an image failed.
    Image {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::BufferTooLarge { what, bytes, limit } => write!(
                f,
                "the volume's {what} need {bytes} bytes, more than this device binds in one \
                 storage buffer ({limit}); bake a coarser volume or split it"
            ),
            RenderError::NoAdapter(e) => write!(
                f,
                "no GPU adapter ({e}); on a machine without a GPU install Mesa's lavapipe \
                 (Debian: mesa-vulkan-drivers)"
            ),
            RenderError::Device(e) => write!(f, "the GPU adapter gave no device: {e}"),
            RenderError::Gpu(e) => write!(f, "GPU error while rendering: {e}"),
            RenderError::BadSettings(e) => write!(f, "cannot render this frame: {e}"),
            RenderError::Image { path, message } => {
                write!(f, "cannot write {}: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for RenderError {}

/// A volume on the GPU: the buffers of `irv_sample.wgsl`'s group 0, their layout and a
/// bind group. Coefficients are decoded to f32 whatever the file's encoding.
#[derive(Debug)]
pub struct GpuVolume {
    /// Layout of group 0 (visible to vertex, fragment and compute stages).
    pub layout: wgpu::BindGroupLayout,
    /// The bind group to set at group 0.
    pub bind_group: wgpu::BindGroup,
    /// Bytes uploaded, all buffers together.
    pub bytes: u64,
}

impl GpuVolume {
    /// Uploads `volume`.
    pub fn new(device: &wgpu::Device, volume: &Volume<'_>) -> Result<Self, RenderError> {
        Self::with_layout(device, volume, &Self::bind_group_layout(device))
    }

    /// The layout of group 0 as [`new`](Self::new) makes it.
    pub fn bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
        let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..7)
            .map(|binding| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::VERTEX
                    | wgpu::ShaderStages::FRAGMENT
                    | wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: if binding == 0 {
                        wgpu::BufferBindingType::Uniform
                    } else {
                        wgpu::BufferBindingType::Storage { read_only: true }
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("irv volume"),
            entries: &entries,
        })
    }

    /// Uploads `volume` with a bind group of `layout` (one from
    /// [`bind_group_layout`](Self::bind_group_layout)), so that several volumes share one
    /// pipeline layout.
    pub fn with_layout(
        device: &wgpu::Device,
        volume: &Volume<'_>,
        layout: &wgpu::BindGroupLayout,
    ) -> Result<Self, RenderError> {
        let file = volume.file();
        let r = file.record();
        let n = file.sample_count();
        let nb = (r.bands as usize).pow(2);
        let (min, max) = volume.bounds();
        let dims = r.root_dims;
        let root_cell =
            (max - min) / irv_sh::glam::Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        let inv = root_cell.recip();
        let mut header: [u32; 20] = [
            min.x.to_bits(),
            min.y.to_bits(),
            min.z.to_bits(),
            r.bands as u32,
            max.x.to_bits(),
            max.y.to_bits(),
            max.z.to_bits(),
            r.node_count,
            inv.x.to_bits(),
            inv.y.to_bits(),
            inv.z.to_bits(),
            0,
            root_cell.x.to_bits(),
            root_cell.y.to_bits(),
            root_cell.z.to_bits(),
            0,
            dims[0],
            dims[1],
            dims[2],
            0,
        ];
        let mut octree: Vec<u32> = bytemuck::cast_slice(file.nodes()).to_vec();
        octree.extend_from_slice(bytemuck::cast_slice(file.links()));
        let mut coefficients = vec![0.0f32; n * nb * 3];
        for (s, c) in coefficients.chunks_exact_mut(nb * 3).enumerate() {
            file.sample_coefficients(s, c);
        }
        let positions: Vec<f32> = file.positions().iter().flatten().copied().collect();
        let mut validity = vec![0u32; n.div_ceil(4)];
        for (s, &f) in file.validity().iter().enumerate() {
            validity[s / 4] |= (f as u32) << (8 * (s % 4));
        }
        let mut gradient_index = vec![u32::MAX; n];
        let mut gradients: Vec<f32> = Vec::new();
        for (s, slot) in gradient_index.iter_mut().enumerate() {
            if let Some(g) = file.gradient(s) {
                *slot = (gradients.len() / (9 * nb)) as u32;
                gradients.extend_from_slice(g);
            }
        }
        // The visibility section as the shader reads it (header, entries, pool), after
        // the links in the octree buffer.
        let mut visibility: Vec<u32> = Vec::new();
        if let Some(vis) = file.visibility() {
            let mut bytes = Vec::with_capacity(16 + 8 * vis.entries.len() + vis.pool.len());
            for word in [vis.side, vis.entries.len() as u32, vis.pool.len() as u32, 0] {
                bytes.extend_from_slice(&word.to_le_bytes());
            }
            bytes.extend_from_slice(bytemuck::cast_slice(vis.entries));
            bytes.extend_from_slice(vis.pool);
            bytes.resize(bytes.len().div_ceil(4) * 4, 0);
            visibility = bytes
                .chunks_exact(4)
                .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
                .collect();
        }
        if !visibility.is_empty() {
            // `IrvHeader.visibility_at`: where the section starts (nodes come first, so
            // never at 0).
            header[11] = octree.len() as u32;
            octree.extend_from_slice(&visibility);
        }
        let limit = device.limits().max_storage_buffer_binding_size;
        let mut total = 0u64;
        let mut buffer = |what: &'static str, data: &[u8], usage: wgpu::BufferUsages| {
            // Empty bindings are not allowed: upload at least one word.
            let data = if data.is_empty() { &[0u8; 4][..] } else { data };
            let bytes = data.len() as u64;
            if usage.contains(wgpu::BufferUsages::STORAGE) && bytes > limit {
                return Err(RenderError::BufferTooLarge { what, bytes, limit });
            }
            total += bytes;
            Ok(
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(what),
                    contents: data,
                    usage,
                }),
            )
        };
        let storage = wgpu::BufferUsages::STORAGE;
        let buffers = [
            buffer(
                "header",
                bytemuck::cast_slice(&header),
                wgpu::BufferUsages::UNIFORM,
            )?,
            buffer("octree", bytemuck::cast_slice(&octree), storage)?,
            buffer("coefficients", bytemuck::cast_slice(&coefficients), storage)?,
            buffer("positions", bytemuck::cast_slice(&positions), storage)?,
            buffer("validity", bytemuck::cast_slice(&validity), storage)?,
            buffer(
                "gradient index",
                bytemuck::cast_slice(&gradient_index),
                storage,
            )?,
            buffer("gradients", bytemuck::cast_slice(&gradients), storage)?,
        ];
        let bind_entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("irv volume"),
            layout,
            entries: &bind_entries,
        });
        Ok(Self {
            layout: layout.clone(),
            bind_group,
            bytes: total,
        })
    }
}
