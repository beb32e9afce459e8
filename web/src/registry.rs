//! Missions started through this service, and the `Idempotency-Key`s that started them.
//! Bounded: at most [`MAX_RECORDS`] missions (the oldest go first) and [`MAX_KEYS`] keys, each
//! key answered for [`KEY_TTL`] after first use.
//!
//! A std `Mutex` is right here (as in mini-redis's `db.rs`): every critical section is a map
//! lookup or insert, never held across an `.await`. Creating a mission is additionally
//! serialised by an async lock in the handler, so two concurrent retries with one key can
//! never both reach the coordinator.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::api::body::{MissionBody, MissionCreated};

/// Missions whose request this service remembers; mission ids grow, so the smallest is the
/// oldest.
pub const MAX_RECORDS: usize = 256;
/// `Idempotency-Key`s remembered at once; beyond it the oldest is forgotten.
pub const MAX_KEYS: usize = 1024;
/// How long a key keeps answering with its first mission.
pub const KEY_TTL: Duration = Duration::from_secs(24 * 3600);

/// A mission this service started.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionRecord {
    pub created: MissionCreated,
    /// The request as the client sent it.
    pub body: MissionBody,
    /// The scenario flown (resolved default included).
    pub scenario: String,
    pub followers: u32,
}

/// What a key answered the first time.
#[derive(Debug, Clone, PartialEq)]
pub struct IdempotentAnswer {
    pub body: MissionBody,
    pub created: MissionCreated,
    /// When the key was first used.
    pub at: Instant,
}

#[derive(Debug, Default)]
struct Inner {
    missions: BTreeMap<u64, MissionRecord>,
    keys: HashMap<String, IdempotentAnswer>,
}

/// The registry; cheap to share behind an `Arc`.
#[derive(Debug, Default)]
pub struct Registry {
    inner: Mutex<Inner>,
}

impl Registry {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding this lock cannot leave the maps half-updated (single inserts),
        // so a poisoned lock is still consistent.
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    pub fn insert(&self, record: MissionRecord, key: Option<String>) {
        self.insert_at(record, key, Instant::now());
    }

    /// [`Self::insert`] at a given time (tests).
    pub fn insert_at(&self, record: MissionRecord, key: Option<String>, now: Instant) {
        let mut inner = self.lock();
        inner.keys.retain(|_, a| now.saturating_duration_since(a.at) < KEY_TTL);
        if let Some(key) = key {
            if inner.keys.len() >= MAX_KEYS {
                let oldest = inner.keys.iter().min_by_key(|(_, a)| a.at).map(|(k, _)| k.clone());
                if let Some(oldest) = oldest {
                    inner.keys.remove(&oldest);
                }
            }
            let answer =
                IdempotentAnswer { body: record.body.clone(), created: record.created.clone(), at: now };
            inner.keys.insert(key, answer);
        }
        inner.missions.insert(record.created.id, record);
        while inner.missions.len() > MAX_RECORDS {
            inner.missions.pop_first();
        }
    }

    /// The first answer to `key`, unless it expired.
    #[must_use]
    pub fn by_key(&self, key: &str) -> Option<IdempotentAnswer> {
        self.by_key_at(key, Instant::now())
    }

    #[must_use]
    pub fn by_key_at(&self, key: &str, now: Instant) -> Option<IdempotentAnswer> {
        self.lock().keys.get(key).filter(|a| now.saturating_duration_since(a.at) < KEY_TTL).cloned()
    }

    /// Keys and missions held (tests, memory bounds).
    #[must_use]
    pub fn sizes(&self) -> (usize, usize) {
        let inner = self.lock();
        (inner.keys.len(), inner.missions.len())
    }

    #[must_use]
    pub fn get(&self, id: u64) -> Option<MissionRecord> {
        self.lock().missions.get(&id).cloned()
    }

    #[must_use]
    pub fn all(&self) -> Vec<MissionRecord> {
        self.lock().missions.values().cloned().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(id: u64) -> MissionRecord {
        MissionRecord {
            created: MissionCreated { id, epoch: 1, leader: 0, location: format!("/api/missions/{id}") },
            body: MissionBody::default(),
            scenario: "path1".into(),
            followers: 1,
        }
    }

    #[test]
    fn keys_expire_and_both_maps_stay_under_their_caps() {
        let r = Registry::default();
        let t0 = Instant::now();
        r.insert_at(record(1), Some("k".into()), t0);
        assert!(r.by_key_at("k", t0 + KEY_TTL / 2).is_some());
        assert!(r.by_key_at("k", t0 + KEY_TTL).is_none(), "expired");
        for id in 2..(MAX_KEYS as u64 + 100) {
            r.insert_at(record(id), Some(format!("k{id}")), t0 + Duration::from_millis(id));
        }
        assert_eq!(r.sizes(), (MAX_KEYS, MAX_RECORDS));
        assert!(r.by_key_at("k2", t0).is_none(), "the oldest key went first");
        assert!(r.get(1).is_none() && r.get(MAX_KEYS as u64 + 99).is_some(), "the oldest mission went first");
    }
}
