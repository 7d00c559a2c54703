//! Tiled bakes: the bake box split into tiles (`[tiles]`), each baked on its own into a
//! volume file, in shards that separate processes or machines bake apart; the index
//! that names the tiles is `irv_format::TileSet`.
//!
//! A tile is a box of whole root cells of the whole bake's lattice, and neighbours share
//! the sample planes of their common face. Each tile is baked at the whole lattice's
//! positions ([`TileFrame`]) against the whole scene ([`crate::bake_tile`]), so a tile's file depends only on
//! the scene, the settings and its index: which process baked it, and which other tiles
//! it baked, change nothing. Shards are a deterministic split of the tiles balanced by
//! an estimate of their cost ([`TilePlan::shard`]).

use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::config::BakeConfig;
use crate::fixup::encode::scene_hash;
use crate::place::TileFrame;
use crate::scene::sky::Sky;
use crate::scene::{Aabb, Scene};
use crate::trace::estimator::hash64;

/// Most tiles a plan may hold (the index's limit).
pub const MAX_TILES: usize = irv_format::tileset::MAX_TILES;

/// One tile of a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct Tile {
    /// Position in the plan's grid of tiles.
    pub index: [u32; 3],
    /// Its place in the whole lattice.
    pub frame: TileFrame,
    /// Its box (the volume file's bounds).
    pub bounds: Aabb,
    /// Estimated cost, in points to trace: a grid's corners; in an octree, per root cell
    /// an eighth of its finest lattice where it holds geometry, and at least its lattice
    /// two levels down (what its error tests trace) everywhere.
    pub cost: u64,
}

/// How a config's bake splits into tiles.
#[derive(Clone, Debug, PartialEq)]
pub struct TilePlan {
    /// The whole lattice's box: the tiles' union.
    pub bounds: Aabb,
    /// Tiles along each axis.
    pub tiles_per_axis: [u32; 3],
    /// Every tile, x fastest, then y, then z.
    pub tiles: Vec<Tile>,
    /// Root cells per tile along each axis (the last tile of an axis may hold fewer).
    pub root_cells_per_tile: [u32; 3],
    /// [`settings_hash`] of the config.
    pub settings_hash: u64,
    /// [`settings_hash`] of the config without its `[tiles]`: what the radiance cache
    /// depends on (the whole scene's, whatever the tiling).
    pub cache_settings_hash: u64,
    /// The scene's hash, as each tile's metadata has it.
    pub scene_hash: u64,
}

impl TilePlan {
    /// The tiles of `config`'s `[tiles]` over its bake box for `scene`, whose geometry
    /// (`bvh`) weighs the costs.
    pub fn new(config: &BakeConfig, scene: &Scene, bvh: &Bvh) -> Result<Self, BakeError> {
        let bad = |what: String| BakeError::settings(what);
        let tiles = config
            .tiles
            .ok_or_else(|| bad("the config has no [tiles]".into()))?;
        let (bounds, _) = config.bake_box(scene);
        let spacing = config.grid.spacing;
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(bad(format!("spacing {spacing} must be a positive length")));
        }
        if bounds.is_empty() || !bounds.min.is_finite() || !bounds.max.is_finite() {
            return Err(bad("the bake box is empty or not finite".into()));
        }
        let levels = config.octree_settings().map_or(0, |o| o.max_level);
        if levels > 10 {
            return Err(bad(format!("octree max_level {levels} too deep to tile")));
        }
        let fine = 1u32 << levels;
        let root_size = spacing * fine as f32;
        let extent = bounds.max - bounds.min;
        let too_many = || {
            bad(format!(
                "a {extent} m box at spacing {spacing} m has too many cells to tile; raise the spacing"
            ))
        };
        let dims_f = (extent / root_size).ceil().max(Vec3::ONE);
        if dims_f.max_element() * fine as f32 >= (1u32 << 20) as f32 {
            return Err(too_many());
        }
        let dims = dims_f.to_array().map(|c| c as u32);
        // The whole lattice as the untiled bake lays it out: a grid grows the box to
        // whole cells, an octree stretches its cells over the box.
        let max = if levels == 0 {
            bounds.min + dims_f * spacing
        } else {
            bounds.max
        };
        let origin = bounds.min.to_array().map(|v| v as f64);
        let step: [f64; 3] =
            [0, 1, 2].map(|a| (max[a] as f64 - origin[a]) / (dims[a] as f64 * fine as f64));
        let per_tile: [u32; 3] = [0, 1, 2].map(|a| {
            let root = step[a] * fine as f64;
            ((tiles.size as f64 / root).round() as u32).clamp(1, dims[a])
        });
        let tiles_per_axis = [0, 1, 2].map(|a| dims[a].div_ceil(per_tile[a]));
        let count = tiles_per_axis
            .iter()
            .try_fold(1usize, |n, &c| n.checked_mul(c as usize))
            .filter(|&n| n <= MAX_TILES)
            .ok_or_else(|| {
                bad(format!(
                    "{tiles_per_axis:?} tiles (limit {MAX_TILES}); raise tiles.size"
                ))
            })?;
        let points = [0, 1, 2].map(|a| dims[a] * fine + 1);
        let mut out = Vec::with_capacity(count);
        for z in 0..tiles_per_axis[2] {
            for y in 0..tiles_per_axis[1] {
                for x in 0..tiles_per_axis[0] {
                    let index = [x, y, z];
                    let first = [0, 1, 2].map(|a| index[a] * per_tile[a]);
                    let tile_dims = [0, 1, 2].map(|a| per_tile[a].min(dims[a] - first[a]));
                    let frame = TileFrame {
                        origin,
                        step,
                        offset: first.map(|f| f * fine),
                        dims: tile_dims,
                        points,
                    };
                    let cost = tile_cost(bvh, &frame, fine);
                    out.push(Tile {
                        index,
                        bounds: frame.bounds(fine),
                        frame,
                        cost,
                    });
                }
            }
        }
        Ok(Self {
            bounds: Aabb {
                min: bounds.min,
                max: TileFrame {
                    origin,
                    step,
                    offset: [0; 3],
                    dims,
                    points,
                }
                .bounds(fine)
                .max,
            },
            tiles_per_axis,
            tiles: out,
            root_cells_per_tile: per_tile,
            settings_hash: settings_hash(config)?,
            cache_settings_hash: settings_hash(&BakeConfig {
                tiles: None,
                ..config.clone()
            })?,
            scene_hash: scene_hash(scene),
        })
    }

    /// The tiles shard `shard` of `count` bakes, ascending: the costliest tile first to
    /// the least loaded shard (the lower on a tie), so the split depends only on the
    /// plan.
    pub fn shard(&self, shard: u32, count: u32) -> Result<Vec<usize>, BakeError> {
        if count == 0 || shard >= count {
            return Err(BakeError::settings(format!(
                "shard {shard}/{count}: the shard must be below the count"
            )));
        }
        let mut order: Vec<usize> = (0..self.tiles.len()).collect();
        order.sort_by_key(|&t| (std::cmp::Reverse(self.tiles[t].cost), t));
        let mut load = vec![0u64; count as usize];
        let mut mine = Vec::new();
        for t in order {
            let (s, _) = load
                .iter()
                .enumerate()
                .min_by_key(|&(s, l)| (*l, s))
                .expect("count > 0");
            load[s] += self.tiles[t].cost.max(1);
            if s as u32 == shard {
                mine.push(t);
            }
        }
        mine.sort_unstable();
        Ok(mine)
    }

    /// What a saved radiance cache for this plan's tiles is keyed by: the scene and the
    /// settings but the tiling ([`crate::trace::cache::RadianceCache::to_bytes`]).
    pub fn cache_key(&self) -> u64 {
        hash64(self.cache_settings_hash ^ hash64(self.scene_hash))
    }

    /// Whether a volume's metadata and bounds are those of tile `t` of this plan, baked
    /// from this scene with these settings (a finished tile a rerun keeps).
    pub fn is_current(&self, t: usize, metadata: &irv_format::Metadata, bounds: Aabb) -> bool {
        let tile = &self.tiles[t];
        let setting = |k: &str| metadata.settings.get(k);
        metadata.scene_hash == format!("{:016x}", self.scene_hash)
            && setting("tile_settings_hash")
                == Some(&serde_json::json!(format!("{:016x}", self.settings_hash)))
            && setting("tile_index") == Some(&serde_json::json!(tile.index))
            && bounds.min.to_array().map(f32::to_bits)
                == tile.bounds.min.to_array().map(f32::to_bits)
            && bounds.max.to_array().map(f32::to_bits)
                == tile.bounds.max.to_array().map(f32::to_bits)
    }
}

