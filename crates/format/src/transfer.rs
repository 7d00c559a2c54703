//! The PRT transfer file (`.irvt`): per-vertex transfer vectors of meshes in their own
//! object space, specified in `docs/FORMAT.md` beside the volume format. Same container
//! (header, section table, CRC per section), its own magic and section kinds (numbered
//! from 16, so an error naming a kind names one section of either file type).
//!
//! A vertex's outgoing radiance under lighting `L` (radiance SH in object space, irv
//! convention) is `Σ_i T[i][c] · L_i[c]` per channel `c`: one dot product per channel.

use alloc::collections::BTreeMap;
use alloc::string::String;
use alloc::vec::Vec;

use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

use crate::FormatError;

/// `\x89IRT\r\n\x1a\n`: the volume magic's trick with "IRT".
pub const MAGIC: [u8; 8] = [0x89, b'I', b'R', b'T', b'\r', b'\n', 0x1A, b'\n'];
/// Major version this crate writes and the newest it reads.
pub const VERSION_MAJOR: u16 = 1;
/// Minor version this crate writes.
pub const VERSION_MINOR: u16 = 0;
/// Largest band count a transfer file stores (as volumes: L15).
pub const MAX_TRANSFER_BANDS: u8 = 16;

/// Section kinds of a transfer file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u32)]
#[non_exhaustive]
pub enum TransferSectionKind {
    /// [`TransferRecord`].
    Transfer = 16,
    /// One [`MeshRecord`] per mesh.
    Meshes = 17,
    /// One [`TransferVertex`] per vertex, meshes one after another.
    Vertices = 18,
    /// `u32` triangle indices, each relative to its mesh's first vertex.
    Indices = 19,
    /// `bands² · 3` f32 per vertex.
    Vectors = 20,
    /// UTF-8 JSON ([`TransferMetadata`]).
    Metadata = 21,
}

impl TransferSectionKind {
    /// Every kind, in the order the writer emits them; all are required.
    pub const ALL: [TransferSectionKind; 6] = [
        TransferSectionKind::Transfer,
        TransferSectionKind::Meshes,
        TransferSectionKind::Vertices,
        TransferSectionKind::Indices,
        TransferSectionKind::Vectors,
        TransferSectionKind::Metadata,
    ];

    /// The kind with this number, if this version knows it.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == v)
    }

    /// Lower-case name, as errors print it.
    pub fn name(self) -> &'static str {
        match self {
            TransferSectionKind::Transfer => "transfer",
            TransferSectionKind::Meshes => "transfer meshes",
            TransferSectionKind::Vertices => "transfer vertices",
            TransferSectionKind::Indices => "transfer indices",
            TransferSectionKind::Vectors => "transfer vectors",
            TransferSectionKind::Metadata => "transfer metadata",
        }
    }
}

/// What a transfer vector accounts for (Sloan, Kautz and Snyder 2002, section 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum TransferKind {
    /// The clamped cosine alone: equal to irradiance shading, `ρ/π · E(n)`.
    Unshadowed = 0,
    /// Times the object's visibility of the distant lighting: self-shadowing.
    Shadowed = 1,
    /// Shadowed, plus light the object reflects onto itself over `bounces` bounces.
    Interreflected = 2,
}

impl TransferKind {
    /// The kind with this number.
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Unshadowed),
            1 => Some(Self::Shadowed),
            2 => Some(Self::Interreflected),
            _ => None,
        }
    }

    /// Lower-case name, as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Unshadowed => "unshadowed",
            Self::Shadowed => "shadowed",
            Self::Interreflected => "interreflected",
        }
    }
}

/// The transfer section (32 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct TransferRecord {
    /// Number of meshes (≥ 1).
    pub mesh_count: u32,
    /// Vertices of all meshes.
    pub vertex_count: u32,
    /// Indices of all meshes (a multiple of 3 per mesh).
    pub index_count: u32,
    /// SH bands of every transfer vector (1..=16).
    pub bands: u8,
    /// [`TransferKind`].
    pub kind: u8,
    /// Bounces of interreflection (≥ 1 for interreflected, 0 otherwise).
    pub bounces: u8,
    /// Zero.
    pub reserved0: u8,
    /// Rays per vertex the bake traced (0 for unshadowed, which is exact).
    pub rays: u32,
    /// Zero.
    pub reserved: [u32; 3],
}

