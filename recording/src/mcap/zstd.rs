//! zstd chunks: written by the reference C library (the `zstd` crate), read back by `ruzstd`.
//!
//! Why C for writing: the recorder's two targets (BENCHMARKS.md, "Recording": under 10 % of a
//! core at 100 agents x 100 Hz, a 160 s four-agent file under 10 MB) were both missed with
//! ruzstd 0.9's encoder, whose only level is `Fastest` and whose entropy stage rebuilds its
//! tables per block, even driven by a match finder of our own (14-15 % of a core, 12.0 MB).
//! The writer compresses only bytes this process produced. The reader keeps the pure-Rust
//! decoder: a file may come from anywhere (`swarm replay`, the fuzz target).

use super::McapError;

/// The level written: zstd's fast end. Level 1 already finds the repeats that matter (an
/// agent's previous state a few hundred bytes back); level 2 is 1.5 % smaller on the 160 s
/// mission file (9.81 MB against 9.96 MB, under the 10 MB target with a margin), level 3 no
/// smaller than 2 (BENCHMARKS.md, "Recording").
pub(crate) const LEVEL: i32 = 2;

/// One compression context, reused for every chunk of a file (its tables are allocated once).
pub(crate) struct ChunkCompressor(zstd::bulk::Compressor<'static>);

impl ChunkCompressor {
    pub(crate) fn new() -> Result<Self, McapError> {
        // zstd's defaults: the content size in the frame header, no frame checksum (the Chunk
        // record carries its own CRC of the same bytes).
        Ok(Self(zstd::bulk::Compressor::new(LEVEL)?))
    }

    /// `data` as one zstd frame.
    pub(crate) fn compress(&mut self, data: &[u8]) -> Result<Vec<u8>, McapError> {
        Ok(self.0.compress(data)?)
    }
}

impl std::fmt::Debug for ChunkCompressor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ChunkCompressor(level {LEVEL})")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn round_trip(c: &mut ChunkCompressor, data: &[u8]) -> usize {
        let frame = c.compress(data).expect("compresses");
        let mut back = Vec::new();
        ruzstd::decoding::StreamingDecoder::new(&frame[..])
            .expect("a zstd frame")
            .read_to_end(&mut back)
            .expect("decodes");
        assert!(back == data, "{} bytes came back as {}", data.len(), back.len());
        frame.len()
    }

    /// A deterministic byte stream (xorshift), incompressible.
    fn noise(n: usize, mut seed: u64) -> Vec<u8> {
        (0..n)
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                seed as u8
            })
            .collect()
    }

    #[test]
    fn frames_of_c_zstd_decode_with_ruzstd_across_block_boundaries() {
        let block = 128 << 10;
        let mut c = ChunkCompressor::new().expect("context");
        for n in [0, 1, 3, 4, 5, 100, block - 1, block, block + 1, 3 * block + 17] {
            round_trip(&mut c, &noise(n, 7));
            round_trip(&mut c, &vec![0u8; n]);
            round_trip(&mut c, &b"abcabcabd".repeat(n / 9 + 1)[..n]);
        }
    }

    #[test]
    fn records_that_repeat_compress_and_one_context_serves_many_frames() {
        // Records of 200 bytes: a constant head, a counter, noise; then the same noise again
        // 300 KiB later (beyond one 128 KiB block).
        let blob = noise(300 << 10, 3);
        let mut data = Vec::new();
        for i in 0u32..2000 {
            data.extend_from_slice(b"{\"agent\":7,\"mission\":1,\"seq\":");
            data.extend_from_slice(&i.to_le_bytes());
            data.extend_from_slice(&blob[i as usize * 13..i as usize * 13 + 166]);
        }
        data.extend_from_slice(&blob);
        data.extend_from_slice(&blob);
        let mut c = ChunkCompressor::new().expect("context");
        for _ in 0..3 {
            let size = round_trip(&mut c, &data);
            assert!(
                size < blob.len() + (100 << 10),
                "the repeated 300 KiB cost little: {size} of {}",
                data.len()
            );
        }
    }
}
