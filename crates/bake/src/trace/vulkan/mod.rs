//! The Vulkan compute backend's host side (ash): instance and device selection, the
//! Khronos validation layer with a debug messenger that records every message, buffers
//! uploaded through staging, compute pipelines from the SPIR-V `build.rs` makes from
//! `shaders/*.wgsl`, and dispatches split into batches with timestamps and a fence
//! timeout.
//!
//! Today it runs the BVH traversal kernel ([`GpuTracer::closest_hits`]), which the probe
//! integrator kernel builds on (issue 6).
//!
//! Device choice: discrete GPU, then integrated, then virtual, then CPU (lavapipe); a
//! name given in [`VulkanOptions::device`] picks the first device whose name contains it.

use std::ffi::{CStr, CString, c_void};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ash::vk;
use bytemuck::{Pod, Zeroable};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::{Bvh, Hit};
use crate::error::DeviceError;

mod backend;
mod layout;
pub use backend::VulkanBackend;

/// Most bands the Vulkan projection kernel accumulates (25 coefficients, L4).
pub const GPU_MAX_BANDS: u8 = 5;

/// SPIR-V of `shaders/bake_trace.wgsl` (compiled by naga in `build.rs`).
const BAKE_TRACE_SPV: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/bake_trace.spv"));

/// How a device is chosen and checked.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VulkanOptions {
    /// A substring of the device name to use (`None`: the best kind available).
    pub device: Option<String>,
    /// Enable `VK_LAYER_KHRONOS_validation` and record its messages (tests do; it is
    /// an error when the layer is missing).
    pub validation: bool,
    /// Testing aid: make probe dispatches fail as a lost device would.
    #[doc(hidden)]
    pub simulate_loss: Option<SimulatedLoss>,
}

/// Testing aid: when probe dispatches report `VK_ERROR_DEVICE_LOST`.
#[doc(hidden)]
#[derive(Clone, Debug, Default)]
pub struct SimulatedLoss {
    /// Dispatches left before one device is lost, shared by every device made from the
    /// same options (a recreated device carries on counting, so the loss happens once).
    pub countdown: Arc<AtomicU32>,
    /// Lose every device instead, each at its own `n`-th dispatch.
    pub every_device_at: Option<u32>,
}

/// The same simulation: one shared countdown and the same per-device rule.
impl PartialEq for SimulatedLoss {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.countdown, &other.countdown)
            && self.every_device_at == other.every_device_at
    }
}

/// What kind of device, best first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DeviceKind {
    /// A discrete GPU.
    Discrete,
    /// An integrated GPU.
    Integrated,
    /// A virtual GPU.
    Virtual,
    /// A CPU implementation (lavapipe).
    Cpu,
    /// Anything else.
    Other,
}

impl DeviceKind {
    fn from_vk(t: vk::PhysicalDeviceType) -> Self {
        match t {
            vk::PhysicalDeviceType::DISCRETE_GPU => Self::Discrete,
            vk::PhysicalDeviceType::INTEGRATED_GPU => Self::Integrated,
            vk::PhysicalDeviceType::VIRTUAL_GPU => Self::Virtual,
            vk::PhysicalDeviceType::CPU => Self::Cpu,
            _ => Self::Other,
        }
    }
}

/// A device as listed by [`Gpu::list`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DeviceInfo {
    /// The driver's name for it.
    pub name: String,
    /// Its kind.
    pub kind: DeviceKind,
}

/// Messages the validation layer (or the driver) reported: warnings and errors.
#[derive(Debug, Default)]
struct Messages {
    errors: Mutex<Vec<String>>,
}

unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    let bad = vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
        | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING;
    if severity.intersects(bad) && !user.is_null() && !data.is_null() {
        // SAFETY: `user` is the `Messages` the `Gpu` owns and outlives the messenger;
        // `data` is valid for the duration of the callback (Vulkan spec).
        let (messages, text) = unsafe {
            let messages = &*(user as *const Messages);
            let text = (*data).message_as_c_str().map_or_else(
                || "(no message)".to_owned(),
                |m| m.to_string_lossy().into_owned(),
            );
            (messages, text)
        };
        if let Ok(mut e) = messages.errors.lock() {
            e.push(format!("{severity:?}: {text}"));
        }
    }
    vk::FALSE
}

fn vk_err(stage: &'static str) -> impl Fn(vk::Result) -> BakeError {
    move |result| {
        if result == vk::Result::ERROR_DEVICE_LOST {
            BakeError::from(DeviceError::Lost { stage })
        } else {
            BakeError::from(DeviceError::Vulkan {
                stage,
                message: format!("{result:?}"),
            })
        }
    }
}

const VALIDATION: &CStr = c"VK_LAYER_KHRONOS_validation";

/// An instance, one device and its compute queue.
pub struct Gpu {
    // Nothing here is dropped by Rust; `Drop` destroys the handles. The entry keeps the
    // Vulkan loader library loaded while they live.
    _entry: ash::Entry,
    instance: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    messages: Box<Messages>,
    physical: vk::PhysicalDevice,
    device: ash::Device,
    queue: vk::Queue,
    pool: vk::CommandPool,
    memory: vk::PhysicalDeviceMemoryProperties,
    /// Nanoseconds per timestamp tick; `None` where the queue has no timestamps.
    timestamp_period: Option<f32>,
    info: DeviceInfo,
    simulate_loss: Option<SimulatedLoss>,
    dispatches: AtomicU32,
    lost: AtomicBool,
}

impl core::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Gpu")
            .field("device", &self.info)
            .finish_non_exhaustive()
    }
}

fn load_entry() -> Result<ash::Entry, BakeError> {
    // SAFETY: loading the Vulkan loader library runs its initialisers; the loader is
    // designed to be loaded this way.
    unsafe { ash::Entry::load() }.map_err(|e| {
        BakeError::from(DeviceError::Vulkan {
            stage: "loading the Vulkan library",
            message: e.to_string(),
        })
    })
}

fn create_instance(entry: &ash::Entry, validation: bool) -> Result<ash::Instance, BakeError> {
    if validation {
        // SAFETY: a plain query of the loader.
        let layers = unsafe { entry.enumerate_instance_layer_properties() }
            .map_err(vk_err("listing instance layers"))?;
        let found = layers
            .iter()
            .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION));
        if !found {
            return Err(BakeError::from(DeviceError::Vulkan {
                stage: "enabling validation",
                message:
                    "VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)"
                        .into(),
            }));
        }
    }
    let app = vk::ApplicationInfo::default()
        .application_name(c"irv-bake")
        .api_version(vk::API_VERSION_1_1);
    let layers = [VALIDATION.as_ptr()];
    let extensions = [ash::ext::debug_utils::NAME.as_ptr()];
    let mut info = vk::InstanceCreateInfo::default().application_info(&app);
    if validation {
        info = info
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
    }
    // SAFETY: `info` and what it points to live across the call.
    unsafe { entry.create_instance(&info, None) }.map_err(vk_err("creating the instance"))
}

