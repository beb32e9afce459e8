//! The raw tap: every sample under the prefix as it arrived (key, payload, receipt time), for
//! the consumers that keep or show the wire as it is (the recorder, the live Foxglove feed).
//! Each consumer has a bounded queue; a full queue loses the sample and counts it, so the tap
//! never waits for a consumer.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

/// One sample as it came off the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawSample {
    pub key: String,
    pub payload: Vec<u8>,
    /// When this service received it (ns since the Unix epoch): the MCAP log time.
    pub log_time_ns: u64,
}

/// Now, in ns since the Unix epoch.
#[must_use]
pub fn unix_ns_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// A bounded queue into a consumer thread, counting what it had to drop.
#[derive(Debug)]
pub struct Outlet<T> {
    tx: SyncSender<T>,
    dropped: Arc<AtomicU64>,
}

impl<T> Clone for Outlet<T> {
    fn clone(&self) -> Self {
        Self { tx: self.tx.clone(), dropped: Arc::clone(&self.dropped) }
    }
}

impl<T> Outlet<T> {
    #[must_use]
    pub fn new(tx: SyncSender<T>) -> Self {
        Self { tx, dropped: Arc::new(AtomicU64::new(0)) }
    }

    /// Hands `item` over without waiting; `false` once the consumer is gone.
    pub fn offer(&self, item: T) -> bool {
        match self.tx.try_send(item) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// Samples lost because the consumer was behind.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Subscribes to every key under `prefix` and hands each sample to the recorder and the live
/// feed until both are gone or the session closes. Payloads larger than any message of the
/// wire (`recording`'s bound) are dropped here, before they are copied.
#[cfg(feature = "session")]
pub async fn run(
    session: zenoh::Session,
    prefix: wire::Prefix,
    recorder: Option<crate::recorder::RecorderHandle>,
    feed: Option<Outlet<Arc<RawSample>>>,
) -> Result<(), zenoh::Error> {
    let everything = wire::keys::Pattern::Everything { prefix }.to_keyexpr()?;
    let subscriber = session.declare_subscriber(everything).await?;
    while let Ok(s) = subscriber.recv_async().await {
        if s.payload().len() > recording::decode::MAX_PAYLOAD_BYTES {
            continue;
        }
        let sample = Arc::new(RawSample {
            key: s.key_expr().as_str().to_owned(),
            payload: s.payload().to_bytes().into_owned(),
            log_time_ns: unix_ns_now(),
        });
        let recorded = recorder.as_ref().is_some_and(|r| r.offer(&sample));
        let shown = feed.as_ref().is_some_and(|f| f.offer(Arc::clone(&sample)));
        if !recorded && !shown {
            break;
        }
    }
    Ok(())
}
