//! Making a valid MCAP of a recording that is not finished: a file still being written (served
//! while its mission flies) or one a crash cut short (repaired at start-up).
//!
//! An MCAP file is a magic, then records (opcode `u8`, length `u64` little-endian, body), then
//! a `DataEnd`, an optional summary, a `Footer` and the magic again. The writer only ever
//! rewrites the header of the chunk it is filling (whose placeholder length, `u64::MAX`, never
//! fits the file), so every record before it is final. A prefix ending at a record boundary plus
//! [`trailer`] (a `DataEnd` and a `Footer` that says "no summary") is a complete file that
//! readers read from the start, the way they read any file without a summary.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::Path;

/// The MCAP magic, at both ends of a file.
pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];
const OP_FOOTER: u8 = 0x02;
const OP_DATA_END: u8 = 0x0f;
/// `DataEnd` record, `Footer` record, magic.
pub const TRAILER_BYTES: usize = (1 + 8 + 4) + (1 + 8 + 20) + 8;

/// A `DataEnd` (no data-section CRC), a `Footer` without summary, and the closing magic.
#[must_use]
pub fn trailer() -> Vec<u8> {
    let mut out = Vec::with_capacity(TRAILER_BYTES);
    out.push(OP_DATA_END);
    out.extend_from_slice(&4u64.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.push(OP_FOOTER);
    out.extend_from_slice(&20u64.to_le_bytes());
    out.extend_from_slice(&[0; 20]);
    out.extend_from_slice(&MAGIC);
    out
}

/// The length of the longest prefix of `file` (of `len` bytes) that is the magic followed by
/// complete data records: where a trailer may go. `None` if it does not start with the magic.
pub fn complete_prefix(file: &mut (impl Read + Seek), len: u64) -> io::Result<Option<u64>> {
    let mut magic = [0u8; 8];
    file.seek(SeekFrom::Start(0))?;
    if len < 8 || file.read_exact(&mut magic).is_err() || magic != MAGIC {
        return Ok(None);
    }
    let mut at = 8u64;
    let mut head = [0u8; 9];
    while at + 9 <= len {
        file.seek(SeekFrom::Start(at))?;
        file.read_exact(&mut head)?;
        let op = head[0];
        let mut body = [0u8; 8];
        body.copy_from_slice(&head[1..]);
        let body = u64::from_le_bytes(body);
        if op == OP_DATA_END || op == OP_FOOTER {
            break;
        }
        match (at + 9).checked_add(body) {
            Some(end) if end <= len => at = end,
            _ => break,
        }
    }
    Ok(Some(at))
}

/// Whether `file` ends like a finished MCAP (a footer's worth of bytes, then the magic).
pub fn is_finished(file: &mut (impl Read + Seek), len: u64) -> io::Result<bool> {
    if len < (8 + TRAILER_BYTES) as u64 {
        return Ok(false);
    }
    let mut magic = [0u8; 8];
    file.seek(SeekFrom::Start(len - 8))?;
    file.read_exact(&mut magic)?;
    Ok(magic == MAGIC)
}

/// Makes the file at `path` a valid MCAP if a crash left it unfinished: cut after its last
/// complete record, then the trailer. Returns its length afterwards, or `None` if it is not
/// an MCAP at all (left alone).
pub fn repair(path: &Path) -> io::Result<Option<u64>> {
    let mut file = OpenOptions::new().read(true).write(true).open(path)?;
    let len = file.metadata()?.len();
    if is_finished(&mut file, len)? {
        return Ok(Some(len));
    }
    let Some(end) = complete_prefix(&mut file, len)? else { return Ok(None) };
    file.set_len(end)?;
    file.seek(SeekFrom::Start(end))?;
    file.write_all(&trailer())?;
    file.sync_data()?;
    Ok(Some(end + TRAILER_BYTES as u64))
}

/// The size of the file at `path`, 0 if it is gone.
#[must_use]
pub fn size(path: &Path) -> u64 {
    File::open(path).and_then(|f| f.metadata()).map_or(0, |m| m.len())
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use super::*;

    fn record(op: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![op];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    #[test]
    fn the_prefix_ends_after_the_last_complete_record() {
        let mut file = MAGIC.to_vec();
        file.extend(record(0x01, b"header"));
        file.extend(record(0x06, &[7; 40]));
        let complete = file.len() as u64;
        // A chunk being written: its placeholder length never fits.
        file.push(0x06);
        file.extend_from_slice(&u64::MAX.to_le_bytes());
        file.extend_from_slice(&[1; 30]);
        let len = file.len() as u64;
        assert_eq!(complete_prefix(&mut Cursor::new(&file), len).unwrap(), Some(complete));
        // Cut inside a record's length field.
        assert_eq!(complete_prefix(&mut Cursor::new(&file), complete + 4).unwrap(), Some(complete));
        assert_eq!(complete_prefix(&mut Cursor::new(b"not mcap"), 8).unwrap(), None);
    }

    #[test]
    fn a_repaired_file_ends_with_data_end_footer_and_magic() {
        let path = std::env::temp_dir().join(format!("seal-{}.mcap", std::process::id()));
        let mut body = MAGIC.to_vec();
        body.extend(record(0x01, b"header"));
        let complete = body.len() as u64;
        body.extend_from_slice(&[0x06, 0xff]);
        std::fs::write(&path, &body).unwrap();
        assert_eq!(repair(&path).unwrap(), Some(complete + TRAILER_BYTES as u64));
        let fixed = std::fs::read(&path).unwrap();
        assert_eq!(&fixed[..complete as usize], &body[..complete as usize]);
        assert_eq!(&fixed[complete as usize..], &trailer()[..]);
        let len = fixed.len() as u64;
        assert!(is_finished(&mut Cursor::new(&fixed), len).unwrap());
        assert_eq!(repair(&path).unwrap(), Some(len), "a finished file is left as it is");
        let _ = std::fs::remove_file(&path);
    }
}
