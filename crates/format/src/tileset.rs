//! The tile index (`.irvset`): a bake split into tiles, each tile its own volume file
//! beside the index, and the JSON that names them, their bounds, their content's
//! CRC-32C and the bake's settings (`docs/FORMAT.md`, "Tile sets").
//!
//! [`TileSet::from_json`] checks every rule the specification lists before it hands the
//! set out, so a runtime that opens the tiles it names can trust their names (plain
//! file names, never a path out of the index's folder), their bounds (finite, a tiling
//! of the set's box whose neighbours share their faces) and their count.

use alloc::collections::BTreeMap;
use alloc::string::String;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::FormatError;

/// The `format` field of every tile index.
pub const TILESET_FORMAT: &str = "irvset";
/// The version this crate writes, and the newest major version it reads.
pub const TILESET_VERSION: [u16; 2] = [1, 0];
/// Most tiles one index may name.
pub const MAX_TILES: usize = 1 << 20;

/// An axis-aligned box (metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TileBounds {
    /// Minimum corner.
    pub min: [f32; 3],
    /// Maximum corner.
    pub max: [f32; 3],
}

/// One tile: where it is in the set and which file holds it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TileEntry {
    /// Position in the set's grid of tiles.
    pub index: [u32; 3],
    /// The volume file, a plain name in the index's folder.
    pub file: String,
    /// The volume's bounds (its file's, to the bit).
    pub bounds: TileBounds,
    /// The file's length in bytes.
    pub bytes: u64,
    /// CRC-32C of the whole file, 8 lowercase hex digits.
    pub crc32c: String,
}

/// A tile index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TileSet {
    /// Always [`TILESET_FORMAT`].
    pub format: String,
    /// Major and minor version.
    pub version: [u16; 2],
    /// What wrote the set, e.g. `irv-bake 0.1.0`.
    pub generator: String,
    /// The scene's hash, as in each tile's metadata (16 lowercase hex digits).
    pub scene_hash: String,
    /// A hash of the bake settings the tiles were baked with (16 lowercase hex digits):
    /// a tile whose metadata carries another was baked with other settings.
    pub settings_hash: String,
    /// The bake settings by name (sorted).
    #[serde(default)]
    pub settings: BTreeMap<String, serde_json::Value>,
    /// The whole bake box: the tiles' union.
    pub bounds: TileBounds,
    /// Tiles along each axis.
    pub tiles_per_axis: [u32; 3],
    /// Every tile once, ordered by index (x fastest, then y, then z).
    pub tiles: Vec<TileEntry>,
}

fn bad(tile: u32, what: &'static str) -> FormatError {
    FormatError::TileSet { tile, what }
}

fn is_hex(s: &str, len: usize) -> bool {
    s.len() == len && s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
}

/// A name a reader may join to the index's folder: no separators, no `.` or `..`, no
/// hidden or control characters, at most 255 bytes.
fn is_plain_file_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 255
        && !name.starts_with('.')
        && !name
            .chars()
            .any(|c| c == '/' || c == '\\' || c == ':' || c.is_control())
}

fn check_bounds(b: &TileBounds, tile: u32) -> Result<(), FormatError> {
    for (k, v) in b.min.iter().chain(&b.max).enumerate() {
        if !v.is_finite() {
            return Err(FormatError::NonFinite {
                what: if tile == u32::MAX {
                    "tile set bounds"
                } else {
                    "tile bounds"
                },
                index: if tile == u32::MAX {
                    k as u64
                } else {
                    tile as u64 * 6 + k as u64
                },
            });
        }
    }
    if (0..3).any(|a| b.min[a] >= b.max[a]) {
        return Err(bad(tile, "bounds: min is not below max on every axis"));
    }
    Ok(())
}

impl TileSet {
    /// Reads and validates an index (the rules of `docs/FORMAT.md`, each with its code).
    pub fn from_json(text: &str) -> Result<Self, FormatError> {
        #[derive(Deserialize)]
        struct Head {
            format: String,
            version: [u16; 2],
        }
        let head: Head = serde_json::from_str(text)
            .map_err(|_| bad(u32::MAX, "not a JSON object with format and version"))?;
        if head.format != TILESET_FORMAT {
            return Err(bad(u32::MAX, "format is not \"irvset\""));
        }
        if head.version[0] > TILESET_VERSION[0] {
            return Err(FormatError::NewerMajorVersion {
                found: head.version[0],
                supported: TILESET_VERSION[0],
            });
        }
        let set: TileSet = serde_json::from_str(text)
            .map_err(|_| bad(u32::MAX, "fields missing or of the wrong type"))?;
        set.validate()?;
        Ok(set)
    }

    /// The index as JSON (fields in a fixed order, settings sorted, one trailing
    /// newline), after [`TileSet::validate`].
    pub fn to_json(&self) -> Result<String, FormatError> {
        self.validate()?;
        let mut text = serde_json::to_string_pretty(self)
            .map_err(|_| bad(u32::MAX, "settings not representable as JSON"))?;
        text.push('\n');
        Ok(text)
    }

