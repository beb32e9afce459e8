//! One quadrotor of the swarm as its own process: it announces itself, waits for an
//! assignment from the coordinator, flies its own plant and controller (the flight core of
//! `sim::fleet::Agent`) and publishes its state over Zenoh.
//!
//! # Layout
//! - [`args`]: command line and TOML configuration, validated into [`Settings`].
//! - [`flight`]: an [`wire::Assignment`] turned into the flight core's agent, built exactly as
//!   the offline runner builds it.
//! - [`link`]: the hand-offs between network and control loop: the [`link::LeaderSlot`] of
//!   leader samples and the [`link::Sink`] the stepping thread publishes through.
//! - [`mode`]: the flight mode and failsafe ladder (hold, land, e-stop, geofence, separation)
//!   as a pure state machine, unit-tested transition by transition.
//! - [`stepper`]: the stepping thread (lockstep and realtime clocks, sample-and-hold), feeding
//!   the mode machine and flying what it says.
//! - [`telemetry`]: the published `AgentState` built from a step.
//! - [`net`]: the zenoh adapter (subscriptions, liveliness token, [`net::Link`]).
//!
//! The control loop runs in a dedicated std thread: incoming messages reach it through a
//! channel and the leader slot, outgoing ones leave through zenoh's synchronous `put`, which in
//! realtime drops under congestion rather than waits (only lockstep waits on the network, by
//! design). Everything async is in [`run`].

pub mod args;
pub mod flight;
pub mod link;
pub mod mode;
pub mod net;
pub mod stepper;
pub mod telemetry;
pub mod transition;

use std::future::Future;
use std::path::PathBuf;

pub use args::{Args, Settings};
use wire::keys::Key;

/// Why the agent stopped.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error("{0}")]
    Usage(String),
    #[error("config file {path}: {reason}")]
    Config { path: PathBuf, reason: String },
    #[error(transparent)]
    Session(#[from] wire::session::SessionError),
    #[error(transparent)]
    Key(#[from] wire::KeyError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("the stepping thread could not start: {0}")]
    Thread(String),
}

/// Runs the agent until `shutdown` resolves. Waits for the router if
/// it is not up yet (the client config retries forever).
pub async fn run(settings: Settings, shutdown: impl Future<Output = ()>) -> Result<(), AgentError> {
    tokio::pin!(shutdown);
    let config = wire::session::client_config(&settings.connect)?;
    let session = tokio::select! {
        () = &mut shutdown => return Ok(()),
        s = wire::session::open(config) => s?,
    };
    let (id, prefix) = (settings.id, settings.prefix.clone());
    tracing::info!(agent = %id, %prefix, "connected");

    let inputs = stepper::Inputs::new(id);
    let (commands, commands_rx) = std::sync::mpsc::sync_channel(stepper::COMMAND_QUEUE);
    let sink = net::Link::declare(&session, &prefix, id, &inputs).await?;
    // Subscriptions before the token: once the coordinator sees the token, the assignment
    // subscription already exists at the router (same link, in order).
    let subs =
        net::command_subscribers(&session, &prefix, id, &commands, &inputs, settings.command_key.clone())
            .await?;
    let token = session
        .liveliness()
        .declare_token(Key::agent_presence(&prefix, id).to_keyexpr()?)
        .await
        .map_err(|e| AgentError::Zenoh(e.to_string()))?;

    let slot = inputs.slot.clone();
    let stepper = stepper::Stepper::new(id, commands_rx, inputs, sink, settings.timing);
    let (stopped_tx, stopped) = tokio::sync::oneshot::channel::<()>();
    let thread = std::thread::Builder::new()
        .name(format!("agent-{id}-step"))
        .spawn(move || {
            let link = stepper.run();
            let _ = stopped_tx.send(());
            link
        })
        .map_err(|e| AgentError::Thread(e.to_string()))?;

    // The thread stops by itself only for fault injection (`--exit-after-step`).
    tokio::select! {
        () = &mut shutdown => {}
        _ = stopped => {}
    }
    // The queue is bounded: wait for room rather than lose the shutdown (the thread drains it).
    while let Err(std::sync::mpsc::TrySendError::Full(_)) = commands.try_send(stepper::Command::Shutdown) {
        slot.interrupt();
        tokio::time::sleep(std::time::Duration::from_millis(1)).await;
    }
    slot.interrupt();
    // The thread exits within one command wait; join it off the async runtime.
    let failures = match tokio::task::spawn_blocking(move || thread.join()).await {
        Ok(Ok(link)) => link.failures(),
        _ => 0,
    };
    // Leave in order: closing the session tells the router this agent is gone (its token with
    // it) only after the states already queued, because zenoh sends the close behind them. An
    // explicit undeclare would travel at zenoh's control priority and could overtake the last
    // batched lockstep states, and a coordinator that re-elects on it would hand followers the
    // new epoch before the old leader's last sample: a leader change no longer deterministic.
    let _ = session.close().await;
    drop((subs, token));
    tracing::info!(agent = %id, publication_failures = failures, "stopped");
    Ok(())
}
