//! `swarm mission start|stop|status|reform`: drives a running coordinator over Zenoh (a query on
//! `swarm/{prefix}/command`), prints the reply, and exits 2 when the request is refused.

use std::time::Duration;

use anyhow::Context;
use clap::{Args, Subcommand};
use wire::{
    AgentId, ClockMode, EStop, EStopAction, FormationSpec, Geometry, MissionReply, MissionRequest,
    MissionSpec, Prefix,
};

use crate::offline::Failure;

/// Where the coordinator is.
#[derive(Args, Debug, Clone)]
pub struct Remote {
    /// Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (the coordinator started with --listen).
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// Deployment prefix of the coordinator.
    #[arg(long)]
    pub prefix: Prefix,
    /// How long to wait for the reply; unanswered attempts are retried (1 s each) within it.
    #[arg(long, default_value_t = 5000)]
    pub timeout_ms: u64,
    /// How long one attempt waits for the reply before the command is sent again.
    #[arg(long, default_value_t = 1000)]
    pub attempt_ms: u64,
}

#[derive(Args, Debug)]
pub struct MissionArgs {
    #[command(subcommand)]
    action: Action,
}

#[derive(Subcommand, Debug)]
enum Action {
    /// Start a mission; refused (exit 2) with a reason when invalid.
    Start(StartArgs),
    /// Stop (abort) a mission.
    Stop {
        #[command(flatten)]
        remote: Remote,
        #[arg(long)]
        mission: u64,
    },
    /// Report a mission (default: the current or most recent one) and the roster.
    Status {
        #[command(flatten)]
        remote: Remote,
        #[arg(long)]
        mission: Option<u64>,
    },
    /// Change the formation and/or the leader of a running mission (a new epoch); a new leader
    /// that was a follower swaps places with the old leader.
    Reform(ReformArgs),
}

#[derive(Args, Debug)]
pub struct ReformArgs {
    #[command(flatten)]
    remote: Remote,
    #[arg(long)]
    mission: u64,
    /// New shape: line, v, column, ring, scenario (default: keep the current formation).
    #[arg(long)]
    shape: Option<String>,
    /// Spacing of the new shape (m).
    #[arg(long, default_value_t = 1.0, requires = "shape")]
    spacing: f64,
    /// Explicit geometry "d,rho,sigma" (m, rad, rad), one per follower; instead of --shape.
    #[arg(long = "geometry", value_parser = parse_geometry, conflicts_with = "shape")]
    geometries: Vec<Geometry>,
    /// New leader id: a live member of the mission (default: keep the current leader).
    #[arg(long)]
    leader: Option<AgentId>,
}

impl ReformArgs {
    fn to_request(&self) -> Result<MissionRequest, Failure> {
        let formation = match (&self.shape, self.geometries.is_empty()) {
            (Some(name), _) => Some(FormationSpec::Shape { name: name.clone(), spacing_m: self.spacing }),
            (None, false) => Some(FormationSpec::Explicit(self.geometries.clone())),
            (None, true) => None,
        };
        if formation.is_none() && self.leader.is_none() {
            return Err(Failure::Usage("give --shape, --geometry or --leader".into()));
        }
        Ok(MissionRequest::Reform { mission: self.mission, formation, leader: self.leader })
    }
}

#[derive(Args, Debug)]
pub struct StartArgs {
    #[command(flatten)]
    remote: Remote,
    #[command(flatten)]
    spec: SpecArgs,
}

