//! Buffers and their memory: creation, host reads and writes, uploads and downloads
//! through staging, and [`Scratch`], which frees a call's buffers on every way out.

use std::time::Duration;

use ash::vk;

use crate::BakeError;
use crate::error::DeviceError;

use super::device::{Gpu, vk_err};

/// A buffer and its memory, freed when dropped.
///
/// Rule: a buffer is dropped only when no submitted work uses it (every submission is
/// waited for) and before its device: whoever holds buffers and an `Arc<Gpu>` drops the
/// buffers first.
pub(crate) struct Buffer {
    pub(crate) buffer: vk::Buffer,
    pub(crate) memory: vk::DeviceMemory,
    pub(crate) size: u64,
    /// The device's function table and handle (a copy; the device outlives the buffer).
    device: ash::Device,
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: by the rule above, the device is live and idle with respect to this
        // buffer, and the handles are not used again.
        unsafe {
            self.device.destroy_buffer(self.buffer, None);
            self.device.free_memory(self.memory, None);
        }
    }
}

impl Gpu {
    pub(crate) fn memory_type(&self, bits: u32, want: vk::MemoryPropertyFlags) -> Option<u32> {
        (0..self.memory.memory_type_count).find(|&i| {
            bits & (1 << i) != 0
                && self.memory.memory_types[i as usize]
                    .property_flags
                    .contains(want)
        })
    }

    pub(crate) fn buffer(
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
        // SAFETY: a live device; the buffer and memory are freed by `Buffer`'s drop.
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
                device: self.device.clone(),
            })
        }
    }

    pub(crate) fn write_host(&self, b: &Buffer, bytes: &[u8]) -> Result<(), BakeError> {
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

    pub(crate) fn read_host(&self, b: &Buffer, out: &mut [u8]) -> Result<(), BakeError> {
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

    /// Copies `bytes` of device buffer `src` into host-visible `dst` after every earlier
    /// dispatch, and reads them into `out`.
    pub(crate) fn download(
        &self,
        src: &Buffer,
        dst: &Buffer,
        out: &mut [u8],
    ) -> Result<(), BakeError> {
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
    pub(crate) fn upload(
        &self,
        bytes: &[u8],
        usage: vk::BufferUsageFlags,
    ) -> Result<Buffer, BakeError> {
        let size = bytes.len() as u64;
        let staging = self.buffer(size, vk::BufferUsageFlags::TRANSFER_SRC, true)?;
        self.write_host(&staging, bytes)?;
        let dst = self.buffer(size, usage | vk::BufferUsageFlags::TRANSFER_DST, false)?;
        let copy = [vk::BufferCopy::default().size(staging.size.min(dst.size))];
        self.submit(Duration::from_secs(10), |cmd| {
            // SAFETY: both buffers are live and large enough; recording only.
            unsafe {
                self.device
                    .cmd_copy_buffer(cmd, staging.buffer, dst.buffer, &copy)
            };
        })?;
        Ok(dst)
    }
}
