//! [`MissionFile`] over the `recording` crate: one [`McapRecorder`] (its own decoder, so the
//! decoded channels of a file depend on that mission's samples only) writing a buffered file.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use recording::mcap::WriterOptions;
use recording::{DecoderConfig, McapRecorder};
use wire::Prefix;

use super::{MissionFile, Opener};
use crate::tap::RawSample;

struct McapFile {
    recorder: McapRecorder<BufWriter<File>>,
}

impl MissionFile for McapFile {
    fn write(&mut self, sample: &RawSample) -> Result<(), String> {
        self.recorder.sample(&sample.key, &sample.payload, sample.log_time_ns).map_err(|e| e.to_string())
    }

    fn flush(&mut self) -> Result<u64, String> {
        self.recorder.flush().map_err(|e| e.to_string())?;
        Ok(self.recorder.writer().bytes_written())
    }

    fn bytes(&self) -> u64 {
        self.recorder.writer().bytes_written()
    }

    fn finish(self: Box<Self>) -> Result<u64, String> {
        let mut out = self.recorder.finish().map_err(|e| e.to_string())?;
        out.flush().map_err(|e| e.to_string())?;
        let file = out.into_inner().map_err(|e| e.to_string())?;
        file.sync_data().map_err(|e| e.to_string())?;
        file.metadata().map(|m| m.len()).map_err(|e| e.to_string())
    }
}

/// Opens MCAP recordings of `prefix`'s samples.
#[must_use]
pub fn opener(prefix: Prefix) -> Opener {
    Box::new(move |path: &Path| {
        let file = File::create(path).map_err(|e| e.to_string())?;
        let recorder = McapRecorder::new(
            BufWriter::new(file),
            prefix.clone(),
            DecoderConfig::default(),
            WriterOptions::default(),
        )
        .map_err(|e| e.to_string())?;
        Ok(Box::new(McapFile { recorder }) as Box<dyn MissionFile>)
    })
}
