//! Missions started through this service, and the `Idempotency-Key`s that started them.
//!
//! A std `Mutex` is right here (as in mini-redis's `db.rs`): every critical section is a map
//! lookup or insert, never held across an `.await`. Creating a mission is additionally
//! serialised by an async lock in the handler, so two concurrent retries with one key can
//! never both reach the coordinator.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Mutex, MutexGuard};

use crate::api::body::{MissionBody, MissionCreated};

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
        let mut inner = self.lock();
        if let Some(key) = key {
            inner
                .keys
                .insert(key, IdempotentAnswer { body: record.body.clone(), created: record.created.clone() });
        }
        inner.missions.insert(record.created.id, record);
    }

    #[must_use]
    pub fn by_key(&self, key: &str) -> Option<IdempotentAnswer> {
        self.lock().keys.get(key).cloned()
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
