//! The live feed: a thread that decodes the tap's samples with the `recording` crate's
//! [`Decoder`] (the same channels the recordings hold) and hands the decoded (JSON) messages
//! to the [`Publisher`]. The raw wire channels stay in the recordings: Foxglove cannot read
//! them without a plugin.

use std::collections::HashMap;
use std::sync::mpsc;
use std::sync::Arc;

use recording::channels::JSON;
use recording::{Channel, Decoder, DecoderConfig};
use wire::Prefix;

use super::protocol::ChannelSpec;
use super::server::Publisher;
use crate::tap::{Outlet, RawSample};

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

/// Starts the feed thread for `prefix`; it ends when every outlet is dropped.
pub fn start(prefix: Prefix, mut publisher: Publisher) -> std::io::Result<Outlet<Arc<RawSample>>> {
    let (tx, rx) = mpsc::sync_channel::<Arc<RawSample>>(QUEUE);
    std::thread::Builder::new().name("foxglove-feed".into()).spawn(move || {
        let mut decoder = Decoder::new(prefix, DecoderConfig::default());
        // Decoder channel id -> Foxglove channel id (`None`: refused, over the bound).
        let mut ids: HashMap<u16, Option<u32>> = HashMap::new();
        let mut out = Vec::new();
        for sample in rx {
            decoder.sample(&sample.key, &sample.payload, sample.log_time_ns, &mut out);
            for m in out.drain(..) {
                if m.channel.message_encoding != JSON {
                    continue;
                }
                let id = *ids.entry(m.channel.id).or_insert_with(|| publisher.channel(&spec(&m.channel)));
                if let Some(id) = id {
                    publisher.publish(id, m.log_time_ns, m.data.into());
                }
            }
        }
    })?;
    Ok(Outlet::new(tx))
}
