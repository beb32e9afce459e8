//! Typed identifiers, validated once at the edge (command line, config, key expression) and
//! passed around as types, never as strings.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Longest accepted [`Prefix`], in bytes.
pub const PREFIX_MAX_LEN: usize = 64;

/// Why a string is not a valid identifier.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdError {
    #[error("prefix is empty")]
    EmptyPrefix,
    #[error("prefix is {len} bytes long, at most {PREFIX_MAX_LEN} are allowed")]
    PrefixTooLong { len: usize },
    #[error("prefix {value:?} contains {bad:?}; only A-Z a-z 0-9 _ - are allowed")]
    PrefixCharacter { value: String, bad: char },
    #[error("agent id {value:?} is not a decimal u32 without sign or leading zeros")]
    AgentId { value: String },
}

/// One agent (one vehicle) of the swarm. Written in key expressions as plain decimal.
///
/// On the wire (postcard) it is the varint of the `u32`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct AgentId(pub u32);

impl AgentId {
    /// The raw number.
    #[must_use]
    pub fn get(self) -> u32 {
        self.0
    }
}

impl From<u32> for AgentId {
    fn from(raw: u32) -> Self {
        Self(raw)
    }
}

impl fmt::Display for AgentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl FromStr for AgentId {
    type Err = IdError;

    /// Accepts only the canonical spelling (what [`Display`](fmt::Display) writes), so that a
    /// key expression has exactly one form: `7`, never `07` or `+7`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || IdError::AgentId { value: s.to_owned() };
        let canonical =
            !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()) && (s == "0" || !s.starts_with('0'));
        if !canonical {
            return Err(bad());
        }
        s.parse::<u32>().map(Self).map_err(|_| bad())
    }
}

/// Deployment prefix: the second segment of every key (`swarm/{prefix}/...`).
///
/// One coordinator serves one prefix; tests pick a fresh one per run so that concurrent runs on
/// the same Zenoh network never see each other's traffic. 1..=64 bytes of `[A-Za-z0-9_-]`,
/// which also guarantees the segment contains no Zenoh wildcard or separator.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Prefix(String);

impl Prefix {
    /// Validates `value` as a prefix.
    pub fn new(value: impl Into<String>) -> Result<Self, IdError> {
        let value = value.into();
        if value.is_empty() {
            return Err(IdError::EmptyPrefix);
        }
        if value.len() > PREFIX_MAX_LEN {
            return Err(IdError::PrefixTooLong { len: value.len() });
        }
        if let Some(bad) = value.chars().find(|&c| !Self::allowed(c)) {
            return Err(IdError::PrefixCharacter { value, bad });
        }
        Ok(Self(value))
    }

    /// Whether [`Self::new`] accepts `value` (checked without allocating).
    #[must_use]
    pub fn is_valid(value: &str) -> bool {
        !value.is_empty() && value.len() <= PREFIX_MAX_LEN && value.chars().all(Self::allowed)
    }

    fn allowed(c: char) -> bool {
        c.is_ascii_alphanumeric() || c == '_' || c == '-'
    }

    /// The validated text.
    #[must_use]
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for Prefix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl FromStr for Prefix {
    type Err = IdError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl TryFrom<String> for Prefix {
    type Error = IdError;
    fn try_from(value: String) -> Result<Self, Self::Error> {
        Self::new(value)
    }
}

impl From<Prefix> for String {
    fn from(prefix: Prefix) -> Self {
        prefix.0
    }
}

impl AsRef<str> for Prefix {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agent_id_round_trips_through_text() {
        for raw in [0, 1, 7, 42, u32::MAX] {
            let id = AgentId(raw);
            assert_eq!(id.to_string().parse::<AgentId>(), Ok(id));
        }
    }

    #[test]
    fn agent_id_rejects_non_canonical_text() {
        for bad in ["", "07", "+7", "-1", " 7", "7a", "4294967296", "*"] {
            assert!(bad.parse::<AgentId>().is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn prefix_accepts_the_allowed_alphabet() {
        let p: Prefix = "Test_run-42".parse().unwrap();
        assert_eq!(p.as_str(), "Test_run-42");
        assert!(Prefix::new("a".repeat(PREFIX_MAX_LEN)).is_ok());
    }

    #[test]
    fn prefix_rejects_empty_long_and_key_expression_characters() {
        assert_eq!(Prefix::new(""), Err(IdError::EmptyPrefix));
        assert_eq!(
            Prefix::new("a".repeat(PREFIX_MAX_LEN + 1)),
            Err(IdError::PrefixTooLong { len: PREFIX_MAX_LEN + 1 })
        );
        for bad in ["a/b", "*", "**", "a b", "$x", "é", "a?b", "a#b"] {
            assert!(Prefix::new(bad).is_err(), "{bad:?} accepted");
        }
    }
}
