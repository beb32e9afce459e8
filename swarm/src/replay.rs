//! `swarm replay`: the raw states and events of a recording back into zenoh, under another
//! prefix if asked, at the recorded pace (receipt times) or `--speed` times faster, so the
//! dashboard, `swarm watch` and any client see the mission as if it were live.
//!
//! Payloads are published byte for byte as recorded, reliably and blocking rather than dropped
//! under congestion (a replay is judged by what arrives), one publisher per key. Before the
//! first sample it waits up to `--wait-ms` for a subscriber to be known, so that a client that
//! subscribed first sees the recording from its start. After the last sample it waits
//! `--drain-ms` before closing the session: zenoh's close does not wait for the queue to reach
//! the router, and its close message (sent at once) can overtake the last batch still being
//! filled; a loaded CI machine lost the last 100 states of a replay that way.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use recording::mcap::McapReader;
use wire::keys::{Key, Pattern};
use wire::Prefix;
use zenoh::qos::CongestionControl;

use crate::offline::Failure;

/// The fastest replay asked for.
pub const MAX_SPEED: f64 = 10_000.0;

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The MCAP file (written by `swarm record` or the web service).
    file: PathBuf,
    /// Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447.
    #[arg(long, required = true)]
    connect: Vec<String>,
    /// Prefix to publish under (the recorded one is replaced).
    #[arg(long)]
    prefix: Prefix,
    /// Replay this many times faster than recorded (in (0, 10000]).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// How long to wait for a subscriber before the first sample (at most 60000).
    #[arg(long, default_value_t = 3000)]
    wait_ms: u64,
    /// How long to let the last samples drain before closing the session (at most 60000).
    #[arg(long, default_value_t = 500)]
    drain_ms: u64,
}

/// The longest `--wait-ms` and `--drain-ms` taken.
pub const MAX_WAIT_MS: u64 = 60_000;

/// The key a recorded raw topic is replayed on: states and events only, under `prefix`.
fn replayed_key(topic: &str, prefix: &Prefix) -> Option<Key> {
    match topic.parse::<Key>().ok()? {
        Key::State { agent, .. } => Some(Key::state(prefix, agent)),
        Key::Event { .. } => Some(Key::event(prefix)),
        Key::AgentEvent { agent, .. } => Some(Key::agent_event(prefix, agent)),
        _ => None,
    }
}

async fn replay_async(args: ReplayArgs) -> anyhow::Result<()> {
    let file = File::open(&args.file).with_context(|| format!("opening {}", args.file.display()))?;
    let mut reader = McapReader::new(BufReader::with_capacity(1 << 16, file))
        .with_context(|| format!("reading {}", args.file.display()))?;
    let config = wire::session::client_config(&args.connect).context("zenoh configuration")?;
    let session = wire::session::open(config).await.context("zenoh session")?;
    let probe = session
        .declare_publisher(Pattern::States { prefix: args.prefix.clone() }.to_keyexpr()?)
        .await
        .map_err(|e| anyhow::anyhow!("publisher: {e}"))?;
    let waited = tokio::time::timeout(Duration::from_millis(args.wait_ms), async {
        while !probe.matching_status().await.is_ok_and(|s| s.matching()) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    if waited.is_err() {
        eprintln!("no subscriber of swarm/{}/agent/*/state yet; replaying anyway", args.prefix);
    }
    let mut publishers: HashMap<String, zenoh::pubsub::Publisher<'static>> = HashMap::new();
    let started = tokio::time::Instant::now();
    let mut first_ns: Option<u64> = None;
    let (mut states, mut events) = (0u64, 0u64);
    while let Some(m) = reader.next_message().with_context(|| format!("reading {}", args.file.display()))? {
        let Some(key) = replayed_key(&m.channel.topic, &args.prefix) else { continue };
        let t0 = *first_ns.get_or_insert(m.log_time_ns);
        let due = Duration::from_secs_f64(m.log_time_ns.saturating_sub(t0) as f64 / 1e9 / args.speed);
        // Ahead by more than a timer tick: wait; behind: catch up without waiting.
        if started + due > tokio::time::Instant::now() + Duration::from_millis(1) {
            tokio::time::sleep_until(started + due).await;
        }
        let text = key.to_string();
        if !publishers.contains_key(&text) {
            let publisher = session
                .declare_publisher(key.to_keyexpr()?)
                .congestion_control(CongestionControl::Block)
                .await
                .map_err(|e| anyhow::anyhow!("publisher {text}: {e}"))?;
            publishers.insert(text.clone(), publisher);
        }
        if let Some(publisher) = publishers.get(&text) {
            publisher.put(m.data).await.map_err(|e| anyhow::anyhow!("put {text}: {e}"))?;
        }
        match key {
            Key::State { .. } => states += 1,
            _ => events += 1,
        }
    }
    let wall = started.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_millis(args.drain_ms)).await;
    for (_, publisher) in publishers.drain() {
        let _ = publisher.undeclare().await;
    }
    let _ = probe.undeclare().await;
    let _ = session.close().await;
    println!(
        "replayed {states} states and {events} events of {} under swarm/{} in {wall:.3} s",
        args.file.display(),
        args.prefix
    );
    Ok(())
}

pub fn replay(args: ReplayArgs) -> Result<(), Failure> {
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= MAX_SPEED) {
        return Err(Failure::Usage(format!("--speed must be in (0, {MAX_SPEED}], got {}", args.speed)));
    }
    for (flag, ms) in [("--wait-ms", args.wait_ms), ("--drain-ms", args.drain_ms)] {
        if ms > MAX_WAIT_MS {
            return Err(Failure::Usage(format!("{flag} must be at most {MAX_WAIT_MS}, got {ms}")));
        }
    }
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    Ok(runtime.block_on(replay_async(args))?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_and_events_move_to_the_new_prefix_and_nothing_else_is_replayed() {
        let to: Prefix = "b".parse().expect("prefix");
        assert_eq!(
            replayed_key("swarm/a/agent/3/state", &to).map(|k| k.to_string()).as_deref(),
            Some("swarm/b/agent/3/state")
        );
        assert_eq!(
            replayed_key("swarm/a/event", &to).map(|k| k.to_string()).as_deref(),
            Some("swarm/b/event")
        );
        for other in ["swarm/a/agent/3/assignment", "swarm/a/clock", "/tf", "/agent/3/telemetry"] {
            assert_eq!(replayed_key(other, &to), None, "{other}");
        }
    }
}
