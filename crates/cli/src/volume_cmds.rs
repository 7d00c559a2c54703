//! `irv validate` and `irv info`: check and summarise volume files (and PRT transfer
//! files, recognised by their magic).

use std::path::Path;

use anyhow::Result;
use irv_format::layout::{NO_CHILD, SectionKind};
use irv_format::{AlignedBytes, FormatError, Transfer, Volume};
use serde::Serialize;

fn load(path: &Path) -> Result<AlignedBytes, FormatError> {
    AlignedBytes::read_file(path)
}

/// Prints the verdict; returns whether the file is valid.
pub(crate) fn validate(path: &Path) -> Result<bool> {
    let verdict = load(path).and_then(|b| match Volume::from_bytes(b.as_bytes()) {
        Ok(v) => Ok(summary_line(&v)),
        // A transfer file: validate it as one.
        Err(FormatError::WrongFileType { .. }) => {
            Transfer::from_bytes(b.as_bytes()).map(|t| transfer_summary(&t))
        }
        Err(e) => Err(e),
    });
    match verdict {
        Ok(line) => {
            println!("{}: valid ({line})", path.display());
            Ok(true)
        }
        Err(e) => {
            println!("{}: invalid: {e}", path.display());
            println!("code: {}", e.code());
            Ok(false)
        }
    }
}

fn transfer_summary(t: &Transfer<'_>) -> String {
    let (major, minor) = t.version();
    let r = t.record();
    format!(
        "transfer file, format {major}.{minor}, {} meshes, {} vertices, {} L{}{}",
        r.mesh_count,
        r.vertex_count,
        t.kind().name(),
        r.bands - 1,
        if r.bounces > 0 {
            format!(", {} bounces", r.bounces)
        } else {
            String::new()
        }
    )
}

#[derive(Serialize)]
struct TransferInfo {
    file: String,
    format_version: [u16; 2],
    bytes: usize,
    kind: &'static str,
    bands: u32,
    bounces: u8,
    rays_per_vertex: u32,
    meshes: Vec<TransferMeshInfo>,
    generator: String,
    settings: std::collections::BTreeMap<String, serde_json::Value>,
}

#[derive(Serialize)]
struct TransferMeshInfo {
    name: String,
    vertices: u32,
    triangles: u32,
    bounds_min: [f32; 3],
    bounds_max: [f32; 3],
}

