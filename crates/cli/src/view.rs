//! `irv view`: a window onto a baked volume lighting its scene, with an orbit camera, a
//! sphere (or mesh) moving along a path, and keys for the debug views and interpolation
//! modes. The frames are the ones `irv render` writes, drawn into the window's surface.
//!
//! The key handling ([`Action`], [`ViewerState`]) knows nothing of winit, so that it can
//! be tested and scripted (`--keys`, `--frames`, `--screenshot`) the same way.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use irv_render::wgpu;
use irv_render::{Camera, FrameSettings, Gpu, Mesh, Object, ObjectShading, Renderer};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::{Quat, Vec3};
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use crate::show::{ShadingArg, ShowArgs, ViewKind, check_size, parse_camera, slice};

/// Arguments of `irv view`.
#[derive(clap::Args)]
pub(crate) struct ViewArgs {
    #[command(flatten)]
    show: ShowArgs,
    /// Window width (physical pixels).
    #[arg(long, default_value_t = 960)]
    width: u32,
    /// Window height (physical pixels).
    #[arg(long, default_value_t = 720)]
    height: u32,
    /// Seconds for one way along the path.
    #[arg(long, default_value_t = 4.0)]
    path_seconds: f32,
    /// The sphere's radius (metres). Default: 6 % of the bounds' smallest side.
    #[arg(long)]
    object_radius: Option<f32>,
    /// Turn on the graphics API's validation layers.
    #[arg(long)]
    validation: bool,
    /// Scripted run: keys to press, one per frame from the first, comma-separated key
    /// names as H lists them (e.g. `3,m,m,space`).
    #[arg(long)]
    keys: Option<String>,
    /// Scripted run: close after this many frames, printing each frame's state as a JSON
    /// line; time advances 1/30 s per frame, so the run is repeatable.
    #[arg(long)]
    frames: Option<u32>,
    /// Write the last frame to this PNG when the window closes.
    #[arg(long)]
    screenshot: Option<PathBuf>,
}

/// What a key does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Action {
    Show(ViewKind),
    /// Next (+1) or previous (-1) interpolation mode.
    CycleMode(i32),
    ToggleShading,
    TogglePause,
    ToggleObject,
    /// Turn the orbit by (yaw, pitch) degrees.
    Orbit(f32, f32),
    /// Multiply the orbit distance.
    Zoom(f32),
    ResetCamera,
    /// Change exposure by this many stops.
    Exposure(f32),
    ExposureReset,
    CycleSliceAxis,
    /// Move the slice plane by this fraction of the bounds along its axis.
    MoveSlice(f32),
    Screenshot,
    Help,
    Quit,
}

/// The keys, by the names `--keys` takes, with what they do; `H` prints this.
const KEYS: &[(&str, Action, &str)] = &[
    ("1", Action::Show(ViewKind::Lit), "lit scene"),
    ("2", Action::Show(ViewKind::Probes), "probes"),
    ("3", Action::Show(ViewKind::Cells), "octree cells"),
    ("4", Action::Show(ViewKind::Validity), "probe validity"),
    ("5", Action::Show(ViewKind::Slice), "slice plane"),
    ("m", Action::CycleMode(1), "next interpolation mode"),
    ("M", Action::CycleMode(-1), "previous interpolation mode"),
    ("tab", Action::CycleMode(1), "next interpolation mode"),
    ("v", Action::ToggleShading, "object per vertex / per pixel"),
    ("space", Action::TogglePause, "pause / move the object"),
    ("o", Action::ToggleObject, "hide / show the object"),
    ("left", Action::Orbit(-10.0, 0.0), "orbit left"),
    ("right", Action::Orbit(10.0, 0.0), "orbit right"),
    ("up", Action::Orbit(0.0, 10.0), "orbit up"),
    ("down", Action::Orbit(0.0, -10.0), "orbit down"),
    ("pageup", Action::Zoom(0.8), "closer (or the mouse wheel)"),
    ("pagedown", Action::Zoom(1.25), "farther"),
    ("r", Action::ResetCamera, "reset the camera"),
    ("+", Action::Exposure(0.5), "half a stop brighter"),
    ("=", Action::Exposure(0.5), "half a stop brighter"),
    ("-", Action::Exposure(-0.5), "half a stop darker"),
    ("0", Action::ExposureReset, "starting exposure"),
    ("x", Action::CycleSliceAxis, "slice axis x / y / z"),
    ("]", Action::MoveSlice(0.05), "slice plane forward"),
    ("[", Action::MoveSlice(-0.05), "slice plane back"),
    ("p", Action::Screenshot, "screenshot irv-view-NNN.png"),
    ("h", Action::Help, "this help"),
    ("q", Action::Quit, "quit"),
    ("escape", Action::Quit, "quit"),
];

