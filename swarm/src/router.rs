//! `swarm router`: a plain zenoh router (no coordinator), for a routed mesh: a second router
//! that agents and clients connect to, itself connected to the coordinator's router, so the
//! fleet is split across two routers (issue 12). `zenohd` does the same; this one needs no
//! second build of zenoh and takes the system's own configuration (`wire::session`: scouting
//! and gossip off, `ZENOH_CONFIG` as the base).

use anyhow::Context;
use clap::Args;

use crate::offline::Failure;

#[derive(Args, Debug)]
pub struct RouterArgs {
    /// Endpoint to listen on, e.g. tcp/0.0.0.0:7448 (repeatable).
    #[arg(long, required = true)]
    listen: Vec<String>,
    /// Another router to connect to, e.g. the coordinator's tcp/10.0.0.1:7447 (repeatable).
    #[arg(long)]
    connect: Vec<String>,
}

/// Routes until ctrl-c or SIGTERM.
pub fn router(args: RouterArgs) -> Result<(), Failure> {
    let config = wire::session::router_config(&args.listen, &args.connect)
        .map_err(|e| Failure::Usage(e.to_string()))?;
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    runtime.block_on(async {
        let session = wire::session::open(config).await.context("zenoh router session")?;
        println!("router listening on {} (connected to {:?})", args.listen.join(", "), args.connect);
        wire::session::terminated().await;
        let _ = session.close().await;
        anyhow::Ok(())
    })?;
    Ok(())
}
