//! Commands that prove they come from the coordinator: an HMAC-SHA256 tag, in the zenoh
//! attachment of every assignment, clock tick and coordinator event, over the key expression
//! and the payload, with a key the coordinator and the agents share ([`CommandKey`]).
//!
//! Why a tag and not the sender's identity: zenoh 1.x tells a subscriber nothing about who
//! published a sample that the publisher could not have written itself (`SourceInfo` is
//! unstable and set by the publisher), so inside a process the only proof of origin is a
//! secret. The router's access control (`acl`) decides who may publish on a key; the tag lets
//! an agent refuse a command even from a session the router let through (another role's
//! leaked credential, an open router). Without a key (the loopback demo) nothing is tagged
//! and nothing is checked.
//!
//! The key file holds 32 to 64 bytes as hex (64 to 128 hex digits, whitespace around them
//! ignored): `deploy/gen-certs.sh` writes one (`command.key`). A replayed tagged sample is
//! still genuine: the mission-number, epoch and step rules decide whether it is news.

use std::path::Path;

use ring::hmac;

/// Environment variable naming the key file, read by the coordinator and the agents when no
/// `--command-key-file` is given.
pub const COMMAND_KEY_ENV: &str = "SWARM_COMMAND_KEY_FILE";
/// The tag's length (bytes): HMAC-SHA256.
pub const TAG_BYTES: usize = 32;
const MIN_KEY_BYTES: usize = 32;
const MAX_KEY_BYTES: usize = 64;

/// Why a key file is not a command key.
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    #[error("reading the command key {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("the command key {path} must be {MIN_KEY_BYTES} to {MAX_KEY_BYTES} bytes in hex: {reason}")]
    Format { path: String, reason: String },
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TagError {
    #[error("no tag: the coordinator tags every command")]
    Missing,
    #[error("the tag does not match the coordinator's key")]
    Wrong,
}

/// The secret shared by the coordinator and its agents.
pub struct CommandKey(hmac::Key);

impl std::fmt::Debug for CommandKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CommandKey(..)")
    }
}

impl CommandKey {
    /// A key from raw bytes (32 to 64).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        if !(MIN_KEY_BYTES..=MAX_KEY_BYTES).contains(&bytes.len()) {
            return Err(format!("{} bytes", bytes.len()));
        }
        Ok(Self(hmac::Key::new(hmac::HMAC_SHA256, bytes)))
    }

    /// The key in `path` (hex).
    pub fn from_file(path: &Path) -> Result<Self, KeyFileError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| KeyFileError::Read { path: shown.clone(), source })?;
        let format = |reason: String| KeyFileError::Format { path: shown.clone(), reason };
        let hex = text.trim();
        if hex.len() % 2 != 0 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format("not an even number of hex digits".into()));
        }
        let bytes: Vec<u8> = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).map_err(|e| format(e.to_string())))
            .collect::<Result<_, _>>()?;
        Self::from_bytes(&bytes).map_err(format)
    }

    /// The key named by `flag`, else by [`COMMAND_KEY_ENV`], else none.
    pub fn load(flag: Option<&Path>) -> Result<Option<Self>, KeyFileError> {
        let env = std::env::var_os(COMMAND_KEY_ENV).filter(|p| !p.is_empty());
        match flag.map(Path::to_path_buf).or(env.map(Into::into)) {
            Some(path) => Self::from_file(&path).map(Some),
            None => Ok(None),
        }
    }

    /// The tag of `payload` published on `key`.
    #[must_use]
    pub fn tag(&self, key: &str, payload: &[u8]) -> Vec<u8> {
        hmac::sign(&self.0, &message(key, payload)).as_ref().to_vec()
    }

    /// Whether `tag` (a sample's attachment) is this key's tag of `payload` on `key`.
    pub fn verify(&self, key: &str, payload: &[u8], tag: Option<&[u8]>) -> Result<(), TagError> {
        let tag = tag.ok_or(TagError::Missing)?;
        hmac::verify(&self.0, &message(key, payload), tag).map_err(|_| TagError::Wrong)
    }
}

/// What is signed: the key's length, the key, the payload (so no payload moves to another key).
fn message(key: &str, payload: &[u8]) -> Vec<u8> {
    let mut m = Vec::with_capacity(4 + key.len() + payload.len());
    m.extend_from_slice(&u32::try_from(key.len()).unwrap_or(u32::MAX).to_le_bytes());
    m.extend_from_slice(key.as_bytes());
    m.extend_from_slice(payload);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(byte: u8) -> CommandKey {
        CommandKey::from_bytes(&[byte; 32]).expect("32 bytes")
    }

    #[test]
    fn a_tag_verifies_only_for_its_key_expression_payload_and_secret() {
        let (k, other) = (key(1), key(2));
        let tag = k.tag("swarm/p/agent/3/assignment", b"payload");
        assert_eq!(tag.len(), TAG_BYTES);
        assert_eq!(k.verify("swarm/p/agent/3/assignment", b"payload", Some(&tag)), Ok(()));
        assert_eq!(k.verify("swarm/p/agent/4/assignment", b"payload", Some(&tag)), Err(TagError::Wrong));
        assert_eq!(k.verify("swarm/p/agent/3/assignment", b"payloae", Some(&tag)), Err(TagError::Wrong));
        assert_eq!(other.verify("swarm/p/agent/3/assignment", b"payload", Some(&tag)), Err(TagError::Wrong));
        assert_eq!(k.verify("swarm/p/agent/3/assignment", b"payload", None), Err(TagError::Missing));
        assert_eq!(
            k.verify("swarm/p/agent/3/assignment", b"payload", Some(&tag[..31])),
            Err(TagError::Wrong)
        );
    }

    #[test]
    fn key_files_are_hex_of_32_to_64_bytes() {
        let dir = std::env::temp_dir().join(format!("wire-auth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).expect("write");
            p
        };
        let good = write("good", &format!("{}\n", "ab".repeat(32)));
        let k = CommandKey::from_file(&good).expect("64 hex digits");
        assert_eq!(k.tag("k", b"x"), key(0xab).tag("k", b"x"));
        for (name, text) in [
            ("short", "ab".repeat(31)),
            ("long", "ab".repeat(65)),
            ("odd", "abc".into()),
            ("text", "zz".repeat(32)),
        ] {
            let p = write(name, &text);
            assert!(matches!(CommandKey::from_file(&p), Err(KeyFileError::Format { .. })), "{name}");
        }
        assert!(matches!(CommandKey::from_file(&dir.join("absent")), Err(KeyFileError::Read { .. })));
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