/// One mesh (48 bytes). Meshes are contiguous: each starts where the previous ends.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct MeshRecord {
    /// Index of its first vertex in the vertex section.
    pub first_vertex: u32,
    /// Its vertices.
    pub vertex_count: u32,
    /// Index of its first index in the index section.
    pub first_index: u32,
    /// Its indices (a multiple of 3).
    pub index_count: u32,
    /// Object-space bounds of its vertices.
    pub bounds_min: [f32; 3],
    /// Object-space bounds of its vertices.
    pub bounds_max: [f32; 3],
    /// Zero.
    pub reserved: [u32; 2],
}

/// A vertex in object space (24 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct TransferVertex {
    /// Position (metres).
    pub position: [f32; 3],
    /// Unit normal (the shading normal the transfer was computed for).
    pub normal: [f32; 3],
}

const _: () = {
    assert!(core::mem::size_of::<TransferRecord>() == 32);
    assert!(core::mem::size_of::<MeshRecord>() == 48);
    assert!(core::mem::size_of::<TransferVertex>() == 24);
};

/// Provenance of a transfer bake, stored as JSON.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct TransferMetadata {
    /// What wrote the file, e.g. `irv 0.1.0`.
    pub generator: String,
    /// Hash of the source mesh file (hex).
    pub source_hash: String,
    /// The mesh names, one per mesh (empty strings for unnamed meshes).
    pub mesh_names: Vec<String>,
    /// Bake settings by name.
    #[serde(default)]
    pub settings: BTreeMap<String, serde_json::Value>,
    /// Fields written by newer versions, kept so a rewrite preserves them.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// A complete transfer file, owned: what `irv transfer` fills in.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferData {
    /// SH bands of the transfer vectors.
    pub bands: u8,
    /// What the vectors account for.
    pub kind: TransferKind,
    /// Interreflection bounces (0 unless interreflected).
    pub bounces: u8,
    /// Rays per vertex traced.
    pub rays: u32,
    /// The meshes.
    pub meshes: Vec<TransferMesh>,
    /// Provenance (its `mesh_names` are taken from the meshes when written).
    pub metadata: TransferMetadata,
}

/// One mesh of a [`TransferData`].
#[derive(Clone, Debug, PartialEq)]
pub struct TransferMesh {
    /// The glTF mesh name (may be empty).
    pub name: String,
    /// Vertex positions and unit normals, object space.
    pub vertices: Vec<TransferVertex>,
    /// Triangle indices into `vertices`.
    pub indices: Vec<u32>,
    /// `vertices.len() · bands² · 3` floats: vertex-major, then coefficient, then channel.
    pub vectors: Vec<f32>,
}

/// A validated transfer file borrowing its bytes.
#[derive(Clone, Debug)]
pub struct Transfer<'a> {
    version: (u16, u16),
    record: &'a TransferRecord,
    meshes: &'a [MeshRecord],
    vertices: &'a [TransferVertex],
    indices: &'a [u32],
    vectors: &'a [f32],
    metadata: TransferMetadata,
}

/// One mesh of a [`Transfer`], in place.
#[derive(Clone, Copy, Debug)]
pub struct TransferMeshView<'a> {
    /// Its name.
    pub name: &'a str,
    /// Its record.
    pub record: &'a MeshRecord,
    /// Its vertices.
    pub vertices: &'a [TransferVertex],
    /// Its indices, relative to its first vertex.
    pub indices: &'a [u32],
    /// Its transfer vectors, `bands² · 3` floats per vertex.
    pub vectors: &'a [f32],
}

fn bad(mesh: u32, what: &'static str) -> FormatError {
    FormatError::Transfer { mesh, what }
}

