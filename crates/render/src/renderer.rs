//! Headless rendering: the static scene shaded per pixel from the volume, moving objects
//! lit per object (or per pixel), and the debug views, into an image read back to the CPU.

use irv_runtime::{Mode, Volume};
use irv_sh::glam::{Mat4, Quat, Vec3, Vec4};
use wgpu::util::DeviceExt;

use crate::debug::{self, Slice};
use crate::{Camera, GpuVolume, IRV_SAMPLE_WGSL, Mesh, RenderError};

/// The renderer's passes, compiled after `irv_sample.wgsl`.
pub const RENDER_WGSL: &str = include_str!("../../../shaders/render.wgsl");

/// A wgpu device for headless rendering.
#[derive(Debug)]
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Which adapter (name, driver, type), for messages and reports.
    pub adapter: wgpu::AdapterInfo,
    /// What the window's surface supports, for a device made by
    /// [`for_window`](Self::for_window).
    pub surface_capabilities: Option<wgpu::SurfaceCapabilities>,
}

impl Gpu {
    /// The first adapter wgpu offers (Vulkan, Metal or DX12; lavapipe where there is no
    /// GPU). `validation` turns on the API validation layers where installed.
    pub fn new(validation: bool) -> Result<Self, RenderError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: BACKENDS,
            flags: instance_flags(validation),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        Self::from_instance(&instance, None)
    }

    /// A device that can present to `window` (e.g. an `Arc<winit::window::Window>`), and
    /// the window's surface, not yet configured.
    pub fn for_window<W>(
        window: W,
        validation: bool,
    ) -> Result<(Self, wgpu::Surface<'static>), RenderError>
    where
        W: wgpu::WindowHandle + wgpu::wgt::WgpuHasDisplayHandle + Clone + 'static,
    {
        // The display handle goes to the instance too: Wayland and some X11 set-ups need
        // it before any surface exists.
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: BACKENDS,
            flags: instance_flags(validation),
            ..wgpu::InstanceDescriptor::new_with_display_handle(Box::new(window.clone()))
        });
        let surface = instance
            .create_surface(window)
            .map_err(|e| RenderError::Device(format!("cannot create a window surface: {e}")))?;
        let gpu = Self::from_instance(&instance, Some(&surface))?;
        Ok((gpu, surface))
    }

    fn from_instance(
        instance: &wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Self, RenderError> {
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            compatible_surface: surface,
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("irv render"),
            required_limits: wgpu::Limits {
                max_storage_buffer_binding_size: adapter.limits().max_storage_buffer_binding_size,
                max_buffer_size: adapter.limits().max_buffer_size,
                ..wgpu::Limits::default()
            },
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(Self {
            device,
            queue,
            adapter: info,
            surface_capabilities: surface.map(|s| s.get_capabilities(&adapter)),
        })
    }
}

const BACKENDS: wgpu::Backends = wgpu::Backends::VULKAN
    .union(wgpu::Backends::METAL)
    .union(wgpu::Backends::DX12);

fn instance_flags(validation: bool) -> wgpu::InstanceFlags {
    if validation {
        wgpu::InstanceFlags::VALIDATION | wgpu::InstanceFlags::DEBUG
    } else {
        wgpu::InstanceFlags::empty()
    }
}

/// How a moving object is lit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ObjectShading {
    /// The talk's demo: the volume sampled once at the centroid on the CPU with its
    /// gradient (`irv_runtime::ObjectLighting`), extrapolated per vertex in the vertex
    /// shader.
    #[default]
    PerVertex,
    /// Like the static scene: the volume sampled per pixel.
    PerPixel,
    /// Precomputed radiance transfer: the object's own transfer vectors (from an `.irvt`
    /// file, see [`Object::with_transfer`]) dotted per vertex with the volume's lighting
    /// at the centroid (and its gradient), rotated into the object's space. Objects
    /// without transfer vectors fall back to [`ObjectShading::PerVertex`].
    Prt,
}

/// A moving object: a mesh in object space, turned by `rotation` and placed at
/// `position`.
#[derive(Clone, Debug)]
pub struct Object {
    /// The shape, centred on its origin (its centroid is where it is lit from).
    pub mesh: Mesh,
    /// Where the origin goes.
    pub position: Vec3,
    /// Its orientation (object to world).
    pub rotation: Quat,
    /// Per vertex from the centroid, per pixel, or by PRT.
    pub shading: ObjectShading,
    /// L2 transfer vectors, 27 floats per mesh vertex (the `.irvt` layout), for
    /// [`ObjectShading::Prt`].
    pub transfer: Option<std::sync::Arc<[f32]>>,
    /// Light the object from the volume's path samples at this time (seconds) instead of
    /// the volume itself (`irv_runtime::PathLighting::object_lighting`, offset from the
    /// path to `position`), for per-vertex and PRT shading; per-pixel shading samples
    /// the volume regardless.
    pub path_time: Option<f32>,
}

impl Object {
    /// A grey sphere of `radius` at `position`.
    pub fn sphere(position: Vec3, radius: f32, shading: ObjectShading) -> Self {
        Self {
            mesh: Mesh::sphere(radius, 16, Vec3::splat(0.8)),
            position,
            rotation: Quat::IDENTITY,
            shading,
            transfer: None,
            path_time: None,
        }
    }

