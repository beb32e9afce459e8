//! [`McapWriter`]: messages into compressed chunks, then the summary that lets readers seek.
//!
//! Layout written: magic, Header, then per chunk a Chunk (holding the Schema and Channel
//! records of channels new in it and the Messages) followed by one Message Index per channel
//! in it; Data End (CRC of every byte before it); the summary: every Schema, every Channel, one
//! Chunk Index per chunk, Statistics; one Summary Offset per summary group; Footer; magic.
//! Nothing is held beyond the open chunk (at most [`WriterOptions::chunk_size`] bytes) and one
//! small index entry per message of it.

use std::collections::BTreeMap;
use std::io::Write;
use std::sync::Arc;

use super::zstd::ChunkCompressor;
use super::{op, record, Compression, McapError, MAGIC};
use crate::channels::{Channel, Message, Schema};

/// How a file is written.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    pub compression: Compression,
    /// A chunk is closed once its uncompressed records exceed this many bytes. Larger chunks
    /// compress better; a reader decompresses a whole chunk to reach one message in it.
    pub chunk_size: usize,
    /// The Header's profile (empty: none of MCAP's well-known profiles).
    pub profile: String,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self { compression: Compression::Zstd, chunk_size: 1 << 20, profile: String::new() }
    }
}

/// What the Header names as the writer.
const LIBRARY: &str = concat!("swarm-recording ", env!("CARGO_PKG_VERSION"));

struct ChunkIndex {
    start_ns: u64,
    end_ns: u64,
    offset: u64,
    length: u64,
    index_offsets: BTreeMap<u16, u64>,
    index_length: u64,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// The open chunk: its uncompressed records and, per channel, (log time, offset) of each message.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    times: Option<(u64, u64)>,
    /// Indexed by channel id (ids are small and dense: a decoder numbers them from 1), empty
    /// for a channel without a message in this chunk; the lists keep their capacity from chunk
    /// to chunk. A vector rather than a map: this is touched for every message.
    index: Vec<Vec<(u64, u64)>>,
}

/// Writes an MCAP file to `W` (a `BufWriter<File>`, a `Vec<u8>`, ...). Call [`finish`](Self::finish)
/// for a complete file: without it the file has no Data End, summary or footer (readers that
/// scan linearly still read every chunk closed so far).
pub struct McapWriter<W: Write> {
    out: W,
    /// Bytes written so far (the offsets of the index records).
    position: u64,
    /// CRC of the data section: every byte from the magic up to Data End.
    crc: crc32fast::Hasher,
    options: WriterOptions,
    chunk: OpenChunk,
    schemas: BTreeMap<u16, Arc<Schema>>,
    channels: BTreeMap<u16, Arc<Channel>>,
    /// Whether a channel (by id) is in `channels`: the check every message makes.
    recorded: Vec<bool>,
    chunk_indexes: Vec<ChunkIndex>,
    /// Messages per channel id (0: none yet), for the Statistics record.
    message_counts: Vec<u64>,
    times: Option<(u64, u64)>,
    scratch: Vec<u8>,
    /// zstd's context, kept from chunk to chunk (made by the first zstd chunk).
    zstd: Option<ChunkCompressor>,
}