/// The action of the key called `name` (case matters: `m` and `M`).
pub(crate) fn action_for_key(name: &str) -> Option<Action> {
    KEYS.iter().find(|(k, ..)| *k == name).map(|&(_, a, _)| a)
}

fn help() -> String {
    let mut s = String::from("irv view keys (left-drag orbits, the wheel zooms):\n");
    for (k, _, what) in KEYS {
        let _ = writeln!(s, "  {k:<9} {what}");
    }
    s
}

/// An orbit camera: `distance` from `target`, turned by `yaw` about +y and `pitch` above
/// the horizontal (degrees).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Orbit {
    pub(crate) target: Vec3,
    pub(crate) yaw: f32,
    pub(crate) pitch: f32,
    pub(crate) distance: f32,
    pub(crate) fov_y_degrees: f32,
}

const MAX_PITCH: f32 = 85.0;

impl Orbit {
    /// The orbit whose camera is `c` (turning about `c.target`).
    pub(crate) fn from_camera(c: &Camera) -> Self {
        let d = c.eye - c.target;
        let distance = d.length().max(1e-3);
        Self {
            target: c.target,
            yaw: d.x.atan2(d.z).to_degrees(),
            pitch: (d.y / distance).clamp(-1.0, 1.0).asin().to_degrees(),
            distance,
            fov_y_degrees: c.fov_y_degrees,
        }
    }

    pub(crate) fn camera(&self) -> Camera {
        let (yaw, pitch) = (self.yaw.to_radians(), self.pitch.to_radians());
        let dir = Vec3::new(
            pitch.cos() * yaw.sin(),
            pitch.sin(),
            pitch.cos() * yaw.cos(),
        );
        Camera {
            fov_y_degrees: self.fov_y_degrees,
            ..Camera::look_at(self.target + self.distance * dir, self.target)
        }
    }

    fn turn(&mut self, yaw: f32, pitch: f32) {
        self.yaw = (self.yaw + yaw).rem_euclid(360.0);
        // Short of the pole, where the view would be along +y.
        self.pitch = (self.pitch + pitch).clamp(-MAX_PITCH, MAX_PITCH);
    }
}

/// Everything the keys change, and the moving object's place on its path.
#[derive(Clone, Debug)]
pub(crate) struct ViewerState {
    pub(crate) view: ViewKind,
    pub(crate) mode: Mode,
    pub(crate) shading: ObjectShading,
    pub(crate) orbit: Orbit,
    home: Orbit,
    /// Zoom limits (metres).
    distance_range: (f32, f32),
    pub(crate) path: (Vec3, Vec3),
    path_seconds: f32,
    /// Where along the path and back, in [0, 2): 0 → 1 out, 1 → 2 back.
    phase: f32,
    pub(crate) paused: bool,
    pub(crate) object_shown: bool,
    /// Stops relative to the starting exposure.
    pub(crate) exposure_stops: f32,
    pub(crate) slice_axis: usize,
    /// The slice plane's place along its axis, as a fraction of the bounds.
    pub(crate) slice_fraction: f32,
    bounds: (Vec3, Vec3),
}

impl ViewerState {
    pub(crate) fn new(camera: &Camera, bounds: (Vec3, Vec3), path: (Vec3, Vec3)) -> Self {
        let orbit = Orbit::from_camera(camera);
        let diagonal = (bounds.1 - bounds.0).length().max(1e-3);
        Self {
            view: ViewKind::Lit,
            mode: Mode::Trilinear,
            shading: ObjectShading::PerVertex,
            orbit,
            home: orbit,
            distance_range: (1e-3 * diagonal, 4.0 * diagonal),
            path,
            path_seconds: 4.0,
            phase: 0.0,
            paused: false,
            object_shown: true,
            exposure_stops: 0.0,
            slice_axis: 1,
            slice_fraction: 0.5,
            bounds,
        }
    }

