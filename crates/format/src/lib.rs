//! The irv file formats: volumes (`.irv`) and PRT transfer files (`.irvt`, [`transfer`]).
//!
//! A baked irradiance volume ships inside games, sometimes from mod folders or downloads,
//! so the reader is built like the best image loaders: [`Volume::from_bytes`] validates
//! every length, offset, alignment, CRC, index and float before it hands out a view, never
//! panics, allocates at most a byte per octree node besides the parsed metadata, and then
//! reads nodes, samples and coefficients in place. [`to_bytes`] writes deterministically;
//! [`write_atomic`] never leaves a partial file. Writers build trees with
//! [`build_octree`] or derive links and junction bits for their own with [`link_octree`].
//! The byte-level specification with its
//! rationale is `docs/FORMAT.md`; [`layout`] mirrors it in code.
//!
//! Features: `std` (default: file I/O, `write_atomic`, `AlignedBytes::read_file`, hardware
//! CRC detection); without it the crate is `no_std` + `alloc` (enable `libm`); `mmap`:
//! `map_file` (memmap2). The zero-copy reader needs a little-endian target, as every
//! platform games ship on is.

#![cfg_attr(not(feature = "std"), no_std)]

#[cfg(target_endian = "big")]
compile_error!("irv-format reads files in place and needs a little-endian target");

extern crate alloc;

mod container;
mod crc;
pub mod encoding;
mod error;
pub mod ktx2;
pub mod layout;
mod octree;
mod read;
pub mod tileset;
pub mod transfer;
mod volume;
mod write;

pub use crc::crc32c;
pub use encoding::{Coefficients, EncodeReport, Encoding};
pub use error::FormatError;
pub use octree::{BuiltOctree, LinkSummary, build_octree, link_octree};
#[cfg(feature = "mmap")]
pub use read::map_file;
pub use read::{AlignedBytes, LatticeView, PathView, VisibilityView, Volume};
pub use tileset::{TileBounds, TileEntry, TileSet};
#[cfg(feature = "std")]
pub use transfer::write_transfer_atomic;
pub use transfer::{
    Transfer, TransferData, TransferKind, TransferMesh, TransferMetadata, transfer_to_bytes,
};
pub use volume::{Gradients, Metadata, PathSamples, RuntimeLight, Visibility, VolumeData};
pub use write::to_bytes;
#[cfg(feature = "std")]
pub use write::write_atomic;
