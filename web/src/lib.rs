//! The mission API and live dashboard of the swarm: an axum service that starts and controls
//! missions over REST, streams telemetry over WebSocket and serves a dashboard. It talks to
//! the coordinator and the agents only through Zenoh, like any other client (`WIRE.md`).
//!
//! # Layout
//! - [`api`]: [`AppState`], [`app`] (the router, OpenAPI document via `utoipa-axum`, bearer
//!   auth, CORS); handlers in [`api::missions`] and [`api::catalog`]; JSON types in
//!   [`api::body`].
//! - [`validate`]: request bodies to wire `MissionSpec`s, reusing the core's rules
//!   (`sim::config::RunConfig::resolve`, Theorem 2, `control::formation`).
//! - [`auth`]: the bearer token: loaded from a file or the environment, compared in constant
//!   time, presented by WebSocket clients as a subprotocol.
//! - [`error`]: [`AppError`], rendered as `application/problem+json`.
//! - [`bus`]: the [`bus::CommandLink`] to the coordinator's
//!   queryable, and the pump of states, events and presence into the telemetry task.
//! - [`telemetry`]: the task that owns all telemetry state and publishes frame batches;
//!   [`telemetry::state`] is its plain-data core, [`telemetry::frame`] the JSON frames.
//! - [`ws`]: the WebSocket streams (per-client rate, drop counting).
//! - [`registry`]: missions started here and their `Idempotency-Key`s.
//! - [`campaigns`]: robustness campaigns started here (`sim::campaign` on a thread of their
//!   own, [`campaigns::job`]), their progress and results; served by [`api::campaigns`].
//! - [`report`]: metrics and SVG figures of a finished mission.
//! - [`dashboard`]: the embedded page (`static/`).
//! - [`tap`]: every sample under the prefix, raw, into bounded queues (recorder, live feed).
//! - [`recorder`]: every mission to MCAP under a disk budget ([`recorder::library`] decides,
//!   [`recorder::task`] is the thread that writes, [`recorder::seal`] makes unfinished files
//!   valid); served by [`api::recording`].
//! - [`foxglove`]: the live Foxglove WebSocket server ([`foxglove::protocol`] sans-IO,
//!   [`foxglove::server`] the tokio shell, `foxglove::feed` the decoding thread).
//! - [`client`]: a minimal HTTP client for this API (bench, tests, process harness).
//! - [`launch`] (feature `session`, default): wires it all to a real Zenoh session; `main.rs`
//!   adds flags and signals. Without the feature the crate has no zenoh (the fuzz targets).

pub mod api;
pub mod auth;
pub mod bus;
pub mod campaigns;
pub mod client;
pub mod dashboard;
pub mod error;
pub mod foxglove;
pub mod recorder;
pub mod registry;
pub mod report;
pub mod tap;
pub mod telemetry;
pub mod validate;
pub mod ws;

#[cfg(feature = "session")]
use std::future::Future;
#[cfg(feature = "session")]
use std::sync::Arc;
use std::time::Duration;

use axum::http::HeaderValue;
#[cfg(feature = "session")]
use tokio::sync::mpsc;
#[cfg(feature = "session")]
use wire::DecodeStats;
use wire::Prefix;

pub use api::{app, AppState, Extras};
pub use error::AppError;

/// How the service is set up (the binary's flags).
#[derive(Debug, Clone)]
pub struct Options {
    /// Zenoh endpoints to connect to, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    pub prefix: Prefix,
    /// Bearer token for mutating endpoints; `None` leaves them open.
    pub token: Option<String>,
    /// Origins allowed by CORS.
    pub cors_origins: Vec<HeaderValue>,
    /// Telemetry batches per second.
    pub frame_hz: f64,
    /// How long to wait for the coordinator's reply.
    pub command_timeout: Duration,
    /// Where missions are recorded and the byte budget; `None`: recording off.
    pub record: Option<recorder::RecordOptions>,
    /// Where the live Foxglove WebSocket server listens; `None`: off.
    pub foxglove: Option<FoxgloveListen>,
}

