//! How a session that leaves is seen to leave, relative to the data it queued last: what an
//! agent's graceful exit relies on (`agent::run` closes its session rather than undeclaring its
//! liveliness token first). A lockstep coordinator re-elects when a leader's token goes and
//! sends the followers a new assignment; if that reached a follower before the old leader's
//! last batched states, the follower would take the new epoch early and a leader change would
//! not be deterministic.
//!
//! Zenoh sends declarations (a token's undeclare, and the router's liveliness delete) at its
//! control priority, ahead of queued data, and the close of a session behind it. So a delete
//! can overtake data anywhere; what must hold is the order of the *reaction*: a "leaver" queues
//! a burst of reliable, non-express puts (batched, as lockstep states are) and leaves, a
//! "reactor" (the coordinator) puts once on the token's delete, and a "follower" counts the
//! leaver's puts that reached it before the reaction. The router forwards in the order it
//! receives, so with the close behind the data every put is ahead of the reaction.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use integration_tests::block_on;
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Wait;

const PUTS: usize = 2000;
const PAYLOAD_BYTES: usize = 4096;

/// The leaver's puts that reached the follower before the reactor's reaction to the leaver's
/// token going, when the leaver leaves as `agent::run` does: its session closed, the token
/// with it.
fn puts_before_the_reaction(case: &str) -> usize {
    block_on(async {
        let port = wire::session::free_port().expect("port");
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let router = wire::session::open(
            wire::session::router_config(std::slice::from_ref(&endpoint), &[]).expect("router"),
        )
        .await
        .expect("router session");
        let client = || {
            wire::session::open(
                wire::session::client_config(std::slice::from_ref(&endpoint)).expect("client"),
            )
        };
        let (leaver, reactor, follower) = (
            client().await.expect("leaver"),
            client().await.expect("reactor"),
            client().await.expect("follower"),
        );
        let data = format!("test/leave-order/{case}/data");
        let token_key = format!("test/leave-order/{case}/token");
        let reaction = format!("test/leave-order/{case}/reaction");

        // The follower: the leaver's puts counted, and the count when the reaction came.
        let received = Arc::new(AtomicUsize::new(0));
        let counted = received.clone();
        let _data_sub = follower
            .declare_subscriber(&data)
            .callback(move |_| {
                counted.fetch_add(1, Ordering::SeqCst);
            })
            .await
            .expect("data subscriber");
        let (reacted_tx, mut reacted) = mpsc::unbounded_channel();
        let at_reaction = received.clone();
        let _reaction_sub = follower
            .declare_subscriber(&reaction)
            .callback(move |_| {
                let _ = reacted_tx.send(at_reaction.load(Ordering::SeqCst));
            })
            .await
            .expect("reaction subscriber");

        // The reactor: one put when the token goes (from a task, as the coordinator's is).
        let (liveliness_tx, mut liveliness) = mpsc::unbounded_channel();
        let _token_sub = reactor
            .liveliness()
            .declare_subscriber(&token_key)
            .history(true)
            .callback(move |s| {
                let _ = liveliness_tx.send(s.kind());
            })
            .await
            .expect("liveliness subscriber");
        let react = reactor.clone();
        let reaction_key = reaction.clone();
        let reacting = tokio::spawn(async move {
            while let Some(kind) = liveliness.recv().await {
                if kind == SampleKind::Delete {
                    react.put(&reaction_key, vec![1u8]).await.expect("reaction put");
                    return;
                }
            }
        });

        let token = leaver.liveliness().declare_token(&token_key).await.expect("token");
        let publisher = leaver
            .declare_publisher(&data)
            .congestion_control(CongestionControl::Block)
            .express(false)
            .await
            .expect("publisher");
        // Every subscription is at the router once a put of each kind went round.
        let (probe_tx, mut probe) = mpsc::unbounded_channel();
        let _probe_sub = leaver
            .declare_subscriber(&reaction)
            .callback(move |_| {
                let _ = probe_tx.send(());
            })
            .await
            .expect("probe subscriber");
        for _ in 0..200 {
            publisher.put(vec![0u8; 8]).await.expect("probe put");
            reactor.put(&reaction, vec![0u8]).await.expect("probe reaction");
            let seen = tokio::time::timeout(Duration::from_millis(50), probe.recv()).await.is_ok();
            if seen && received.load(Ordering::SeqCst) > 0 {
                break;
            }
        }
        assert!(received.load(Ordering::SeqCst) > 0, "the follower's subscription never matched");
        tokio::time::sleep(Duration::from_millis(100)).await;
        while reacted.try_recv().is_ok() {}
        received.store(0, Ordering::SeqCst);

        let payload = vec![7u8; PAYLOAD_BYTES];
        for _ in 0..PUTS {
            publisher.put(payload.clone()).wait().expect("put");
        }
        leaver.close().await.expect("close");
        drop(token);
        let before = tokio::time::timeout(Duration::from_secs(20), reacted.recv())
            .await
            .expect("a reaction within 20 s")
            .expect("reaction");
        reacting.await.expect("reactor task");
        drop(router);
        before
    })
}

/// The order `agent::run` leaves in: the router has forwarded every queued put before anyone
/// learns that the leaver is gone, so a reaction to it arrives behind them.
#[test]
fn a_reaction_to_a_closed_session_arrives_after_its_queued_data() {
    for round in 0..5 {
        let before = puts_before_the_reaction(&format!("round-{round}"));
        assert_eq!(before, PUTS, "round {round}: the leaver's puts that arrived before the reaction");
    }
}
