//! Timestamp queries around dispatches, where the queue has them.

use std::time::Duration;

use ash::vk;

use crate::BakeError;

use super::device::{Gpu, vk_err};

/// Two timestamp queries around a dispatch (a no-op where the queue has none).
pub(crate) struct Timer {
    pub(crate) pool: vk::QueryPool,
    pub(crate) period_ns: Option<f32>,
    pub(crate) device: ash::Device,
}

impl Timer {
    pub(crate) fn new(gpu: &Gpu) -> Result<Self, BakeError> {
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

    pub(crate) fn start(&self, cmd: vk::CommandBuffer) {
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

    pub(crate) fn stop(&self, cmd: vk::CommandBuffer) {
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
    pub(crate) fn elapsed(&self) -> Option<Duration> {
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

    pub(crate) fn destroy(&self, _gpu: &Gpu) {
        // SAFETY: not in use; a null pool is ignored.
        unsafe { self.device.destroy_query_pool(self.pool, None) };
    }
}
