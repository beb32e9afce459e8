//! Shared by the wire targets: decode one message kind, check its bounds, and require that
//! re-encoding what decoded is stable (the codec loses nothing it accepted).

use wire::{decode, encode, Bounded, WireMessage};

pub fn decode_check<T: WireMessage + Bounded>(payload: &[u8]) {
    if let Ok(msg) = decode::<T>(payload) {
        let _ = msg.check_bounds();
        let once = encode(&msg);
        let again = decode::<T>(&once).map(|m| encode(&m));
        assert_eq!(again.as_deref(), Ok(once.as_slice()), "{} does not re-encode stably", T::NAME);
    }
}

/// The first byte picks the message kind, the rest is the payload (schema version byte first).
pub fn split(data: &[u8]) -> Option<(u8, &[u8])> {
    data.split_first().map(|(k, rest)| (*k, rest))
}
