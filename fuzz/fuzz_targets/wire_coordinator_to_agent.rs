//! What the coordinator publishes: `Assignment`, `ClockTick`, `Event`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wire::{Assignment, ClockTick, Event};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((kind, payload)) = common::split(data) else { return };
    match kind % 3 {
        0 => common::decode_check::<Assignment>(payload),
        1 => common::decode_check::<ClockTick>(payload),
        _ => common::decode_check::<Event>(payload),
    }
});
