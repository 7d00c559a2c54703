//! The writer: deterministic bytes, atomic files.

use alloc::vec::Vec;

use crate::FormatError;
use crate::encoding::Coefficients;
use crate::layout::*;
use crate::volume::VolumeData;

fn push_pod<T: bytemuck::Pod>(out: &mut Vec<u8>, v: &T) {
    out.extend_from_slice(bytemuck::bytes_of(v));
}

fn push_slice<T: bytemuck::Pod>(out: &mut Vec<u8>, v: &[T]) {
    out.extend_from_slice(bytemuck::cast_slice(v));
}

fn pad_to(out: &mut Vec<u8>, align: usize) {
    while !out.len().is_multiple_of(align) {
        out.push(0);
    }
}

/// Serialises a volume. The same volume always gives the same bytes (fixed section
/// order, zero padding, sorted JSON keys), and the result is validated by the reader
/// before it is returned, so a file this function produces always loads.
pub fn to_bytes(v: &VolumeData) -> Result<Vec<u8>, FormatError> {
    let n = v.positions.len();
    let sample_count = u32::try_from(n).map_err(|_| FormatError::CountOverflow {
        what: "sample count",
    })?;
    let node_count = u32::try_from(v.nodes.len())
        .map_err(|_| FormatError::CountOverflow { what: "node count" })?;
    let link_count = u32::try_from(v.links.len())
        .map_err(|_| FormatError::CountOverflow { what: "link count" })?;
    let encoding = v.coefficients.encoding();
    let mut payloads: Vec<(SectionKind, Vec<u8>)> = Vec::new();

    let record = VolumeRecord {
        bounds_min: v.bounds_min,
        bounds_max: v.bounds_max,
        root_dims: v.root_dims,
        sample_count,
        min_level: v.min_level,
        max_level: v.max_level,
        bands: v.bands,
        encoding: encoding as u8,
        node_count,
        link_count,
        reserved: [0; 3],
    };
    payloads.push((SectionKind::Volume, bytemuck::bytes_of(&record).to_vec()));

    // Each node's visibility entry comes from `v.visibility` (nodes not listed: none).
    let mut nodes = v.nodes.clone();
    let visibility = match &v.visibility {
        Some(vis) => Some(pack_visibility(vis, &mut nodes)?),
        None => {
            nodes.iter_mut().for_each(|n| n.visibility = [0; 3]);
            None
        }
    };
    let mut octree = Vec::with_capacity(v.nodes.len() * 48 + v.links.len() * 16);
    push_slice(&mut octree, &nodes);
    push_slice(&mut octree, &v.links);
    payloads.push((SectionKind::Octree, octree));

    let mut samples = Vec::new();
    push_slice(&mut samples, &v.positions);
    pad_to(&mut samples, 16);
    match &v.coefficients {
        Coefficients::F32(c) => push_slice(&mut samples, c),
        Coefficients::F16(c) => push_slice(&mut samples, c),
        Coefficients::Unorm8 { l0, rest } => {
            push_slice(&mut samples, l0);
            samples.extend_from_slice(rest);
        }
    }
    payloads.push((SectionKind::Samples, samples));

    if let Some(g) = &v.gradients {
        let words = n.div_ceil(32);
        let mut bitmap = alloc::vec![0u32; words];
        // The values are stored in list order and read back by rank in sample order:
        // any other order would hand each sample another's gradients.
        if g.samples.windows(2).any(|w| w[0] >= w[1]) {
            return Err(FormatError::InvalidField {
                what: "gradient samples must be strictly increasing",
            });
        }
        for &s in &g.samples {
            let s = s as usize;
            if s >= n {
                return Err(FormatError::IndexOutOfRange {
                    what: "gradient sample",
                    index: s as u64,
                    limit: n as u64,
                });
            }
            bitmap[s / 32] |= 1 << (s % 32);
        }
        let mut rank = Vec::with_capacity(words);
        let mut acc = 0u32;
        for w in &bitmap {
            rank.push(acc);
            acc += w.count_ones();
        }
        let mut out = Vec::new();
        push_pod(
            &mut out,
            &GradientsRecord {
                present_count: g.samples.len() as u32,
                reserved: [0; 3],
            },
        );
        push_slice(&mut out, &bitmap);
        push_slice(&mut out, &rank);
        push_slice(&mut out, &g.values);
        payloads.push((SectionKind::Gradients, out));
    }

    payloads.push((SectionKind::Validity, v.validity.clone()));
    let json = serde_json::to_vec(&v.metadata).map_err(|_| FormatError::Metadata)?;
    payloads.push((SectionKind::Metadata, json));

    if let Some(p) = &v.path {
        let mut out = Vec::new();
        push_pod(
            &mut out,
            &PathRecord {
                count: p.times.len() as u32,
                bands: p.bands,
                has_gradients: p.gradients.is_some() as u32,
                reserved: 0,
            },
        );
        push_slice(&mut out, &p.times);
        push_slice(&mut out, &p.positions);
        push_slice(&mut out, &p.coefficients);
        if let Some(g) = &p.gradients {
            push_slice(&mut out, g);
        }
        payloads.push((SectionKind::PathSamples, out));
    }

    if let Some(section) = visibility {
        payloads.push((SectionKind::Visibility, section));
    }

    let payloads: Vec<(u32, Vec<u8>)> = payloads.into_iter().map(|(k, p)| (k as u32, p)).collect();
    let out = crate::container::write(MAGIC, (VERSION_MAJOR, VERSION_MINOR), &payloads);

    // Never hand out bytes the reader would refuse.
    let aligned = crate::AlignedBytes::copy_from(&out);
    crate::Volume::from_bytes(aligned.as_bytes())?;
    Ok(out)
}

