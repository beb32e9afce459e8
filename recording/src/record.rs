//! [`McapRecorder`]: a [`Decoder`] feeding an [`McapWriter`], what `swarm record` and the web
//! service run per recording.

use std::io::Write;

use wire::Prefix;

use crate::mcap::{McapError, McapWriter, WriterOptions};
use crate::{Decoder, DecoderConfig, Message};

/// Records the samples of one prefix into one MCAP file.
pub struct McapRecorder<W: Write> {
    decoder: Decoder,
    writer: McapWriter<W>,
    scratch: Vec<Message>,
}

impl<W: Write> McapRecorder<W> {
    pub fn new(
        out: W,
        prefix: Prefix,
        config: DecoderConfig,
        options: WriterOptions,
    ) -> Result<Self, McapError> {
        Ok(Self {
            decoder: Decoder::new(prefix, config),
            writer: McapWriter::new(out, options)?,
            scratch: Vec::new(),
        })
    }

    /// One sample received on `key` at `receipt_ns` (ns since the Unix epoch), written with
    /// everything it decodes to.
    pub fn sample(&mut self, key: &str, payload: &[u8], receipt_ns: u64) -> Result<(), McapError> {
        self.decoder.sample(key, payload, receipt_ns, &mut self.scratch);
        self.write_scratch()
    }

    /// [`Self::sample`] of a payload the caller owns: its raw message takes it without a copy.
    pub fn sample_owned(&mut self, key: &str, payload: Vec<u8>, receipt_ns: u64) -> Result<(), McapError> {
        self.decoder.sample_owned(key, payload, receipt_ns, &mut self.scratch);
        self.write_scratch()
    }

    fn write_scratch(&mut self) -> Result<(), McapError> {
        for m in self.scratch.drain(..) {
            self.writer.write(&m)?;
        }
        Ok(())
    }

    /// The decoder (channels, counters).
    #[must_use]
    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }

    /// The writer (messages and bytes so far).
    #[must_use]
    pub fn writer(&self) -> &McapWriter<W> {
        &self.writer
    }

    /// Writes out the open chunk (a reader of the file so far sees everything recorded).
    pub fn flush(&mut self) -> Result<(), McapError> {
        self.writer.flush_chunk()
    }

    /// Completes the file: Data End, summary, footer.
    pub fn finish(self) -> Result<W, McapError> {
        self.writer.finish()
    }
}
