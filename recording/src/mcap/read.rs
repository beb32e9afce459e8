//! [`McapReader`]: the messages of a file in file order (a linear scan: replay needs nothing
//! else), chunks decompressed and CRC-checked one at a time.
//!
//! Bounds (a file comes from outside): a record or a chunk's records at most
//! [`MAX_RECORD_BYTES`]; at most [`MAX_CHANNELS`] channels. A file cut short (a recorder that
//! was killed) yields every complete chunk and then [`McapError::Truncated`].

use std::collections::BTreeMap;
use std::io::Read;
use std::sync::Arc;

use super::{op, McapError, MAGIC};
use crate::channels::{Channel, Schema};

/// The largest record (and uncompressed chunk) read: 256 MiB.
pub const MAX_RECORD_BYTES: u64 = 256 << 20;
/// The most channels a file may define (MCAP ids are `u16`).
pub const MAX_CHANNELS: usize = 1 << 16;

/// One message as read.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadMessage {
    pub channel: Arc<Channel>,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// Reads an MCAP file from `R` front to back.
pub struct McapReader<R: Read> {
    input: R,
    offset: u64,
    schemas: BTreeMap<u16, Arc<Schema>>,
    channels: BTreeMap<u16, Arc<Channel>>,
    /// Messages of the chunk being read, in order.
    pending: std::collections::VecDeque<ReadMessage>,
    done: bool,
}

impl<R: Read> McapReader<R> {
    /// Checks the magic; messages follow from [`next_message`](Self::next_message).
    pub fn new(mut input: R) -> Result<Self, McapError> {
        let mut magic = [0u8; 8];
        input.read_exact(&mut magic).map_err(|_| McapError::BadMagic)?;
        if magic != MAGIC {
            return Err(McapError::BadMagic);
        }
        Ok(Self {
            input,
            offset: 8,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            pending: Default::default(),
            done: false,
        })
    }

    /// The channels defined so far.
    pub fn channels(&self) -> impl Iterator<Item = &Arc<Channel>> {
        self.channels.values()
    }

    /// The next message, or `None` after Data End (or the footer).
    pub fn next_message(&mut self) -> Result<Option<ReadMessage>, McapError> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Ok(Some(m));
            }
            if self.done {
                return Ok(None);
            }
            let Some((opcode, body)) = self.next_record()? else {
                self.done = true;
                return Ok(None);
            };
            match opcode {
                op::CHUNK => {
                    let at = self.offset;
                    let records =
                        decompress_chunk(&body).map_err(|reason| McapError::Chunk { offset: at, reason })?;
                    let mut rest = &records[..];
                    while !rest.is_empty() {
                        let (inner, body, tail) = split_record(rest).ok_or(McapError::Chunk {
                            offset: at,
                            reason: "a record runs past the chunk".into(),
                        })?;
                        rest = tail;
                        self.handle(inner, body)?;
                    }
                }
                op::DATA_END | op::FOOTER => self.done = true,
                other => self.handle(other, &body)?,
            }
        }
    }

    /// Schema, Channel and Message records; anything else is skipped.
    fn handle(&mut self, opcode: u8, body: &[u8]) -> Result<(), McapError> {
        let offset = self.offset;
        let truncated = move |what| McapError::Truncated { what, offset };
        let mut c = Cursor(body);
        match opcode {
            op::SCHEMA => {
                let id = c.u16().ok_or(truncated("schema"))?;
                let name = c.string().ok_or(truncated("schema"))?;
                let encoding = c.string().ok_or(truncated("schema"))?;
                let data = c.bytes().ok_or(truncated("schema"))?.to_vec();
                self.schemas.insert(id, Arc::new(Schema { id, name, encoding, data }));
            }
            op::CHANNEL => {
                let id = c.u16().ok_or(truncated("channel"))?;
                let schema_id = c.u16().ok_or(truncated("channel"))?;
                let topic = c.string().ok_or(truncated("channel"))?;
                let message_encoding = c.string().ok_or(truncated("channel"))?;
                let mut metadata = BTreeMap::new();
                let mut map = Cursor(c.bytes().ok_or(truncated("channel"))?);
                while !map.0.is_empty() {
                    let k = map.string().ok_or(truncated("channel metadata"))?;
                    let v = map.string().ok_or(truncated("channel metadata"))?;
                    metadata.insert(k, v);
                }
                let schema = self.schemas.get(&schema_id).cloned().unwrap_or_else(|| {
                    Arc::new(Schema { id: 0, name: String::new(), encoding: String::new(), data: Vec::new() })
                });
                if self.channels.len() >= MAX_CHANNELS {
                    return Err(McapError::TooManyChannels { max: MAX_CHANNELS });
                }
                self.channels.insert(id, Arc::new(Channel { id, topic, message_encoding, schema, metadata }));
            }
            op::MESSAGE => {
                let id = c.u16().ok_or(truncated("message"))?;
                let sequence = c.u32().ok_or(truncated("message"))?;
                let log_time_ns = c.u64().ok_or(truncated("message"))?;
                let publish_time_ns = c.u64().ok_or(truncated("message"))?;
                let channel =
                    self.channels.get(&id).cloned().ok_or(McapError::UnknownChannel { channel: id })?;
                self.pending.push_back(ReadMessage {
                    channel,
                    sequence,
                    log_time_ns,
                    publish_time_ns,
                    data: c.0.to_vec(),
                });
            }
            _ => {}
        }
        Ok(())
    }

    /// The next top-level record, `None` at a clean end of input.
    fn next_record(&mut self) -> Result<Option<(u8, Vec<u8>)>, McapError> {
        let mut head = [0u8; 9];
        match read_full(&mut self.input, &mut head)? {
            0 => return Ok(None),
            9 => {}
            _ => return Err(McapError::Truncated { what: "record header", offset: self.offset }),
        }
        let length = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
        if length > MAX_RECORD_BYTES {
            return Err(McapError::TooLong { offset: self.offset, length, max: MAX_RECORD_BYTES });
        }
        // Grown as bytes arrive, not sized from the header: a 9-byte file claiming 256 MiB
        // must not allocate them.
        let mut body = Vec::with_capacity(preallocation(length));
        (&mut self.input).take(length).read_to_end(&mut body)?;
        if body.len() as u64 != length {
            return Err(McapError::Truncated { what: "record", offset: self.offset });
        }
        self.offset += 9 + length;
        Ok(Some((head[0], body)))
    }
}