fn size(kind: TransferSectionKind, expected: Option<u64>, found: usize) -> Result<(), FormatError> {
    let expected = expected.ok_or(FormatError::CountOverflow {
        what: "transfer counts",
    })?;
    if expected != found as u64 {
        return Err(FormatError::SectionSize {
            kind: kind as u32,
            expected,
            found: found as u64,
        });
    }
    Ok(())
}

fn finite(values: &[f32], what: &'static str) -> Result<(), FormatError> {
    if values.iter().fold(true, |ok, v| ok & v.is_finite()) {
        return Ok(());
    }
    let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0) as u64;
    Err(FormatError::NonFinite { what, index })
}

/// How far a stored normal's length may be from one.
const NORMAL_TOLERANCE: f32 = 1e-3;

impl<'a> Transfer<'a> {
    /// Validates `bytes` completely (16-byte aligned, as for volumes) and returns a view.
    /// Never panics; allocates only the parsed metadata.
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, FormatError> {
        let mut found: [Option<&'a [u8]>; 6] = [None; 6];
        let expect = crate::container::Expect {
            magic: MAGIC,
            major: VERSION_MAJOR,
            other_magic: crate::layout::MAGIC,
            other_name: "an irv volume (.irv)",
        };
        let header = crate::container::read(bytes, &expect, |kind, payload| {
            if let Some(k) = TransferSectionKind::from_u32(kind) {
                let slot = &mut found[k as usize - 16];
                if slot.is_some() {
                    return Err(FormatError::DuplicateSection { kind });
                }
                *slot = Some(payload);
            }
            Ok(())
        })?;
        let mut section = [&[][..]; 6];
        for k in TransferSectionKind::ALL {
            section[k as usize - 16] =
                found[k as usize - 16].ok_or(FormatError::MissingSection { kind: k as u32 })?;
        }
        let [rb, mb, vb, ib, tb, jb] = section;

        size(TransferSectionKind::Transfer, Some(32), rb.len())?;
        let record: &TransferRecord = &bytemuck::cast_slice::<u8, TransferRecord>(rb)[0];
        let whole = u32::MAX;
        if record.bands == 0 || record.bands > MAX_TRANSFER_BANDS {
            return Err(bad(whole, "bands must be 1..=16"));
        }
        let kind = TransferKind::from_u8(record.kind).ok_or(bad(whole, "unknown kind"))?;
        match (kind, record.bounces) {
            (TransferKind::Interreflected, 0) => {
                return Err(bad(whole, "interreflected transfer with 0 bounces"));
            }
            (TransferKind::Unshadowed | TransferKind::Shadowed, b) if b != 0 => {
                return Err(bad(
                    whole,
                    "bounces on a transfer that does not interreflect",
                ));
            }
            _ => {}
        }
        if record.mesh_count == 0 {
            return Err(bad(whole, "no meshes"));
        }
        let (m, v, i) = (
            record.mesh_count as u64,
            record.vertex_count as u64,
            record.index_count as u64,
        );
        let per_vertex = (record.bands as u64).pow(2) * 3;
        size(TransferSectionKind::Meshes, m.checked_mul(48), mb.len())?;
        size(TransferSectionKind::Vertices, v.checked_mul(24), vb.len())?;
        size(TransferSectionKind::Indices, i.checked_mul(4), ib.len())?;
        size(
            TransferSectionKind::Vectors,
            v.checked_mul(per_vertex * 4),
            tb.len(),
        )?;
        // Offsets are multiples of 16 from a 16-aligned base; lengths were checked above.
        let meshes: &[MeshRecord] = bytemuck::cast_slice(mb);
        let vertices: &[TransferVertex] = bytemuck::cast_slice(vb);
        let indices: &[u32] = bytemuck::cast_slice(ib);
        let vectors: &[f32] = bytemuck::cast_slice(tb);
        finite(bytemuck::cast_slice(vertices), "transfer vertex component")?;
        finite(vectors, "transfer vector component")?;

        let (mut next_vertex, mut next_index) = (0u64, 0u64);
        for (k, mesh) in meshes.iter().enumerate() {
            let k = k as u32;
            if mesh.first_vertex as u64 != next_vertex || mesh.first_index as u64 != next_index {
                return Err(bad(k, "meshes are not contiguous"));
            }
            if !mesh.index_count.is_multiple_of(3) {
                return Err(bad(k, "index count is not a multiple of 3"));
            }
            next_vertex += mesh.vertex_count as u64;
            next_index += mesh.index_count as u64;
            if next_vertex > v || next_index > i {
                return Err(bad(k, "mesh extends past the vertex or index section"));
            }
            finite(&mesh.bounds_min, "mesh bounds component")?;
            finite(&mesh.bounds_max, "mesh bounds component")?;
            let verts = &vertices[mesh.first_vertex as usize..next_vertex as usize];
            for vert in verts {
                for a in 0..3 {
                    let p = vert.position[a];
                    if p < mesh.bounds_min[a] || p > mesh.bounds_max[a] {
                        return Err(bad(k, "a vertex lies outside the mesh's bounds"));
                    }
                }
                let [x, y, z] = vert.normal;
                // Squared, so no square root is needed (`no_std`): |n|² within 2·tol of 1.
                if (x * x + y * y + z * z - 1.0).abs() > 2.0 * NORMAL_TOLERANCE {
                    return Err(bad(k, "a normal is not of unit length"));
                }
            }
            let idx = &indices[mesh.first_index as usize..next_index as usize];
            if let Some(&bad_index) = idx.iter().find(|&&x| x >= mesh.vertex_count) {
                return Err(FormatError::IndexOutOfRange {
                    what: "transfer mesh index",
                    index: bad_index as u64,
                    limit: mesh.vertex_count as u64,
                });
            }
        }
        if next_vertex != v || next_index != i {
            return Err(bad(whole, "the meshes do not cover every vertex and index"));
        }

        let text = core::str::from_utf8(jb).map_err(|_| FormatError::Metadata)?;
        let metadata: TransferMetadata =
            serde_json::from_str(text).map_err(|_| FormatError::Metadata)?;
        if metadata.mesh_names.len() as u64 != m {
            return Err(bad(
                whole,
                "the metadata names a different number of meshes",
            ));
        }
        Ok(Self {
            version: header.version,
            record,
            meshes,
            vertices,
            indices,
            vectors,
            metadata,
        })
    }

    /// `(major, minor)` of the file.
    pub fn version(&self) -> (u16, u16) {
        self.version
    }

    /// The transfer record.
    pub fn record(&self) -> &'a TransferRecord {
        self.record
    }

