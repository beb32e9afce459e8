//! The one encode/decode entry point: a payload is one schema-version byte followed by the
//! postcard body of the message (see `WIRE.md` for the byte-level rules).

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Version of every message layout in this crate. Any change to a message (field added,
/// removed, reordered, retyped; enum variant added anywhere but the end) bumps it.
pub const SCHEMA_VERSION: u8 = 4;

/// A message of the system. Sealed: only the types of this crate are messages, which is what
/// makes [`encode`] infallible (they are plain derives of fixed-shape data).
pub trait WireMessage: Serialize + DeserializeOwned + sealed::Sealed {
    /// Short type name, for logs and decode counters.
    const NAME: &'static str;
}

pub(crate) mod sealed {
    pub trait Sealed {}
}

/// Declares the listed types as [`WireMessage`]s.
macro_rules! wire_messages {
    ($($ty:ty => $name:literal),* $(,)?) => {$(
        impl $crate::codec::sealed::Sealed for $ty {}
        impl $crate::codec::WireMessage for $ty {
            const NAME: &'static str = $name;
        }
    )*};
}
pub(crate) use wire_messages;

/// Why a payload did not decode. Receivers count it ([`crate::DecodeStats`]) and log it; a bad
/// payload is never a crash.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("empty payload")]
    Empty,
    #[error("schema version {got}, this build speaks {want}")]
    WrongVersion { got: u8, want: u8 },
    #[error("malformed body: {0}")]
    Body(#[from] postcard::Error),
    /// The body decoded but bytes were left over: the sender's layout differs from ours
    /// although the version byte agrees.
    #[error("{extra} bytes left after the message")]
    TrailingBytes { extra: usize },
}

/// Encodes `msg` as `[SCHEMA_VERSION, postcard body...]`.
///
/// Postcard into a `Vec` can only fail for unknown-length sequences or custom serializer
/// errors, neither of which the (sealed) message types have. Should it fail anyway, the error
/// is logged and an empty payload returned, which every receiver rejects as
/// [`DecodeError::Empty`]: a counted decode failure, not a crash.
#[must_use]
pub fn encode<T: WireMessage>(msg: &T) -> Vec<u8> {
    match postcard::to_extend(msg, vec![SCHEMA_VERSION]) {
        Ok(bytes) => bytes,
        Err(error) => {
            tracing::error!(message = T::NAME, %error, "encoding failed (bug in wire)");
            Vec::new()
        }
    }
}

/// Decodes a payload produced by [`encode`]. Never panics, whatever the bytes.
pub fn decode<T: WireMessage>(payload: &[u8]) -> Result<T, DecodeError> {
    let (&version, body) = payload.split_first().ok_or(DecodeError::Empty)?;
    if version != SCHEMA_VERSION {
        return Err(DecodeError::WrongVersion { got: version, want: SCHEMA_VERSION });
    }
    let (msg, rest) = postcard::take_from_bytes(body)?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes { extra: rest.len() });
    }
    Ok(msg)
}
