//! The Vulkan compute backend's host side (ash): instance and device selection, the
//! Khronos validation layer with a debug messenger that records every message, buffers
//! uploaded through staging, compute pipelines from the SPIR-V `build.rs` makes from
//! `shaders/*.wgsl`, and dispatches split into batches with timestamps and a fence
//! timeout.
//!
//! [`GpuTracer`] runs the BVH traversal kernel alone ([`GpuTracer::closest_hits`], what
//! the tests compare with the CPU), [`GpuProbeTracer`] the probe integrator, and
//! [`VulkanBackend`] puts the latter behind [`TraceBackend`](crate::trace::TraceBackend).
//! Files: `device.rs`, `memory.rs` (buffers freed on drop), `dispatch.rs` (kernels and
//! the one submission path), `timer.rs`, `tracer.rs`, `probes.rs`, `backend.rs`, and
//! `layout.rs` (the `#[repr(C)]` mirrors checked against the shaders at build time).
//!
//! Device choice: discrete GPU, then integrated, then virtual, then CPU (lavapipe); a
//! name given in [`VulkanOptions::device`] picks the first device whose name contains it.

mod backend;
mod device;
mod dispatch;
mod layout;
mod memory;
mod probes;
mod timer;
mod tracer;

pub use backend::VulkanBackend;
pub use device::{DeviceInfo, DeviceKind, Gpu, SimulatedLoss, VulkanOptions};
pub use probes::{GpuProbeTracer, GpuStats};
pub use tracer::{GpuHits, GpuTracer};

/// Most bands the Vulkan projection kernel accumulates (25 coefficients, L4).
pub const GPU_MAX_BANDS: u8 = 5;