fn devices(
    instance: &ash::Instance,
) -> Result<Vec<(vk::PhysicalDevice, DeviceInfo, u32)>, BakeError> {
    // SAFETY: plain queries on a live instance.
    let physical =
        unsafe { instance.enumerate_physical_devices() }.map_err(vk_err("listing devices"))?;
    let mut out = Vec::new();
    for pd in physical {
        // SAFETY: as above.
        let (props, families) = unsafe {
            (
                instance.get_physical_device_properties(pd),
                instance.get_physical_device_queue_family_properties(pd),
            )
        };
        let Some(family) = families
            .iter()
            .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
        else {
            continue;
        };
        let name = props.device_name_as_c_str().map_or_else(
            |_| "(unnamed)".to_owned(),
            |n| n.to_string_lossy().into_owned(),
        );
        out.push((
            pd,
            DeviceInfo {
                name,
                kind: DeviceKind::from_vk(props.device_type),
            },
            family as u32,
        ));
    }
    Ok(out)
}

/// The first device whose name contains `want`, or the best kind (stable among equals).
fn pick<T>(
    mut list: Vec<T>,
    info: impl Fn(&T) -> &DeviceInfo,
    want: Option<&str>,
) -> Result<T, BakeError> {
    list.sort_by_key(|d| info(d).kind);
    let found = match want {
        Some(w) => list.into_iter().find(|d| info(d).name.contains(w)),
        None => list.into_iter().next(),
    };
    found.ok_or_else(|| {
        BakeError::from(DeviceError::Vulkan {
            stage: "choosing a device",
            message: match want {
                Some(w) => format!("no Vulkan device's name contains {w:?}"),
                None => "no Vulkan device with a compute queue".into(),
            },
        })
    })
}

impl Gpu {
    /// The device [`Gpu::new`] would open for `options`, without opening it.
    pub fn find(options: &VulkanOptions) -> Result<DeviceInfo, BakeError> {
        pick(Self::list()?, |d| d, options.device.as_deref())
    }

    /// The devices with a compute queue, best kind first.
    pub fn list() -> Result<Vec<DeviceInfo>, BakeError> {
        let entry = load_entry()?;
        let instance = create_instance(&entry, false)?;
        let list = devices(&instance);
        // SAFETY: nothing created from the instance is alive.
        unsafe { instance.destroy_instance(None) };
        let mut list: Vec<DeviceInfo> = list?.into_iter().map(|d| d.1).collect();
        list.sort_by_key(|d| d.kind);
        Ok(list)
    }