    /// SH bands of the transfer vectors.
    pub fn bands(&self) -> u32 {
        self.record.bands as u32
    }

    /// What the vectors account for.
    pub fn kind(&self) -> TransferKind {
        TransferKind::from_u8(self.record.kind).expect("validated")
    }

    /// Number of meshes.
    pub fn mesh_count(&self) -> usize {
        self.meshes.len()
    }

    /// Mesh `k`, or `None` past the last.
    pub fn mesh(&self, k: usize) -> Option<TransferMeshView<'_>> {
        let record = self.meshes.get(k)?;
        let per = (self.record.bands as usize).pow(2) * 3;
        let (v0, v1) = (
            record.first_vertex as usize,
            (record.first_vertex + record.vertex_count) as usize,
        );
        let (i0, i1) = (
            record.first_index as usize,
            (record.first_index + record.index_count) as usize,
        );
        Some(TransferMeshView {
            name: self.metadata.mesh_names.get(k).map_or("", String::as_str),
            record,
            vertices: &self.vertices[v0..v1],
            indices: &self.indices[i0..i1],
            vectors: &self.vectors[v0 * per..v1 * per],
        })
    }

    /// All vertices of all meshes.
    pub fn vertices(&self) -> &'a [TransferVertex] {
        self.vertices
    }

    /// All transfer vectors, `bands² · 3` floats per vertex.
    pub fn vectors(&self) -> &'a [f32] {
        self.vectors
    }

    /// Provenance.
    pub fn metadata(&self) -> &TransferMetadata {
        &self.metadata
    }

    /// Copies everything into an owned [`TransferData`] (which writes back to the same
    /// bytes).
    pub fn to_owned_data(&self) -> TransferData {
        TransferData {
            bands: self.record.bands,
            kind: self.kind(),
            bounces: self.record.bounces,
            rays: self.record.rays,
            meshes: (0..self.mesh_count())
                .filter_map(|k| self.mesh(k))
                .map(|m| TransferMesh {
                    name: m.name.into(),
                    vertices: m.vertices.to_vec(),
                    indices: m.indices.to_vec(),
                    vectors: m.vectors.to_vec(),
                })
                .collect(),
            metadata: self.metadata.clone(),
        }
    }
}

