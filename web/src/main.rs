//! `web`: the mission API and dashboard.
//!
//! ```text
//! web --connect tcp/127.0.0.1:7447 --prefix demo --listen 127.0.0.1:8080 [--token-file PATH] [--cors ORIGIN]...
//! ```
//! The bearer token comes from `--token-file` or the `SWARM_WEB_TOKEN` environment variable,
//! never from the command line (visible to every local user). Listening beyond loopback
//! without a token is refused unless `--insecure-open` is given.
//! Records every mission to MCAP in `--record-dir` within `--record-max-bytes` (`--no-record`)
//! and serves Foxglove live on `--foxglove ADDR` (default 127.0.0.1:8765, `--no-foxglove`); prints
//! `web: foxglove on ws://ADDR` when that server runs.
//! Prints `web: listening on http://ADDR` once it accepts connections (`--listen HOST:0` picks
//! a free port). Stops cleanly on ctrl-c or SIGTERM, open recordings finished.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use tokio::sync::watch;
use wire::Prefix;

#[derive(Parser)]
#[command(name = "web", version, about = "Mission API and live dashboard of the swarm")]
struct Args {
    /// Zenoh endpoint to connect to (repeatable).
    #[arg(long, required = true)]
    connect: Vec<String>,
    /// Deployment prefix (`swarm/{prefix}/...`).
    #[arg(long)]
    prefix: Prefix,
    /// HTTP address to listen on.
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// File holding the bearer token that every `/api` route but the OpenAPI document requires (or set
    /// SWARM_WEB_TOKEN; default: none, open).
    #[arg(long)]
    token_file: Option<std::path::PathBuf>,
    /// Serve without a token on a non-loopback address (anyone who reaches it may command).
    #[arg(long)]
    insecure_open: bool,
    /// Allowed CORS origin (repeatable), e.g. http://localhost:3000.
    #[arg(long)]
    cors: Vec<String>,
    /// Telemetry batches per second.
    #[arg(long, default_value_t = 50.0)]
    frame_hz: f64,
    /// How long to wait for the coordinator's reply (ms).
    #[arg(long, default_value_t = 2000)]
    command_timeout_ms: u64,
    /// Directory of the mission recordings (or set SWARM_WEB_RECORD_DIR; default: TMPDIR/swarm-web/PREFIX).
    /// One web service per directory.
    #[arg(long)]
    record_dir: Option<PathBuf>,
    /// Bytes the recordings may take together, oldest deleted first (or set
    /// SWARM_WEB_RECORD_MAX_BYTES; 1 MiB to 1 TiB; default 1 GiB).
    #[arg(long)]
    record_max_bytes: Option<u64>,
    /// Record nothing.
    #[arg(long)]
    no_record: bool,
    /// Address of the live Foxglove WebSocket server [default: 127.0.0.1:8765, skipped with a
    /// warning if taken]. It checks no token: beyond loopback it needs --insecure-open.
    #[arg(long)]
    foxglove: Option<SocketAddr>,
    /// No Foxglove server.
    #[arg(long, conflicts_with = "foxglove")]
    no_foxglove: bool,
}

/// Where the Foxglove server listens unless told otherwise.
const FOXGLOVE_DEFAULT: SocketAddr =
    SocketAddr::new(std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST), 8765);
/// Recording budget unless told otherwise (bytes).
const RECORD_DEFAULT_BYTES: u64 = 1 << 30;
/// Largest recording budget accepted (bytes).
const RECORD_MAX_BYTES: u64 = 1 << 40;
const RECORD_DIR_ENV: &str = "SWARM_WEB_RECORD_DIR";
const RECORD_BYTES_ENV: &str = "SWARM_WEB_RECORD_MAX_BYTES";

