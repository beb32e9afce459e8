//! Counting decode failures.
//!
//! Policy for every receiver of the system: a payload that does not decode is counted here and
//! logged (`warn`, with the key and the reason), then dropped. It is never a crash and never
//! stops a subscriber loop. [`DecodeStats::decode`] does all three in one call;
//! [`DecodeStats::accept`] also drops (and counts as `rejected`) a message outside its
//! documented bounds ([`crate::bounds`]) or whose agent id differs from its key's `{id}`.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::bounds::{key_agent, BoundError, Bounded};
use crate::codec::{decode, DecodeError, WireMessage};

/// Decode-failure counters, one per [`DecodeError`] kind. Shareable (`&self` everywhere, e.g.
/// in an `Arc` or a `static`); `Relaxed` atomics because each counter is independent and only
/// ever read as a statistic.
#[derive(Debug, Default)]
pub struct DecodeStats {
    empty: AtomicU64,
    wrong_version: AtomicU64,
    body: AtomicU64,
    trailing_bytes: AtomicU64,
    rejected: AtomicU64,
}

/// A point-in-time copy of [`DecodeStats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeCounts {
    pub empty: u64,
    pub wrong_version: u64,
    pub body: u64,
    pub trailing_bytes: u64,
    /// Decoded, but out of bounds or sent under another agent's key.
    pub rejected: u64,
}

impl DecodeCounts {
    /// All failures together.
    #[must_use]
    pub fn total(&self) -> u64 {
        self.empty + self.wrong_version + self.body + self.trailing_bytes + self.rejected
    }
}

impl DecodeStats {
    /// All counters at zero; `const` so it can back a `static`.
    #[must_use]
    pub const fn new() -> Self {
        Self {
            empty: AtomicU64::new(0),
            wrong_version: AtomicU64::new(0),
            body: AtomicU64::new(0),
            trailing_bytes: AtomicU64::new(0),
            rejected: AtomicU64::new(0),
        }
    }

    /// Counts one failure of the given kind.
    pub fn record(&self, error: &DecodeError) {
        let counter = match error {
            DecodeError::Empty => &self.empty,
            DecodeError::WrongVersion { .. } => &self.wrong_version,
            DecodeError::Body(_) => &self.body,
            DecodeError::TrailingBytes { .. } => &self.trailing_bytes,
        };
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Current counts.
    #[must_use]
    pub fn snapshot(&self) -> DecodeCounts {
        DecodeCounts {
            empty: self.empty.load(Ordering::Relaxed),
            wrong_version: self.wrong_version.load(Ordering::Relaxed),
            body: self.body.load(Ordering::Relaxed),
            trailing_bytes: self.trailing_bytes.load(Ordering::Relaxed),
            rejected: self.rejected.load(Ordering::Relaxed),
        }
    }

    /// Decodes `payload` received on `key`; on failure counts it, logs it and returns `None`.
    pub fn decode<T: WireMessage>(&self, key: &str, payload: &[u8]) -> Option<T> {
        match decode::<T>(payload) {
            Ok(msg) => Some(msg),
            Err(error) => {
                self.record(&error);
                tracing::warn!(key, message = T::NAME, len = payload.len(), %error, "dropped payload");
                None
            }
        }
    }

    /// Counts one message refused after decoding.
    pub fn reject(&self, key: &str, message: &str, error: &BoundError) {
        self.rejected.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(key, message, %error, "rejected message");
    }

    /// [`Self::decode`], then the message's bound check, for messages naming an agent the
    /// check that it is the agent of `key`, and the message's own key rule
    /// ([`Bounded::check_key`]); a failure is counted as `rejected` and logged.
    pub fn accept<T: WireMessage + Bounded>(&self, key: &str, payload: &[u8]) -> Option<T> {
        let msg = self.decode::<T>(key, payload)?;
        match msg
            .check_bounds()
            .and_then(|()| key_agent(key, msg.agent_id()))
            .and_then(|()| msg.check_key(key))
        {
            Ok(()) => Some(msg),
            Err(error) => {
                self.reject(key, T::NAME, &error);
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{encode, AgentId, TickAck, SCHEMA_VERSION};

    #[test]
    fn each_failure_kind_is_counted_and_success_is_not() {
        let stats = DecodeStats::new();
        let good = encode(&TickAck { mission: 1, agent: AgentId(2), step: 3 });
        assert!(stats.decode::<TickAck>("k", &good).is_some());
        assert_eq!(stats.snapshot().total(), 0);

        let mut trailing = good.clone();
        trailing.push(0);
        assert!(stats.decode::<TickAck>("k", &[]).is_none());
        assert!(stats.decode::<TickAck>("k", &[SCHEMA_VERSION + 1, 0, 0, 0]).is_none());
        assert!(stats.decode::<TickAck>("k", &[SCHEMA_VERSION, 0xff]).is_none());
        assert!(stats.decode::<TickAck>("k", &trailing).is_none());
        assert!(stats.decode::<TickAck>("k", &trailing).is_none());
        let counts = stats.snapshot();
        assert_eq!(
            counts,
            DecodeCounts { empty: 1, wrong_version: 1, body: 1, trailing_bytes: 2, rejected: 0 }
        );
        assert_eq!(counts.total(), 5);
    }

    #[test]
    fn a_static_counter_is_possible() {
        static STATS: DecodeStats = DecodeStats::new();
        STATS.record(&DecodeError::Empty);
        assert_eq!(STATS.snapshot().empty, 1);
    }
}