    /// Opens the device `options` ask for.
    pub fn new(options: &VulkanOptions) -> Result<Self, BakeError> {
        let entry = load_entry()?;
        let instance = create_instance(&entry, options.validation)?;
        let messages = Box::<Messages>::default();
        let mut gpu_debug = None;
        if options.validation {
            let du = ash::ext::debug_utils::Instance::new(&entry, &instance);
            let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                        | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(on_message))
                .user_data(&*messages as *const Messages as *mut c_void);
            // SAFETY: `messages` is boxed (stable address) and owned by the `Gpu`, which
            // destroys the messenger before dropping it.
            match unsafe { du.create_debug_utils_messenger(&info, None) } {
                Ok(m) => gpu_debug = Some((du, m)),
                Err(e) => {
                    // SAFETY: nothing else was created from the instance.
                    unsafe { instance.destroy_instance(None) };
                    return Err(vk_err("creating the debug messenger")(e));
                }
            }
        }
        let chosen =
            devices(&instance).and_then(|list| pick(list, |d| &d.1, options.device.as_deref()));
        let (physical, info, family) = match chosen {
            Ok(c) => c,
            Err(e) => {
                // SAFETY: destroy in reverse order of creation; nothing else exists.
                unsafe {
                    if let Some((du, m)) = &gpu_debug {
                        du.destroy_debug_utils_messenger(*m, None);
                    }
                    instance.destroy_instance(None);
                }
                return Err(e);
            }
        };
        let priorities = [1.0f32];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        let device_info = vk::DeviceCreateInfo::default().queue_create_infos(&queue_info);
        // SAFETY: `physical` came from this instance; the create info lives across the call.
        let device = match unsafe { instance.create_device(physical, &device_info, None) } {
            Ok(d) => d,
            Err(e) => {
                // SAFETY: as above.
                unsafe {
                    if let Some((du, m)) = &gpu_debug {
                        du.destroy_debug_utils_messenger(*m, None);
                    }
                    instance.destroy_instance(None);
                }
                return Err(vk_err("creating the device")(e));
            }
        };
        // SAFETY: queue 0 of `family` was requested above; the rest are plain queries.
        let (queue, memory, props, families) = unsafe {
            (
                device.get_device_queue(family, 0),
                instance.get_physical_device_memory_properties(physical),
                instance.get_physical_device_properties(physical),
                instance.get_physical_device_queue_family_properties(physical),
            )
        };
        let timestamp_period = (families[family as usize].timestamp_valid_bits > 0
            && props.limits.timestamp_period > 0.0)
            .then_some(props.limits.timestamp_period);
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        let mut gpu = Self {
            _entry: entry,
            instance,
            debug: gpu_debug,
            messages,
            physical,
            device,
            queue,
            pool: vk::CommandPool::null(),
            memory,
            timestamp_period,
            info,
            simulate_loss: options.simulate_loss.clone(),
            dispatches: AtomicU32::new(0),
            lost: AtomicBool::new(false),
        };
        // SAFETY: a live device; the pool is destroyed in `Drop`.
        gpu.pool = unsafe { gpu.device.create_command_pool(&pool_info, None) }
            .map_err(vk_err("creating the command pool"))?;
        Ok(gpu)
    }

    /// The device in use.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// Before a probe dispatch: whether the device is (or, simulated, just became) lost.
    fn check_lost(&self) -> Result<(), BakeError> {
        let n = self.dispatches.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(sim) = &self.simulate_loss {
            let lose = match sim.every_device_at {
                Some(at) => n >= at,
                None => {
                    sim.countdown
                        .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |c| c.checked_sub(1))
                        == Ok(1)
                }
            };
            if lose {
                self.lost.store(true, Ordering::Relaxed);
            }
        }
        if self.lost.load(Ordering::Relaxed) {
            return Err(BakeError::from(DeviceError::Lost {
                stage: "dispatching probes (simulated)",
            }));
        }
        Ok(())
    }

    /// Every warning and error the validation layer reported so far.
    pub fn validation_messages(&self) -> Vec<String> {
        self.messages
            .errors
            .lock()
            .map(|e| e.clone())
            .unwrap_or_default()
    }

    /// Sends an error-severity message through the debug-utils messenger, as the
    /// validation layer would: the canary that shows messages are being recorded (tests
    /// use it; a message then appears in [`validation_messages`](Self::validation_messages)).
    /// Without validation this does nothing.
    pub fn inject_test_message(&self) {
        if let Some((du, _)) = &self.debug {
            let data = vk::DebugUtilsMessengerCallbackDataEXT::default()
                .message(c"irv canary: an injected validation-severity message");
            // SAFETY: a live instance with the debug-utils extension enabled; `data`
            // lives across the call.
            unsafe {
                du.submit_debug_utils_message(
                    vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                    vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION,
                    &data,
                )
            };
        }
    }

    fn memory_type(&self, bits: u32, want: vk::MemoryPropertyFlags) -> Option<u32> {
        (0..self.memory.memory_type_count).find(|&i| {
            bits & (1 << i) != 0
                && self.memory.memory_types[i as usize]
                    .property_flags
                    .contains(want)
        })
    }

    fn buffer(
        &self,
        size: u64,
        usage: vk::BufferUsageFlags,
        host: bool,
    ) -> Result<Buffer, BakeError> {
        let size = size.max(16);
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: a live device; the buffer and memory are freed by `Buffer::destroy`.
        unsafe {
            let buffer = self
                .device
                .create_buffer(&info, None)
                .map_err(vk_err("creating a buffer"))?;
            let req = self.device.get_buffer_memory_requirements(buffer);
            let flags = if host {
                vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT
            } else {
                vk::MemoryPropertyFlags::DEVICE_LOCAL
            };
            let Some(index) = self.memory_type(req.memory_type_bits, flags).or_else(|| {
                (!host)
                    .then(|| {
                        self.memory_type(req.memory_type_bits, vk::MemoryPropertyFlags::empty())
                    })
                    .flatten()
            }) else {
                self.device.destroy_buffer(buffer, None);
                return Err(BakeError::from(DeviceError::Vulkan {
                    stage: "allocating buffer memory",
                    message: format!("no memory type with {flags:?}"),
                }));
            };
            let alloc = vk::MemoryAllocateInfo::default()
                .allocation_size(req.size)
                .memory_type_index(index);
            let memory = match self.device.allocate_memory(&alloc, None) {
                Ok(m) => m,
                Err(e) => {
                    self.device.destroy_buffer(buffer, None);
                    return Err(vk_err("allocating buffer memory")(e));
                }
            };
            if let Err(e) = self.device.bind_buffer_memory(buffer, memory, 0) {
                self.device.destroy_buffer(buffer, None);
                self.device.free_memory(memory, None);
                return Err(vk_err("binding buffer memory")(e));
            }
            Ok(Buffer {
                buffer,
                memory,
                size,
            })
        }
    }

    fn write_host(&self, b: &Buffer, bytes: &[u8]) -> Result<(), BakeError> {
        debug_assert!(bytes.len() as u64 <= b.size);
        // SAFETY: `b` is host-visible and coherent, at least `bytes.len()` long, and not
        // in use by the device (every submission is waited for).
        unsafe {
            let ptr = self
                .device
                .map_memory(b.memory, 0, b.size, vk::MemoryMapFlags::empty())
                .map_err(vk_err("mapping memory"))?;
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), ptr.cast::<u8>(), bytes.len());
            self.device.unmap_memory(b.memory);
        }
        Ok(())
    }

    fn read_host(&self, b: &Buffer, out: &mut [u8]) -> Result<(), BakeError> {
        debug_assert!(out.len() as u64 <= b.size);
        // SAFETY: as `write_host`, reading.
        unsafe {
            let ptr = self
                .device
                .map_memory(b.memory, 0, b.size, vk::MemoryMapFlags::empty())
                .map_err(vk_err("mapping memory"))?;
            std::ptr::copy_nonoverlapping(ptr.cast::<u8>(), out.as_mut_ptr(), out.len());
            self.device.unmap_memory(b.memory);
        }
        Ok(())
    }

    /// Records commands into a fresh command buffer, submits them and waits at most
    /// `timeout` for them to finish.
    fn submit(
        &self,
        timeout: Duration,
        record: impl FnOnce(vk::CommandBuffer),
    ) -> Result<(), BakeError> {
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: a live pool and device; the command buffer and fence are freed below
        // on every path, after the fence has signalled or the wait failed.
        unsafe {
            let cmd = self
                .device
                .allocate_command_buffers(&alloc)
                .map_err(vk_err("allocating a command buffer"))?[0];
            let fence = match self
                .device
                .create_fence(&vk::FenceCreateInfo::default(), None)
            {
                Ok(f) => f,
                Err(e) => {
                    self.device.free_command_buffers(self.pool, &[cmd]);
                    return Err(vk_err("creating a fence")(e));
                }
            };
            let result = (|| {
                self.device
                    .begin_command_buffer(
                        cmd,
                        &vk::CommandBufferBeginInfo::default()
                            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                    )
                    .map_err(vk_err("recording commands"))?;
                record(cmd);
                self.device
                    .end_command_buffer(cmd)
                    .map_err(vk_err("recording commands"))?;
                let cmds = [cmd];
                let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
                self.device
                    .queue_submit(self.queue, &submit, fence)
                    .map_err(vk_err("submitting work"))?;
                match self
                    .device
                    .wait_for_fences(&[fence], true, timeout.as_nanos() as u64)
                {
                    Ok(()) => Ok(()),
                    Err(vk::Result::TIMEOUT) => Err(BakeError::from(DeviceError::Lost {
                        stage: "waiting for a dispatch (timed out)",
                    })),
                    Err(e) => Err(vk_err("waiting for a dispatch")(e)),
                }
            })();
            if result.is_err() {
                // Nothing may still use the command buffer when it is freed.
                let _ = self.device.device_wait_idle();
            }
            self.device.destroy_fence(fence, None);
            self.device.free_command_buffers(self.pool, &[cmd]);
            result
        }
    }

    /// A global memory dependency: earlier commands' `src` accesses happen before later
    /// commands' `dst` accesses (covers work from earlier submissions too).
    fn barrier(
        &self,
        cmd: vk::CommandBuffer,
        (src_stage, src): (vk::PipelineStageFlags, vk::AccessFlags),
        (dst_stage, dst): (vk::PipelineStageFlags, vk::AccessFlags),
    ) {
        let b = [vk::MemoryBarrier::default()
            .src_access_mask(src)
            .dst_access_mask(dst)];
        // SAFETY: recording into a command buffer in the recording state.
        unsafe {
            self.device.cmd_pipeline_barrier(
                cmd,
                src_stage,
                dst_stage,
                vk::DependencyFlags::empty(),
                &b,
                &[],
                &[],
            )
        };
    }

    /// Copies `bytes` of device buffer `src` into host-visible `dst` after every earlier
    /// dispatch, and reads them into `out`.
    fn download(&self, src: &Buffer, dst: &Buffer, out: &mut [u8]) -> Result<(), BakeError> {
        self.submit(Duration::from_secs(10), |cmd| {
            let copy = [vk::BufferCopy::default().size(out.len() as u64)];
            self.barrier(
                cmd,
                (
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::AccessFlags::SHADER_WRITE,
                ),
                (
                    vk::PipelineStageFlags::TRANSFER,
                    vk::AccessFlags::TRANSFER_READ,
                ),
            );
            // SAFETY: both buffers are live and at least `out.len()` long.
            unsafe {
                self.device
                    .cmd_copy_buffer(cmd, src.buffer, dst.buffer, &copy)
            };
            self.barrier(
                cmd,
                (
                    vk::PipelineStageFlags::TRANSFER,
                    vk::AccessFlags::TRANSFER_WRITE,
                ),
                (vk::PipelineStageFlags::HOST, vk::AccessFlags::HOST_READ),
            );
        })?;
        self.read_host(dst, out)
    }

    /// A device-local storage buffer holding `bytes`, uploaded through a staging buffer.
    fn upload(&self, bytes: &[u8], usage: vk::BufferUsageFlags) -> Result<Buffer, BakeError> {
        let size = bytes.len() as u64;
        let staging = self.buffer(size, vk::BufferUsageFlags::TRANSFER_SRC, true)?;
        let result = (|| {
            self.write_host(&staging, bytes)?;
            let dst = self.buffer(size, usage | vk::BufferUsageFlags::TRANSFER_DST, false)?;
            let copy = [vk::BufferCopy::default().size(staging.size.min(dst.size))];
            let r = self.submit(Duration::from_secs(10), |cmd| {
                // SAFETY: both buffers are live and large enough; recording only.
                unsafe {
                    self.device
                        .cmd_copy_buffer(cmd, staging.buffer, dst.buffer, &copy)
                };
            });
            match r {
                Ok(()) => Ok(dst),
                Err(e) => {
                    dst.destroy(&self.device);
                    Err(e)
                }
            }
        })();
        staging.destroy(&self.device);
        result
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // SAFETY: reverse order of creation, after the device is idle; nothing created
        // from these handles outlives the `Gpu` (buffers and pipelines are destroyed by
        // their owners, which borrow it).
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_command_pool(self.pool, None);
            self.device.destroy_device(None);
            if let Some((du, m)) = &self.debug {
                du.destroy_debug_utils_messenger(*m, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// A buffer and its memory (destroyed explicitly: it needs the device).
struct Buffer {
    buffer: vk::Buffer,
    memory: vk::DeviceMemory,
    size: u64,
}

impl Buffer {
    fn destroy(&self, device: &ash::Device) {
        // SAFETY: the device is idle with respect to this buffer (every submission is
        // waited for) and the handles are not used again.
        unsafe {
            device.destroy_buffer(self.buffer, None);
            device.free_memory(self.memory, None);
        }
    }
}

/// A compute pipeline over `bindings` descriptors: binding 0 a uniform buffer, the rest
/// storage buffers.
struct Kernel {
    set_layout: vk::DescriptorSetLayout,
    layout: vk::PipelineLayout,
    pipeline: vk::Pipeline,
    pool: vk::DescriptorPool,
    set: vk::DescriptorSet,
}

impl Kernel {
    fn new(gpu: &Gpu, spirv: &[u8], bindings: u32) -> Result<Self, BakeError> {
        let words = ash::util::read_spv(&mut std::io::Cursor::new(spirv)).map_err(|e| {
            BakeError::from(DeviceError::Vulkan {
                stage: "reading SPIR-V",
                message: e.to_string(),
            })
        })?;
        let d = &gpu.device;
        let binding_info: Vec<_> = (0..bindings)
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(if b == 0 {
                        vk::DescriptorType::UNIFORM_BUFFER
                    } else {
                        vk::DescriptorType::STORAGE_BUFFER
                    })
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let entry = CString::new("main").expect("no NUL");
        // SAFETY: a live device; every object is destroyed by `Kernel::destroy` (or here
        // on failure, in reverse order).
        unsafe {
            let set_layout = d
                .create_descriptor_set_layout(
                    &vk::DescriptorSetLayoutCreateInfo::default().bindings(&binding_info),
                    None,
                )
                .map_err(vk_err("creating a descriptor set layout"))?;
            let layouts = [set_layout];
            let layout = match d.create_pipeline_layout(
                &vk::PipelineLayoutCreateInfo::default().set_layouts(&layouts),
                None,
            ) {
                Ok(l) => l,
                Err(e) => {
                    d.destroy_descriptor_set_layout(set_layout, None);
                    return Err(vk_err("creating a pipeline layout")(e));
                }
            };
            let module = match d
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)
            {
                Ok(m) => m,
                Err(e) => {
                    d.destroy_pipeline_layout(layout, None);
                    d.destroy_descriptor_set_layout(set_layout, None);
                    return Err(vk_err("creating a shader module")(e));
                }
            };
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(&entry);
            let info = [vk::ComputePipelineCreateInfo::default()
                .stage(stage)
                .layout(layout)];
            let pipeline = d.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            d.destroy_shader_module(module, None);
            let pipeline = match pipeline {
                Ok(p) => p[0],
                Err((_, e)) => {
                    d.destroy_pipeline_layout(layout, None);
                    d.destroy_descriptor_set_layout(set_layout, None);
                    return Err(vk_err("creating the compute pipeline")(e));
                }
            };
            let sizes = [
                vk::DescriptorPoolSize::default()
                    .ty(vk::DescriptorType::UNIFORM_BUFFER)
                    .descriptor_count(1),
                vk::DescriptorPoolSize::default()
                    .ty(vk::DescriptorType::STORAGE_BUFFER)
                    .descriptor_count(bindings.saturating_sub(1).max(1)),
            ];
            let kernel = |pool, set| Self {
                set_layout,
                layout,
                pipeline,
                pool,
                set,
            };
            let pool = match d.create_descriptor_pool(
                &vk::DescriptorPoolCreateInfo::default()
                    .max_sets(1)
                    .pool_sizes(&sizes),
                None,
            ) {
                Ok(p) => p,
                Err(e) => {
                    kernel(vk::DescriptorPool::null(), vk::DescriptorSet::null()).destroy(gpu);
                    return Err(vk_err("creating a descriptor pool")(e));
                }
            };
            match d.allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default()
                    .descriptor_pool(pool)
                    .set_layouts(&layouts),
            ) {
                Ok(sets) => Ok(kernel(pool, sets[0])),
                Err(e) => {
                    kernel(pool, vk::DescriptorSet::null()).destroy(gpu);
                    Err(vk_err("allocating a descriptor set")(e))
                }
            }
        }
    }

    /// One dispatch of `groups` workgroups in its own submission, after every earlier
    /// upload and dispatch, timed by `timer`; waits at most `timeout`. Returns the device
    /// time where timestamps exist.
    fn dispatch(
        &self,
        gpu: &Gpu,
        timer: &Timer,
        groups: u32,
        timeout: Duration,
    ) -> Result<Option<Duration>, BakeError> {
        gpu.submit(timeout, |cmd| {
            // Uploads (transfer writes) and earlier dispatches happen before this
            // dispatch's reads and writes.
            gpu.barrier(
                cmd,
                (
                    vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::AccessFlags::TRANSFER_WRITE | vk::AccessFlags::SHADER_WRITE,
                ),
                (
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
                ),
            );
            timer.start(cmd);
            // SAFETY: recording into a live command buffer with live objects.
            unsafe {
                gpu.device
                    .cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, self.pipeline);
                gpu.device.cmd_bind_descriptor_sets(
                    cmd,
                    vk::PipelineBindPoint::COMPUTE,
                    self.layout,
                    0,
                    &[self.set],
                    &[],
                );
                gpu.device.cmd_dispatch(cmd, groups, 1, 1);
            }
            timer.stop(cmd);
        })?;
        Ok(timer.elapsed())
    }

    /// Points the descriptors at `buffers` (binding `i` = `buffers[i]`).
    fn bind(&self, gpu: &Gpu, buffers: &[&Buffer]) {
        let infos: Vec<[vk::DescriptorBufferInfo; 1]> = buffers
            .iter()
            .map(|b| {
                [vk::DescriptorBufferInfo::default()
                    .buffer(b.buffer)
                    .range(vk::WHOLE_SIZE)]
            })
            .collect();
        let writes: Vec<_> = infos
            .iter()
            .enumerate()
            .map(|(i, info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(self.set)
                    .dst_binding(i as u32)
                    .descriptor_type(if i == 0 {
                        vk::DescriptorType::UNIFORM_BUFFER
                    } else {
                        vk::DescriptorType::STORAGE_BUFFER
                    })
                    .buffer_info(info)
            })
            .collect();
        // SAFETY: the set is not in use by the device (every submission is waited for).
        unsafe { gpu.device.update_descriptor_sets(&writes, &[]) };
    }

    fn destroy(&self, gpu: &Gpu) {
        let d = &gpu.device;
        // SAFETY: not in use (every submission is waited for); null handles are ignored.
        unsafe {
            d.destroy_descriptor_pool(self.pool, None);
            d.destroy_pipeline(self.pipeline, None);
            d.destroy_pipeline_layout(self.layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// Two timestamp queries around a dispatch (a no-op where the queue has none).
struct Timer {
    pool: vk::QueryPool,
    period_ns: Option<f32>,
    device: ash::Device,
}

impl Timer {
    fn new(gpu: &Gpu) -> Result<Self, BakeError> {
        let mut pool = vk::QueryPool::null();
        if gpu.timestamp_period.is_some() {
            let info = vk::QueryPoolCreateInfo::default()
                .query_type(vk::QueryType::TIMESTAMP)
                .query_count(2);
            // SAFETY: a live device; destroyed by `destroy`.
            pool = unsafe { gpu.device.create_query_pool(&info, None) }
                .map_err(vk_err("creating a timestamp query pool"))?;
        }
        Ok(Self {
            pool,
            period_ns: gpu.timestamp_period,
            device: gpu.device.clone(),
        })
    }

    fn start(&self, cmd: vk::CommandBuffer) {
        if self.period_ns.is_some() {
            // SAFETY: recording; the pool holds two queries.
            unsafe {
                self.device.cmd_reset_query_pool(cmd, self.pool, 0, 2);
                self.device.cmd_write_timestamp(
                    cmd,
                    vk::PipelineStageFlags::TOP_OF_PIPE,
                    self.pool,
                    0,
                );
            }
        }
    }

    fn stop(&self, cmd: vk::CommandBuffer) {
        if self.period_ns.is_some() {
            // SAFETY: as above.
            unsafe {
                self.device.cmd_write_timestamp(
                    cmd,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    self.pool,
                    1,
                )
            };
        }
    }

    /// The time between the two stamps of the last finished submission.
    fn elapsed(&self) -> Option<Duration> {
        let period = self.period_ns?;
        let mut stamps = [0u64; 2];
        // SAFETY: the submission that wrote both queries was waited for.
        unsafe {
            self.device.get_query_pool_results(
                self.pool,
                0,
                &mut stamps,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .ok()?;
        let ticks = stamps[1].checked_sub(stamps[0])?;
        Some(Duration::from_nanos((ticks as f64 * period as f64) as u64))
    }

    fn destroy(&self, _gpu: &Gpu) {
        // SAFETY: not in use; a null pool is ignored.
        unsafe { self.device.destroy_query_pool(self.pool, None) };
    }
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuRay {
    origin: [f32; 3],
    t_max: f32,
    dir: [f32; 3],
    pad: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuHit {
    t: f32,
    triangle: u32,
    b1: f32,
    b2: f32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct TraceParams {
    ray_count: u32,
    first_ray: u32,
    node_count: u32,
    triangle_count: u32,
}

/// Closest hits from the device, with what they cost there.
#[derive(Clone, Debug, PartialEq)]
pub struct GpuHits {
    /// One per ray, as [`Bvh::closest_hit`] answers it.
    pub hits: Vec<Option<Hit>>,
    /// Device time of the dispatches (timestamp queries), where the queue has them.
    pub gpu_time: Option<Duration>,
    /// Dispatches the rays were split into.
    pub dispatches: usize,
}

/// A BVH uploaded to the device, with the traversal kernel.
pub struct GpuTracer<'g> {
    gpu: &'g Gpu,
    kernel: Kernel,
    nodes: Buffer,
    triangles: Buffer,
    node_count: u32,
    triangle_count: u32,
}

impl core::fmt::Debug for GpuTracer<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("GpuTracer")
            .field("device", &self.gpu.info)
            .field("nodes", &self.node_count)
            .field("triangles", &self.triangle_count)
            .finish()
    }
}

/// Rays per dispatch: small enough that a dispatch stays far below desktop watchdogs
/// (~2 s) even on slow devices.
const RAYS_PER_DISPATCH: usize = 1 << 16;

impl<'g> GpuTracer<'g> {
    /// Uploads `bvh` (its arrays unchanged) and builds the kernel.
    pub fn new(gpu: &'g Gpu, bvh: &Bvh) -> Result<Self, BakeError> {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let nodes = gpu.upload(bytemuck::cast_slice(&bvh.nodes), storage)?;
        let triangles = match gpu.upload(bytemuck::cast_slice(&bvh.triangles), storage) {
            Ok(t) => t,
            Err(e) => {
                nodes.destroy(&gpu.device);
                return Err(e);
            }
        };
        let kernel = match Kernel::new(gpu, BAKE_TRACE_SPV, 5) {
            Ok(k) => k,
            Err(e) => {
                nodes.destroy(&gpu.device);
                triangles.destroy(&gpu.device);
                return Err(e);
            }
        };
        Ok(Self {
            gpu,
            kernel,
            nodes,
            triangles,
            node_count: bvh.nodes.len() as u32,
            triangle_count: bvh.triangles.len() as u32,
        })
    }

    /// The closest hit of each ray `(origin, dir, t_max)`.
    pub fn closest_hits(&self, rays: &[(Vec3, Vec3, f32)]) -> Result<GpuHits, BakeError> {
        let gpu = self.gpu;
        let n = rays.len();
        if n == 0 {
            return Ok(GpuHits {
                hits: Vec::new(),
                gpu_time: Some(Duration::ZERO),
                dispatches: 0,
            });
        }
        let timer = Timer::new(gpu)?;
        let packed: Vec<GpuRay> = rays
            .iter()
            .map(|(o, d, t)| GpuRay {
                origin: o.to_array(),
                t_max: if t.is_finite() { *t } else { f32::MAX },
                dir: d.to_array(),
                pad: 0,
            })
            .collect();
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let ray_buf = gpu.upload(bytemuck::cast_slice(&packed), storage)?;
        let mut owned = vec![ray_buf];
        let result = (|| {
            let hit_bytes = (n * size_of::<GpuHit>()) as u64;
            owned.push(gpu.buffer(
                hit_bytes,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                false,
            )?);
            owned.push(gpu.buffer(hit_bytes, vk::BufferUsageFlags::TRANSFER_DST, true)?);
            owned.push(gpu.buffer(
                size_of::<TraceParams>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                true,
            )?);
            let (rays_b, hits_b, readback, params) = (&owned[0], &owned[1], &owned[2], &owned[3]);
            self.kernel
                .bind(gpu, &[params, &self.nodes, &self.triangles, rays_b, hits_b]);
            let mut gpu_time = Some(Duration::ZERO);
            let mut dispatches = 0;
            for first in (0..n).step_by(RAYS_PER_DISPATCH) {
                let count = (n - first).min(RAYS_PER_DISPATCH);
                let p = TraceParams {
                    ray_count: count as u32,
                    first_ray: first as u32,
                    node_count: self.node_count,
                    triangle_count: self.triangle_count,
                };
                gpu.write_host(params, bytemuck::bytes_of(&p))?;
                let took = self.kernel.dispatch(
                    gpu,
                    &timer,
                    (count as u32).div_ceil(64),
                    Duration::from_secs(2),
                )?;
                dispatches += 1;
                gpu_time = match (gpu_time, took) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
            }
            let mut hits = vec![GpuHit::zeroed(); n];
            gpu.download(hits_b, readback, bytemuck::cast_slice_mut(&mut hits))?;
            let hits = hits
                .into_iter()
                .map(|h| {
                    (h.t >= 0.0).then_some(Hit {
                        t: h.t,
                        triangle: h.triangle,
                        b1: h.b1,
                        b2: h.b2,
                    })
                })
                .collect();
            Ok(GpuHits {
                hits,
                gpu_time,
                dispatches,
            })
        })();
        for b in &owned {
            b.destroy(&gpu.device);
        }
        timer.destroy(gpu);
        result
    }
}

impl Drop for GpuTracer<'_> {
    fn drop(&mut self) {
        // SAFETY: every submission was waited for.
        unsafe {
            let _ = self.gpu.device.device_wait_idle();
        }
        self.kernel.destroy(self.gpu);
        self.nodes.destroy(&self.gpu.device);
        self.triangles.destroy(&self.gpu.device);
    }
}

/// SPIR-V of `shaders/bake_probe.wgsl`.
const BAKE_PROBE_SPV: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/bake_probe.spv"));
/// SPIR-V of `shaders/bake_project.wgsl`.
const BAKE_PROJECT_SPV: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/bake_project.spv"));

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct ProjectParams {
    probe_count: u32,
    rays: u32,
    coeffs: u32,
    clamp: f32,
    first_probe: u32,
    pad: [u32; 3],
}

/// vec4s per probe in the projection's output: 25 coefficients and two of statistics.
const PROJECTED_PER_PROBE: usize = 27;

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct ProbeParams {
    ray_count: u32,
    first_ray: u32,
    bounces: u32,
    rr_from: u32,
    seed32: u32,
    light_count: u32,
    emitter_count: u32,
    sky_kind: u32,
    sky_width: u32,
    sky_height: u32,
    sky_offset: u32,
    sky_table: u32,
    sky_color: [f32; 3],
    pad: f32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuMaterial {
    base: [f32; 4],
    emissive: [f32; 3],
    flags: u32,
    cutoff: f32,
    base_tex: i32,
    emissive_tex: i32,
    pad: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuTexInfo {
    offset: u32,
    width: u32,
    height: u32,
    wrap: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuLight {
    kind: u32,
    range: f32,
    cos_inner: f32,
    cos_outer: f32,
    position: [f32; 3],
    p0: f32,
    direction: [f32; 3],
    p1: f32,
    intensity: [f32; 3],
    p2: f32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuEmitter {
    triangle: u32,
    cdf: f32,
    pick: f32,
    pad: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuPrimary {
    origin: [f32; 3],
    probe: u32,
    dir: [f32; 3],
    ray: u32,
}

#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
struct GpuRayResult {
    radiance: [f32; 3],
    back_t: f32,
    traced: u32,
    pad: [u32; 3],
}

/// How long one dispatch may take before the device counts as lost.
const DISPATCH_TIMEOUT: Duration = Duration::from_secs(10);

/// Bindings of the probe kernel: the uniform and twelve storage buffers.
const PROBE_BINDINGS: u32 = 13;

/// Aim for dispatches of this length (the watchdog limit on desktops is ~2 s; the issue
/// asks for ≤ 100 ms).
const TARGET_DISPATCH: Duration = Duration::from_millis(50);

/// The probe integrator on the device: the scene uploaded once, probes traced in
/// dispatches sized from timestamps to take about 50 ms each.
pub struct GpuProbeTracer<'t> {
    gpu: Arc<Gpu>,
    tracer: &'t crate::trace::integrator::Tracer<'t>,
    kernel: Kernel,
    /// The per-probe SH projection and reduction.
    project: Kernel,
    /// Bindings 1..=10: nodes, triangles, uvs, materials, texels, textures, lights,
    /// emitters, entry_of, sky cells.
    scene: Vec<Buffer>,
    params: ProbeParams,
    /// Rays per dispatch, adapted from the timestamps.
    batch: std::cell::Cell<usize>,
}

impl GpuProbeTracer<'_> {
    /// The device it runs on.
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }
}

impl core::fmt::Debug for GpuProbeTracer<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("GpuProbeTracer")
            .field("device", &self.gpu.info)
            .finish_non_exhaustive()
    }
}

/// What tracing a set of probes cost on the device.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuStats {
    /// Device time of the path-tracing dispatches, where timestamps exist.
    pub gpu_time: Option<Duration>,
    /// Device time of the projection and reduction dispatches.
    pub project_time: Option<Duration>,
    /// Dispatches.
    pub dispatches: usize,
    /// Rays traced (shadow rays included), as the device counted them.
    pub rays: u64,
}

impl<'t> GpuProbeTracer<'t> {
    /// Uploads `bvh` (built over `tracer`'s scene), the materials, textures, lights and
    /// light-sampling tables.
    pub fn new(
        gpu: Arc<Gpu>,
        tracer: &'t crate::trace::integrator::Tracer<'t>,
        bvh: &Bvh,
    ) -> Result<Self, BakeError> {
        use crate::scene::{Alpha, Light, Wrap};
        let gpu_arc = gpu;
        let gpu = &*gpu_arc;
        use crate::scene::sky::Sky;
        let scene = tracer.scene();
        // SAFETY: a plain query.
        let limits = unsafe { gpu.instance.get_physical_device_properties(gpu.physical) }.limits;
        if limits.max_per_stage_descriptor_storage_buffers < PROBE_BINDINGS - 1 {
            return Err(BakeError::from(DeviceError::Vulkan {
                stage: "checking limits",
                message: format!(
                    "the probe kernel needs {} storage buffers per stage; {} has {}",
                    PROBE_BINDINGS - 1,
                    gpu.info.name,
                    limits.max_per_stage_descriptor_storage_buffers
                ),
            }));
        }
        let mut uv = Vec::with_capacity(scene.triangles.len() * 2);
        for t in &scene.triangles {
            uv.push([t.uv[0].x, t.uv[0].y, t.uv[1].x, t.uv[1].y]);
            uv.push([t.uv[2].x, t.uv[2].y, 0.0, 0.0]);
        }
        let materials: Vec<GpuMaterial> = scene
            .materials
            .iter()
            .map(|m| GpuMaterial {
                base: m.base_color.to_array(),
                emissive: m.emissive.to_array(),
                flags: m.double_sided as u32 | (matches!(m.alpha, Alpha::Mask(_)) as u32) << 1,
                cutoff: match m.alpha {
                    Alpha::Mask(c) => c,
                    _ => 0.0,
                },
                base_tex: m.base_color_texture.map_or(-1, |t| t.texture as i32),
                emissive_tex: m.emissive_texture.map_or(-1, |t| t.texture as i32),
                pad: 0,
            })
            .collect();
        let mut texels: Vec<[f32; 4]> = Vec::new();
        let wrap = |w: Wrap| match w {
            Wrap::Repeat => 0u32,
            Wrap::Clamp => 1,
            Wrap::Mirror => 2,
        };
        let mut textures = Vec::with_capacity(scene.textures.len());
        for t in &scene.textures {
            textures.push(GpuTexInfo {
                offset: texels.len() as u32,
                width: t.width,
                height: t.height,
                wrap: wrap(t.wrap_s) | wrap(t.wrap_t) << 8,
            });
            texels.extend(t.texels.iter().map(|c| c.to_array()));
        }
        let sky_offset = texels.len() as u32;
        let (sky_kind, sky_width, sky_height, sky_color) = match tracer.sky() {
            Sky::Constant(c) => (0u32, 0u32, 0u32, *c),
            Sky::Map(map) => {
                use irv_sh::env::EnvMap;
                match &**map {
                    EnvMap::Equirect {
                        width,
                        height,
                        texels: t,
                    } => {
                        texels.extend(t.iter().map(|c| c.extend(0.0).to_array()));
                        (1, *width as u32, *height as u32, Vec3::ZERO)
                    }
                    EnvMap::Cube { size, faces } => {
                        for f in faces.iter() {
                            texels.extend(f.iter().map(|c| c.extend(0.0).to_array()));
                        }
                        (2, *size as u32, *size as u32, Vec3::ZERO)
                    }
                    EnvMap::Angular { size, texels: t } => {
                        texels.extend(t.iter().map(|c| c.extend(0.0).to_array()));
                        (3, *size as u32, *size as u32, Vec3::ZERO)
                    }
                    #[allow(unreachable_patterns)]
                    _ => {
                        return Err(BakeError::from(DeviceError::Vulkan {
                            stage: "uploading the sky",
                            message: "an environment layout the Vulkan backend does not know"
                                .into(),
                        }));
                    }
                }
            }
        };
        let lights: Vec<GpuLight> = scene
            .lights
            .iter()
            .map(|l| {
                let mut g = GpuLight::zeroed();
                match *l {
                    Light::Point {
                        position,
                        intensity,
                        range,
                    } => {
                        g.kind = 0;
                        g.position = position.to_array();
                        g.intensity = intensity.to_array();
                        g.range = range.unwrap_or(0.0);
                    }
                    Light::Spot {
                        position,
                        direction,
                        intensity,
                        range,
                        inner_cone,
                        outer_cone,
                    } => {
                        g.kind = 1;
                        g.position = position.to_array();
                        g.direction = direction.to_array();
                        g.intensity = intensity.to_array();
                        g.range = range.unwrap_or(0.0);
                        g.cos_inner = inner_cone.cos();
                        g.cos_outer = outer_cone.cos();
                    }
                    Light::Directional {
                        direction,
                        illuminance,
                    } => {
                        g.kind = 2;
                        g.direction = direction.to_array();
                        g.intensity = illuminance.to_array();
                    }
                }
                g
            })
            .collect();
        let tables = tracer.light_tables();
        let emitters: Vec<GpuEmitter> = (0..tables.emitter_triangle.len())
            .map(|i| GpuEmitter {
                triangle: tables.emitter_triangle[i],
                cdf: tables.emitter_cdf[i],
                pick: tables.emitter_pick[i],
                pad: 0,
            })
            .collect();
        // Per scene triangle its emitter entry, then its index in the BVH's order.
        let mut entry_of = tables.entry_of.to_vec();
        let mut bvh_index = vec![0u32; scene.triangles.len()];
        for (i, t) in bvh.triangles.iter().enumerate() {
            if let Some(slot) = bvh_index.get_mut(t.source as usize) {
                *slot = i as u32;
            }
        }
        entry_of.extend(bvh_index);
        let sky_cells: Vec<[f32; 2]> = match tables.sky {
            Some((cdf, pdf)) => cdf.iter().zip(pdf).map(|(c, p)| [*c, *p]).collect(),
            None => vec![[1.0, 0.0]],
        };
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let mut buffers = Vec::new();
        let uploads: [&[u8]; 10] = [
            bytemuck::cast_slice(&bvh.nodes),
            bytemuck::cast_slice(&bvh.triangles),
            bytemuck::cast_slice(&uv),
            bytemuck::cast_slice(&materials),
            bytemuck::cast_slice(&texels),
            bytemuck::cast_slice(&textures),
            bytemuck::cast_slice(&lights),
            bytemuck::cast_slice(&emitters),
            bytemuck::cast_slice(&entry_of),
            bytemuck::cast_slice(&sky_cells),
        ];
        for bytes in uploads {
            match gpu.upload(bytes, storage) {
                Ok(b) => buffers.push(b),
                Err(e) => {
                    buffers.iter().for_each(|b| b.destroy(&gpu.device));
                    return Err(e);
                }
            }
        }
        let kernel = match Kernel::new(gpu, BAKE_PROBE_SPV, PROBE_BINDINGS) {
            Ok(k) => k,
            Err(e) => {
                buffers.iter().for_each(|b| b.destroy(&gpu.device));
                return Err(e);
            }
        };
        let project = match Kernel::new(gpu, BAKE_PROJECT_SPV, 4) {
            Ok(k) => k,
            Err(e) => {
                kernel.destroy(gpu);
                buffers.iter().for_each(|b| b.destroy(&gpu.device));
                return Err(e);
            }
        };
        let path = tracer.path();
        let params = ProbeParams {
            ray_count: 0,
            first_ray: 0,
            bounces: path.bounces,
            rr_from: path.russian_roulette_from,
            seed32: crate::trace::integrator::seed32(tracer.seed()),
            light_count: lights.len() as u32,
            emitter_count: emitters.len() as u32,
            sky_kind,
            sky_width,
            sky_height,
            sky_offset,
            sky_table: tables.sky.is_some() as u32,
            sky_color: sky_color.to_array(),
            pad: 0.0,
        };
        Ok(Self {
            gpu: gpu_arc.clone(),
            tracer,
            kernel,
            project,
            scene: buffers,
            params,
            // Small first: a CPU device (lavapipe) may be a thousand times slower than a
            // GPU; the timestamps grow it from there.
            batch: std::cell::Cell::new(1024),
        })
    }

    /// Traces probe `ids[k]` at `positions[k]` with `rays` rays each; the same results
    /// as [`Tracer::trace_probe`](crate::trace::integrator::Tracer::trace_probe) up to float
    /// rounding (fused multiply-adds, transcendental functions).
    pub fn trace_probes<const N: usize>(
        &self,
        positions: &[Vec3],
        ids: &[u64],
        rays: u32,
    ) -> Result<(Vec<crate::trace::integrator::ProbeResult<N>>, GpuStats), BakeError> {
        let gpu = &*self.gpu;
        let rays = rays.max(1);
        if positions.len() != ids.len() {
            return Err(BakeError::settings(format!(
                "{} positions for {} probe ids",
                positions.len(),
                ids.len()
            )));
        }
        let mut primary = Vec::with_capacity(positions.len() * rays as usize);
        for (p, &id) in positions.iter().zip(ids) {
            for (i, d) in self.tracer.probe_directions(id, rays).enumerate() {
                primary.push(GpuPrimary {
                    origin: p.to_array(),
                    probe: id as u32,
                    dir: d.to_array(),
                    ray: i as u32,
                });
            }
        }
        let n = primary.len();
        let mut stats = GpuStats {
            gpu_time: Some(Duration::ZERO),
            project_time: Some(Duration::ZERO),
            ..Default::default()
        };
        if n == 0 {
            return Ok((Vec::new(), stats));
        }
        let timer = Timer::new(gpu)?;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let mut owned = Vec::new();
        let result = (|| -> Result<_, BakeError> {
            owned.push(gpu.upload(bytemuck::cast_slice(&primary), storage)?);
            let out_bytes = (n * size_of::<GpuRayResult>()) as u64;
            owned.push(gpu.buffer(
                out_bytes,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                false,
            )?);
            owned.push(gpu.buffer(
                size_of::<ProbeParams>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                true,
            )?);
            let (prim_b, out_b, params_b) = (&owned[0], &owned[1], &owned[2]);
            let mut bind: Vec<&Buffer> = vec![params_b];
            bind.extend(self.scene.iter());
            bind.push(prim_b);
            bind.push(out_b);
            self.kernel.bind(gpu, &bind);
            let mut first = 0;
            while first < n {
                let count = (n - first).min(self.batch.get());
                let p = ProbeParams {
                    ray_count: count as u32,
                    first_ray: first as u32,
                    ..self.params
                };
                gpu.write_host(params_b, bytemuck::bytes_of(&p))?;
                gpu.check_lost()?;
                // Dispatches aim at 50 ms; far past that the device is hung or lost.
                let took = self.kernel.dispatch(
                    gpu,
                    &timer,
                    (count as u32).div_ceil(64),
                    DISPATCH_TIMEOUT,
                )?;
                stats.dispatches += 1;
                stats.gpu_time = match (stats.gpu_time, took) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
                // Size the next dispatch to take about TARGET_DISPATCH.
                if let Some(t) = took.filter(|t| !t.is_zero()) {
                    let scale = TARGET_DISPATCH.as_secs_f64() / t.as_secs_f64();
                    let next = (count as f64 * scale.clamp(0.25, 4.0)) as usize;
                    self.batch.set(next.clamp(1024, 1 << 22));
                }
                first += count;
            }
            // Projection and reduction on the device: one workgroup per probe.
            let probes = positions.len();
            let proj_bytes = (probes * PROJECTED_PER_PROBE * 16) as u64;
            owned.push(gpu.buffer(
                proj_bytes,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                false,
            )?);
            owned.push(gpu.buffer(proj_bytes, vk::BufferUsageFlags::TRANSFER_DST, true)?);
            owned.push(gpu.buffer(
                size_of::<ProjectParams>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                true,
            )?);
            let (prim_b, out_b) = (&owned[0], &owned[1]);
            let (proj_b, proj_read, proj_params) = (&owned[3], &owned[4], &owned[5]);
            self.project
                .bind(gpu, &[proj_params, prim_b, out_b, proj_b]);
            // At most 65 535 workgroups per dispatch (the Vulkan minimum limit).
            for first_probe in (0..probes).step_by(65_535) {
                let count = (probes - first_probe).min(65_535);
                let pp = ProjectParams {
                    probe_count: probes as u32,
                    rays,
                    coeffs: N.min(25) as u32,
                    clamp: self.tracer.path().firefly_clamp.unwrap_or(0.0),
                    first_probe: first_probe as u32,
                    pad: [0; 3],
                };
                gpu.write_host(proj_params, bytemuck::bytes_of(&pp))?;
                let took = self
                    .project
                    .dispatch(gpu, &timer, count as u32, DISPATCH_TIMEOUT)?;
                stats.project_time = match (stats.project_time, took) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
            }
            let mut out = vec![[0.0f32; 4]; probes * PROJECTED_PER_PROBE];
            gpu.download(proj_b, proj_read, bytemuck::cast_slice_mut(&mut out))?;
            Ok(out)
        })();
        owned.iter().for_each(|b| b.destroy(&gpu.device));
        timer.destroy(gpu);
        let out = result?;
        let per = rays as usize;
        let mut total_rays = 0u64;
        let results = positions
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let rows = &out[k * PROJECTED_PER_PROBE..(k + 1) * PROJECTED_PER_PROBE];
                let sums: Vec<Vec3> = rows[..N.min(25)]
                    .iter()
                    .map(|c| Vec3::new(c[0], c[1], c[2]))
                    .collect();
                let [back, t, ray, traced] = rows[25];
                let [clamped, total, _, _] = rows[26];
                total_rays += traced as u64;
                let nearest = (t >= 0.0).then(|| (t, primary[k * per + ray as usize].dir.into()));
                self.tracer.finish_probe::<N>(
                    *p,
                    rays,
                    &sums,
                    back as u32,
                    nearest,
                    traced as u64,
                    clamped as f64,
                    total as f64,
                )
            })
            .collect();
        stats.rays = total_rays;
        Ok((results, stats))
    }
}

impl Drop for GpuProbeTracer<'_> {
    fn drop(&mut self) {
        // SAFETY: every submission was waited for.
        unsafe {
            let _ = self.gpu.device.device_wait_idle();
        }
        self.kernel.destroy(&self.gpu);
        self.project.destroy(&self.gpu);
        self.scene.iter().for_each(|b| b.destroy(&self.gpu.device));
    }
}