/// A mission as flags.
#[derive(Args, Debug, Clone)]
pub struct SpecArgs {
    /// Named scenario: path1, path2, square, helix, eight.
    #[arg(long, default_value = "path1")]
    pub scenario: String,
    /// hinf, ibs or hinf-i.
    #[arg(long, default_value = "hinf")]
    pub controller: String,
    /// H-infinity attenuation level (> 1); default design when absent.
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Formation shape: scenario (the scenario's own geometry), line, v, column, ring.
    #[arg(long, default_value = "scenario")]
    pub formation: String,
    /// Spacing of a named shape (m).
    #[arg(long, default_value_t = 1.0)]
    pub spacing: f64,
    /// Explicit geometry "d,rho,sigma" (m, rad, rad), one per follower; overrides --formation.
    #[arg(long = "geometry", value_parser = parse_geometry)]
    pub geometries: Vec<Geometry>,
    /// Followers beyond the leader.
    #[arg(long, default_value_t = 3)]
    pub followers: u32,
    /// Preferred leader id (default: the lowest live id).
    #[arg(long)]
    pub leader: Option<AgentId>,
    /// realtime or lockstep.
    #[arg(long, default_value = "realtime", value_parser = parse_clock)]
    pub clock: ClockMode,
    /// Mission length (s); default: the scenario's own. Spelled as in `swarm sim`.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Named circumstance: nominal, disturbed, plus30, minus30, leader-only, mass20.
    #[arg(long, default_value = "nominal")]
    pub circumstance: String,
    /// State exchange period in 1 ms control steps (10 = 100 Hz).
    #[arg(long, default_value_t = 10)]
    pub publish_every: u32,
    /// hinf-i's disturbance-observer bandwidth L (rad/s), every axis; default 20.
    #[arg(long)]
    pub observer_rad_s: Option<f64>,
}

fn parse_geometry(s: &str) -> Result<Geometry, String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("{p:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match parts.as_slice() {
        [d_m, rho_rad, sigma_rad] => Ok(Geometry { d_m: *d_m, rho_rad: *rho_rad, sigma_rad: *sigma_rad }),
        _ => Err(format!("expected d,rho,sigma, got {s:?}")),
    }
}

fn parse_clock(s: &str) -> Result<ClockMode, String> {
    match s {
        "realtime" => Ok(ClockMode::Realtime),
        "lockstep" => Ok(ClockMode::Lockstep),
        other => Err(format!("unknown clock {other:?} (expected realtime or lockstep)")),
    }
}

impl SpecArgs {
    pub fn to_spec(&self) -> MissionSpec {
        let formation = if self.geometries.is_empty() {
            FormationSpec::Shape { name: self.formation.clone(), spacing_m: self.spacing }
        } else {
            FormationSpec::Explicit(self.geometries.clone())
        };
        MissionSpec {
            scenario: self.scenario.clone(),
            controller: self.controller.clone(),
            gamma: self.gamma,
            formation,
            followers: self.followers,
            leader: self.leader,
            clock: self.clock,
            duration_s: self.duration_s,
            circumstance: self.circumstance.clone(),
            publish_every_steps: self.publish_every,
            reference: None,
            weights: None,
            hinf_gains: None,
            ibs_gains: None,
            failsafe: None,
            observer_rad_s: self.observer_rad_s.map(|l| [l; 3]),
        }
    }
}

/// `swarm estop`: lands (or with `--cut` drops) every agent of the prefix, or the listed ones.
#[derive(Args, Debug)]
pub struct EStopArgs {
    #[command(flatten)]
    remote: Remote,
    /// Only these agents, e.g. `--ids 2,3` (default: every agent of the prefix).
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    ids: Vec<AgentId>,
    /// Cut the rotors instead of landing: the vehicles fall.
    #[arg(long)]
    cut: bool,
}