impl<W: Write> McapWriter<W> {
    /// Starts a file: magic and Header.
    pub fn new(out: W, options: WriterOptions) -> Result<Self, McapError> {
        let mut writer = Self {
            out,
            position: 0,
            crc: crc32fast::Hasher::new(),
            options,
            chunk: OpenChunk::default(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            recorded: Vec::new(),
            chunk_indexes: Vec::new(),
            message_counts: Vec::new(),
            times: None,
            scratch: Vec::new(),
            zstd: None,
        };
        let mut head = MAGIC.to_vec();
        let profile = writer.options.profile.clone();
        record(&mut head, op::HEADER, |f| {
            f.bytes(profile.as_bytes())?.bytes(LIBRARY.as_bytes())?;
            Ok(())
        })?;
        writer.emit(&head, true)?;
        Ok(writer)
    }

    /// Appends `message`; its channel (and the channel's schema) is recorded the first time.
    pub fn write(&mut self, message: &Message) -> Result<(), McapError> {
        let channel = &message.channel;
        let id = usize::from(channel.id);
        if !self.recorded.get(id).copied().unwrap_or(false) {
            if !self.schemas.contains_key(&channel.schema.id) {
                schema_record(&mut self.chunk.records, &channel.schema)?;
                self.schemas.insert(channel.schema.id, channel.schema.clone());
            }
            channel_record(&mut self.chunk.records, channel)?;
            self.channels.insert(channel.id, channel.clone());
            grow(&mut self.recorded, id);
            self.recorded[id] = true;
        }
        let offset = self.chunk.records.len() as u64;
        record(&mut self.chunk.records, op::MESSAGE, |f| {
            f.u16(channel.id).u32(message.sequence).u64(message.log_time_ns).u64(message.publish_time_ns);
            f.0.extend_from_slice(&message.data);
            Ok(())
        })?;
        let t = message.log_time_ns;
        grow(&mut self.chunk.index, id);
        self.chunk.index[id].push((t, offset));
        self.chunk.times = Some(self.chunk.times.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
        grow(&mut self.message_counts, id);
        self.message_counts[id] += 1;
        if self.chunk.records.len() >= self.options.chunk_size {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Messages written so far.
    #[must_use]
    pub fn message_count(&self) -> u64 {
        self.message_counts.iter().sum()
    }

    /// Bytes written to `W` so far (the open chunk is not among them).
    #[must_use]
    pub fn bytes_written(&self) -> u64 {
        self.position
    }

    /// Closes the open chunk, so that everything written so far is in `W` (then flush `W`).
    pub fn flush_chunk(&mut self) -> Result<(), McapError> {
        self.close_chunk()?;
        self.out.flush()?;
        Ok(())
    }

    /// Closes the last chunk and writes Data End, the summary and the footer; returns `W`.
    pub fn finish(mut self) -> Result<W, McapError> {
        self.close_chunk()?;
        let mut end = Vec::new();
        let crc = std::mem::take(&mut self.crc).finalize();
        record(&mut end, op::DATA_END, |f| {
            f.u32(crc);
            Ok(())
        })?;
        self.emit(&end, false)?;
        let summary_start = self.position;
        let mut summary = Vec::new();
        let mut groups: Vec<(u8, u64, u64)> = Vec::new();
        let mut group = |summary: &mut Vec<u8>, opcode: u8, start: usize| {
            if summary.len() > start {
                groups.push((opcode, summary_start + start as u64, (summary.len() - start) as u64));
            }
        };
        let start = summary.len();
        for schema in self.schemas.values() {
            schema_record(&mut summary, schema)?;
        }
        group(&mut summary, op::SCHEMA, start);
        let start = summary.len();
        for channel in self.channels.values() {
            channel_record(&mut summary, channel)?;
        }
        group(&mut summary, op::CHANNEL, start);
        let start = summary.len();
        for c in &self.chunk_indexes {
            record(&mut summary, op::CHUNK_INDEX, |f| {
                f.u64(c.start_ns).u64(c.end_ns).u64(c.offset).u64(c.length);
                f.group(|m| {
                    for (channel, offset) in &c.index_offsets {
                        m.u16(*channel).u64(*offset);
                    }
                })?;
                f.u64(c.index_length).bytes(self.options.compression.name().as_bytes())?;
                f.u64(c.compressed_size).u64(c.uncompressed_size);
                Ok(())
            })?;
        }
        group(&mut summary, op::CHUNK_INDEX, start);
        let start = summary.len();
        let (first, last) = self.times.unwrap_or((0, 0));
        record(&mut summary, op::STATISTICS, |f| {
            f.u64(self.message_counts.iter().sum())
                .u16(self.schemas.len() as u16)
                .u32(self.channels.len() as u32)
                .u32(0) // attachments
                .u32(0) // metadata
                .u32(self.chunk_indexes.len() as u32)
                .u64(first)
                .u64(last);
            f.group(|m| {
                for (channel, n) in by_id(&self.message_counts, |n| *n > 0) {
                    m.u16(channel).u64(*n);
                }
            })?;
            Ok(())
        })?;
        group(&mut summary, op::STATISTICS, start);
        let offsets_start = summary_start + summary.len() as u64;
        for (opcode, at, length) in groups {
            record(&mut summary, op::SUMMARY_OFFSET, |f| {
                f.u8(opcode).u64(at).u64(length);
                Ok(())
            })?;
        }
        // The summary CRC covers the summary, the offsets and the footer up to the CRC itself.
        summary.push(op::FOOTER);
        summary.extend_from_slice(&20u64.to_le_bytes());
        summary.extend_from_slice(&summary_start.to_le_bytes());
        summary.extend_from_slice(&offsets_start.to_le_bytes());
        let crc = crc32fast::hash(&summary);
        summary.extend_from_slice(&crc.to_le_bytes());
        summary.extend_from_slice(&MAGIC);
        self.emit(&summary, false)?;
        self.out.flush()?;
        Ok(self.out)
    }

    fn close_chunk(&mut self) -> Result<(), McapError> {
        let Some((start_ns, end_ns)) = self.chunk.times else {
            // Channel records without a message wait for the next chunk.
            return Ok(());
        };
        let mut chunk = std::mem::take(&mut self.chunk);
        let uncompressed_crc = crc32fast::hash(&chunk.records);
        let compressed = match self.options.compression {
            Compression::Zstd => {
                let zstd = match &mut self.zstd {
                    Some(z) => z,
                    None => self.zstd.insert(ChunkCompressor::new()?),
                };
                zstd.compress(&chunk.records)?
            }
            Compression::Lz4 => {
                let mut encoder = lz4_flex::frame::FrameEncoder::new(Vec::new());
                encoder.write_all(&chunk.records)?;
                encoder.finish().map_err(|e| McapError::Io(std::io::Error::other(e)))?
            }
            Compression::None => chunk.records.clone(),
        };
        let mut out = std::mem::take(&mut self.scratch);
        out.clear();
        let compression = self.options.compression.name();
        record(&mut out, op::CHUNK, |f| {
            f.u64(start_ns).u64(end_ns).u64(chunk.records.len() as u64).u32(uncompressed_crc);
            f.bytes(compression.as_bytes())?.u64(compressed.len() as u64);
            f.0.extend_from_slice(&compressed);
            Ok(())
        })?;
        let offset = self.position;
        let length = out.len() as u64;
        let mut index_offsets = BTreeMap::new();
        for (channel, entries) in by_id(&chunk.index, |e| !e.is_empty()) {
            index_offsets.insert(channel, offset + out.len() as u64);
            record(&mut out, op::MESSAGE_INDEX, |f| {
                f.u16(channel);
                f.group(|a| {
                    for (t, at) in entries {
                        a.u64(*t).u64(*at);
                    }
                })?;
                Ok(())
            })?;
        }
        let index_length = out.len() as u64 - length;
        self.emit(&out, true)?;
        self.scratch = out;
        self.chunk_indexes.push(ChunkIndex {
            start_ns,
            end_ns,
            offset,
            length,
            index_offsets,
            index_length,
            compressed_size: compressed.len() as u64,
            uncompressed_size: chunk.records.len() as u64,
        });
        self.times = Some(self.times.map_or((start_ns, end_ns), |(a, b)| (a.min(start_ns), b.max(end_ns))));
        // Keep the buffers' capacity for the next chunk.
        self.chunk.records = chunk.records;
        self.chunk.records.clear();
        for entries in &mut chunk.index {
            entries.clear();
        }
        self.chunk.index = chunk.index;
        Ok(())
    }

    fn emit(&mut self, bytes: &[u8], data_section: bool) -> Result<(), McapError> {
        self.out.write_all(bytes)?;
        if data_section {
            self.crc.update(bytes);
        }
        self.position += bytes.len() as u64;
        Ok(())
    }
}

/// Makes `slots[id]` exist.
fn grow<T: Default>(slots: &mut Vec<T>, id: usize) {
    if slots.len() <= id {
        slots.resize_with(id + 1, T::default);
    }
}

/// The entries of a vector indexed by channel id that `has` something, in id order: what a
/// map by id holding only those would iterate.
fn by_id<T>(slots: &[T], has: impl Fn(&T) -> bool) -> impl Iterator<Item = (u16, &T)> {
    // The slots are indexed by u16 channel ids, so every index fits.
    slots.iter().enumerate().filter(move |(_, v)| has(v)).map(|(id, v)| (id as u16, v))
}

fn schema_record(out: &mut Vec<u8>, schema: &Schema) -> Result<(), McapError> {
    record(out, op::SCHEMA, |f| {
        f.u16(schema.id)
            .bytes(schema.name.as_bytes())?
            .bytes(schema.encoding.as_bytes())?
            .bytes(&schema.data)?;
        Ok(())
    })
}

fn channel_record(out: &mut Vec<u8>, channel: &Channel) -> Result<(), McapError> {
    record(out, op::CHANNEL, |f| {
        f.u16(channel.id).u16(channel.schema.id);
        f.bytes(channel.topic.as_bytes())?.bytes(channel.message_encoding.as_bytes())?;
        let mut result = Ok(());
        f.group(|m| {
            for (k, v) in &channel.metadata {
                if let Err(e) = m.bytes(k.as_bytes()).and_then(|m| m.bytes(v.as_bytes())) {
                    result = Err(e);
                }
            }
        })?;
        result
    })
}
