//! The transfer file (`.irvt`): write → read → write is bit-identical, and every reading
//! rule of `docs/FORMAT.md` rejects a file that breaks it, with its error code.

mod common;

use irv_format::transfer::{TransferSectionKind, TransferVertex};
use irv_format::{
    AlignedBytes, FormatError, Transfer, TransferData, TransferKind, TransferMesh,
    TransferMetadata, Volume, crc32c, to_bytes, transfer_to_bytes,
};
use proptest::prelude::*;

/// A mesh of `tris` random triangles over `verts` vertices with unit normals.
fn mesh(rng: &mut common::Rng, verts: usize, tris: usize, bands: u8, name: &str) -> TransferMesh {
    let vertices = (0..verts)
        .map(|_| {
            let n = loop {
                let n = [
                    rng.f32() * 2.0 - 1.0,
                    rng.f32() * 2.0 - 1.0,
                    rng.f32() * 2.0 - 1.0,
                ];
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if l > 0.1 && l <= 1.0 {
                    break n.map(|x| x / l);
                }
            };
            TransferVertex {
                position: [rng.f32() * 4.0 - 2.0, rng.f32(), rng.f32() * 10.0],
                normal: n,
            }
        })
        .collect();
    let indices = (0..tris * 3)
        .map(|_| (rng.f32() * verts as f32) as u32 % verts as u32)
        .collect();
    let per = (bands as usize).pow(2) * 3;
    TransferMesh {
        name: name.into(),
        vertices,
        indices,
        vectors: (0..verts * per).map(|_| rng.f32() - 0.5).collect(),
    }
}

fn data(seed: u64, meshes: usize, bands: u8, kind: TransferKind) -> TransferData {
    let mut rng = common::Rng(seed);
    TransferData {
        bands,
        kind,
        bounces: if kind == TransferKind::Interreflected {
            2
        } else {
            0
        },
        rays: 256,
        meshes: (0..meshes)
            .map(|k| {
                let v = 3 + (rng.f32() * 20.0) as usize;
                let t = 1 + (rng.f32() * 10.0) as usize;
                mesh(&mut rng, v, t, bands, &format!("mesh {k}"))
            })
            .collect(),
        metadata: TransferMetadata {
            generator: "test".into(),
            source_hash: "00".into(),
            ..TransferMetadata::default()
        },
    }
}

fn read(bytes: &[u8]) -> Result<TransferData, FormatError> {
    let aligned = AlignedBytes::copy_from(bytes);
    Transfer::from_bytes(aligned.as_bytes()).map(|t| t.to_owned_data())
}

/// Rewrites section `kind`'s payload through `edit` and fixes both CRCs, so the rule
/// under test is the only thing the file breaks.
fn patch(bytes: &[u8], kind: TransferSectionKind, edit: impl FnOnce(&mut [u8])) -> Vec<u8> {
    let mut edit = Some(edit);
    let mut out = bytes.to_vec();
    let count = u32::from_le_bytes(out[24..28].try_into().unwrap()) as usize;
    for e in 0..count {
        let at = 64 + 32 * e;
        let field = |o: usize, n: usize| {
            u64::from_le_bytes({
                let mut b = [0u8; 8];
                b[..n].copy_from_slice(&out[at + o..at + o + n]);
                b
            })
        };
        if field(0, 4) as u32 != kind as u32 {
            continue;
        }
        let (offset, length) = (field(8, 8) as usize, field(16, 8) as usize);
        if let Some(edit) = edit.take() {
            edit(&mut out[offset..offset + length]);
        }
        let crc = crc32c(&out[offset..offset + length]);
        out[at + 24..at + 28].copy_from_slice(&crc.to_le_bytes());
    }
    let table_end = 64 + 32 * count;
    let mut head = out[..28].to_vec();
    head.extend_from_slice(&out[32..table_end]);
    let crc = crc32c(&head);
    out[28..32].copy_from_slice(&crc.to_le_bytes());
    out
}

fn code(r: Result<TransferData, FormatError>) -> u16 {
    r.expect_err("the file breaks a rule").code()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn write_read_write_is_bit_identical(seed in any::<u64>(), meshes in 1usize..4, bands in 1u8..7, kind in 0u8..3) {
        let d = data(seed, meshes, bands, TransferKind::from_u8(kind).unwrap());
        let bytes = transfer_to_bytes(&d).unwrap();
        prop_assert_eq!(&transfer_to_bytes(&d).unwrap(), &bytes, "the writer must be deterministic");
        let mut back = read(&bytes).unwrap();
        prop_assert_eq!(transfer_to_bytes(&back).unwrap(), bytes);
        // Names travel through the metadata.
        back.metadata.mesh_names.clear();
        prop_assert_eq!(back, d);
    }
}

