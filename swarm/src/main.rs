//! `swarm`: the command line of the formation-flight system.
//!
//! - `swarm sim`: one offline run (log, metrics, figures) from a TOML file and/or flags.
//! - `swarm reproduce`: the paper's whole study and REPORT.md.
//! - `swarm campaign`: a robustness campaign over sampled worlds and CAMPAIGN.md.
//! - `swarm worker`: flies campaign sample ranges for `swarm campaign --connect`.
//! - `swarm mission start|stop|status`: drive a running coordinator over Zenoh.
//! - `swarm estop`: land (or cut) every agent of a prefix, or some, straight over Zenoh.
//! - `swarm watch`: live decoded telemetry of a deployment.
//! - `swarm demo`: coordinator (router) + leader + followers as processes on loopback.
//! - `swarm acl`: the secure router's configuration (TLS, certificates, access control).
//! - `swarm record`: everything under a prefix into an MCAP file (raw and decoded for Foxglove).
//! - `swarm replay`: a recording's states and events back into zenoh.
//! - `swarm router`: a plain zenoh router, e.g. the second router of a routed mesh.
//!
//! Bad configuration exits with code 2 before anything is written; run-time failures exit 1.

mod acl;
mod campaign;
mod demo;
mod farm;
mod offline;
mod record;
mod remote;
mod replay;
mod router;
mod watch;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "swarm",
    version,
    about = "Leader-follower quadrotor formation flight: H-infinity vs integral backstepping"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fly one scenario offline and write log.csv, metrics.json and SVG figures.
    Sim(offline::SimArgs),
    /// Run the paper's whole study (both controllers, every case) and write REPORT.md.
    Reproduce(offline::ReproduceArgs),
    /// Fly every controller through thousands of sampled worlds (campaign.toml) and write
    /// samples.csv, samples.arrow, CAMPAIGN.md and SVG figures.
    Campaign(campaign::CampaignArgs),
    /// Serve campaign sample ranges over Zenoh to `swarm campaign --connect`.
    Worker(farm::WorkerArgs),
    /// Start, stop or query a mission on a running coordinator (exit 2 when refused).
    Mission(remote::MissionArgs),
    /// Emergency stop: every agent of the prefix (or --ids) lands at once, or drops with --cut;
    /// published straight to the agents, so it works without a coordinator.
    Estop(remote::EStopArgs),
    /// Print live telemetry of a deployment, decoded.
    Watch(watch::WatchArgs),
    /// Fly path1 with H-infinity in realtime on loopback: a coordinator process (also the
    /// zenoh router) and one agent process per quadrotor.
    Demo(demo::DemoArgs),
    /// Write the secure zenoh router configuration (TLS, client certificates, access control
    /// from the role table of WIRE.md section 8).
    Acl(acl::AclArgs),
    /// Record everything published under a prefix into an MCAP file: the raw wire payloads and
    /// decoded channels Foxglove shows (frames, markers, telemetry), until ctrl-c or the end of
    /// --mission.
    Record(record::RecordArgs),
    /// Publish a recording's states and events again (under --prefix), at the recorded pace or
    /// --speed times faster.
    Replay(replay::ReplayArgs),
    /// A plain zenoh router (no coordinator): listen, and connect to other routers, so agents
    /// and clients can be split across a routed mesh.
    Router(router::RouterArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => offline::sim(args),
        Command::Reproduce(args) => offline::reproduce(args),
        Command::Campaign(args) => campaign::campaign(args),
        Command::Worker(args) => farm::worker(args),
        Command::Mission(args) => remote::mission(args),
        Command::Estop(args) => remote::estop(args),
        Command::Watch(args) => watch::watch(args),
        Command::Demo(args) => demo::demo(args),
        Command::Acl(args) => acl::acl(args),
        Command::Record(args) => record::record(args),
        Command::Replay(args) => replay::replay(args),
        Command::Router(args) => router::router(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(offline::Failure::Usage(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(offline::Failure::Run(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
