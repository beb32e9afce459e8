//! MCAP (<https://mcap.dev/spec>, major version 0), the subset this system writes and reads:
//! Header, Schema, Channel, Message, zstd Chunks with their Message Indexes, Data End, and a
//! summary (Schema, Channel, Chunk Index, Statistics, Summary Offset) so that readers seek.
//! Attachments and metadata records are never written; a reader skips them.
//!
//! Every record is `opcode u8, content length u64 LE, content`; integers little-endian;
//! strings and byte arrays `u32` length-prefixed; maps `u32` byte length then the entries.

pub mod read;
pub mod write;
mod zstd;

pub use read::{McapReader, ReadMessage};
pub use write::{McapWriter, WriterOptions};

/// The first and last eight bytes of every file.
pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];

/// Record opcodes.
pub(crate) mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const STATISTICS: u8 = 0x0B;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// `zstd` (written by C zstd at level 2, read by ruzstd: `zstd.rs`).
    #[default]
    Zstd,
    /// `lz4` (LZ4 frames): several times faster to write, files about a third larger.
    Lz4,
    /// No compression (`""`): for tests and for readers without zstd.
    None,
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            "none" => Ok(Self::None),
            other => Err(format!("unknown compression {other:?} (zstd, lz4 or none)")),
        }
    }
}

impl Compression {
    /// The name the Chunk record carries.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Zstd => "zstd",
            Self::Lz4 => "lz4",
            Self::None => "",
        }
    }
}

/// Why a file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("not an MCAP file (bad magic)")]
    BadMagic,
    #[error("truncated {what} at byte {offset}")]
    Truncated { what: &'static str, offset: u64 },
    #[error("record at byte {offset} claims {length} bytes, more than the {max} allowed")]
    TooLong { offset: u64, length: u64, max: u64 },
    #[error("chunk at byte {offset}: {reason}")]
    Chunk { offset: u64, reason: String },
    #[error("message on channel {channel} before its Channel record")]
    UnknownChannel { channel: u16 },
    #[error("more than {max} channels")]
    TooManyChannels { max: usize },
    #[error("a {what} does not fit its u32 length prefix")]
    TooBig { what: &'static str },
}

/// Serialisation of record fields into a buffer.
pub(crate) struct Fields<'a>(pub &'a mut Vec<u8>);

impl Fields<'_> {
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// A `u32` length-prefixed string or byte array.
    pub fn bytes(&mut self, v: &[u8]) -> Result<&mut Self, McapError> {
        let n = u32::try_from(v.len()).map_err(|_| McapError::TooBig { what: "string or byte array" })?;
        self.u32(n);
        self.0.extend_from_slice(v);
        Ok(self)
    }
    /// A `u32` byte-length-prefixed group (map or array) written by `body`.
    pub fn group(&mut self, body: impl FnOnce(&mut Fields<'_>)) -> Result<&mut Self, McapError> {
        let at = self.0.len();
        self.u32(0);
        body(&mut Fields(self.0));
        let n =
            u32::try_from(self.0.len() - at - 4).map_err(|_| McapError::TooBig { what: "map or array" })?;
        self.0[at..at + 4].copy_from_slice(&n.to_le_bytes());
        Ok(self)
    }
}

/// Appends one record (`op`, length, content written by `body`) to `out`.
pub(crate) fn record(
    out: &mut Vec<u8>,
    op: u8,
    body: impl FnOnce(&mut Fields<'_>) -> Result<(), McapError>,
) -> Result<(), McapError> {
    out.push(op);
    let at = out.len();
    out.extend_from_slice(&[0; 8]);
    body(&mut Fields(out))?;
    let n = (out.len() - at - 8) as u64;
    out[at..at + 8].copy_from_slice(&n.to_le_bytes());
    Ok(())
}

#[cfg(test)]
mod tests;