    /// Checks the rules a reader checks: the format and version, hashes, the box, the
    /// count, each tile's index, file name, CRC and bounds, and that the tiles' bounds
    /// tile the box (along each axis, the tiles of one index share a range, and each
    /// range ends where the next begins).
    pub fn validate(&self) -> Result<(), FormatError> {
        if self.format != TILESET_FORMAT {
            return Err(bad(u32::MAX, "format is not \"irvset\""));
        }
        if self.version[0] > TILESET_VERSION[0] {
            return Err(FormatError::NewerMajorVersion {
                found: self.version[0],
                supported: TILESET_VERSION[0],
            });
        }
        if !is_hex(&self.scene_hash, 16) || !is_hex(&self.settings_hash, 16) {
            return Err(bad(u32::MAX, "hashes are not 16 lowercase hex digits"));
        }
        check_bounds(&self.bounds, u32::MAX)?;
        let n = self
            .tiles_per_axis
            .iter()
            .try_fold(1usize, |n, &c| n.checked_mul(c as usize))
            .filter(|&n| n <= MAX_TILES)
            .ok_or(FormatError::CountOverflow {
                what: "tiles per axis",
            })?;
        if n == 0 {
            return Err(bad(u32::MAX, "tiles_per_axis has a zero"));
        }
        if self.tiles.len() != n {
            return Err(bad(
                u32::MAX,
                "tile count is not the product of tiles_per_axis",
            ));
        }
        let [nx, ny, _] = self.tiles_per_axis.map(|c| c as usize);
        // Per axis and index along it: the range its tiles share.
        let mut ranges: [Vec<Option<(f32, f32)>>; 3] =
            core::array::from_fn(|a| alloc::vec![None; self.tiles_per_axis[a] as usize]);
        let mut names: Vec<&str> = Vec::with_capacity(n);
        for (t, tile) in self.tiles.iter().enumerate() {
            let id = t as u32;
            let expected = [t % nx, t / nx % ny, t / (nx * ny)].map(|i| i as u32);
            if tile.index != expected {
                return Err(bad(id, "tiles are not in index order (x fastest)"));
            }
            if !is_plain_file_name(&tile.file) {
                return Err(bad(id, "file is not a plain file name"));
            }
            if !is_hex(&tile.crc32c, 8) {
                return Err(bad(id, "crc32c is not 8 lowercase hex digits"));
            }
            check_bounds(&tile.bounds, id)?;
            for a in 0..3 {
                let range = (tile.bounds.min[a], tile.bounds.max[a]);
                let slot = &mut ranges[a][tile.index[a] as usize];
                match slot {
                    None => *slot = Some(range),
                    Some(r) if *r == range => {}
                    Some(_) => {
                        return Err(bad(id, "bounds differ from its row's along an axis"));
                    }
                }
            }
            names.push(&tile.file);
        }
        for (a, axis) in ranges.iter().enumerate() {
            let mut at = self.bounds.min[a];
            for r in axis {
                // Every index along the axis has a tile (the count and order say so).
                let (lo, hi) = r.ok_or(bad(u32::MAX, "an index without a tile"))?;
                if lo != at {
                    return Err(bad(u32::MAX, "tiles leave a gap or overlap"));
                }
                at = hi;
            }
            if at != self.bounds.max[a] {
                return Err(bad(u32::MAX, "tiles do not end at the set's bounds"));
            }
        }
        names.sort_unstable();
        if names.windows(2).any(|w| w[0] == w[1]) {
            return Err(bad(u32::MAX, "two tiles name one file"));
        }
        Ok(())
    }

    /// The tile whose box holds `p` (half-open boxes, the last along each axis closed),
    /// if any.
    pub fn tile_at(&self, p: [f32; 3]) -> Option<&TileEntry> {
        let [nx, ny, _] = self.tiles_per_axis.map(|c| c as usize);
        let mut index = [0usize; 3];
        for (a, slot) in index.iter_mut().enumerate() {
            if !(p[a] >= self.bounds.min[a] && p[a] <= self.bounds.max[a]) {
                return None;
            }
            let count = self.tiles_per_axis[a] as usize;
            let stride = [1, nx, nx * ny][a];
            // The tiles along the axis are sorted: the last whose min is at most p.
            let row = |i: usize| &self.tiles[i * stride].bounds;
            let (mut lo, mut hi) = (0usize, count);
            while hi - lo > 1 {
                let mid = (lo + hi) / 2;
                if row(mid).min[a] <= p[a] {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            *slot = lo;
        }
        self.tiles.get(index[0] + nx * (index[1] + ny * index[2]))
    }
}

impl TileEntry {
    /// The CRC-32C field for a file's bytes.
    pub fn crc_of(bytes: &[u8]) -> String {
        alloc::format!("{:08x}", crate::crc32c(bytes))
    }
}
