//! The live feed: a thread that decodes the tap's samples with the `recording` crate's
//! [`Decoder`] (the same channels the recordings hold) and hands the decoded (JSON) messages
//! to the [`Publisher`]. The raw wire channels stay in the recordings: Foxglove cannot read
//! them without a plugin.

use std::collections::HashMap;
use std::sync::mpsc;
use std::sync::Arc;

use recording::channels::JSON;
use recording::{Channel, Decoder, DecoderConfig};
use wire::keys::Key;
use wire::{Event, EventKind, Lifecycle, Prefix};

use super::protocol::ChannelSpec;
use super::server::Publisher;
use crate::recorder::{belongs, Belongs};
use crate::tap::{Outlet, RawSample};

/// The tap's side of the feed thread.
pub type Feed = Outlet<Arc<RawSample>>;

/// Samples queued for the feed before the tap starts dropping them.
pub const QUEUE: usize = 16_384;

/// The Foxglove channel of a decoded `recording` channel.
#[must_use]
pub fn spec(channel: &Channel) -> ChannelSpec {
    ChannelSpec {
        topic: channel.topic.clone(),
        encoding: channel.message_encoding.clone(),
        schema_name: channel.schema.name.clone(),
        schema: String::from_utf8_lossy(&channel.schema.data).into_owned(),
        schema_encoding: Some(channel.schema.encoding.clone()),
    }
}

/// The mission a sample announces (`Created` or `Running`), if it is such an event.
fn announced(sample: &RawSample) -> Option<u64> {
    if !matches!(sample.key.parse::<Key>(), Ok(Key::Event { .. })) {
        return None;
    }
    match wire::decode::<Event>(&sample.payload) {
        Ok(Event {
            mission, kind: EventKind::MissionState(Lifecycle::Created | Lifecycle::Running), ..
        }) if mission != 0 => Some(mission),
        _ => None,
    }
}

/// Starts the feed thread for `prefix`; it ends when every outlet is dropped.
pub fn start(prefix: Prefix, mut publisher: Publisher) -> std::io::Result<Feed> {
    let (tx, rx) = mpsc::sync_channel::<Arc<RawSample>>(QUEUE);
    std::thread::Builder::new().name("foxglove-feed".into()).spawn(move || {
        let mut decoder = Decoder::new(prefix.clone(), DecoderConfig::default());
        // Topic -> Foxglove channel id (`None`: refused, over the bound).
        let mut ids: HashMap<String, Option<u32>> = HashMap::new();
        let mut out = Vec::new();
        let mut highest: Option<u64> = None;
        for sample in rx {
            // The decoder follows the highest mission number it has seen; a restarted
            // coordinator counts from 1 again, so a lower one announced starts afresh.
            if let Some(m) = announced(&sample) {
                if highest.is_some_and(|h| m < h) {
                    decoder = Decoder::new(prefix.clone(), DecoderConfig::default());
                    highest = Some(m);
                }
            }
            if let Belongs::Mission(m, _) = belongs(&sample) {
                highest = Some(highest.map_or(m, |h| h.max(m)));
            }
            decoder.sample(&sample.key, &sample.payload, sample.log_time_ns, &mut out);
            for m in out.drain(..) {
                if m.channel.message_encoding != JSON {
                    continue;
                }
                let id = match ids.get(&m.channel.topic) {
                    Some(id) => *id,
                    None => {
                        *ids.entry(m.channel.topic.clone()).or_insert(publisher.channel(&spec(&m.channel)))
                    }
                };
                if let Some(id) = id {
                    publisher.publish(id, m.log_time_ns, m.data.into());
                }
            }
        }
    })?;
    Ok(Outlet::new(tx))
}