    /// Applies `a`; returns `false` for the actions the window handles itself
    /// (screenshot, help, quit).
    pub(crate) fn apply(&mut self, a: Action) -> bool {
        match a {
            Action::Show(v) => self.view = v,
            Action::CycleMode(step) => {
                let k = Mode::ALL.iter().position(|&m| m == self.mode).unwrap_or(1) as i32;
                self.mode = Mode::ALL[(k + step).rem_euclid(Mode::ALL.len() as i32) as usize];
            }
            Action::ToggleShading => {
                self.shading = match self.shading {
                    ObjectShading::PerVertex => ObjectShading::PerPixel,
                    ObjectShading::PerPixel => ObjectShading::PerVertex,
                    // `irv view` has no PRT objects (`irv render --object-transfer` does).
                    ObjectShading::Prt => ObjectShading::PerPixel,
                }
            }
            Action::TogglePause => self.paused = !self.paused,
            Action::ToggleObject => self.object_shown = !self.object_shown,
            Action::Orbit(yaw, pitch) => self.orbit.turn(yaw, pitch),
            Action::Zoom(f) => {
                let (lo, hi) = self.distance_range;
                self.orbit.distance = (self.orbit.distance * f).clamp(lo, hi);
            }
            Action::ResetCamera => self.orbit = self.home,
            // Within ±20 stops: far enough to see anything, short of overflow.
            Action::Exposure(stops) => {
                self.exposure_stops = (self.exposure_stops + stops).clamp(-20.0, 20.0)
            }
            Action::ExposureReset => self.exposure_stops = 0.0,
            Action::CycleSliceAxis => self.slice_axis = (self.slice_axis + 1) % 3,
            Action::MoveSlice(f) => self.slice_fraction = (self.slice_fraction + f).clamp(0.0, 1.0),
            Action::Screenshot | Action::Help | Action::Quit => return false,
        }
        true
    }

    /// Moves the object `seconds` further along its path (unless paused).
    pub(crate) fn advance(&mut self, seconds: f32) {
        if !self.paused && self.path_seconds > 0.0 {
            self.phase = (self.phase + seconds / self.path_seconds).rem_euclid(2.0);
        }
    }

    pub(crate) fn object_position(&self) -> Vec3 {
        let t = if self.phase <= 1.0 {
            self.phase
        } else {
            2.0 - self.phase
        };
        self.path.0.lerp(self.path.1, t)
    }

    fn slice_at(&self) -> f32 {
        let (lo, hi) = (
            self.bounds.0[self.slice_axis],
            self.bounds.1[self.slice_axis],
        );
        lo + self.slice_fraction * (hi - lo)
    }

    /// This state's frame at `size`; `base_exposure` is what 0 stops stands for.
    pub(crate) fn frame<'r>(
        &self,
        size: (u32, u32),
        base_exposure: f32,
        object: &Object,
        reference: Option<(&'r Volume<'r>, f32)>,
        surface_bias: f32,
    ) -> FrameSettings<'r> {
        let view = self
            .view
            .view(|| slice(self.slice_axis, self.slice_at(), reference));
        let objects = if self.object_shown {
            vec![Object {
                position: self.object_position(),
                shading: self.shading,
                ..object.clone()
            }]
        } else {
            Vec::new()
        };
        FrameSettings {
            width: size.0,
            height: size.1,
            mode: self.mode,
            view,
            exposure: Some(base_exposure * self.exposure_stops.exp2()),
            objects,
            surface_bias,
            ..FrameSettings::new(self.orbit.camera())
        }
    }

    fn title(&self, base_exposure: f32) -> String {
        format!(
            "irv view — {} · {} · object {} · exposure {:.3} — H for help",
            self.view.name(),
            self.mode.name(),
            match self.shading {
                ObjectShading::PerVertex => "per vertex",
                ObjectShading::PerPixel => "per pixel",
                ObjectShading::Prt => "PRT",
            },
            base_exposure * self.exposure_stops.exp2()
        )
    }

    fn report(&self, frame: u32, size: (u32, u32), base_exposure: f32) -> serde_json::Value {
        let camera = self.orbit.camera();
        serde_json::json!({
            "frame": frame,
            "size": [size.0, size.1],
            "view": self.view.name(),
            "mode": self.mode.name(),
            "shading": match self.shading {
                ObjectShading::PerVertex => "vertex",
                ObjectShading::PerPixel => "pixel",
                ObjectShading::Prt => "prt",
            },
            "object": self.object_shown.then(|| self.object_position().to_array()),
            "eye": camera.eye.to_array(),
            "target": camera.target.to_array(),
            "fov": camera.fov_y_degrees,
            "exposure": base_exposure * self.exposure_stops.exp2(),
            "slice": [self.slice_axis, self.slice_at()],
        })
    }
}

