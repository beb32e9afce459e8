//! `web`: the mission API and dashboard.
//!
//! ```text
//! web --connect tcp/127.0.0.1:7447 --prefix demo --listen 127.0.0.1:8080 [--token-file PATH] [--cors ORIGIN]...
//! ```
//! The bearer token comes from `--token-file` or the `SWARM_WEB_TOKEN` environment variable,
//! never from the command line (visible to every local user). Listening beyond loopback
//! without a token is refused unless `--insecure-open` is given.
//! Prints `web: listening on http://ADDR` once it accepts connections (`--listen HOST:0` picks
//! a free port). Stops cleanly on ctrl-c or SIGTERM.

use std::net::SocketAddr;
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
    let options = web::Options {
        connect: args.connect,
        prefix: args.prefix,
        token,
        cors_origins,
        frame_hz: args.frame_hz,
        command_timeout: Duration::from_millis(args.command_timeout_ms),
    };
    let (stop_tx, stop_rx) = watch::channel(false);
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    let state = web::launch(&options, stopped(stop_rx.clone())).await.context("starting the service")?;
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
    Ok(())
}
