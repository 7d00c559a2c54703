//! [`VolumeSet`]: the volumes of a tiled bake (`.irvset`), loaded on demand around what
//! the application asks about and kept within a memory budget.
//!
//! The core does no I/O: [`VolumeSet::request`] says which boxes are wanted,
//! [`VolumeSet::poll`] hands out the tiles to load (the caller reads them its own way,
//! from a package or in the background), and [`VolumeSet::load`] takes their bytes,
//! checks them against the index (length, CRC-32C, bounds) and validates them, evicting
//! the least recently requested tiles beyond the budget. With `std`, [`VolumeSet::open`]
//! and [`VolumeSet::load_requested`] do that I/O from the index's folder.
//!
//! A query goes to the tile whose box holds the point. Neighbouring tiles hold the
//! samples of their shared face (at the same positions, traced alike), so a query
//! crossing a face reads the same samples from either side.

use alloc::vec::Vec;
use core::sync::atomic::{AtomicUsize, Ordering};

use irv_format::{AlignedBytes, TileSet};
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::{Mode, RuntimeError, Volume};

/// A loaded tile: the validated view and the bytes it reads in place.
struct Loaded {
    // Declared first, so dropped first: it borrows `bytes`.
    volume: Volume<'static>,
    // Never moved out or changed while `volume` lives: its heap buffer is what `volume`
    // reads (moving the `AlignedBytes` value does not move the buffer).
    bytes: AlignedBytes,
}

#[derive(Default)]
struct Slot {
    loaded: Option<Loaded>,
    /// The request count when a request last covered it.
    last_requested: u64,
    /// Waiting in [`VolumeSet::pending`].
    pending: bool,
}

/// A tile to load, as [`VolumeSet::poll`] hands it out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileRequest<'s> {
    /// The tile's number in the index (what [`VolumeSet::load`] takes).
    pub tile: usize,
    /// Its file, a plain name in the index's folder.
    pub file: &'s str,
    /// Its length in bytes.
    pub bytes: u64,
}

/// The tiles of a tile index, loaded on demand; see the module docs.
pub struct VolumeSet {
    index: TileSet,
    /// Per axis, where the tiles along it begin, then where the last ends: a query's
    /// tile from three short searches in contiguous memory.
    edges: [Vec<f32>; 3],
    /// Per axis, tiles per metre from the first edge (the guess's scale, so a lookup
    /// multiplies instead of dividing).
    scale: [f32; 3],
    /// Per tile, `[min, max)` per axis (the last along an axis a float beyond its max,
    /// so that box is closed there), for [`VolumeSet::tile_at`]'s first guess.
    boxes: Vec<[f32; 6]>,
    /// The tile the last query found: queries along a path stay in it (a hint, so
    /// relaxed; written only when it changes).
    last: AtomicUsize,
    slots: Vec<Slot>,
    /// Tiles requested and not loaded, oldest request first.
    pending: Vec<usize>,
    requests: u64,
    budget: usize,
    resident: usize,
    #[cfg(feature = "std")]
    dir: Option<std::path::PathBuf>,
}

/// The same view for the length of a borrow of the set (never `'static`: a tile's
/// bytes go when it is evicted).
fn shorten<'s>(v: &'s Volume<'static>) -> &'s Volume<'s> {
    v
}

impl VolumeSet {
    /// A set over `index` (validated by `TileSet::from_json`) holding at most `budget`
    /// bytes of tile files (at least the last tile loaded, whatever its size).
    pub fn new(index: TileSet, budget: usize) -> Result<Self, RuntimeError> {
        index.validate().map_err(RuntimeError::Format)?;
        let slots = (0..index.tiles.len()).map(|_| Slot::default()).collect();
        let [nx, ny, _] = index.tiles_per_axis.map(|n| n as usize);
        let edges = core::array::from_fn(|a| {
            let stride = [1, nx, nx * ny][a];
            let mut e: Vec<f32> = (0..index.tiles_per_axis[a] as usize)
                .map(|i| index.tiles[i * stride].bounds.min[a])
                .collect();
            e.push(index.bounds.max[a]);
            e
        });
        let scale = core::array::from_fn(|a| {
            let e: &Vec<f32> = &edges[a];
            (e.len() - 1) as f32 / (e[e.len() - 1] - e[0])
        });
        let boxes = index
            .tiles
            .iter()
            .map(|t| {
                let hi = core::array::from_fn::<f32, 3, _>(|a| {
                    if t.index[a] + 1 == index.tiles_per_axis[a] {
                        t.bounds.max[a].next_up()
                    } else {
                        t.bounds.max[a]
                    }
                });
                let [x0, y0, z0] = t.bounds.min;
                [x0, y0, z0, hi[0], hi[1], hi[2]]
            })
            .collect();
        Ok(Self {
            index,
            edges,
            scale,
            boxes,
            last: AtomicUsize::new(0),
            slots,
            pending: Vec::new(),
            requests: 0,
            budget,
            resident: 0,
            #[cfg(feature = "std")]
            dir: None,
        })
    }

