//! Round trip of every message and variant; truncated, mis-versioned, padded and random
//! payloads are errors, never panics.

use std::fmt::Debug;

use proptest::prelude::*;

use crate::samples::*;
use crate::*;

/// Encodes and decodes each message, then checks every way of damaging the payload is an error.
fn check_all<T: WireMessage + PartialEq + Debug>(msgs: Vec<T>) {
    assert!(!msgs.is_empty());
    for msg in msgs {
        let bytes = encode(&msg);
        assert!(bytes.len() > 1, "{} encoded to {bytes:?}", T::NAME);
        assert_eq!(bytes[0], SCHEMA_VERSION);
        assert_eq!(decode::<T>(&bytes).as_ref(), Ok(&msg), "{}", T::NAME);

        for cut in 0..bytes.len() {
            assert!(decode::<T>(&bytes[..cut]).is_err(), "{} cut at {cut} decoded", T::NAME);
        }
        let mut other_version = bytes.clone();
        for version in [0, SCHEMA_VERSION + 1, 0xff] {
            other_version[0] = version;
            assert_eq!(
                decode::<T>(&other_version),
                Err(DecodeError::WrongVersion { got: version, want: SCHEMA_VERSION })
            );
        }
        let mut padded = bytes.clone();
        padded.push(0);
        assert_eq!(decode::<T>(&padded), Err(DecodeError::TrailingBytes { extra: 1 }));
    }
}

#[test]
fn agent_state_round_trips() {
    check_all(agent_states());
}

#[test]
fn tick_ack_round_trips() {
    check_all(tick_acks());
}

#[test]
fn assignment_round_trips() {
    check_all(assignments());
}

#[test]
fn clock_tick_round_trips() {
    check_all(clock_ticks());
}

#[test]
fn event_round_trips() {
    check_all(events());
}

#[test]
fn estop_round_trips() {
    check_all(estops());
}

#[test]
fn estop_concerns_all_or_the_listed() {
    let [all, listed, none] = <[EStop; 3]>::try_from(estops()).unwrap();
    assert!(all.concerns(AgentId(7)));
    assert!(listed.concerns(AgentId(1)) && !listed.concerns(AgentId(7)));
    assert!(!none.concerns(AgentId(1)));
}

#[test]
fn mission_request_round_trips() {
    check_all(mission_requests());
}

#[test]
fn mission_reply_round_trips() {
    check_all(mission_replies());
}

#[test]
fn empty_payload_is_its_own_error() {
    assert_eq!(decode::<Event>(&[]), Err(DecodeError::Empty));
}

#[test]
fn unknown_enum_variant_is_a_body_error() {
    // MissionRequest has variants 0..=3.
    assert!(matches!(decode::<MissionRequest>(&[SCHEMA_VERSION, 4, 0]), Err(DecodeError::Body(_))));
}

/// Decodes `bytes` as every message type; only checks that nothing panics.
fn decode_as_everything(bytes: &[u8]) {
    let _ = decode::<AgentState>(bytes);
    let _ = decode::<TickAck>(bytes);
    let _ = decode::<Assignment>(bytes);
    let _ = decode::<ClockTick>(bytes);
    let _ = decode::<Event>(bytes);
    let _ = decode::<MissionRequest>(bytes);
    let _ = decode::<MissionReply>(bytes);
}

fn finite() -> impl Strategy<Value = f64> {
    prop::num::f64::NORMAL | prop::num::f64::ZERO | prop::num::f64::SUBNORMAL
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        decode_as_everything(&bytes);
    }

    #[test]
    fn random_bodies_with_the_right_version_never_panic(
        body in prop::collection::vec(any::<u8>(), 0..512)
    ) {
        let mut bytes = vec![SCHEMA_VERSION];
        bytes.extend(body);
        decode_as_everything(&bytes);
    }

    #[test]
    fn flipped_bytes_of_real_messages_never_panic(index in any::<prop::sample::Index>(), xor in 1u8..) {
        for msg in assignments() {
            let mut bytes = encode(&msg);
            let i = index.index(bytes.len());
            bytes[i] ^= xor;
            decode_as_everything(&bytes);
        }
    }

    #[test]
    fn arbitrary_agent_states_round_trip(
        agent in any::<u32>(),
        counters in any::<[u64; 4]>(),
        floats in prop::array::uniform12(finite()),
        extra in prop::array::uniform8(finite()),
        leader_age_ms in any::<Option<u32>>(),
        formation_error_m in prop::option::of(finite()),
    ) {
        let msg = AgentState {
            agent: AgentId(agent),
            mission: counters[0],
            seq: counters[1],
            step: counters[2],
            time_s: extra[0],
            state: floats,
            accel_mps2: [extra[1], extra[2], extra[3]],
            yaw_rate_rad_s: extra[4],
            yaw_accel_rad_s2: extra[5],
            thrust_n: extra[6],
            torque_nm: [extra[7], extra[0], extra[1]],
            mode: Mode::Flying,
            health: Health {
                decode_errors: counters[3],
                missed_deadlines: counters[0],
                leader_age_ms,
                rejected_payloads: counters[1],
                dropped_commands: counters[2],
            },
            role: Role::Follower,
            epoch: counters[1],
            formation_error_m,
        };
        prop_assert_eq!(decode::<AgentState>(&encode(&msg)), Ok(msg));
    }
}
