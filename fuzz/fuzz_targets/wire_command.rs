//! The queryables: the coordinator's `MissionRequest` and its `MissionReply`, and a campaign
//! worker's `CampaignTask` and its `CampaignResult`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wire::campaign::{CampaignResult, CampaignTask};
use wire::{MissionReply, MissionRequest};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((kind, payload)) = common::split(data) else { return };
    match kind & 3 {
        0 => common::decode_check::<MissionRequest>(payload),
        1 => common::decode_check::<MissionReply>(payload),
        2 => common::decode_check::<CampaignTask>(payload),
        _ => common::decode_check::<CampaignResult>(payload),
    }
});