/// Points the tile's root cells are expected to trace: a grid's corners; in an octree,
/// an eighth of a root cell's finest lattice where it holds geometry (refined there,
/// not everywhere), at least the lattice two levels down that it traces elsewhere (what the error tests
/// trace before they stop), which on the bundled scenes' bakes is within a factor of
/// two of what the tiles traced.
fn tile_cost(bvh: &Bvh, frame: &TileFrame, fine: u32) -> u64 {
    let mut cost = 0u64;
    let (near, far) = if fine == 1 {
        (1, 1)
    } else {
        let far = (fine.min(4) as u64 + 1).pow(3);
        (((fine as u64 + 1).pow(3) / 8).max(far), far)
    };
    for z in 0..frame.dims[2] {
        for y in 0..frame.dims[1] {
            for x in 0..frame.dims[0] {
                let lo = frame.world([x * fine, y * fine, z * fine]);
                let hi = frame.world([(x + 1) * fine, (y + 1) * fine, (z + 1) * fine]);
                cost += if fine > 1 && bvh.overlaps_box(lo, hi) {
                    near
                } else {
                    far
                };
            }
        }
    }
    cost
}

/// A hash of what a tile's bake depends on besides the scene and its index: the
/// config's settings (not the threads, which change nothing, nor where the config
/// file is), the sky's texels and the baker's version.
pub fn settings_hash(config: &BakeConfig) -> Result<u64, BakeError> {
    let mut c = config.clone();
    c.run.threads = 0;
    c.base_dir = Default::default();
    c.sky.map = None;
    let mut h = 0u64;
    let mut mix = |x: u64| h = hash64(h ^ x);
    for b in format!("{c:?} {}", env!("CARGO_PKG_VERSION")).bytes() {
        mix(b as u64);
    }
    let texels: Vec<Vec3> = match config.sky()? {
        Sky::Constant(c) => vec![c],
        Sky::Map(map) => match &*map {
            irv_sh::env::EnvMap::Equirect {
                width,
                height,
                texels,
            } => {
                mix(*width as u64);
                mix(*height as u64);
                texels.clone()
            }
            irv_sh::env::EnvMap::Cube { size, faces } => {
                mix(*size as u64);
                faces.concat()
            }
            irv_sh::env::EnvMap::Angular { size, texels } => {
                mix(*size as u64 | 1 << 40);
                texels.clone()
            }
            #[allow(unreachable_patterns)]
            _ => Vec::new(),
        },
    };
    for t in texels {
        for v in t.to_array() {
            mix(v.to_bits() as u64);
        }
    }
    Ok(h)
}
