//! Compute pipelines ([`Kernel`]) and the one way work reaches the queue
//! ([`Gpu::submit`](super::Gpu): record, submit, wait with a timeout).

use std::ffi::CString;
use std::time::Duration;

use ash::vk;

use crate::BakeError;
use crate::error::DeviceError;

use super::device::{Gpu, vk_err};
use super::memory::Buffer;
use super::timer::Timer;

/// How long one dispatch may take before the device counts as lost: long enough for a
/// software device shared with other work (lavapipe in CI) to finish one.
pub(crate) const DISPATCH_TIMEOUT: Duration = Duration::from_secs(10);

/// A compute pipeline over `bindings` descriptors: binding 0 a uniform buffer, the rest
/// storage buffers.
pub(crate) struct Kernel {
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) layout: vk::PipelineLayout,
    pub(crate) pipeline: vk::Pipeline,
    pub(crate) pool: vk::DescriptorPool,
    pub(crate) set: vk::DescriptorSet,
}

impl Kernel {
    pub(crate) fn new(gpu: &Gpu, spirv: &[u8], bindings: u32) -> Result<Self, BakeError> {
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
    pub(crate) fn dispatch(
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
    pub(crate) fn bind(&self, gpu: &Gpu, buffers: &[&Buffer]) {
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

    pub(crate) fn destroy(&self, gpu: &Gpu) {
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

impl Gpu {
    /// Records commands into a fresh command buffer, submits them and waits at most
    /// `timeout` for them to finish.
    pub(crate) fn submit(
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
    pub(crate) fn barrier(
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
}