    /// Mesh `mesh` of a transfer file as a PRT-shaded object: its triangles expanded to
    /// the renderer's triangle list, each corner carrying its vertex's transfer (lowest
    /// nine coefficients: the renderer shades L2).
    pub fn with_transfer(
        file: &irv_format::Transfer<'_>,
        mesh: usize,
        position: Vec3,
        rotation: Quat,
    ) -> Result<Self, RenderError> {
        let view = file.mesh(mesh).ok_or_else(|| {
            RenderError::BadSettings(format!(
                "mesh {mesh} asked for; the transfer file has {}",
                file.mesh_count()
            ))
        })?;
        let per = (file.bands() as usize).pow(2) * 3;
        let mut m = Mesh::default();
        let mut transfer = Vec::with_capacity(view.indices.len() * 27);
        for &i in view.indices {
            let v = &view.vertices[i as usize];
            m.positions.push(Vec3::from_array(v.position));
            m.normals.push(Vec3::from_array(v.normal));
            // Albedo is inside the transfer; the mesh's is what other views show.
            m.albedo.push(Vec3::splat(0.8));
            m.emission.push(Vec3::ZERO);
            let t = &view.vectors[i as usize * per..(i as usize + 1) * per];
            let mut nine = [0.0f32; 27];
            let n = per.min(27);
            nine[..n].copy_from_slice(&t[..n]);
            transfer.extend_from_slice(&nine);
        }
        Ok(Self {
            mesh: m,
            position,
            rotation,
            shading: ObjectShading::Prt,
            transfer: Some(transfer.into()),
            path_time: None,
        })
    }
}

/// What the image shows.
#[derive(Clone, Copy, Debug)]
pub enum View<'r> {
    /// The scene lit by the volume.
    Lit,
    /// The probes as small spheres, each shaded by its own stored irradiance, over the
    /// dimmed scene.
    Probes,
    /// Leaf cells as wireframe coloured by level ([`debug::level_colour`]) over the scene.
    Cells,
    /// The probes coloured by validity: red invalid, magenta unreachable, yellow
    /// relocated, cyan dilated, green valid.
    Validity,
    /// A plane through the volume showing irradiance or its error against a reference.
    Slice(Slice<'r>),
}

/// One frame's settings.
#[derive(Clone, Debug)]
pub struct FrameSettings<'r> {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The camera.
    pub camera: Camera,
    /// How the volume is interpolated (scene, objects' centroids, slice).
    pub mode: Mode,
    /// What to show.
    pub view: View<'r>,
    /// Exposure (multiplies radiance before the tone curve); `None` picks
    /// [`debug::auto_exposure`].
    pub exposure: Option<f32>,
    /// Moving objects.
    pub objects: Vec<Object>,
    /// How far above a surface the static scene samples the volume (metres), so that
    /// samples behind a wall do not leak through it.
    pub surface_bias: f32,
    /// How exposed radiance becomes the displayed image.
    pub tone_map: ToneMap,
    /// A sun drawn in real time, shadowed by a shadow map of the scene and the objects:
    /// the direct light a volume baked with `[lights] directional = "runtime"` leaves
    /// out (its `Metadata::runtime_lights`). `None`: the volume's light alone.
    pub sun: Option<Sun>,
}

/// A directional light the renderer draws itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sun {
    /// Unit direction the light travels (from the sun into the scene).
    pub direction: Vec3,
    /// Illuminance on a surface facing the sun (the scene's units, per channel).
    pub illuminance: Vec3,
}

/// How exposed radiance becomes display values (the linear target is never tone-mapped).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ToneMap {
    /// Narkowicz's fit of the ACES filmic curve: highlights roll off.
    #[default]
    Aces,
    /// Clamped to [0, 1], as an engine with tone mapping off shows it.
    Clamp,
}

impl FrameSettings<'_> {
    /// A 640 × 480 lit view from `camera` in trilinear mode, automatic exposure.
    pub fn new(camera: Camera) -> Self {
        Self {
            width: 640,
            height: 480,
            camera,
            mode: Mode::Trilinear,
            view: View::Lit,
            exposure: None,
            objects: Vec::new(),
            surface_bias: 0.02,
            tone_map: ToneMap::Aces,
            sun: None,
        }
    }
}

/// A rendered frame, read back.
#[derive(Clone, Debug)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The displayed image: sRGB-encoded RGBA, row-major from the top.
    pub rgba8: Vec<u8>,
    /// Per pixel the linear radiance before exposure and the id of what covers it: 0
    /// for the static scene or the background, `k + 1` for object `k`.
    pub linear: Vec<[f32; 4]>,
    /// The exposure used.
    pub exposure: f32,
}

impl Image {
    /// The mean linear radiance over the pixels object `k` covers, `None` when it covers
    /// none.
    pub fn object_mean(&self, k: usize) -> Option<Vec3> {
        let id = (k + 1) as f32;
        let (sum, count) = self
            .linear
            .iter()
            .filter(|p| p[3] == id)
            .fold((Vec3::ZERO, 0usize), |(s, c), p| {
                (s + Vec3::new(p[0], p[1], p[2]), c + 1)
            });
        (count > 0).then(|| sum / count as f32)
    }

    /// Pixels object `k` covers.
    pub fn object_pixels(&self, k: usize) -> usize {
        let id = (k + 1) as f32;
        self.linear.iter().filter(|p| p[3] == id).count()
    }

