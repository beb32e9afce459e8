//! zstd chunks: ruzstd's frame and block encoder, driven by a match finder of this crate.
//!
//! Why not ruzstd's own matcher (its only level, `Fastest`): it looks back only 128 KiB (one
//! block), keeps the *oldest* position per hash and, in a dev build, keeps a second copy of
//! its window for a debug assertion. A chunk is about 1 MiB of similar records (an agent's
//! previous state lies a few hundred bytes back, a repeated scene message a few hundred KiB),
//! so [`ChunkMatcher`] keeps the whole chunk as its window, the newest position per hash, and
//! steps faster through input that does not match (LZ4's acceleration). On a recorded
//! four-agent mission (BENCHMARKS.md, "Recording") that makes chunks about 10 % smaller and
//! compression about a third cheaper; the bytes are standard zstd frames either way (read
//! by ruzstd here, by C zstd in the Python `mcap` reader).

use ruzstd::encoding::{CompressionLevel, FrameCompressor, Matcher, Sequence};

/// The shortest match emitted (zstd allows 3; shorter matches cost more than their literals
/// with ruzstd's encoder, which spends a full offset on each).
const MIN_MATCH: usize = 4;
/// Hash table of 2^16 positions (256 KiB, allocated once per writer).
const HASH_LOG: u32 = 16;
/// The window the frame header declares: matches reach at most this far back.
const WINDOW: usize = 4 << 20;
/// zstd's largest block; the encoder asks for one space of this size at a time.
const BLOCK: usize = 128 << 10;

/// A greedy match finder over one frame (module docs). `Default` allocates nothing: the
/// table is sized by the first `reset`.
#[derive(Default)]
pub(crate) struct ChunkMatcher {
    /// Every byte of the frame so far (the current block is its tail).
    history: Vec<u8>,
    /// Hash of 4 bytes -> newest position + 1 (0: none).
    table: Vec<u32>,
    block_start: usize,
    spare: Vec<Vec<u8>>,
}

impl ChunkMatcher {
    #[inline(always)]
    fn hash(bytes: &[u8]) -> usize {
        let mut word = [0u8; 8];
        word[..MIN_MATCH].copy_from_slice(&bytes[..MIN_MATCH]);
        (u64::from_le_bytes(word).wrapping_mul(0x9E37_79B1_85EB_CA87) >> (64 - HASH_LOG)) as usize
    }
}

impl Matcher for ChunkMatcher {
    fn get_next_space(&mut self) -> Vec<u8> {
        let mut space = self.spare.pop().unwrap_or_default();
        space.resize(BLOCK, 0);
        space
    }

    fn get_last_space(&mut self) -> &[u8] {
        &self.history[self.block_start..]
    }

    fn commit_space(&mut self, space: Vec<u8>) {
        self.block_start = self.history.len();
        self.history.extend_from_slice(&space);
        self.spare.push(space);
    }

    fn skip_matching(&mut self) {}

    fn start_matching(&mut self, mut handle: impl for<'a> FnMut(Sequence<'a>)) {
        let h = &self.history;
        let end = h.len();
        let mut anchor = self.block_start;
        // Positions are stored as u32; a frame beyond that (a chunk of 4 GiB) stays literal.
        if end >= u32::MAX as usize {
            handle(Sequence::Literals { literals: &h[anchor..] });
            return;
        }
        // The first sequence of a block carries a literal: a block whose literal lengths are
        // all 0 makes ruzstd 0.9's FSE table builder panic (one symbol only).
        let mut i = anchor + 1;
        let mut misses = 0usize;
        while i + MIN_MATCH <= end {
            let slot = Self::hash(&h[i..]);
            let candidate = self.table[slot] as usize;
            self.table[slot] = (i + 1) as u32;
            if let Some(c) = candidate.checked_sub(1) {
                if i - c <= WINDOW && h[c..c + MIN_MATCH] == h[i..i + MIN_MATCH] {
                    let mut len = MIN_MATCH;
                    while i + len < end && h[c + len] == h[i + len] {
                        len += 1;
                    }
                    handle(Sequence::Triple { literals: &h[anchor..i], offset: i - c, match_len: len });
                    // A few positions inside the match, so that the next record finds it too.
                    let mut j = i + 1;
                    while j + MIN_MATCH <= (i + len).min(end) {
                        self.table[Self::hash(&h[j..])] = (j + 1) as u32;
                        j += 3;
                    }
                    i += len;
                    anchor = i;
                    misses = 0;
                    continue;
                }
            }
            misses += 1;
            i += 1 + (misses >> 5);
        }
        if anchor < end {
            handle(Sequence::Literals { literals: &h[anchor..] });
        }
    }

    fn reset(&mut self, _level: CompressionLevel) {
        self.history.clear();
        self.table.clear();
        self.table.resize(1 << HASH_LOG, 0);
        self.block_start = 0;
    }

    fn window_size(&self) -> u64 {
        WINDOW as u64
    }
}

/// Compresses `data` into one zstd frame with `matcher` (kept for the next chunk).
pub(crate) fn compress(matcher: &mut ChunkMatcher, data: &[u8]) -> Vec<u8> {
    let mut frame = FrameCompressor::new_with_matcher(std::mem::take(matcher), CompressionLevel::Fastest);
    frame.set_source(data);
    frame.set_drain(Vec::with_capacity(data.len() / 2));
    frame.compress();
    let out = frame.take_drain().unwrap_or_default();
    *matcher = frame.replace_matcher(ChunkMatcher::default());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn round_trip(data: &[u8]) -> usize {
        let mut matcher = ChunkMatcher::default();
        let frame = compress(&mut matcher, data);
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
    fn frames_decode_to_their_input_across_block_boundaries() {
        for n in [0, 1, 3, 4, 5, 100, BLOCK - 1, BLOCK, BLOCK + 1, 3 * BLOCK + 17] {
            round_trip(&noise(n, 7));
            round_trip(&vec![0u8; n]);
            round_trip(&b"abcabcabd".repeat(n / 9 + 1)[..n]);
        }
    }

    #[test]
    fn records_that_repeat_compress_and_matches_reach_back_over_blocks() {
        // Records of 200 bytes: a constant head, a counter, noise; then the same noise again
        // 300 KiB later (beyond ruzstd's own 128 KiB window).
        let blob = noise(300 << 10, 3);
        let mut data = Vec::new();
        for i in 0u32..2000 {
            data.extend_from_slice(b"{\"agent\":7,\"mission\":1,\"seq\":");
            data.extend_from_slice(&i.to_le_bytes());
            data.extend_from_slice(&blob[i as usize * 13..i as usize * 13 + 166]);
        }
        data.extend_from_slice(&blob);
        data.extend_from_slice(&blob);
        let size = round_trip(&data);
        // ruzstd's own matcher stores both copies of the noise (about 650 KB in all).
        assert!(
            size < blob.len() + (100 << 10),
            "the repeated 300 KiB cost little: {size} of {}",
            data.len()
        );
    }

    #[test]
    fn one_matcher_serves_many_frames() {
        let mut matcher = ChunkMatcher::default();
        for seed in 1..5 {
            let data = [noise(5000, seed), noise(5000, seed)].concat();
            let frame = compress(&mut matcher, &data);
            let mut back = Vec::new();
            ruzstd::decoding::StreamingDecoder::new(&frame[..])
                .expect("frame")
                .read_to_end(&mut back)
                .expect("ok");
            assert_eq!(back, data);
            assert!(frame.len() < 6000, "the second half matched the first: {}", frame.len());
        }
    }
}
