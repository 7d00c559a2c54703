//! The container both irv file types share: a 64-byte header (magic, version, length,
//! section count, CRC), a table of 32-byte section entries, then CRC-checked payloads
//! at aligned offsets. `docs/FORMAT.md` specifies it once for `.irv` and `.irvt`.

use alloc::vec::Vec;

use crate::FormatError;
use crate::crc::crc32c;
use crate::layout::{HEADER_SIZE, MAX_SECTIONS, SECTION_ALIGN, SECTION_ENTRY_SIZE, SectionEntry};

/// What the header says about the file.
pub(crate) struct Header<'a> {
    /// `(major, minor)`.
    pub version: (u16, u16),
    /// The section table, every entry's bounds, alignment and CRC checked.
    pub sections: &'a [SectionEntry],
}

/// The magic of the other irv file type, for a message better than "bad magic" when a
/// reader is handed the wrong kind of irv file.
pub(crate) struct Expect {
    pub magic: [u8; 8],
    pub major: u16,
    pub other_magic: [u8; 8],
    pub other_name: &'static str,
}

pub(crate) fn get(bytes: &[u8], at: u64, len: u64) -> Result<&[u8], FormatError> {
    let end = at.checked_add(len).ok_or(FormatError::CountOverflow {
        what: "section extent",
    })?;
    if end > bytes.len() as u64 {
        return Err(FormatError::Truncated {
            needed: end,
            found: bytes.len() as u64,
        });
    }
    Ok(&bytes[at as usize..end as usize])
}

/// Validates the header, the table and every payload's bounds, alignment and CRC, and
/// returns the table; `section` is called once per entry in table order with its kind
/// and payload.
pub(crate) fn read<'a>(
    bytes: &'a [u8],
    expect: &Expect,
    mut section: impl FnMut(u32, &'a [u8]) -> Result<(), FormatError>,
) -> Result<Header<'a>, FormatError> {
    if !(bytes.as_ptr() as usize).is_multiple_of(16) {
        return Err(FormatError::Misaligned { index: u32::MAX });
    }
    let header = get(bytes, 0, HEADER_SIZE as u64)?;
    if header[0..8] != expect.magic {
        if header[0..8] == expect.other_magic {
            return Err(FormatError::WrongFileType {
                found: expect.other_name,
            });
        }
        return Err(FormatError::BadMagic);
    }
    let u16_at = |o: usize| u16::from_le_bytes([header[o], header[o + 1]]);
    let u32_at =
        |o: usize| u32::from_le_bytes([header[o], header[o + 1], header[o + 2], header[o + 3]]);
    let (major, minor) = (u16_at(8), u16_at(10));
    if major > expect.major {
        return Err(FormatError::NewerMajorVersion {
            found: major,
            supported: expect.major,
        });
    }
    if major == 0 {
        return Err(FormatError::InvalidField {
            what: "major version 0",
        });
    }
    let declared = u64::from_le_bytes(header[16..24].try_into().expect("8 bytes"));
    if declared > bytes.len() as u64 {
        return Err(FormatError::Truncated {
            needed: declared,
            found: bytes.len() as u64,
        });
    }
    if declared != bytes.len() as u64 {
        return Err(FormatError::LengthMismatch {
            declared,
            actual: bytes.len() as u64,
        });
    }
    let count = u32_at(24);
    if count > MAX_SECTIONS {
        return Err(FormatError::CountOverflow {
            what: "section count",
        });
    }
    let table_end = HEADER_SIZE as u64 + SECTION_ENTRY_SIZE as u64 * count as u64;
    let head = get(bytes, 0, table_end)?;
    if header_crc(head) != u32_at(28) {
        return Err(FormatError::HeaderCrc);
    }
    // The table starts at 64 of a 16-aligned input and is a whole number of entries.
    let sections: &[SectionEntry] = bytemuck::cast_slice(&head[HEADER_SIZE..]);
    let mut prev_end = table_end;
    for (i, e) in sections.iter().enumerate() {
        let index = i as u32;
        if e.alignment < 16 || !e.alignment.is_power_of_two() || e.alignment > 1 << 16 {
            return Err(FormatError::Misaligned { index });
        }
        if !e.offset.is_multiple_of(e.alignment as u64) {
            return Err(FormatError::Misaligned { index });
        }
        let end = e
            .offset
            .checked_add(e.length)
            .ok_or(FormatError::SectionBounds { index })?;
        if e.offset < prev_end || end > bytes.len() as u64 {
            return Err(FormatError::SectionBounds { index });
        }
        prev_end = end;
        let payload = &bytes[e.offset as usize..end as usize];
        if crc32c(payload) != e.crc32c {
            return Err(FormatError::SectionCrc { kind: e.kind });
        }
        section(e.kind, payload)?;
    }
    Ok(Header {
        version: (major, minor),
        sections,
    })
}

/// Lays out `payloads` (kind, bytes) after the header and table, each at a 16-byte
/// boundary, and fills in lengths and CRCs.
pub(crate) fn write(
    magic: [u8; 8],
    (major, minor): (u16, u16),
    payloads: &[(u32, Vec<u8>)],
) -> Vec<u8> {
    let pad_to = |out: &mut Vec<u8>| {
        while !out.len().is_multiple_of(SECTION_ALIGN as usize) {
            out.push(0);
        }
    };
    let table_end = HEADER_SIZE + SECTION_ENTRY_SIZE * payloads.len();
    let mut out = alloc::vec![0u8; table_end];
    let mut entries = Vec::with_capacity(payloads.len());
    for (kind, payload) in payloads {
        pad_to(&mut out);
        entries.push(SectionEntry {
            kind: *kind,
            alignment: SECTION_ALIGN,
            offset: out.len() as u64,
            length: payload.len() as u64,
            crc32c: crc32c(payload),
            reserved: 0,
        });
        out.extend_from_slice(payload);
    }
    pad_to(&mut out);
    let total = out.len() as u64;
    out[0..8].copy_from_slice(&magic);
    out[8..10].copy_from_slice(&major.to_le_bytes());
    out[10..12].copy_from_slice(&minor.to_le_bytes());
    out[12..16].copy_from_slice(&0u32.to_le_bytes());
    out[16..24].copy_from_slice(&total.to_le_bytes());
    out[24..28].copy_from_slice(&(entries.len() as u32).to_le_bytes());
    out[HEADER_SIZE..table_end].copy_from_slice(bytemuck::cast_slice(&entries));
    let crc = header_crc(&out[..table_end]);
    out[28..32].copy_from_slice(&crc.to_le_bytes());
    out
}

/// CRC-32C of the header without its CRC field, followed by the section table.
pub(crate) fn header_crc(header_and_table: &[u8]) -> u32 {
    let mut c = crate::crc::crc32c_update(!0, &header_and_table[..28]);
    c = crate::crc::crc32c_update(c, &header_and_table[32..]);
    !c
}