/// The default path: through the bounds' centre along their longest horizontal side,
/// a little below the middle, from 10 % to 90 % of the way.
pub(crate) fn default_path(min: Vec3, max: Vec3) -> (Vec3, Vec3) {
    let e = max - min;
    let axis = if e.x >= e.z { Vec3::X } else { Vec3::Z };
    let c = 0.5 * (min + max) - Vec3::new(0.0, 0.2 * e.y, 0.0);
    let half = 0.4 * e.dot(axis);
    (c - half * axis, c + half * axis)
}

/// The window's device, surface and renderer, made once the event loop is running.
struct Graphics {
    window: Arc<Window>,
    gpu: Gpu,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    renderer: Renderer,
    /// For screenshots when the surface's format is not 8-bit RGBA or BGRA.
    readback: Option<Renderer>,
}

struct App<'a> {
    args: &'a ViewArgs,
    volume: &'a Volume<'a>,
    reference: Option<&'a Volume<'a>>,
    scene: &'a Mesh,
    object: Object,
    /// The sun the volume leaves to the renderer, unless `--no-sun`.
    sun: Option<irv_render::Sun>,
    state: ViewerState,
    base_exposure: Option<f32>,
    gfx: Option<Graphics>,
    script: VecDeque<Action>,
    frames_drawn: u32,
    last: Option<Instant>,
    drag: Option<PhysicalPosition<f64>>,
    cursor: PhysicalPosition<f64>,
    error: Option<anyhow::Error>,
}

/// Surface formats in order of preference: 8-bit sRGB (what `render` reads back), then
/// any sRGB, then whatever the surface offers first.
fn pick_format(formats: &[wgpu::TextureFormat]) -> Option<wgpu::TextureFormat> {
    let preferred = [
        wgpu::TextureFormat::Bgra8UnormSrgb,
        wgpu::TextureFormat::Rgba8UnormSrgb,
    ];
    preferred
        .into_iter()
        .find(|f| formats.contains(f))
        .or_else(|| formats.iter().copied().find(|f| f.is_srgb()))
        .or_else(|| formats.first().copied())
}