#[test]
fn the_writer_refuses_what_the_reader_would() {
    let good = data(1, 2, 3, TransferKind::Shadowed);
    let mut d = good.clone();
    d.meshes[0].vectors.pop();
    assert_eq!(transfer_to_bytes(&d).unwrap_err().code(), 24);
    let mut d = good.clone();
    d.meshes[1].indices[0] = 1000;
    assert_eq!(transfer_to_bytes(&d).unwrap_err().code(), 15);
    let mut d = good.clone();
    d.meshes[0].indices.pop();
    assert_eq!(
        transfer_to_bytes(&d).unwrap_err().code(),
        24,
        "indices not whole triangles"
    );
    let mut d = good.clone();
    d.meshes[0].vertices[0].normal = [0.0, 0.0, 0.9];
    assert_eq!(
        transfer_to_bytes(&d).unwrap_err().code(),
        24,
        "a non-unit normal"
    );
    let mut d = good.clone();
    d.meshes[0].vertices[1].position[2] = f32::NAN;
    assert_eq!(transfer_to_bytes(&d).unwrap_err().code(), 14);
    let mut d = good.clone();
    d.meshes[1].vectors[5] = f32::INFINITY;
    assert_eq!(transfer_to_bytes(&d).unwrap_err().code(), 14);
    let mut d = good.clone();
    d.bounces = 1;
    assert_eq!(
        transfer_to_bytes(&d).unwrap_err().code(),
        24,
        "bounces on shadowed"
    );
    let mut d = good.clone();
    d.kind = TransferKind::Interreflected;
    assert_eq!(
        transfer_to_bytes(&d).unwrap_err().code(),
        24,
        "interreflected, 0 bounces"
    );
    let mut d = good.clone();
    d.bands = 0;
    d.meshes.iter_mut().for_each(|m| m.vectors.clear());
    assert_eq!(transfer_to_bytes(&d).unwrap_err().code(), 24);
    let mut d = good;
    d.meshes.clear();
    assert_eq!(transfer_to_bytes(&d).unwrap_err().code(), 24, "no meshes");
}

#[test]
fn every_reading_rule_rejects_with_its_code() {
    let bytes = transfer_to_bytes(&data(7, 2, 3, TransferKind::Interreflected)).unwrap();
    assert!(read(&bytes).is_ok());
    // The patch helper itself leaves a file intact.
    assert!(read(&patch(&bytes, TransferSectionKind::Meshes, |_| {})).is_ok());

    // Container rules, shared with volumes.
    assert_eq!(code(read(&bytes[..40])), 1);
    let mut b = bytes.clone();
    b[3] = b'X';
    assert_eq!(code(read(&b)), 2);
    let mut b = bytes.clone();
    b[70] ^= 1;
    assert_eq!(code(read(&b)), 5);
    let mut b = bytes.clone();
    let last = b.len() - 20;
    b[last] ^= 0x40;
    assert_eq!(code(read(&b)), 8, "a payload byte flipped");
    let mut b = bytes.clone();
    b.extend_from_slice(&[0; 16]);
    assert_eq!(code(read(&b)), 4);

    // The record.
    let record = |o: usize, v: u8| patch(&bytes, TransferSectionKind::Transfer, |p| p[o] = v);
    assert_eq!(code(read(&record(12, 0))), 24, "0 bands");
    assert_eq!(code(read(&record(12, 17))), 24, "17 bands");
    assert_eq!(code(read(&record(13, 3))), 24, "unknown kind");
    assert_eq!(
        code(read(&record(14, 0))),
        24,
        "interreflected with 0 bounces"
    );
    assert_eq!(
        code(read(&record(4, 99))),
        11,
        "vertex count against the sections"
    );

    // Meshes: contiguity, whole triangles, bounds.
    let mesh_u32 = |m: usize, field: usize, v: u32| {
        patch(&bytes, TransferSectionKind::Meshes, |p| {
            p[48 * m + 4 * field..48 * m + 4 * field + 4].copy_from_slice(&v.to_le_bytes())
        })
    };
    assert_eq!(
        code(read(&mesh_u32(1, 0, 0))),
        24,
        "mesh 1 starts at vertex 0"
    );
    assert_eq!(code(read(&mesh_u32(0, 3, 2))), 24, "2 indices");
    let b = patch(&bytes, TransferSectionKind::Meshes, |p| {
        p[16..20].copy_from_slice(&100.0f32.to_le_bytes())
    });
    assert_eq!(code(read(&b)), 24, "vertices outside the mesh's bounds");

    // Indices past the mesh's vertices.
    let b = patch(&bytes, TransferSectionKind::Indices, |p| {
        p[..4].copy_from_slice(&10_000u32.to_le_bytes())
    });
    assert_eq!(code(read(&b)), 15);
    // Non-finite vectors.
    let b = patch(&bytes, TransferSectionKind::Vectors, |p| {
        p[8..12].copy_from_slice(&f32::NAN.to_le_bytes())
    });
    assert_eq!(code(read(&b)), 14);
    // Metadata: not JSON.
    let b = patch(&bytes, TransferSectionKind::Metadata, |p| p[0] = b'#');
    assert_eq!(code(read(&b)), 18);
}

#[test]
fn each_reader_names_the_other_file_type() {
    let transfer = transfer_to_bytes(&data(3, 1, 3, TransferKind::Unshadowed)).unwrap();
    let aligned = AlignedBytes::copy_from(&transfer);
    let e = Volume::from_bytes(aligned.as_bytes()).unwrap_err();
    assert_eq!(e.code(), 23);
    assert!(e.to_string().contains(".irvt"), "{e}");

    let volume = to_bytes(&common::volume(3, irv_format::Encoding::F32)).unwrap();
    let aligned = AlignedBytes::copy_from(&volume);
    let e = Transfer::from_bytes(aligned.as_bytes()).unwrap_err();
    assert_eq!(e.code(), 23);
    assert!(e.to_string().contains(".irv)"), "{e}");
}
