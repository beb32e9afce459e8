//! `coordinator --prefix P (--listen tcp/127.0.0.1:7447 | --connect ENDPOINT)`. Stops on
//! ctrl-c or SIGTERM.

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
    let args = coordinator::Args::parse();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(coordinator::run(args, wire::session::terminated())).context("coordinator failed")
}