impl App<'_> {
    fn fail(&mut self, event_loop: &ActiveEventLoop, e: anyhow::Error) {
        self.error.get_or_insert(e);
        event_loop.exit();
    }

    fn create_graphics(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let attributes = Window::default_attributes()
            .with_title("irv view")
            .with_inner_size(PhysicalSize::new(self.args.width, self.args.height));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .context("cannot open a window")?,
        );
        let (mut gpu, surface) = Gpu::for_window(window.clone(), self.args.validation)?;
        let caps = gpu
            .surface_capabilities
            .take()
            .context("the device reported no surface capabilities")?;
        let format = pick_format(&caps.formats)
            .with_context(|| format!("the window surface offers no formats ({caps:?})"))?;
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: size.width.max(1),
            height: size.height.max(1),
            // Fifo is the one mode every surface supports; it paces frames to the display.
            present_mode: wgpu::PresentMode::Fifo,
            desired_maximum_frame_latency: 2,
            alpha_mode: wgpu::CompositeAlphaMode::Auto,
            view_formats: Vec::new(),
        };
        surface.configure(&gpu.device, &config);
        eprintln!(
            "view: {} ({:?}), surface {format:?}, {} × {}",
            gpu.adapter.name, gpu.adapter.device_type, config.width, config.height
        );
        let renderer = Renderer::with_format(&gpu, self.volume, self.scene, format)?;
        let base = self.base_exposure.unwrap_or(renderer.auto_exposure());
        self.base_exposure = Some(base);
        window.set_title(&self.state.title(base));
        window.request_redraw();
        self.gfx = Some(Graphics {
            window,
            gpu,
            surface,
            config,
            renderer,
            readback: None,
        });
        Ok(())
    }

    fn settings(&self, size: (u32, u32)) -> FrameSettings<'_> {
        let show = &self.args.show;
        let reference = self.reference.map(|r| (r, show.max_error));
        let base = self.base_exposure.unwrap_or(1.0);
        let mut frame = self
            .state
            .frame(size, base, &self.object, reference, show.surface_bias);
        frame.sun = self.sun;
        frame
    }

    /// Handles an action the state does not: screenshot, help, quit.
    fn act(&mut self, event_loop: &ActiveEventLoop, a: Action) -> Result<()> {
        if self.state.apply(a) {
            if let Some(g) = &self.gfx {
                g.window
                    .set_title(&self.state.title(self.base_exposure.unwrap_or(1.0)));
            }
            return Ok(());
        }
        match a {
            Action::Screenshot => {
                let path = next_free("irv-view", "png");
                self.screenshot(&path)?;
            }
            Action::Help => eprint!("{}", help()),
            Action::Quit => event_loop.exit(),
            _ => {}
        }
        Ok(())
    }

    /// Renders the current state at the window's size and writes it to `path`.
    fn screenshot(&mut self, path: &Path) -> Result<()> {
        let Some(g) = &self.gfx else {
            bail!("no window yet");
        };
        let size = (g.config.width, g.config.height);
        let readable = matches!(
            g.config.format,
            wgpu::TextureFormat::Bgra8UnormSrgb
                | wgpu::TextureFormat::Rgba8UnormSrgb
                | wgpu::TextureFormat::Bgra8Unorm
                | wgpu::TextureFormat::Rgba8Unorm
        );
        if !readable && g.readback.is_none() {
            let r = Renderer::new(&g.gpu, self.volume, self.scene)?;
            self.gfx.as_mut().expect("checked above").readback = Some(r);
        }
        let g = self.gfx.as_ref().expect("checked above");
        let renderer = g.readback.as_ref().unwrap_or(&g.renderer);
        let image = renderer.render(&g.gpu, self.volume, &self.settings(size))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        image.save_png(path)?;
        eprintln!("view: wrote {}", path.display());
        Ok(())
    }

    fn redraw(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let scripted = self.args.frames.is_some();
        if let Some(a) = self.script.pop_front() {
            self.act(event_loop, a)?;
        }
        // Scripted runs step a fixed 1/30 s so that they repeat exactly.
        let now = Instant::now();
        let dt = if scripted {
            1.0 / 30.0
        } else {
            self.last
                .map_or(0.0, |t| now.duration_since(t).as_secs_f32().min(0.1))
        };
        self.last = Some(now);
        if self.frames_drawn > 0 {
            self.state.advance(dt);
        }
        let Some(g) = &mut self.gfx else {
            return Ok(());
        };
        let texture = match g.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) => t,
            wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                g.surface.configure(&g.gpu.device, &g.config);
                g.window.request_redraw();
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                g.window.request_redraw();
                return Ok(());
            }
            other => bail!("cannot get the window's next frame: {other:?}"),
        };
        let target = texture
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        let g = self.gfx.as_ref().expect("checked above");
        let size = (g.config.width, g.config.height);
        let settings = self.settings(size);
        g.renderer.draw(&g.gpu, self.volume, &settings, &target)?;
        g.window.pre_present_notify();
        g.gpu.queue.present(texture);
        if scripted {
            let report =
                self.state
                    .report(self.frames_drawn, size, self.base_exposure.unwrap_or(1.0));
            println!("{report}");
        }
        self.frames_drawn += 1;
        if self.args.frames.is_some_and(|n| self.frames_drawn >= n) {
            self.finish(event_loop)?;
            return Ok(());
        }
        self.gfx
            .as_ref()
            .expect("checked above")
            .window
            .request_redraw();
        Ok(())
    }

    fn finish(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        if let Some(path) = self.args.screenshot.clone() {
            self.screenshot(&path)?;
        }
        event_loop.exit();
        Ok(())
    }
}

