//! The writer: deterministic bytes, atomic files.

use alloc::vec::Vec;

use crate::FormatError;
use crate::crc::crc32c;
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

    let mut octree = Vec::with_capacity(v.nodes.len() * 48 + v.links.len() * 16);
    push_slice(&mut octree, &v.nodes);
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

    // Lay out: header, table, then each payload at a 16-byte boundary.
    let table_end = HEADER_SIZE + SECTION_ENTRY_SIZE * payloads.len();
    let mut out = alloc::vec![0u8; table_end];
    let mut entries = Vec::with_capacity(payloads.len());
    for (kind, payload) in &payloads {
        pad_to(&mut out, SECTION_ALIGN as usize);
        entries.push(SectionEntry {
            kind: *kind as u32,
            alignment: SECTION_ALIGN,
            offset: out.len() as u64,
            length: payload.len() as u64,
            crc32c: crc32c(payload),
            reserved: 0,
        });
        out.extend_from_slice(payload);
    }
    pad_to(&mut out, SECTION_ALIGN as usize);
    let total = out.len() as u64;
    out[0..8].copy_from_slice(&MAGIC);
    out[8..10].copy_from_slice(&VERSION_MAJOR.to_le_bytes());
    out[10..12].copy_from_slice(&VERSION_MINOR.to_le_bytes());
    out[12..16].copy_from_slice(&0u32.to_le_bytes());
    out[16..24].copy_from_slice(&total.to_le_bytes());
    out[24..28].copy_from_slice(&(entries.len() as u32).to_le_bytes());
    out[HEADER_SIZE..table_end].copy_from_slice(bytemuck::cast_slice(&entries));
    let crc = header_crc(&out[..table_end]);
    out[28..32].copy_from_slice(&crc.to_le_bytes());

    // Never hand out bytes the reader would refuse.
    let aligned = crate::AlignedBytes::copy_from(&out);
    crate::Volume::from_bytes(aligned.as_bytes())?;
    Ok(out)
}

/// CRC-32C of the header without its CRC field, followed by the section table.
pub(crate) fn header_crc(header_and_table: &[u8]) -> u32 {
    let mut c = crate::crc::crc32c_update(!0, &header_and_table[..28]);
    c = crate::crc::crc32c_update(c, &header_and_table[32..]);
    !c
}

/// Writes a volume to `path` atomically: a temporary file beside it, `fsync`, rename over
/// the target, `fsync` of the folder. An interrupted write leaves either the old file or
/// the new one under `path`, never a partial one.
#[cfg(feature = "std")]
pub fn write_atomic(path: &std::path::Path, v: &VolumeData) -> Result<(), FormatError> {
    use std::io::Write;
    let bytes = to_bytes(v)?;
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
        f.write_all(&bytes).map_err(io(&tmp))?;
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