    /// Parses and validates the index's JSON, then [`VolumeSet::new`].
    pub fn from_json(text: &str, budget: usize) -> Result<Self, RuntimeError> {
        Self::new(
            TileSet::from_json(text).map_err(RuntimeError::Format)?,
            budget,
        )
    }

    /// The index.
    pub fn index(&self) -> &TileSet {
        &self.index
    }

    /// Bytes of tile files held now.
    pub fn resident_bytes(&self) -> usize {
        self.resident
    }

    /// Wants the tiles whose boxes meet `[min, max]` (an object's bounds, a camera's
    /// surroundings): those not loaded join the tiles [`poll`](Self::poll) hands out,
    /// and all of them become the most recently requested, the last to be evicted.
    pub fn request(&mut self, min: Vec3, max: Vec3) {
        self.requests += 1;
        let Some(range) = self.range(min, max) else {
            return;
        };
        let [nx, ny, _] = self.index.tiles_per_axis.map(|n| n as usize);
        for z in range[2].0..=range[2].1 {
            for y in range[1].0..=range[1].1 {
                for x in range[0].0..=range[0].1 {
                    let t = x + nx * (y + ny * z);
                    let slot = &mut self.slots[t];
                    slot.last_requested = self.requests;
                    if slot.loaded.is_none() && !slot.pending {
                        slot.pending = true;
                        self.pending.push(t);
                    }
                }
            }
        }
    }

    /// Per axis, the first and last tile index meeting `[min, max]`, if it meets the set.
    fn range(&self, min: Vec3, max: Vec3) -> Option<[(usize, usize); 3]> {
        let b = &self.index.bounds;
        let lo = Vec3::from_array(b.min).max(min);
        let hi = Vec3::from_array(b.max).min(max);
        if !(lo.cmple(hi).all()) {
            return None;
        }
        let [nx, ny, _] = self.index.tiles_per_axis.map(|n| n as usize);
        let coords = |t: usize| [t % nx, t / nx % ny, t / (nx * ny)];
        let (first, last) = (coords(self.tile_at(lo)?), coords(self.tile_at(hi)?));
        Some([0, 1, 2].map(|a| (first[a], last[a])))
    }