/// The recorder's directory and budget from the flags, else the environment, else defaults.
fn record_options(args: &Args) -> anyhow::Result<Option<web::recorder::RecordOptions>> {
    if args.no_record {
        return Ok(None);
    }
    let env = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
    let dir = args
        .record_dir
        .clone()
        .or_else(|| env(RECORD_DIR_ENV).map(PathBuf::from))
        .unwrap_or_else(|| std::env::temp_dir().join("swarm-web").join(args.prefix.as_str()));
    let max_bytes = match (args.record_max_bytes, env(RECORD_BYTES_ENV)) {
        (Some(b), _) => b,
        (None, Some(text)) => {
            text.parse().with_context(|| format!("{RECORD_BYTES_ENV}={text:?} is not a byte count"))?
        }
        (None, None) => RECORD_DEFAULT_BYTES,
    };
    let min = web::recorder::library::MIN_BUDGET_BYTES;
    anyhow::ensure!(
        (min..=RECORD_MAX_BYTES).contains(&max_bytes),
        "the recording budget must be {min} to {RECORD_MAX_BYTES} bytes, got {max_bytes}"
    );
    Ok(Some(web::recorder::RecordOptions { dir, max_bytes }))
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn,web=info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let token = web::auth::load_token(args.token_file.as_deref(), std::env::var(web::auth::TOKEN_ENV).ok())?;
    match (&token, args.listen.ip().is_loopback(), args.insecure_open) {
        (None, false, false) => anyhow::bail!(
            "refusing to serve {} without a token: give --token-file or {}, or --insecure-open",
            args.listen,
            web::auth::TOKEN_ENV
        ),
        (None, _, _) => {
            tracing::warn!(listen = %args.listen, "no token: anyone who reaches the service may command")
        }
        (Some(_), _, _) => {}
    }
    let cors_origins = args
        .cors
        .iter()
        .map(|o| o.parse().with_context(|| format!("--cors {o:?} is not a valid origin")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let foxglove = match (args.no_foxglove, args.foxglove) {
        (true, _) => None,
        (false, Some(addr)) => Some(web::FoxgloveListen { addr, optional: false }),
        (false, None) => Some(web::FoxgloveListen { addr: FOXGLOVE_DEFAULT, optional: true }),
    };
    if let Some(f) = &foxglove {
        anyhow::ensure!(
            f.addr.ip().is_loopback() || args.insecure_open,
            "refusing to serve Foxglove on {} (it checks no token): give --insecure-open, or --no-foxglove",
            f.addr
        );
    }
    let record = record_options(&args)?;
    let options = web::Options {
        connect: args.connect,
        prefix: args.prefix,
        token,
        cors_origins,
        frame_hz: args.frame_hz,
        command_timeout: Duration::from_millis(args.command_timeout_ms),
        record,
        foxglove,
    };
    let (stop_tx, stop_rx) = watch::channel(false);
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    let state = web::launch(&options, stopped(stop_rx.clone())).await.context("starting the service")?;
    let extras = state.extras.clone();
    if let Some(addr) = extras.foxglove_addr {
        println!("web: foxglove on ws://{addr}");
    }
    if let Some(r) = &options.record {
        tracing::info!(dir = %r.dir.display(), max_bytes = r.max_bytes, "recording missions");
    }
    let listener = tokio::net::TcpListener::bind(args.listen)
        .await
        .with_context(|| format!("binding {}", args.listen))?;
    let addr = listener.local_addr().context("reading the bound address")?;
    println!("web: listening on http://{addr}");
    let serve = axum::serve(listener, web::app(state)).with_graceful_shutdown(async move {
        wire::session::terminated().await;
        let _ = stop_tx.send(true);
    });
    // Upgraded WebSocket connections are not waited for by the graceful shutdown: give
    // in-flight requests a moment, then exit even if telemetry clients are still connected.
    let grace = async move {
        stopped(stop_rx).await;
        tokio::time::sleep(Duration::from_secs(2)).await;
    };
    tokio::select! {
        served = serve => served.context("serving")?,
        () = grace => tracing::info!("stopped with telemetry clients still connected"),
    }
    // Open recordings get their summary and footer before the process ends.
    if let Some(recorder) = &extras.recorder {
        if tokio::time::timeout(Duration::from_secs(10), recorder.stop()).await.is_err() {
            tracing::error!("the recorder did not finish its files within 10 s");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shared_launch_line_parses() {
        let prefix: Prefix = "launch".parse().expect("prefix");
        let line = wire::launch::web_args(&prefix, "tcp/127.0.0.1:9", "127.0.0.1:0");
        let args = Args::try_parse_from(std::iter::once("web".to_owned()).chain(line))
            .expect("web takes wire::launch::web_args");
        assert_eq!(
            (args.prefix, args.connect, args.listen.port()),
            (prefix, vec!["tcp/127.0.0.1:9".into()], 0)
        );
    }
}