/// Publishes the e-stop straight on `swarm/{prefix}/estop`: the agents take it themselves, so
/// it works with the coordinator dead. Nothing answers: it is re-published until every agent
/// it is for shows in its state that it no longer flies (exit 1 naming those that did not
/// within `--timeout-ms`).
pub fn estop(args: EStopArgs) -> Result<(), Failure> {
    if args.ids.len() > EStop::MAX_AGENTS {
        return Err(Failure::Usage(format!("at most {} ids", EStop::MAX_AGENTS)));
    }
    let action = if args.cut { EStopAction::Cut } else { EStopAction::Land };
    let estop = EStop { agents: (!args.ids.is_empty()).then(|| args.ids.clone()), action };
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    let missing = runtime.block_on(async {
        let timeout = Duration::from_millis(args.remote.timeout_ms);
        let config = wire::session::client_config(&args.remote.connect).context("zenoh configuration")?;
        let session = tokio::time::timeout(timeout, wire::session::open(config))
            .await
            .context("could not reach the router in time")?
            .context("zenoh session")?;
        let missing = wire::session::estop_until_acknowledged(&session, &args.remote.prefix, &estop, timeout)
            .await
            .context("publishing the e-stop")?;
        let _ = session.close().await;
        anyhow::Ok(missing)
    });
    let missing = match missing {
        Ok(m) => m,
        Err(e) => return Err(Failure::Run(e)),
    };
    let whom = estop.agents.as_ref().map_or("every agent".to_owned(), |ids| {
        ids.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")
    });
    println!("e-stop ({action:?}) published on {} for {whom}", wire::Key::estop(&args.remote.prefix));
    if !missing.is_empty() {
        let ids: Vec<String> = missing.iter().map(ToString::to_string).collect();
        return Err(Failure::Run(anyhow::anyhow!(
            "no acknowledgement within {} ms from agent(s) {}",
            args.remote.timeout_ms,
            ids.join(", ")
        )));
    }
    println!("acknowledged by every agent it was for");
    Ok(())
}

/// Sends one request, retried until answered within `--timeout-ms`, and returns the reply.
pub async fn ask(remote: &Remote, request: &MissionRequest) -> anyhow::Result<MissionReply> {
    let config = wire::session::client_config(&remote.connect).context("zenoh configuration")?;
    let session = tokio::time::timeout(Duration::from_millis(remote.timeout_ms), wire::session::open(config))
        .await
        .context("could not reach the router in time")?
        .context("zenoh session")?;
    let total = Duration::from_millis(remote.timeout_ms);
    let retry =
        wire::session::Retry { attempt: total.min(Duration::from_millis(remote.attempt_ms.max(1))), total };
    let reply = wire::session::request_until_answered(&session, &remote.prefix, request, retry).await;
    let _ = session.close().await;
    Ok(reply?)
}

pub fn mission(args: MissionArgs) -> Result<(), Failure> {
    let (remote, request) = match args.action {
        Action::Start(a) => (a.remote, MissionRequest::Start(a.spec.to_spec())),
        Action::Stop { remote, mission } => (remote, MissionRequest::Stop { mission }),
        Action::Status { remote, mission } => (remote, MissionRequest::Status { mission }),
        Action::Reform(a) => {
            let request = a.to_request()?;
            (a.remote, request)
        }
    };
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    let reply = runtime.block_on(ask(&remote, &request))?;
    match reply {
        MissionReply::Refused { reason } => Err(Failure::Usage(format!("refused: {reason}"))),
        MissionReply::Accepted { mission, epoch, leader } => {
            println!("accepted: mission {mission}, epoch {epoch}, leader {leader}");
            Ok(())
        }
        MissionReply::Stopped { mission } => {
            println!("stopped: mission {mission}");
            Ok(())
        }
        MissionReply::Reformed { mission, epoch, leader } => {
            println!("reformed: mission {mission}, epoch {epoch}, leader {leader}");
            Ok(())
        }
        MissionReply::Status(r) => {
            let leader = r.leader.map_or("-".to_string(), |l| l.to_string());
            println!("mission {} {:?}, epoch {}, leader {leader}", r.mission, r.lifecycle, r.epoch);
            for a in r.agents {
                println!(
                    "  agent {:>4}  {:<10} {:<8} last seen {} ms ago",
                    a.agent,
                    format!("{:?}", a.role),
                    format!("{:?}", a.mode),
                    a.last_seen_ms
                );
            }
            Ok(())
        }
    }
}