    /// The next tile to load, oldest request first (it leaves the queue: request it
    /// again if loading it fails).
    pub fn poll(&mut self) -> Option<TileRequest<'_>> {
        while !self.pending.is_empty() {
            let t = self.pending.remove(0);
            let slot = &mut self.slots[t];
            slot.pending = false;
            if slot.loaded.is_none() {
                let entry = &self.index.tiles[t];
                return Some(TileRequest {
                    tile: t,
                    file: &entry.file,
                    bytes: entry.bytes,
                });
            }
        }
        None
    }

    /// Takes tile `tile`'s file: checks its length, CRC-32C and bounds against the index,
    /// validates it, and keeps it; then evicts the least recently requested other tiles
    /// while more than the budget is held. Returns the tiles evicted.
    pub fn load(&mut self, tile: usize, data: &[u8]) -> Result<Vec<usize>, RuntimeError> {
        let bad = |what| RuntimeError::Tile { tile, what };
        let entry = self
            .index
            .tiles
            .get(tile)
            .ok_or(bad("not a tile of the index"))?;
        if data.len() as u64 != entry.bytes {
            return Err(bad("its length is not the index's"));
        }
        if alloc::format!("{:08x}", irv_format::crc32c(data)) != entry.crc32c {
            return Err(bad("its CRC-32C is not the index's"));
        }
        let bytes = AlignedBytes::copy_from(data);
        let view = bytes.as_bytes();
        // SAFETY: `view` points into `bytes`' heap buffer, which `Loaded` keeps, unmoved
        // and unchanged, for as long as the volume reading it (dropped first); the
        // volume is only ever lent out for a borrow of the set (`shorten`).
        let view: &'static [u8] = unsafe { core::slice::from_raw_parts(view.as_ptr(), view.len()) };
        let volume = Volume::from_bytes(view)?;
        let r = volume.file.record();
        let bits = |v: [f32; 3]| v.map(f32::to_bits);
        if bits(r.bounds_min) != bits(entry.bounds.min)
            || bits(r.bounds_max) != bits(entry.bounds.max)
        {
            return Err(bad("its bounds are not the index's"));
        }
        let slot = &mut self.slots[tile];
        if slot.loaded.is_none() {
            self.resident += data.len();
        }
        slot.loaded = Some(Loaded { volume, bytes });
        slot.pending = false;
        let mut evicted = Vec::new();
        while self.resident > self.budget {
            let oldest = self
                .slots
                .iter()
                .enumerate()
                .filter(|(t, s)| *t != tile && s.loaded.is_some())
                .min_by_key(|(t, s)| (s.last_requested, *t))
                .map(|(t, _)| t);
            let Some(t) = oldest else { break };
            if let Some(l) = self.slots[t].loaded.take() {
                self.resident -= l.bytes.as_bytes().len();
            }
            evicted.push(t);
        }
        Ok(evicted)
    }

    /// Whether tile `tile` is loaded.
    pub fn is_loaded(&self, tile: usize) -> bool {
        self.slots.get(tile).is_some_and(|s| s.loaded.is_some())
    }

    /// Tile `tile`'s volume, where it is loaded.
    pub fn volume(&self, tile: usize) -> Option<&Volume<'_>> {
        let loaded = self.slots.get(tile)?.loaded.as_ref()?;
        Some(shorten(&loaded.volume))
    }

    /// The number of the tile whose box holds `p` (half-open boxes, the last along each
    /// axis closed, as `TileSet::tile_at`), if any.
    #[inline]
    pub fn tile_at(&self, p: Vec3) -> Option<usize> {
        let hint = self.last.load(Ordering::Relaxed);
        if let Some(b) = self.boxes.get(hint)
            && p.x >= b[0]
            && p.y >= b[1]
            && p.z >= b[2]
            && p.x < b[3]
            && p.y < b[4]
            && p.z < b[5]
        {
            return Some(hint);
        }
        let t = self.search(p)?;
        self.last.store(t, Ordering::Relaxed);
        Some(t)
    }

    /// [`VolumeSet::tile_at`] without the hint.
    fn search(&self, p: Vec3) -> Option<usize> {
        let mut index = [0usize; 3];
        for (a, slot) in index.iter_mut().enumerate() {
            let e = self.edges[a].as_slice();
            let n = e.len() - 1;
            let (first, last) = (e[0], e[n]);
            let v = p[a];
            if !(v >= first && v <= last) {
                return None;
            }
            // Tiles are of one size but the last: a guess, then a step or two.
            let mut k = (((v - first) * self.scale[a]) as usize).min(n - 1);
            while k > 0 && v < e[k] {
                k -= 1;
            }
            while k + 1 < n && v >= e[k + 1] {
                k += 1;
            }
            *slot = k;
        }
        let [nx, ny, _] = self.index.tiles_per_axis.map(|n| n as usize);
        Some(index[0] + nx * (index[1] + ny * index[2]))
    }

    /// The loaded tile whose box holds `p`, with its number; `None` outside the set or
    /// where that tile is not loaded.
    #[inline]
    pub fn volume_at(&self, p: Vec3) -> Option<(usize, &Volume<'_>)> {
        let t = self.tile_at(p)?;
        let loaded = self.slots[t].loaded.as_ref()?;
        Some((t, shorten(&loaded.volume)))
    }

    /// Radiance SH at `p` from the tile that holds it ([`Volume::sample`]); `None`
    /// outside the set or where that tile is not loaded (request it first).
    #[inline]
    pub fn sample<const N: usize>(&self, p: Vec3, mode: Mode) -> Option<ShRgb<N>> {
        self.volume_at(p).map(|(_, v)| v.sample::<N>(p, mode))
    }

    /// Irradiance at `p` for unit normal `n` ([`Volume::irradiance`]); `None` as for
    /// [`sample`](Self::sample).
    pub fn irradiance(&self, p: Vec3, n: Vec3, mode: Mode) -> Option<Vec3> {
        self.volume_at(p).map(|(_, v)| v.irradiance(p, n, mode))
    }
}

#[cfg(feature = "std")]
impl VolumeSet {
    /// Reads the index at `path` (its tiles are the files beside it).
    pub fn open(path: &std::path::Path, budget: usize) -> Result<Self, RuntimeError> {
        let text = std::fs::read_to_string(path).map_err(|source| {
            RuntimeError::Format(irv_format::FormatError::Io {
                path: path.to_path_buf(),
                source,
            })
        })?;
        let mut set = Self::from_json(&text, budget)?;
        set.dir = Some(path.parent().map(|p| p.to_path_buf()).unwrap_or_default());
        Ok(set)
    }

    /// Loads every tile [`poll`](Self::poll) hands out from the index's folder (a set
    /// made by [`open`](Self::open)); returns how many it loaded.
    pub fn load_requested(&mut self) -> Result<usize, RuntimeError> {
        let Some(dir) = self.dir.clone() else {
            return Ok(0);
        };
        let mut n = 0;
        while let Some(r) = self.poll() {
            let (tile, path) = (r.tile, dir.join(r.file));
            let data = std::fs::read(&path).map_err(|source| {
                RuntimeError::Format(irv_format::FormatError::Io { path, source })
            })?;
            self.load(tile, &data)?;
            n += 1;
        }
        Ok(n)
    }
}