/// The Foxglove WebSocket server's address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoxgloveListen {
    pub addr: std::net::SocketAddr,
    /// A failure to bind only warns (the default address, which another service may hold).
    pub optional: bool,
}

/// Why the service could not start.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("frame rate must be in (0, 1000] Hz, got {0}")]
    FrameRate(f64),
    #[error("recording directory {0}: {1}")]
    Recorder(String, std::io::Error),
    #[error("foxglove server on {0}: {1}")]
    Foxglove(std::net::SocketAddr, std::io::Error),
}

#[cfg(feature = "session")]
/// Opens the Zenoh session, starts the pump and the telemetry task, and returns the state to
/// build [`app`] from. Both tasks stop when `shutdown` resolves.
pub async fn launch(
    options: &Options,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<AppState, LaunchError> {
    if !(options.frame_hz.is_finite() && options.frame_hz > 0.0 && options.frame_hz <= 1000.0) {
        return Err(LaunchError::FrameRate(options.frame_hz));
    }
    let zerr = |e: wire::session::SessionError| LaunchError::Zenoh(e.to_string());
    let config = wire::session::client_config(&options.connect).map_err(zerr)?;
    let session = wire::session::open(config).await.map_err(zerr)?;
    let (tx, rx) = mpsc::channel(4096);
    let stats = Arc::new(DecodeStats::new());
    let pump_session = session.clone();
    let prefix = options.prefix.clone();
    tokio::spawn(async move {
        if let Err(e) = bus::pump(pump_session, prefix, tx, stats).await {
            tracing::error!(error = %e, "telemetry subscriptions failed");
        }
    });
    let shutdown = futures_util::FutureExt::shared(shutdown);
    let (telemetry, _task) =
        telemetry::spawn(rx, Duration::from_secs_f64(1.0 / options.frame_hz), shutdown.clone());
    let recorder = match &options.record {
        Some(r) => Some(
            recorder::start(r, recorder::mcap_file::opener(options.prefix.clone()), recorder::belongs)
                .map_err(|e| LaunchError::Recorder(r.dir.display().to_string(), e))?,
        ),
        None => None,
    };
    let foxglove = match &options.foxglove {
        Some(f) => start_foxglove(f, &options.prefix, shutdown).await?,
        None => None,
    };
    let (feed, foxglove_addr) = foxglove.unzip();
    if recorder.is_some() || feed.is_some() {
        let (session, prefix, recorder) = (session.clone(), options.prefix.clone(), recorder.clone());
        tokio::spawn(async move {
            if let Err(e) = tap::run(session, prefix, recorder, feed).await {
                tracing::error!(error = %e, "recording subscription failed");
            }
        });
    }
    let link = bus::ZenohLink::new(session, options.prefix.clone(), options.command_timeout);
    Ok(AppState::with_extras(
        Arc::new(link),
        telemetry,
        options.token.clone(),
        options.cors_origins.clone(),
        api::Extras { recorder, foxglove_addr },
    ))
}

#[cfg(feature = "session")]
/// Binds the Foxglove server and starts it with its feed (returned with the bound address);
/// an optional address that cannot be bound leaves it off.
async fn start_foxglove(
    f: &FoxgloveListen,
    prefix: &Prefix,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<Option<(foxglove::feed::Feed, std::net::SocketAddr)>, LaunchError> {
    let listener = match tokio::net::TcpListener::bind(f.addr).await {
        Ok(l) => l,
        Err(e) if f.optional => {
            tracing::warn!(addr = %f.addr, error = %e, "foxglove server off: cannot listen");
            return Ok(None);
        }
        Err(e) => return Err(LaunchError::Foxglove(f.addr, e)),
    };
    let addr = listener.local_addr().map_err(|e| LaunchError::Foxglove(f.addr, e))?;
    let (publisher, handle) = foxglove::live();
    let feed =
        foxglove::feed::start(prefix.clone(), publisher).map_err(|e| LaunchError::Foxglove(addr, e))?;
    tokio::spawn(foxglove::serve(listener, handle, shutdown));
    Ok(Some((feed, addr)))
}
