//! `swarm watch`: live telemetry of a prefix, decoded and readable (like `z_sub`): every
//! agent's state (decimated) and every event.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use anyhow::Context;
use clap::Args;
use wire::keys::Pattern;
use wire::{AgentState, DecodeStats, Event, EventKind, Prefix};

use crate::offline::Failure;

#[derive(Args, Debug)]
pub struct WatchArgs {
    /// Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447.
    #[arg(long, required = true)]
    connect: Vec<String>,
    /// Deployment prefix to watch.
    #[arg(long)]
    prefix: Prefix,
    /// Print one state in N per agent (events are always printed).
    #[arg(long, default_value_t = 10)]
    every: u64,
}

/// One line for a state.
pub fn state_line(s: &AgentState) -> String {
    let err = s.formation_error_m.map_or(String::new(), |e| format!(" err {:.3} m", e));
    let age = s.health.leader_age_ms.map_or(String::new(), |a| format!(" leader age {a} ms"));
    format!(
        "t {:>8.3} s  agent {:>3} {:<8} {:<7} epoch {} p ({:>7.3}, {:>7.3}, {:>7.3}) psi {:>6.3}{err}{age} decode errors {}",
        s.time_s,
        s.agent,
        format!("{:?}", s.role),
        format!("{:?}", s.mode),
        s.epoch,
        s.state[0],
        s.state[1],
        s.state[2],
        s.state[8],
        s.health.decode_errors
    )
}

/// One line for an event.
pub fn event_line(e: &Event) -> String {
    let what = match &e.kind {
        EventKind::MissionState(l) => format!("mission {l:?}"),
        EventKind::LeaderChanged { old, new } => {
            format!("leader {} -> {new}", old.map_or("-".into(), |o| o.to_string()))
        }
        EventKind::AgentJoined(a) => format!("agent {a} joined"),
        EventKind::AgentLost(a) => format!("agent {a} lost"),
        EventKind::Hold(a) => {
            format!("agent {a} holds (states too old: a follower's leader, a leader's members)")
        }
        EventKind::Resumed(a) => format!("agent {a} resumed"),
        EventKind::Completed { metrics_json } => format!("completed: {metrics_json}"),
        EventKind::FormationChanged { leader, followers } => {
            format!("formation changed: leader {leader}, followers {followers:?}")
        }
        EventKind::GeofenceBreach { agent, position_m: p, action } => {
            format!(
                "agent {agent} stopped at the geofence at ({:.3}, {:.3}, {:.3}), then {action:?}",
                p[0], p[1], p[2]
            )
        }
        EventKind::SeparationViolation { agent, neighbour, distance_m } => {
            format!("agent {agent} holds: neighbour {neighbour} at {distance_m:.3} m")
        }
        EventKind::Landing { agent, reason } => format!("agent {agent} landing ({reason:?})"),
        EventKind::Landed(a) => format!("agent {a} landed"),
    };
    format!("[event] mission {} epoch {} t {:.3} s: {what}", e.mission, e.epoch, e.time_s)
}

async fn watch_async(args: WatchArgs) -> anyhow::Result<()> {
    let config = wire::session::client_config(&args.connect).context("zenoh configuration")?;
    let session = wire::session::open(config).await.context("zenoh session")?;
    let stats = Arc::new(DecodeStats::new());
    let counts: Arc<Mutex<HashMap<u32, u64>>> = Arc::default();
    let (every, st) = (args.every.max(1), stats.clone());
    let _states = session
        .declare_subscriber(Pattern::States { prefix: args.prefix.clone() }.to_keyexpr()?)
        .callback(move |sample| {
            let Some(s) = st.decode::<AgentState>(sample.key_expr().as_str(), &sample.payload().to_bytes())
            else {
                return;
            };
            let mut counts = counts.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let n = counts.entry(s.agent.get()).or_insert(0);
            if n.is_multiple_of(every) {
                println!("{}", state_line(&s));
            }
            *n += 1;
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe: {e}"))?;
    let st = stats.clone();
    let _events = session
        .declare_subscriber(Pattern::Events { prefix: args.prefix.clone() }.to_keyexpr()?)
        .callback(move |sample| {
            if let Some(e) = st.decode::<Event>(sample.key_expr().as_str(), &sample.payload().to_bytes()) {
                println!("{}", event_line(&e));
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe: {e}"))?;
    eprintln!("watching swarm/{}/** (ctrl-c to stop)", args.prefix);
    wire::session::terminated().await;
    eprintln!("payloads that did not decode: {}", stats.snapshot().total());
    let _ = session.close().await;
    Ok(())
}

pub fn watch(args: WatchArgs) -> Result<(), Failure> {
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    Ok(runtime.block_on(watch_async(args))?)
}