    /// Writes the displayed image as an 8-bit sRGB PNG.
    pub fn save_png(&self, path: &std::path::Path) -> Result<(), RenderError> {
        image::save_buffer(
            path,
            &self.rgba8,
            self.width,
            self.height,
            image::ExtendedColorType::Rgba8,
        )
        .map_err(|e| RenderError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }
}

/// Geometry on the GPU: the shader's `Vertex` records.
#[derive(Debug)]
struct GpuMesh {
    vertices: wgpu::Buffer,
    count: u32,
}

impl GpuMesh {
    fn new(device: &wgpu::Device, mesh: &Mesh, what: &str) -> Self {
        let data = mesh.gpu_vertices();
        // Empty bindings are not allowed: at least one record.
        let bytes: &[u8] = if data.is_empty() {
            &[0u8; 64]
        } else {
            bytemuck::cast_slice(&data)
        };
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(what),
            contents: bytes,
            usage: wgpu::BufferUsages::STORAGE,
        });
        Self {
            vertices,
            count: data.len() as u32,
        }
    }
}

// Shading kinds (render.wgsl).
const SHADE_VOLUME_PER_PIXEL: u32 = 0;
const SHADE_OBJECT_PER_VERTEX: u32 = 1;
const SHADE_UNLIT: u32 = 2;
const SHADE_PROBE_IRRADIANCE: u32 = 3;
const SHADE_PROBE_FLAGS: u32 = 4;
const SHADE_OBJECT_PRT: u32 = 5;
/// `vec4`s of per-draw constants: `ObjectConstants` (29) or `PrtConstants` (37).
const DRAW_CONSTANTS: usize = 37;
/// `u32`s of a draw's uniforms before its constants: model, kind, rotation, clip box.
const DRAW_HEADER: usize = 20;

const DISPLAY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const LINEAR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Texels a side of the sun's shadow map, which covers the scene's bounding sphere.
const SHADOW_SIZE: u32 = 2048;
/// Floats in the frame uniform (`Frame` in render.wgsl).
const FRAME_FLOATS: usize = 52;

/// Probe spheres' radius as a fraction of the smallest leaf side at the probe.
const PROBE_SCALE: f32 = 0.12;

/// A volume and the part of space it lights, for frames lit by several volumes (the
/// tiles of a tiled bake, as `irv_runtime::VolumeSet` reads them): the scene and the
/// per-pixel objects take their irradiance at a point in `[min, max)` (per axis) from
/// `volume`. Boxes that partition space, infinite on the outer sides, light every
/// point from exactly one volume.
#[derive(Clone, Copy, Debug)]
pub struct Tile<'v> {
    /// The volume.
    pub volume: &'v Volume<'v>,
    /// The box's lower corner (included).
    pub min: Vec3,
    /// Its upper corner (excluded).
    pub max: Vec3,
}

impl<'v> Tile<'v> {
    /// `volume` lighting all of space.
    pub fn everywhere(volume: &'v Volume<'v>) -> Self {
        Self {
            volume,
            min: Vec3::NEG_INFINITY,
            max: Vec3::INFINITY,
        }
    }

    /// Whether `p` lies in the box.
    pub fn holds(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmplt(self.max).all()
    }

    /// The box as the shader compares with it: infinities as the largest floats, which
    /// every finite point lies within.
    fn clip(&self) -> (Vec3, Vec3) {
        (self.min.max(Vec3::MIN), self.max.min(Vec3::MAX))
    }
}

/// A draw's clip box that holds every point.
const UNCLIPPED: (Vec3, Vec3) = (Vec3::MIN, Vec3::MAX);

/// One volume on the GPU with what its debug views draw, and the box it lights.
#[derive(Debug)]
struct Layer {
    volume: GpuVolume,
    min: Vec3,
    max: Vec3,
    probes: wgpu::Buffer,
    probe_count: u32,
    cells: wgpu::Buffer,
    cell_vertices: u32,
}

/// A scene and its volumes on the GPU, ready to render frames.
#[derive(Debug)]
pub struct Renderer {
    layers: Vec<Layer>,
    frame_layout: wgpu::BindGroupLayout,
    draw_layout: wgpu::BindGroupLayout,
    shadow_layout: wgpu::BindGroupLayout,
    shadow_sampler: wgpu::Sampler,
    /// Depth only, from the sun: `vs_mesh` under the sun's projection.
    shadow_pipeline: wgpu::RenderPipeline,
    /// The scene's bounds, which the shadow map covers.
    scene_bounds: (Vec3, Vec3),
    mesh_pipeline: wgpu::RenderPipeline,
    probe_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    scene: GpuMesh,
    probe_sphere: GpuMesh,
    auto_exposure: f32,
    display_format: wgpu::TextureFormat,
}

/// A frame recorded but not submitted: its commands and the targets it owns.
struct Recorded {
    encoder: wgpu::CommandEncoder,
    display: Option<wgpu::Texture>,
    linear: wgpu::Texture,
    exposure: f32,
    scope: wgpu::ErrorScopeGuard,
}

impl Renderer {
    /// Uploads `volume` and the static `scene`, and compiles the passes for
    /// [`render`](Self::render)'s 8-bit sRGB RGBA images.
    pub fn new(gpu: &Gpu, volume: &Volume<'_>, scene: &Mesh) -> Result<Self, RenderError> {
        Self::with_format(gpu, volume, scene, DISPLAY_FORMAT)
    }

