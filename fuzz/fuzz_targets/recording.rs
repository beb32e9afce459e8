//! The recording's two decoders: the MCAP reader (`swarm replay` reads files from anywhere)
//! and the sans-IO `Decoder` every recorder and the live Foxglove feed run on Zenoh samples.
//! First byte even: the rest is an MCAP file; whatever reads must write back and read again
//! to the same messages, and its raw messages go through a `Decoder`. Odd: the second byte
//! picks a recorded key, the rest is its payload.
#![no_main]

use libfuzzer_sys::fuzz_target;
use recording::mcap::{Compression, McapReader, McapWriter, WriterOptions};
use recording::{Decoder, DecoderConfig, Message};
use wire::keys::Key;
use wire::{AgentId, Prefix};

/// Messages read from one file at most: a fuzz input is small, this bounds a loop only.
const MAX_MESSAGES: usize = 4096;

fn prefix() -> Prefix {
    "fuzz".parse().expect("a valid prefix")
}

fn keys() -> Vec<String> {
    let p = prefix();
    let mut keys = vec![Key::clock(&p), Key::event(&p), Key::estop(&p), Key::command(&p)];
    for id in [1, 2, 3, u32::MAX] {
        let a = AgentId(id);
        keys.extend([Key::state(&p, a), Key::assignment(&p, a), Key::ack(&p, a), Key::history(&p, a)]);
    }
    keys.iter().map(ToString::to_string).collect()
}

fn replay_file(file: &[u8]) {
    let Ok(reader) = McapReader::new(file) else { return };
    let messages: Vec<_> = reader.take(MAX_MESSAGES).map_while(Result::ok).collect();
    let mut decoder = Decoder::new(prefix(), DecoderConfig::default());
    let mut decoded = Vec::new();
    for m in &messages {
        decoder.sample(&m.channel.topic, &m.data, m.log_time_ns, &mut decoded);
    }
    // What was read, written again, reads back the same (topics, times, bytes). A file may
    // redefine a channel id; the writer keeps an id's first definition, so such files skip this.
    let mut by_id = std::collections::HashMap::new();
    let stable = messages.iter().all(|m| {
        let first = by_id.entry(m.channel.id).or_insert_with(|| m.channel.clone());
        std::sync::Arc::ptr_eq(first, &m.channel)
    });
    if !stable {
        return;
    }
    // Uncompressed: the compressor is not what is fuzzed here, and it would cost most of the time.
    let options = WriterOptions { compression: Compression::None, ..Default::default() };
    let Ok(mut writer) = McapWriter::new(Vec::new(), options) else { return };
    for m in &messages {
        let message = Message {
            channel: m.channel.clone(),
            sequence: m.sequence,
            log_time_ns: m.log_time_ns,
            publish_time_ns: m.publish_time_ns,
            data: m.data.clone(),
        };
        writer.write(&message).expect("a message that was read can be written");
    }
    let again = writer.finish().expect("the writer finishes");
    let reread: Vec<_> = McapReader::new(&again[..])
        .expect("our own file has the magic")
        .collect::<Result<_, _>>()
        .expect("our own file reads back");
    assert_eq!(reread.len(), messages.len());
    for (a, b) in messages.iter().zip(&reread) {
        assert_eq!(
            (&a.channel.topic, a.log_time_ns, a.publish_time_ns),
            (&b.channel.topic, b.log_time_ns, b.publish_time_ns)
        );
        assert_eq!(a.data, b.data);
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&kind, rest)) = data.split_first() else { return };
    if kind & 1 == 0 {
        replay_file(rest);
        return;
    }
    let Some((&key, payload)) = rest.split_first() else { return };
    let keys = keys();
    let key = &keys[usize::from(key) % keys.len()];
    let mut decoder = Decoder::new(prefix(), DecoderConfig::default());
    let mut out = Vec::new();
    decoder.sample(key, payload, 1_700_000_000_000_000_000, &mut out);
    decoder.sample(key, payload, 1_700_000_000_010_000_000, &mut out);
});