/// Serialises a transfer file deterministically, computing each mesh's bounds; the
/// result is validated by [`Transfer::from_bytes`] before it is returned.
pub fn transfer_to_bytes(t: &TransferData) -> Result<Vec<u8>, FormatError> {
    let count = |n: usize, what| u32::try_from(n).map_err(|_| FormatError::CountOverflow { what });
    let per = (t.bands as usize).pow(2) * 3;
    let mut meshes = Vec::with_capacity(t.meshes.len());
    let (mut vertices, mut indices, mut vectors) = (Vec::new(), Vec::new(), Vec::new());
    for (k, m) in t.meshes.iter().enumerate() {
        if m.vectors.len() != m.vertices.len() * per {
            return Err(bad(
                k as u32,
                "transfer vectors do not match the vertex count",
            ));
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for v in &m.vertices {
            for a in 0..3 {
                lo[a] = lo[a].min(v.position[a]);
                hi[a] = hi[a].max(v.position[a]);
            }
        }
        if m.vertices.is_empty() {
            (lo, hi) = ([0.0; 3], [0.0; 3]);
        }
        meshes.push(MeshRecord {
            first_vertex: count(vertices.len(), "vertex count")?,
            vertex_count: count(m.vertices.len(), "vertex count")?,
            first_index: count(indices.len(), "index count")?,
            index_count: count(m.indices.len(), "index count")?,
            bounds_min: lo,
            bounds_max: hi,
            reserved: [0; 2],
        });
        vertices.extend_from_slice(&m.vertices);
        indices.extend_from_slice(&m.indices);
        vectors.extend_from_slice(&m.vectors);
    }
    let record = TransferRecord {
        mesh_count: count(t.meshes.len(), "mesh count")?,
        vertex_count: count(vertices.len(), "vertex count")?,
        index_count: count(indices.len(), "index count")?,
        bands: t.bands,
        kind: t.kind as u8,
        bounces: t.bounces,
        reserved0: 0,
        rays: t.rays,
        reserved: [0; 3],
    };
    let mut metadata = t.metadata.clone();
    metadata.mesh_names = t.meshes.iter().map(|m| m.name.clone()).collect();
    let json = serde_json::to_vec(&metadata).map_err(|_| FormatError::Metadata)?;
    let payloads = [
        (
            TransferSectionKind::Transfer as u32,
            bytemuck::bytes_of(&record).to_vec(),
        ),
        (
            TransferSectionKind::Meshes as u32,
            bytemuck::cast_slice(&meshes).to_vec(),
        ),
        (
            TransferSectionKind::Vertices as u32,
            bytemuck::cast_slice(&vertices).to_vec(),
        ),
        (
            TransferSectionKind::Indices as u32,
            bytemuck::cast_slice(&indices).to_vec(),
        ),
        (
            TransferSectionKind::Vectors as u32,
            bytemuck::cast_slice(&vectors).to_vec(),
        ),
        (TransferSectionKind::Metadata as u32, json),
    ];
    let out = crate::container::write(MAGIC, (VERSION_MAJOR, VERSION_MINOR), &payloads);
    let aligned = crate::AlignedBytes::copy_from(&out);
    Transfer::from_bytes(aligned.as_bytes())?;
    Ok(out)
}

/// Writes a transfer file atomically (as [`crate::write_atomic`] does volumes).
#[cfg(feature = "std")]
pub fn write_transfer_atomic(path: &std::path::Path, t: &TransferData) -> Result<(), FormatError> {
    crate::write::write_bytes_atomic(path, &transfer_to_bytes(t)?)
}
