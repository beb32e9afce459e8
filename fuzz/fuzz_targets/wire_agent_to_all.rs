//! What agents publish: `AgentState` (also each agent's history replies) and `TickAck`, with
//! the receivers' full check (`DecodeStats::accept`: bounds and the key's agent id) on a key
//! taken from the input too.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wire::{AgentState, DecodeStats, TickAck};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((kind, rest)) = common::split(data) else { return };
    // A key of up to 40 bytes, then the payload.
    let cut = rest.len().min(usize::from(kind >> 2) % 41);
    let (key, payload) = rest.split_at(cut);
    let key = String::from_utf8_lossy(key);
    let stats = DecodeStats::new();
    match kind & 1 {
        0 => {
            common::decode_check::<AgentState>(payload);
            let _ = stats.accept::<AgentState>(&key, payload);
        }
        _ => {
            common::decode_check::<TickAck>(payload);
            let _ = stats.accept::<TickAck>(&key, payload);
        }
    }
    if let Ok(k) = key.parse::<wire::Key>() {
        assert_eq!(k.to_string().parse::<wire::Key>().as_ref(), Ok(&k), "a parsed key prints back");
    }
});
