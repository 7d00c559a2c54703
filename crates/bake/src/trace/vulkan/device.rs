//! The instance and the device: loading Vulkan, the validation layer and the debug
//! messenger that records its messages, choosing a device, and what [`Gpu`] is.

use std::ffi::{CStr, c_void};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::BakeError;
use crate::error::DeviceError;

/// The Khronos validation layer.
pub(crate) const VALIDATION: &CStr = c"VK_LAYER_KHRONOS_validation";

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
    pub(crate) fn from_vk(t: vk::PhysicalDeviceType) -> Self {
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
pub(crate) struct Messages {
    pub(crate) errors: Mutex<Vec<String>>,
}

pub(crate) unsafe extern "system" fn on_message(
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

pub(crate) fn vk_err(stage: &'static str) -> impl Fn(vk::Result) -> BakeError {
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

/// An instance, one device and its compute queue.
pub struct Gpu {
    // Nothing here is dropped by Rust; `Drop` destroys the handles. The entry keeps the
    // Vulkan loader library loaded while they live.
    pub(crate) _entry: ash::Entry,
    pub(crate) instance: ash::Instance,
    pub(crate) debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    pub(crate) messages: Box<Messages>,
    pub(crate) physical: vk::PhysicalDevice,
    pub(crate) device: ash::Device,
    pub(crate) queue: vk::Queue,
    pub(crate) pool: vk::CommandPool,
    pub(crate) memory: vk::PhysicalDeviceMemoryProperties,
    /// Nanoseconds per timestamp tick; `None` where the queue has no timestamps.
    pub(crate) timestamp_period: Option<f32>,
    pub(crate) info: DeviceInfo,
    pub(crate) simulate_loss: Option<SimulatedLoss>,
    pub(crate) dispatches: AtomicU32,
    pub(crate) lost: AtomicBool,
}

impl core::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Gpu")
            .field("device", &self.info)
            .finish_non_exhaustive()
    }
}

pub(crate) fn load_entry() -> Result<ash::Entry, BakeError> {
    // SAFETY: loading the Vulkan loader library runs its initialisers; the loader is
    // designed to be loaded this way.
    unsafe { ash::Entry::load() }.map_err(|e| {
        BakeError::from(DeviceError::Vulkan {
            stage: "loading the Vulkan library",
            message: e.to_string(),
        })
    })
}

pub(crate) fn create_instance(
    entry: &ash::Entry,
    validation: bool,
) -> Result<ash::Instance, BakeError> {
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

pub(crate) fn devices(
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
pub(crate) fn pick<T>(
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
    pub(crate) fn check_lost(&self) -> Result<(), BakeError> {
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
}
