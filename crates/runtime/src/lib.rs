//! Run-time queries of baked irradiance volumes.
//!
//! Planned (issue 4): octree descent, nearest / trilinear / inverse-distance / Taylor /
//! tricubic sampling without popping across levels, per-object lighting. Depends only on
//! `irv-sh` and `irv-format` and never on the baker, Vulkan or wgpu. No code yet.
#![cfg_attr(not(feature = "std"), no_std)]