    /// [`new`](Self::new) for drawing into targets of `display_format` with
    /// [`draw`](Self::draw) — a window's surface, an engine's frame. An sRGB format gets
    /// the tone-mapped image encoded by the hardware; a linear one, the tone-mapped values
    /// as they are.
    pub fn with_format(
        gpu: &Gpu,
        volume: &Volume<'_>,
        scene: &Mesh,
        display_format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        Self::with_tiles(gpu, &[Tile::everywhere(volume)], scene, display_format)
    }

    /// [`new`](Self::new) for a scene lit by several volumes, each in its own box:
    /// frames come from [`render_tiled`](Self::render_tiled) with the same tiles.
    pub fn tiled(gpu: &Gpu, tiles: &[Tile<'_>], scene: &Mesh) -> Result<Self, RenderError> {
        Self::with_tiles(gpu, tiles, scene, DISPLAY_FORMAT)
    }

    fn with_tiles(
        gpu: &Gpu,
        tiles: &[Tile<'_>],
        scene: &Mesh,
        display_format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        if tiles.is_empty() {
            return Err(RenderError::BadSettings(
                "a renderer needs at least one volume".into(),
            ));
        }
        if let Some(t) = tiles.iter().find(|t| !(t.min.cmplt(t.max).all())) {
            return Err(RenderError::BadSettings(format!(
                "a tile's box {} .. {} is empty",
                t.min, t.max
            )));
        }
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let volume_layout = GpuVolume::bind_group_layout(device);
        let uniform = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let storage = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("irv frame"),
            entries: &[uniform(0)],
        });
        let draw_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("irv draw"),
            entries: &[uniform(0), storage(1), storage(2)],
        });
        // Its own group: the shadow pass renders into the map the other passes read.
        let shadow_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("irv shadow map"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("irv render"),
            bind_group_layouts: &[
                Some(&volume_layout),
                Some(&frame_layout),
                Some(&draw_layout),
                Some(&shadow_layout),
            ],
            immediate_size: 0,
        });
        let shadow_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("irv shadow pass"),
                bind_group_layouts: &[
                    Some(&volume_layout),
                    Some(&frame_layout),
                    Some(&draw_layout),
                ],
                immediate_size: 0,
            });
        let source = format!("{IRV_SAMPLE_WGSL}\n{RENDER_WGSL}");
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("irv_sample.wgsl + render.wgsl"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let targets = [
            Some(wgpu::ColorTargetState {
                format: display_format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            }),
            Some(wgpu::ColorTargetState {
                format: LINEAR_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            }),
        ];
        let pipeline = |vs: &str, fs: &str, topology| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(vs),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let mesh_pipeline = pipeline("vs_mesh", "fs_mesh", wgpu::PrimitiveTopology::TriangleList);
        let probe_pipeline = pipeline(
            "vs_probe",
            "fs_probe",
            wgpu::PrimitiveTopology::TriangleList,
        );
        let line_pipeline = pipeline("vs_line", "fs_line", wgpu::PrimitiveTopology::LineList);
        let shadow_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&shadow_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_mesh"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                // Against acne on surfaces the sun grazes.
                bias: wgpu::DepthBiasState {
                    constant: 2,
                    slope_scale: 2.0,
                    clamp: 0.0,
                },
            }),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let storage_buffer = |what: &str, data: &[[f32; 8]]| {
            let bytes: &[u8] = if data.is_empty() {
                &[0u8; 32]
            } else {
                bytemuck::cast_slice(data)
            };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(what),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let mut layers = Vec::with_capacity(tiles.len());
        for tile in tiles {
            let probe_data = debug::probe_instances(tile.volume, PROBE_SCALE);
            let cell_data = debug::cell_lines(tile.volume);
            layers.push(Layer {
                volume: GpuVolume::with_layout(device, tile.volume, &volume_layout)?,
                min: tile.min,
                max: tile.max,
                probes: storage_buffer("probes", &probe_data),
                probe_count: probe_data.len() as u32,
                cells: storage_buffer("cells", &cell_data),
                cell_vertices: cell_data.len() as u32,
            });
        }
        let volumes: Vec<&Volume<'_>> = tiles.iter().map(|t| t.volume).collect();
        let renderer = Self {
            layers,
            frame_layout,
            draw_layout,
            shadow_layout,
            shadow_sampler,
            shadow_pipeline,
            scene_bounds: scene.bounds().unwrap_or((Vec3::ZERO, Vec3::ZERO)),
            mesh_pipeline,
            probe_pipeline,
            line_pipeline,
            scene: GpuMesh::new(device, scene, "scene"),
            probe_sphere: GpuMesh::new(device, &Mesh::sphere(1.0, 6, Vec3::ONE), "probe sphere"),
            auto_exposure: debug::auto_exposure_over(&volumes),
            display_format,
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        Ok(renderer)
    }

    /// The sun's view and projection for its shadow map, travelling along unit `d`: an
    /// orthographic box around the bounding sphere of the scene and `objects`, and the
    /// size of one texel in metres.
    fn sun_view_proj(&self, d: Vec3, objects: &[Object]) -> (Mat4, f32) {
        let (mut lo, mut hi) = self.scene_bounds;
        for o in objects {
            if let Some((a, b)) = o.mesh.bounds() {
                lo = lo.min(a + o.position - (b - a).length());
                hi = hi.max(b + o.position + (b - a).length());
            }
        }
        let centre = 0.5 * (lo + hi);
        let r = (0.5 * (hi - lo).length()).max(1e-3);
        let up = if d.y.abs() < 0.99 { Vec3::Y } else { Vec3::X };
        let eye = centre - d * (2.0 * r);
        // Right-handed, looking down -z, as `Camera::view_proj`; depth [0, 1] from
        // `near` to `far`.
        let side = d.cross(up).normalize();
        let u = side.cross(d);
        let view = Mat4::from_cols(
            Vec4::new(side.x, u.x, -d.x, 0.0),
            Vec4::new(side.y, u.y, -d.y, 0.0),
            Vec4::new(side.z, u.z, -d.z, 0.0),
            Vec4::new(-side.dot(eye), -u.dot(eye), d.dot(eye), 1.0),
        );
        let (near, far) = (0.5 * r, 3.5 * r);
        let proj = Mat4::from_cols(
            Vec4::new(1.0 / r, 0.0, 0.0, 0.0),
            Vec4::new(0.0, 1.0 / r, 0.0, 0.0),
            Vec4::new(0.0, 0.0, -1.0 / (far - near), 0.0),
            Vec4::new(0.0, 0.0, -near / (far - near), 1.0),
        );
        (proj * view, 2.0 * r / SHADOW_SIZE as f32)
    }

    /// The exposure [`FrameSettings::exposure`] `None` stands for.
    pub fn auto_exposure(&self) -> f32 {
        self.auto_exposure
    }

    /// Draws one frame into `target` (a view of a texture of this renderer's display
    /// format, `frame.width` × `frame.height`, e.g. a window's surface texture) and
    /// submits it. Returns the exposure used.
    pub fn draw(
        &self,
        gpu: &Gpu,
        volume: &Volume<'_>,
        frame: &FrameSettings<'_>,
        target: &wgpu::TextureView,
    ) -> Result<f32, RenderError> {
        let rec = self.record(gpu, &[Tile::everywhere(volume)], frame, Some(target))?;
        gpu.queue.submit([rec.encoder.finish()]);
        if let Some(e) = pollster::block_on(rec.scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        Ok(rec.exposure)
    }

    /// Checks `frame`, builds its draws and records the pass into `target` (or into a
    /// display texture of its own).
    fn record(
        &self,
        gpu: &Gpu,
        tiles: &[Tile<'_>],
        frame: &FrameSettings<'_>,
        target: Option<&wgpu::TextureView>,
    ) -> Result<Recorded, RenderError> {
        if tiles.len() != self.layers.len()
            || tiles
                .iter()
                .zip(&self.layers)
                .any(|(t, l)| t.min != l.min || t.max != l.max)
        {
            return Err(RenderError::BadSettings(format!(
                "{} volume(s) given; this renderer was made with {}, and a frame takes the \
                 same ones in the same boxes",
                tiles.len(),
                self.layers.len()
            )));
        }
        let (w, h) = (frame.width, frame.height);
        let max = gpu.device.limits().max_texture_dimension_2d;
        if w == 0 || h == 0 || w > max || h > max {
            return Err(RenderError::BadSettings(format!(
                "image size {w} x {h}: each side must be in 1..={max}"
            )));
        }
        if !frame.camera.is_valid() {
            return Err(RenderError::BadSettings(format!(
                "camera {:?} does not define a view (eye and target apart, up not along \
                 the view, field of view in (0, 180) degrees)",
                frame.camera
            )));
        }
        let exposure = frame.exposure.unwrap_or(self.auto_exposure);
        if !(exposure.is_finite() && exposure > 0.0) {
            return Err(RenderError::BadSettings(format!(
                "exposure {exposure} must be positive"
            )));
        }
        if !(frame.surface_bias.is_finite() && frame.surface_bias >= 0.0) {
            return Err(RenderError::BadSettings(format!(
                "surface bias {} must be a non-negative distance",
                frame.surface_bias
            )));
        }
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let view_proj: Mat4 = frame.camera.view_proj(w as f32 / h as f32);
        let scene_scale = match frame.view {
            View::Lit => 1.0,
            View::Cells => 0.6,
            _ => 0.35,
        };
        let sun = match frame.sun {
            Some(sun) => {
                let d = sun.direction.normalize_or_zero();
                if d == Vec3::ZERO
                    || !sun.illuminance.is_finite()
                    || sun.illuminance.min_element() < 0.0
                {
                    return Err(RenderError::BadSettings(format!(
                        "sun {sun:?}: the direction must be non-zero and the illuminance finite \
                         and non-negative"
                    )));
                }
                Some((self.sun_view_proj(d, &frame.objects), d, sun.illuminance))
            }
            None => None,
        };
        let mut frame_data = [0u32; FRAME_FLOATS];
        for (i, v) in view_proj.to_cols_array().iter().enumerate() {
            frame_data[i] = v.to_bits();
        }
        if let Some(((sun_view_proj, texel), d, e)) = sun {
            for (i, v) in sun_view_proj.to_cols_array().iter().enumerate() {
                frame_data[28 + i] = v.to_bits();
            }
            for (i, v) in (-d).extend(1.0).to_array().iter().enumerate() {
                frame_data[44 + i] = v.to_bits();
            }
            for (i, v) in e.extend(texel).to_array().iter().enumerate() {
                frame_data[48 + i] = v.to_bits();
            }
        }
        for (i, v) in frame.camera.eye.extend(1.0).to_array().iter().enumerate() {
            frame_data[16 + i] = v.to_bits();
        }
        frame_data[20] = frame.mode.wgsl_index();
        let clamp = match frame.tone_map {
            ToneMap::Aces => 0.0,
            ToneMap::Clamp => 1.0,
        };
        for (i, v) in [exposure, frame.surface_bias, scene_scale, clamp]
            .iter()
            .enumerate()
        {
            frame_data[24 + i] = v.to_bits();
        }
        // One frame's uniforms as the bind group every draw of a pass shares.
        let frame_group = |label: &str, data: &[u32; FRAME_FLOATS]| {
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(data),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout: &self.frame_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffer.as_entire_binding(),
                }],
            })
        };
        // The shadow pass sees the frame from the sun.
        let shadow_frame_group = sun.is_some().then(|| {
            let mut shadow_frame = frame_data;
            shadow_frame[..16].copy_from_slice(&frame_data[28..44]);
            frame_group("shadow frame", &shadow_frame)
        });
        let frame_group = frame_group("frame", &frame_data);
        let shadow_side = if sun.is_some() { SHADOW_SIZE } else { 1 };
        let shadow_map = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow map"),
            size: wgpu::Extent3d {
                width: shadow_side,
                height: shadow_side,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let shadow_view = shadow_map.create_view(&Default::default());
        let shadow_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow map"),
            layout: &self.shadow_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&shadow_view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.shadow_sampler),
                },
            ],
        });

        // The layer's volume is at group 0.
        // The draws: (layer, pipeline, bind group, vertices, instances, casts a shadow).
        let mut draws: Vec<(
            usize,
            &wgpu::RenderPipeline,
            wgpu::BindGroup,
            u32,
            u32,
            bool,
        )> = Vec::new();
        let draw_group = |model: [f32; 4],
                          rotation: Quat,
                          kind: u32,
                          id: u32,
                          clip: (Vec3, Vec3),
                          k: Option<&[f32]>,
                          vertices: &wgpu::Buffer,
                          instances: &wgpu::Buffer| {
            let mut data = [0u32; DRAW_HEADER + 4 * DRAW_CONSTANTS];
            for i in 0..4 {
                data[i] = model[i].to_bits();
                data[8 + i] = rotation.to_array()[i].to_bits();
            }
            data[4] = kind;
            data[5] = id;
            for i in 0..3 {
                data[12 + i] = clip.0[i].to_bits();
                data[16 + i] = clip.1[i].to_bits();
            }
            if let Some(k) = k {
                for (i, v) in k.iter().take(4 * DRAW_CONSTANTS).enumerate() {
                    data[DRAW_HEADER + i] = v.to_bits();
                }
            }
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("draw"),
                contents: bytemuck::cast_slice(&data),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("draw"),
                layout: &self.draw_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: vertices.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: instances.as_entire_binding(),
                    },
                ],
            })
        };
        let identity = [0.0, 0.0, 0.0, 1.0];
        for (l, (layer, tile)) in self.layers.iter().zip(tiles).enumerate() {
            let clip = tile.clip();
            draws.push((
                l,
                &self.mesh_pipeline,
                draw_group(
                    identity,
                    Quat::IDENTITY,
                    SHADE_VOLUME_PER_PIXEL,
                    0,
                    clip,
                    None,
                    &self.scene.vertices,
                    &layer.probes,
                ),
                self.scene.count,
                1,
                l == 0,
            ));
            match frame.view {
                View::Probes | View::Validity => {
                    let kind = if matches!(frame.view, View::Probes) {
                        SHADE_PROBE_IRRADIANCE
                    } else {
                        SHADE_PROBE_FLAGS
                    };
                    draws.push((
                        l,
                        &self.probe_pipeline,
                        draw_group(
                            identity,
                            Quat::IDENTITY,
                            kind,
                            0,
                            UNCLIPPED,
                            None,
                            &self.probe_sphere.vertices,
                            &layer.probes,
                        ),
                        self.probe_sphere.count,
                        layer.probe_count,
                        false,
                    ));
                }
                View::Cells => draws.push((
                    l,
                    &self.line_pipeline,
                    draw_group(
                        identity,
                        Quat::IDENTITY,
                        SHADE_UNLIT,
                        0,
                        UNCLIPPED,
                        None,
                        &self.probe_sphere.vertices,
                        &layer.cells,
                    ),
                    layer.cell_vertices,
                    1,
                    false,
                )),
                View::Slice(slice) => {
                    // Each tile draws the plane over its own bounds, kept to its box; a
                    // tile the plane misses draws none (its bounds would move it).
                    let (lo, hi) = tile.volume.bounds();
                    let a = slice.axis.min(2);
                    let spans = tiles.len() == 1
                        || (slice.at >= tile.min[a]
                            && slice.at < tile.max[a]
                            && slice.at >= lo[a]
                            && slice.at <= hi[a]);
                    if spans {
                        let mesh = debug::slice_mesh(
                            tile.volume,
                            &slice,
                            frame.mode,
                            exposure,
                            frame.camera.eye,
                        );
                        let mesh = GpuMesh::new(device, &mesh, "slice");
                        draws.push((
                            l,
                            &self.mesh_pipeline,
                            draw_group(
                                identity,
                                Quat::IDENTITY,
                                SHADE_UNLIT,
                                0,
                                clip,
                                None,
                                &mesh.vertices,
                                &layer.probes,
                            ),
                            mesh.count,
                            1,
                            false,
                        ));
                    }
                }
                View::Lit => {}
            }
        }
        let rotator = irv_sh::ShRotator::new(3).expect("3 bands");
        for (k, object) in frame.objects.iter().enumerate() {
            if !object.position.is_finite() || !object.rotation.is_finite() {
                return Err(RenderError::BadSettings(format!(
                    "object {k} is at {} turned by {}, not a finite placement",
                    object.position, object.rotation
                )));
            }
            if let Some(t) = &object.transfer
                && t.len() != object.mesh.len() * 27
            {
                return Err(RenderError::BadSettings(format!(
                    "object {k} has {} transfer floats for {} vertices (27 each)",
                    t.len(),
                    object.mesh.len()
                )));
            }
            let mesh = GpuMesh::new(device, &object.mesh, "object");
            // PRT objects read their transfer vectors where other draws read instances.
            let transfer = match (&object.shading, &object.transfer) {
                (ObjectShading::Prt, Some(t)) if !t.is_empty() => {
                    // 7 vec4 per vertex: 27 floats and one of padding.
                    let mut padded = Vec::with_capacity(t.len() / 27 * 28);
                    for v in t.chunks_exact(27) {
                        padded.extend_from_slice(v);
                        padded.push(0.0);
                    }
                    Some(
                        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                            label: Some("transfer"),
                            contents: bytemuck::cast_slice(&padded),
                            usage: wgpu::BufferUsages::STORAGE,
                        }),
                    )
                }
                _ => None,
            };
            // Lit as a whole from the tile holding its centre (the one a
            // `VolumeSet` answers from there).
            let home = tiles
                .iter()
                .position(|t| t.holds(object.position))
                .unwrap_or(0);
            let volume = tiles[home].volume;
            // The object's lighting: from the volume at its centroid, or from the path.
            let path = irv_runtime::PathLighting::new(volume.file());
            let lighting = match (object.path_time, &path) {
                (None, _) => volume.object_lighting::<9>(object.position, frame.mode),
                (Some(t), Some(p)) if t.is_finite() => {
                    p.object_lighting::<9>(t, object.position - p.position(t))
                }
                (Some(t), Some(_)) => {
                    return Err(RenderError::BadSettings(format!(
                        "object {k}: path time {t} is not finite"
                    )));
                }
                (Some(_), None) => {
                    return Err(RenderError::BadSettings(format!(
                        "object {k} is lit from path samples, but the volume has none"
                    )));
                }
            };
            let (kind, constants) = match (object.shading, &transfer) {
                (ObjectShading::PerVertex, _) | (ObjectShading::Prt, None) => (
                    SHADE_OBJECT_PER_VERTEX,
                    Some(lighting.constants().to_floats().to_vec()),
                ),
                (ObjectShading::PerPixel, _) => (SHADE_VOLUME_PER_PIXEL, None),
                (ObjectShading::Prt, Some(_)) => {
                    let prt = irv_runtime::PrtLighting::new(
                        &lighting,
                        object.rotation,
                        object.position,
                        true,
                        &rotator,
                    )
                    .map_err(|e| RenderError::BadSettings(format!("object {k}: {e}")))?;
                    let c = prt.constants();
                    let floats: Vec<f32> =
                        c.sh.iter()
                            .chain(c.gradient.iter().flatten())
                            .chain([&c.centre])
                            .flatten()
                            .copied()
                            .collect();
                    (SHADE_OBJECT_PRT, Some(floats))
                }
            };
            let p = object.position;
            // Per pixel, like the scene, each tile shades the part in its box; otherwise
            // the object is drawn once, from its home tile.
            let passes: Vec<(usize, (Vec3, Vec3))> = if kind == SHADE_VOLUME_PER_PIXEL {
                tiles.iter().map(|t| t.clip()).enumerate().collect()
            } else {
                vec![(home, UNCLIPPED)]
            };
            for (pass, (l, clip)) in passes.into_iter().enumerate() {
                let first = pass == 0;
                draws.push((
                    l,
                    &self.mesh_pipeline,
                    draw_group(
                        [p.x, p.y, p.z, 1.0],
                        object.rotation.normalize(),
                        kind,
                        k as u32 + 1,
                        clip,
                        constants.as_deref(),
                        &mesh.vertices,
                        transfer.as_ref().unwrap_or(&self.layers[l].probes),
                    ),
                    mesh.count,
                    1,
                    first,
                ));
            }
        }

        let texture = |format, usage, what| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(what),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let copyable = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let display = match target {
            Some(_) => None,
            None => Some(texture(self.display_format, copyable, "display")),
        };
        let linear = texture(LINEAR_FORMAT, copyable, "linear");
        let depth = texture(
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
            "depth",
        );
        let own_view = display.as_ref().map(|t| t.create_view(&Default::default()));
        let display_view = target
            .or(own_view.as_ref())
            .expect("a target or a display texture of its own");
        let linear_view = linear.create_view(&Default::default());
        let depth_view = depth.create_view(&Default::default());
        let mut encoder = device.create_command_encoder(&Default::default());
        if let Some(shadow_frame_group) = &shadow_frame_group {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("irv shadow map"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &shadow_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.shadow_pipeline);
            pass.set_bind_group(0, &self.layers[0].volume.bind_group, &[]);
            pass.set_bind_group(1, shadow_frame_group, &[]);
            for (_, _, group, vertices, instances, casts) in &draws {
                if *casts && *vertices > 0 && *instances > 0 {
                    pass.set_bind_group(2, group, &[]);
                    pass.draw(0..*vertices, 0..*instances);
                }
            }
        }
        {
            let background = wgpu::Color {
                r: 0.02,
                g: 0.02,
                b: 0.025,
                a: 1.0,
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("irv frame"),
                color_attachments: &[
                    Some(wgpu::RenderPassColorAttachment {
                        view: display_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(background),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &linear_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(1, &frame_group, &[]);
            pass.set_bind_group(3, &shadow_group, &[]);
            let mut bound = None;
            for (layer, pipeline, group, vertices, instances, _) in &draws {
                if *vertices == 0 || *instances == 0 {
                    continue;
                }
                if bound != Some(*layer) {
                    pass.set_bind_group(0, &self.layers[*layer].volume.bind_group, &[]);
                    bound = Some(*layer);
                }
                pass.set_pipeline(pipeline);
                pass.set_bind_group(2, group, &[]);
                pass.draw(0..*vertices, 0..*instances);
            }
        }
        Ok(Recorded {
            encoder,
            display,
            linear,
            exposure,
            scope,
        })
    }

    /// Renders one frame and reads it back. `volume` must be the one the renderer was
    /// made with (objects' lighting and the slice are computed from it on the CPU).
    pub fn render(
        &self,
        gpu: &Gpu,
        volume: &Volume<'_>,
        frame: &FrameSettings<'_>,
    ) -> Result<Image, RenderError> {
        self.render_tiled(gpu, &[Tile::everywhere(volume)], frame)
    }

    /// [`render`](Self::render) for a renderer made by [`tiled`](Self::tiled): `tiles`
    /// are the ones it was made with, in the same order. Each tile draws the scene's
    /// points in its box; the depth test keeps the nearest, so the tiles together draw
    /// each pixel once. An object lit per vertex or by PRT is lit as a whole from the tile
    /// holding its centre.
    pub fn render_tiled(
        &self,
        gpu: &Gpu,
        tiles: &[Tile<'_>],
        frame: &FrameSettings<'_>,
    ) -> Result<Image, RenderError> {
        let bgra = match self.display_format {
            wgpu::TextureFormat::Rgba8UnormSrgb | wgpu::TextureFormat::Rgba8Unorm => false,
            wgpu::TextureFormat::Bgra8UnormSrgb | wgpu::TextureFormat::Bgra8Unorm => true,
            other => {
                return Err(RenderError::BadSettings(format!(
                    "render() reads back 8-bit RGBA or BGRA; this renderer draws {other:?}: \
                     use draw() into your own target"
                )));
            }
        };
        let Recorded {
            mut encoder,
            display,
            linear,
            exposure,
            scope,
        } = self.record(gpu, tiles, frame, None)?;
        let display = display.expect("record made the display target");
        let (w, h) = (frame.width, frame.height);
        let device = &gpu.device;
        let readback = |encoder: &mut wgpu::CommandEncoder, texture: &wgpu::Texture, bpp: u32| {
            let row = (w * bpp).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
                * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: (row * h) as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row),
                        rows_per_image: Some(h),
                    },
                },
                wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
            );
            (buffer, row)
        };
        let (display_buf, display_row) = readback(&mut encoder, &display, 4);
        let (linear_buf, linear_row) = readback(&mut encoder, &linear, 16);
        gpu.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        let read = |buffer: &wgpu::Buffer, row: u32, bpp: u32| -> Result<Vec<u8>, RenderError> {
            let slice = buffer.slice(..);
            let (tx, rx) = std::sync::mpsc::channel();
            slice.map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
            device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| RenderError::Gpu(e.to_string()))?;
            rx.recv()
                .map_err(|e| RenderError::Gpu(e.to_string()))?
                .map_err(|e| RenderError::Gpu(e.to_string()))?;
            let view = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Gpu(e.to_string()))?;
            let mut out = Vec::with_capacity((w * h * bpp) as usize);
            for y in 0..h as usize {
                let start = y * row as usize;
                out.extend_from_slice(&view[start..start + (w * bpp) as usize]);
            }
            Ok(out)
        };
        let mut rgba8 = read(&display_buf, display_row, 4)?;
        if bgra {
            rgba8.chunks_exact_mut(4).for_each(|p| p.swap(0, 2));
        }
        let linear_bytes = read(&linear_buf, linear_row, 16)?;
        let float = |b: &[u8]| f32::from_ne_bytes([b[0], b[1], b[2], b[3]]);
        let linear = linear_bytes
            .chunks_exact(16)
            .map(|c| {
                [
                    float(&c[0..4]),
                    float(&c[4..8]),
                    float(&c[8..12]),
                    float(&c[12..16]),
                ]
            })
            .collect();
        Ok(Image {
            width: w,
            height: h,
            rgba8,
            linear,
            exposure,
        })
    }
}