impl ApplicationHandler for App<'_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_none()
            && let Err(e) = self.create_graphics(event_loop)
        {
            self.fail(event_loop, e);
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let result = match event {
            WindowEvent::CloseRequested => {
                if self.args.screenshot.is_some() {
                    self.finish(event_loop)
                } else {
                    event_loop.exit();
                    Ok(())
                }
            }
            WindowEvent::Resized(size) => {
                if let Some(g) = &mut self.gfx
                    && size.width > 0
                    && size.height > 0
                {
                    g.config.width = size.width;
                    g.config.height = size.height;
                    g.surface.configure(&g.gpu.device, &g.config);
                    g.window.request_redraw();
                }
                Ok(())
            }
            WindowEvent::RedrawRequested => self.redraw(event_loop),
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                match key_name(&event.logical_key)
                    .as_deref()
                    .and_then(action_for_key)
                {
                    Some(a) => self.act(event_loop, a),
                    None => Ok(()),
                }
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.drag = (state == ElementState::Pressed).then_some(self.cursor);
                Ok(())
            }
            WindowEvent::CursorMoved { position, .. } => {
                self.cursor = position;
                if let Some(from) = self.drag.replace(position) {
                    let (dx, dy) = (position.x - from.x, position.y - from.y);
                    self.act(event_loop, Action::Orbit(-0.3 * dx as f32, 0.3 * dy as f32))
                } else {
                    Ok(())
                }
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                self.act(event_loop, Action::Zoom(0.9f32.powf(lines)))
            }
            _ => Ok(()),
        };
        if let Err(e) = result {
            self.fail(event_loop, e);
        }
    }
}

/// winit's key as `--keys` names it.
fn key_name(key: &Key) -> Option<String> {
    Some(match key {
        Key::Character(c) => c.to_string(),
        Key::Named(n) => match n {
            NamedKey::Space => "space",
            NamedKey::Tab => "tab",
            NamedKey::Escape => "escape",
            NamedKey::ArrowLeft => "left",
            NamedKey::ArrowRight => "right",
            NamedKey::ArrowUp => "up",
            NamedKey::ArrowDown => "down",
            NamedKey::PageUp => "pageup",
            NamedKey::PageDown => "pagedown",
            NamedKey::Home => "r",
            _ => return None,
        }
        .to_string(),
        _ => return None,
    })
}

/// `STEM-NNN.EXT` with the first number not taken in the working directory.
fn next_free(stem: &str, ext: &str) -> PathBuf {
    (0..)
        .map(|k| PathBuf::from(format!("{stem}-{k:03}.{ext}")))
        .find(|p| !p.exists())
        .expect("some name is free")
}

pub(crate) fn parse_keys(s: &str) -> Result<Vec<Action>> {
    s.split(',')
        .map(str::trim)
        .filter(|k| !k.is_empty())
        .map(|k| {
            action_for_key(k).with_context(|| {
                let names: Vec<&str> = KEYS.iter().map(|(k, ..)| *k).collect();
                format!("--keys: unknown key `{k}` (keys: {})", names.join(" "))
            })
        })
        .collect()
}