impl<R: Read> Iterator for McapReader<R> {
    type Item = Result<ReadMessage, McapError>;
    fn next(&mut self) -> Option<Self::Item> {
        match self.next_message() {
            Ok(m) => m.map(Ok),
            Err(e) => {
                self.done = true;
                self.pending.clear();
                Some(Err(e))
            }
        }
    }
}

/// What to reserve for `claimed` bytes a file announces: at most 1 MiB up front, the rest as
/// it really arrives.
fn preallocation(claimed: u64) -> usize {
    usize::try_from(claimed.min(1 << 20)).unwrap_or(1 << 20)
}

/// Reads until `buf` is full or the input ends; how many bytes were read.
fn read_full(input: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match input.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// `(opcode, content, rest)` of the first record of `bytes`.
fn split_record(bytes: &[u8]) -> Option<(u8, &[u8], &[u8])> {
    let (&opcode, rest) = bytes.split_first()?;
    let length = usize::try_from(u64::from_le_bytes(rest.get(..8)?.try_into().ok()?)).ok()?;
    let rest = &rest[8..];
    (rest.len() >= length).then(|| (opcode, &rest[..length], &rest[length..]))
}

/// The records of a Chunk record's content, decompressed and checked against its CRC.
fn decompress_chunk(body: &[u8]) -> Result<Vec<u8>, String> {
    let mut c = Cursor(body);
    let (_start, _end) = (c.u64(), c.u64());
    let size = c.u64().ok_or("truncated")?;
    let crc = c.u32().ok_or("truncated")?;
    let compression = c.string().ok_or("truncated")?;
    let length = usize::try_from(c.u64().ok_or("truncated")?).map_err(|e| e.to_string())?;
    let data = c.0.get(..length).ok_or("records run past the chunk")?;
    if size > MAX_RECORD_BYTES {
        return Err(format!("{size} bytes uncompressed, more than {MAX_RECORD_BYTES}"));
    }
    let records = match compression.as_str() {
        "" => data.to_vec(),
        "zstd" => {
            let mut out = Vec::with_capacity(preallocation(size));
            let decoder = ruzstd::decoding::StreamingDecoder::new(data).map_err(|e| format!("zstd: {e}"))?;
            decoder.take(size + 1).read_to_end(&mut out).map_err(|e| format!("zstd: {e}"))?;
            out
        }
        "lz4" => {
            let mut out = Vec::with_capacity(preallocation(size));
            let decoder = lz4_flex::frame::FrameDecoder::new(data);
            decoder.take(size + 1).read_to_end(&mut out).map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => return Err(format!("unsupported compression {other:?}")),
    };
    if records.len() as u64 != size {
        return Err(format!("{} bytes after decompression, the chunk says {size}", records.len()));
    }
    if crc != 0 && crc32fast::hash(&records) != crc {
        return Err("CRC mismatch".into());
    }
    Ok(records)
}

/// Little-endian field reads from a byte slice; `None` when it is too short.
struct Cursor<'a>(&'a [u8]);

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let (head, rest) = (self.0.get(..n)?, self.0.get(n..)?);
        self.0 = rest;
        Some(head)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn bytes(&mut self) -> Option<&'a [u8]> {
        let n = self.u32()? as usize;
        self.take(n)
    }
    fn string(&mut self) -> Option<String> {
        String::from_utf8(self.bytes()?.to_vec()).ok()
    }
}
