//! The command queryable: `MissionRequest` and its `MissionReply`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wire::{MissionReply, MissionRequest};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((kind, payload)) = common::split(data) else { return };
    match kind & 1 {
        0 => common::decode_check::<MissionRequest>(payload),
        _ => common::decode_check::<MissionReply>(payload),
    }
});