pub(crate) fn run(args: &ViewArgs) -> Result<()> {
    let show = &args.show;
    if args.frames == Some(0) {
        bail!("--frames must be at least 1");
    }
    check_size(args.width, args.height)?;
    if !(args.path_seconds.is_finite() && args.path_seconds > 0.0) {
        bail!("--path-seconds must be a positive number");
    }
    let script = args
        .keys
        .as_deref()
        .map(parse_keys)
        .transpose()?
        .unwrap_or_default();
    let loaded = show.load()?;
    let volume = loaded.volume()?;
    let reference = loaded.reference();
    let mesh = &loaded.mesh;
    let (min, max) = volume.bounds();
    let camera = match &show.camera {
        Some(c) => parse_camera(c)?,
        None => {
            // Orbit about the middle of the view rather than the far wall.
            let c = loaded.default_camera(&volume);
            Camera {
                target: c.eye + 0.5 * (c.target - c.eye),
                ..c
            }
        }
    };
    let path = match show.path()? {
        Some(p) => p,
        None => default_path(min, max),
    };
    let shading = match show.object_shading {
        ShadingArg::Vertex => ObjectShading::PerVertex,
        ShadingArg::Pixel => ObjectShading::PerPixel,
        ShadingArg::Prt => {
            bail!("irv view does not draw PRT objects yet; irv render --object-transfer does")
        }
    };
    let object = match &loaded.object_mesh {
        Some(m) => Object {
            mesh: m.clone(),
            position: path.0,
            rotation: Quat::IDENTITY,
            shading,
            transfer: None,
            path_time: None,
        },
        None => {
            let radius = args
                .object_radius
                .unwrap_or(0.06 * (max - min).min_element());
            if !(radius.is_finite() && radius > 0.0) {
                bail!("--object-radius must be a positive number");
            }
            Object::sphere(path.0, radius, shading)
        }
    };
    let mut state = ViewerState::new(&camera, (min, max), path);
    state.mode = show.mode;
    state.shading = shading;
    state.path_seconds = args.path_seconds;
    state.slice_axis = show.slice_axis.index();
    let event_loop = EventLoop::new().map_err(|e| {
        anyhow!(
            "irv view needs a display (X11 or Wayland) — {e} \
             For images without one, use `irv render`."
        )
    })?;
    if args.frames.is_none() {
        eprint!("{}", help());
    }
    let mut app = App {
        args,
        volume: &volume,
        reference: reference.as_ref(),
        scene: mesh,
        object,
        sun: (!show.no_sun).then(|| loaded.runtime_sun()).flatten(),
        state,
        base_exposure: show.exposure,
        gfx: None,
        script: script.into(),
        frames_drawn: 0,
        last: None,
        drag: None,
        cursor: PhysicalPosition::new(0.0, 0.0),
        error: None,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| anyhow!("window event loop: {e}"))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    if app.gfx.is_none() {
        bail!("the window never opened");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use irv_render::View;

    fn state() -> ViewerState {
        let cam = Camera::look_at(Vec3::new(0.0, 1.0, -3.0), Vec3::new(0.0, 1.0, 0.0));
        ViewerState::new(
            &cam,
            (Vec3::ZERO, Vec3::new(4.0, 2.0, 6.0)),
            (Vec3::new(0.0, 1.0, 0.0), Vec3::new(2.0, 1.0, 0.0)),
        )
    }

    #[test]
    fn orbit_round_trips_its_camera() {
        let cam = Camera::look_at(Vec3::new(1.0, 2.0, -3.0), Vec3::new(0.5, 1.0, 2.0));
        let back = Orbit::from_camera(&cam).camera();
        assert!((back.eye - cam.eye).length() < 1e-5, "{back:?} vs {cam:?}");
        assert_eq!(back.target, cam.target);
    }

    #[test]
    fn orbit_keeps_distance_and_stops_short_of_the_pole() {
        let mut s = state();
        let d = s.orbit.distance;
        for _ in 0..20 {
            s.apply(Action::Orbit(17.0, 10.0));
        }
        assert_eq!(s.orbit.pitch, MAX_PITCH);
        assert!(s.orbit.camera().is_valid());
        let c = s.orbit.camera();
        assert!(((c.eye - c.target).length() - d).abs() < 1e-4);
        s.apply(Action::ResetCamera);
        assert_eq!(s.orbit, s.home);
    }

    #[test]
    fn zoom_is_bounded() {
        let mut s = state();
        for _ in 0..200 {
            s.apply(Action::Zoom(0.5));
        }
        assert!(s.orbit.distance > 0.0 && s.orbit.camera().is_valid());
        for _ in 0..200 {
            s.apply(Action::Zoom(2.0));
        }
        assert!(s.orbit.distance <= 4.0 * Vec3::new(4.0, 2.0, 6.0).length() + 1e-3);
    }

    #[test]
    fn keys_cycle_modes_both_ways_and_switch_views() {
        let mut s = state();
        let mut seen = vec![s.mode];
        for _ in 0..4 {
            s.apply(action_for_key("m").unwrap());
            seen.push(s.mode);
        }
        seen.sort_by_key(|m| m.name());
        seen.dedup();
        assert_eq!(seen.len(), 5, "m visits every mode once");
        s.apply(action_for_key("m").unwrap());
        assert_eq!(s.mode, Mode::Trilinear, "and comes back");
        s.apply(action_for_key("M").unwrap());
        assert_eq!(s.mode, Mode::Nearest);
        for (key, view) in [
            ("1", ViewKind::Lit),
            ("2", ViewKind::Probes),
            ("3", ViewKind::Cells),
            ("4", ViewKind::Validity),
            ("5", ViewKind::Slice),
        ] {
            s.apply(action_for_key(key).unwrap());
            assert_eq!(s.view, view);
        }
        assert!(!s.apply(action_for_key("escape").unwrap()));
        assert!(action_for_key("k").is_none());
    }

    #[test]
    fn the_object_goes_along_its_path_and_back() {
        let mut s = state();
        assert_eq!(s.object_position(), s.path.0);
        s.advance(2.0); // half of the 4 s way out
        assert!((s.object_position() - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-5);
        s.advance(2.0);
        assert!((s.object_position() - s.path.1).length() < 1e-5);
        s.advance(3.0); // three quarters of the way back
        assert!((s.object_position() - Vec3::new(0.5, 1.0, 0.0)).length() < 1e-5);
        s.apply(Action::TogglePause);
        let p = s.object_position();
        s.advance(1.0);
        assert_eq!(s.object_position(), p, "paused");
    }

    #[test]
    fn exposure_and_slice_keys() {
        let mut s = state();
        s.apply(action_for_key("+").unwrap());
        s.apply(action_for_key("+").unwrap());
        let object = Object::sphere(Vec3::ZERO, 0.1, ObjectShading::PerVertex);
        let f = s.frame((64, 48), 0.5, &object, None, 0.02);
        assert!(
            (f.exposure.unwrap() - 1.0).abs() < 1e-6,
            "two half stops double"
        );
        s.apply(action_for_key("0").unwrap());
        assert_eq!(s.exposure_stops, 0.0);
        s.apply(action_for_key("5").unwrap());
        s.apply(action_for_key("x").unwrap());
        for _ in 0..30 {
            s.apply(action_for_key("]").unwrap());
        }
        match s.frame((64, 48), 0.5, &object, None, 0.02).view {
            View::Slice(sl) => {
                assert_eq!(sl.axis, 2);
                assert_eq!(sl.at, 6.0, "clamped to the bounds");
            }
            other => panic!("expected the slice, got {other:?}"),
        }
        s.apply(action_for_key("o").unwrap());
        assert!(
            s.frame((64, 48), 0.5, &object, None, 0.02)
                .objects
                .is_empty()
        );
    }

    #[test]
    fn scripts_name_keys_and_reject_unknown_ones() {
        let keys = parse_keys("3, m,space,,left").unwrap();
        assert_eq!(
            keys,
            vec![
                Action::Show(ViewKind::Cells),
                Action::CycleMode(1),
                Action::TogglePause,
                Action::Orbit(-10.0, 0.0)
            ]
        );
        let e = parse_keys("3,F13").unwrap_err().to_string();
        assert!(e.contains("`F13`") && e.contains("space"), "{e}");
    }

    #[test]
    fn window_keys_have_the_names_scripts_use() {
        let named = |n| key_name(&Key::Named(n));
        assert_eq!(named(NamedKey::ArrowLeft).as_deref(), Some("left"));
        assert_eq!(named(NamedKey::Space).as_deref(), Some("space"));
        assert_eq!(named(NamedKey::F13), None);
        let shifted = key_name(&Key::Character("M".into())).unwrap();
        assert_eq!(action_for_key(&shifted), Some(Action::CycleMode(-1)));
        // Every key in the help has an action, and every named key maps to one of them.
        for (k, a, _) in KEYS {
            assert_eq!(action_for_key(k), Some(*a));
        }
        for n in [
            NamedKey::Space,
            NamedKey::Tab,
            NamedKey::Escape,
            NamedKey::ArrowLeft,
            NamedKey::ArrowRight,
            NamedKey::ArrowUp,
            NamedKey::ArrowDown,
            NamedKey::PageUp,
            NamedKey::PageDown,
            NamedKey::Home,
        ] {
            assert!(action_for_key(&named(n).unwrap()).is_some(), "{n:?}");
        }
    }

    #[test]
    fn default_path_runs_along_the_longest_horizontal_side_inside_the_bounds() {
        let (min, max) = (Vec3::ZERO, Vec3::new(4.0, 2.0, 6.0));
        let (a, b) = default_path(min, max);
        assert_eq!(a.x, b.x);
        assert!((b.z - a.z - 4.8).abs() < 1e-5);
        for p in [a, b] {
            assert!(p.cmpge(min).all() && p.cmple(max).all());
        }
    }
}
