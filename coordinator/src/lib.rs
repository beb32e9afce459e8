//! The coordinator: keeps the roster from liveliness, answers mission commands, assigns the
//! leader and the followers' geometry, re-elects on leader loss, and in lockstep drives the
//! clock. With `--listen` it is also the zenoh router, so a local run needs nothing else.
//!
//! # Layout
//! - [`plan`]: mission validation (refusals with a reason) and formation planning.
//! - [`mission`]: one mission: lifecycle, epoch, members, lockstep clock, metrics.
//! - [`transition`]: Hungarian slot assignment and the bounded-speed move of a reform.
//! - [`separation`]: the distance between members as flown, for the metrics.
//! - [`core`]: every decision as a state machine without I/O: `handle_*(now, ..)` in,
//!   [`core::Action`]s out; the election, reform, transition and adoption rules are there.
//! - [`events`]: the [`events::Event`] enum and the zenoh sources merged into one channel.
//! - [`handlers`]: the zenoh shell: [`handlers::Coordinator`] feeds events to the core and
//!   carries out its actions.
//!
//! One task owns all state and loops over the merged events ([`run`]).

pub mod core;
pub mod events;
pub mod handlers;
pub mod mission;
pub mod plan;
pub mod separation;
pub mod transition;

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use wire::{DecodeStats, Prefix};

/// Why the coordinator stopped or a handler failed.
#[derive(Debug, thiserror::Error)]
pub enum CoordinatorError {
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Session(#[from] wire::session::SessionError),
    #[error(transparent)]
    Key(#[from] wire::KeyError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    CommandKey(#[from] wire::auth::KeyFileError),
}

#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "coordinator",
    version,
    about = "Swarm coordinator: roster, mission lifecycle, leader election, lockstep clock"
)]
pub struct Args {
    /// Deployment prefix: keys live under swarm/{prefix}/.
    #[arg(long)]
    pub prefix: Prefix,
    /// Run as the zenoh router listening here, e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    pub listen: Option<String>,
    /// Zenoh endpoint to connect to (a router), repeatable; with --listen, other routers.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Lockstep: control steps per clock tick (one ack barrier per window).
    #[arg(long, default_value_t = mission::LOCKSTEP_WINDOW_STEPS, value_parser = clap::value_parser!(u64).range(1..))]
    pub lockstep_window_steps: u64,
    /// Peak speed of a formation transition (reform, re-election), m/s; 0 jumps at once.
    #[arg(long, default_value_t = transition::TRANSITION_SPEED_MPS, value_parser = parse_speed)]
    pub transition_speed_mps: f64,
    /// Hex key file: tag every assignment, tick and event with it (wire::auth; or set
    /// SWARM_COMMAND_KEY_FILE). Agents that hold the key refuse untagged commands.
    #[arg(long)]
    pub command_key_file: Option<std::path::PathBuf>,
}

/// A transition speed: finite, in [0, 10] m/s (faster than any formation flies).
fn parse_speed(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && (0.0..=10.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("the transition speed must be in [0, 10] m/s, got {v}"))
    }
}

/// Period of the housekeeping timer (re-sends, timeouts, realtime completion).
const TIMER: Duration = Duration::from_millis(50);
/// Events queued before the zenoh callbacks start dropping (and counting) them.
const EVENT_QUEUE: usize = 1 << 16;

/// Runs the coordinator until `shutdown` resolves.
pub async fn run(args: Args, shutdown: impl Future<Output = ()>) -> Result<(), CoordinatorError> {
    let config = match &args.listen {
        Some(listen) => wire::session::router_config(std::slice::from_ref(listen), &args.connect)?,
        None if args.connect.is_empty() => {
            return Err(CoordinatorError::Usage(
                "give --listen ENDPOINT (router) or --connect ENDPOINT".into(),
            ))
        }
        None => wire::session::client_config(&args.connect)?,
    };
    let command_key = wire::auth::CommandKey::load(args.command_key_file.as_deref())?;
    let session = wire::session::open(config).await?;
    tracing::info!(prefix = %args.prefix, listen = ?args.listen, tagged = command_key.is_some(), "coordinator up");
    let decode = Arc::new(DecodeStats::new());
    let (sink, mut events) = events::EventSink::new(EVENT_QUEUE);
    let config = core::Config {
        window_steps: args.lockstep_window_steps,
        transition_speed_mps: args.transition_speed_mps,
    };
    let mut coordinator =
        handlers::Coordinator::new(session.clone(), args.prefix.clone(), config, command_key, sink.clone())
            .await?;
    let sources = events::declare(&session, &args.prefix, &sink, &decode).await?;
    let mut timer = tokio::time::interval(TIMER);
    timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            Some(event) = events.recv() => coordinator.handle(event).await,
            _ = timer.tick() => coordinator.handle(events::Event::Timer).await,
        }
    }
    coordinator.shutdown().await;
    drop(sources);
    let _ = session.close().await;
    tracing::info!(decode_errors = decode.snapshot().total(), "coordinator stopped");
    Ok(())
}

#[cfg(test)]
mod args_tests {
    use clap::Parser;

    use super::Args;

    #[test]
    fn the_shared_launch_line_parses() {
        let prefix: wire::Prefix = "launch".parse().expect("prefix");
        let line = wire::launch::coordinator_args(&prefix, "tcp/127.0.0.1:9");
        let args = Args::try_parse_from(std::iter::once("coordinator".to_owned()).chain(line))
            .expect("the coordinator takes wire::launch::coordinator_args");
        assert_eq!((args.prefix, args.listen.as_deref()), (prefix, Some("tcp/127.0.0.1:9")));
    }
}
