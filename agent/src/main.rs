//! `agent --id N --connect tcp/HOST:PORT --prefix P [--config FILE]`: one quadrotor process.
//! Stops on ctrl-c or SIGTERM.

use anyhow::Context;
use clap::Parser;

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,zenoh=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = agent::Args::parse();
    let settings = args.settings().context("invalid arguments")?;
    // One runtime thread is plenty: the async side only forwards messages (the stepping runs
    // in its own thread, zenoh in its own runtime), and fewer threads keep the agent small.
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(agent::run(settings, wire::session::terminated())).context("agent failed")
}