fn transfer_info(path: &Path, bytes: &AlignedBytes, json: bool) -> Result<()> {
    let t = Transfer::from_bytes(bytes.as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let r = t.record();
    let info = TransferInfo {
        file: path.display().to_string(),
        format_version: [t.version().0, t.version().1],
        bytes: bytes.as_bytes().len(),
        kind: t.kind().name(),
        bands: t.bands(),
        bounces: r.bounces,
        rays_per_vertex: r.rays,
        meshes: (0..t.mesh_count())
            .filter_map(|k| t.mesh(k))
            .map(|m| TransferMeshInfo {
                name: m.name.to_owned(),
                vertices: m.record.vertex_count,
                triangles: m.record.index_count / 3,
                bounds_min: m.record.bounds_min,
                bounds_max: m.record.bounds_max,
            })
            .collect(),
        generator: t.metadata().generator.clone(),
        settings: t.metadata().settings.clone(),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(());
    }
    println!("file        {} ({} bytes)", info.file, info.bytes);
    println!(
        "format      irv transfer {}.{}",
        info.format_version[0], info.format_version[1]
    );
    println!(
        "transfer    {}, L{}, {} bounces, {} rays per vertex",
        info.kind,
        info.bands - 1,
        info.bounces,
        info.rays_per_vertex
    );
    for m in &info.meshes {
        println!(
            "mesh        {:?}: {} vertices, {} triangles, bounds {:?} to {:?}",
            m.name, m.vertices, m.triangles, m.bounds_min, m.bounds_max
        );
    }
    println!("generator   {}", info.generator);
    Ok(())
}

fn summary_line(v: &Volume<'_>) -> String {
    let (major, minor) = v.version();
    format!(
        "format {major}.{minor}, {} samples, {} nodes, L{} {}",
        v.sample_count(),
        v.nodes().len(),
        v.bands() - 1,
        v.encoding().name()
    )
}

#[derive(Serialize)]
struct Info {
    file: String,
    format_version: [u16; 2],
    bytes: usize,
    bounds_min: [f32; 3],
    bounds_max: [f32; 3],
    root_dims: [u32; 3],
    root_cell_size: [f32; 3],
    min_level: u8,
    max_level: u8,
    bands: u32,
    encoding: &'static str,
    samples: usize,
    samples_with_gradients: usize,
    valid_samples: usize,
    /// Valid samples by how they came to be: moved out of geometry, filled from
    /// neighbours, walled off from the light (blended only where nothing else has weight).
    relocated_samples: usize,
    dilated_samples: usize,
    unreachable_samples: usize,
    nodes: usize,
    leaves_per_level: Vec<usize>,
    links: usize,
    path_samples: usize,
    /// Leaves with a visibility lattice, and its points per axis (0 without).
    visibility_leaves: usize,
    visibility_points_per_axis: u32,
    sections: Vec<SectionInfo>,
    metadata: serde_json::Value,
}

#[derive(Serialize)]
struct SectionInfo {
    kind: String,
    offset: u64,
    bytes: u64,
}

pub(crate) fn info(path: &Path, json: bool) -> Result<()> {
    let bytes = load(path)?;
    let v = match Volume::from_bytes(bytes.as_bytes()) {
        Err(FormatError::WrongFileType { .. }) => return transfer_info(path, &bytes, json),
        r => r.map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
    };
    let r = v.record();
    let mut leaves = vec![0usize; r.max_level as usize + 1];
    for n in v.nodes().iter().filter(|n| n.first_child == NO_CHILD) {
        leaves[n.level as usize] += 1;
    }
    use irv_format::layout::validity;
    let flagged = |bits: u8| v.validity().iter().filter(|&&f| f & bits == bits).count();
    let info = Info {
        file: path.display().to_string(),
        format_version: [v.version().0, v.version().1],
        bytes: bytes.as_bytes().len(),
        bounds_min: r.bounds_min,
        bounds_max: r.bounds_max,
        root_dims: r.root_dims,
        root_cell_size: std::array::from_fn(|a| {
            (r.bounds_max[a] - r.bounds_min[a]) / r.root_dims[a] as f32
        }),
        min_level: r.min_level,
        max_level: r.max_level,
        bands: v.bands(),
        encoding: v.encoding().name(),
        samples: v.sample_count(),
        samples_with_gradients: v.gradient_count(),
        valid_samples: flagged(validity::VALID),
        relocated_samples: flagged(validity::VALID | validity::RELOCATED),
        dilated_samples: flagged(validity::VALID | validity::DILATED),
        unreachable_samples: flagged(validity::VALID | validity::UNREACHABLE),
        nodes: v.nodes().len(),
        leaves_per_level: leaves,
        links: v.links().len(),
        path_samples: v.path_sample_count(),
        visibility_leaves: v.visibility().map_or(0, |vis| vis.entries.len()),
        visibility_points_per_axis: v.visibility().map_or(0, |vis| vis.side + 1),
        sections: v
            .sections()
            .iter()
            .map(|e| SectionInfo {
                kind: SectionKind::from_u32(e.kind)
                    .map(|k| k.name().to_owned())
                    .unwrap_or_else(|| format!("unknown ({})", e.kind)),
                offset: e.offset,
                bytes: e.length,
            })
            .collect(),
        metadata: serde_json::to_value(v.metadata())?,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(());
    }
    println!(
        "{}: irv volume format {}.{}, {} bytes",
        info.file, info.format_version[0], info.format_version[1], info.bytes
    );
    println!("bounds      {:?} .. {:?}", info.bounds_min, info.bounds_max);
    println!(
        "root grid   {:?} cells of {:?} m",
        info.root_dims, info.root_cell_size
    );
    println!(
        "levels      {}..={}, leaves per level {:?}",
        info.min_level, info.max_level, info.leaves_per_level
    );
    println!(
        "samples     {} ({} valid, {} with gradients), L{} {}",
        info.samples,
        info.valid_samples,
        info.samples_with_gradients,
        info.bands - 1,
        info.encoding
    );
    println!(
        "validity    {} relocated, {} dilated, {} unreachable",
        info.relocated_samples, info.dilated_samples, info.unreachable_samples
    );
    println!("octree      {} nodes, {} links", info.nodes, info.links);
    if info.path_samples > 0 {
        println!("path        {} samples", info.path_samples);
    }
    if info.visibility_leaves > 0 {
        println!(
            "visibility  {} leaves, lattices of {}^3 points",
            info.visibility_leaves, info.visibility_points_per_axis
        );
    }
    println!("sections");
    for s in &info.sections {
        println!("  {:<14} {:>12} bytes at {}", s.kind, s.bytes, s.offset);
    }
    println!("metadata    {}", serde_json::to_string(&info.metadata)?);
    Ok(())
}