/// Writes a volume to `path` atomically: a temporary file beside it, `fsync`, rename over
/// the target, `fsync` of the folder. An interrupted write leaves either the old file or
/// the new one under `path`, never a partial one.
#[cfg(feature = "std")]
pub fn write_atomic(path: &std::path::Path, v: &VolumeData) -> Result<(), FormatError> {
    write_bytes_atomic(path, &to_bytes(v)?)
}

/// [`write_atomic`] for bytes already serialised (a transfer file, for one).
#[cfg(feature = "std")]
pub(crate) fn write_bytes_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), FormatError> {
    use std::io::Write;
    let io = |p: &std::path::Path| {
        let p = p.to_path_buf();
        move |source| FormatError::Io { path: p, source }
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io(path))?;
        // Make the rename itself durable.
        #[cfg(unix)]
        std::fs::File::open(&dir)
            .and_then(|d| d.sync_all())
            .map_err(io(&dir))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The visibility section for `vis`, setting each listed leaf's entry in `nodes` (and
/// clearing the others'): entries in node order, each lattice as a palette of its
/// distinct bytes and the fewest index bits that address it.
fn pack_visibility(vis: &crate::Visibility, nodes: &mut [Node]) -> Result<Vec<u8>, FormatError> {
    let bad = |entry: u32, what| FormatError::Visibility { entry, what };
    let side = vis.side as u32;
    if !(1..=MAX_VISIBILITY_SIDE).contains(&side) {
        return Err(bad(u32::MAX, "lattice side outside 1..=8"));
    }
    let points = ((side + 1) * (side + 1) * (side + 1)) as usize;
    if vis.leaves.len() >= 1 << 24 {
        return Err(FormatError::CountOverflow {
            what: "visibility entries",
        });
    }
    nodes.iter_mut().for_each(|n| n.visibility = [0; 3]);
    let mut order: Vec<usize> = (0..vis.leaves.len()).collect();
    order.sort_by_key(|&k| vis.leaves[k].0);
    let mut entries: Vec<VisibilityEntry> = Vec::with_capacity(order.len());
    let mut pool: Vec<u8> = Vec::new();
    for (e, &k) in order.iter().enumerate() {
        let (node, lattice) = &vis.leaves[k];
        let e = e as u32;
        let n = nodes
            .get_mut(*node as usize)
            .ok_or(bad(e, "node out of range"))?;
        if n.first_child != NO_CHILD {
            return Err(bad(e, "only leaves have visibility"));
        }
        if n.visibility != [0; 3] {
            return Err(bad(e, "a leaf listed twice"));
        }
        if lattice.len() != points {
            return Err(bad(e, "lattice size is not (side + 1)^3"));
        }
        let id = e + 1;
        n.visibility = [id as u8, (id >> 8) as u8, (id >> 16) as u8];
        let mut palette = lattice.clone();
        palette.sort_unstable();
        palette.dedup();
        let bits: u8 = match palette.len() {
            1 => 0,
            2 => 1,
            3..=4 => 2,
            5..=16 => 4,
            _ => 8,
        };
        let offset = u32::try_from(pool.len()).map_err(|_| FormatError::CountOverflow {
            what: "visibility pool",
        })?;
        entries.push(VisibilityEntry {
            offset,
            palette_len: palette.len() as u16,
            index_bits: bits,
            reserved: 0,
        });
        pool.extend_from_slice(&palette);
        if bits > 0 {
            let start = pool.len();
            pool.resize(start + (points * bits as usize).div_ceil(8), 0);
            for (i, b) in lattice.iter().enumerate() {
                // The palette is sorted: the index is the byte's rank.
                let index = palette.binary_search(b).unwrap_or(0) as u8;
                let bit = i * bits as usize;
                pool[start + bit / 8] |= index << (bit % 8);
            }
        }
    }
    let mut out = Vec::new();
    push_pod(
        &mut out,
        &VisibilityRecord {
            side,
            entry_count: entries.len() as u32,
            pool_bytes: u32::try_from(pool.len()).map_err(|_| FormatError::CountOverflow {
                what: "visibility pool",
            })?,
            reserved: 0,
        },
    );
    push_slice(&mut out, &entries);
    out.extend_from_slice(&pool);
    Ok(out)
}
