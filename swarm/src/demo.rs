//! `swarm demo`: the whole system on loopback in one command.
//!
//! Process layout: one `coordinator` process that is also the zenoh router (listening on
//! `127.0.0.1:<free port>`), and one `agent` process per quadrotor (a leader and N followers),
//! each with its own zenoh client session. The binaries are the siblings of this executable.
//! This process connects as one more client, starts the mission and prints progress.
//!
//! The `web` service (mission API and dashboard) listens on `--web-listen` ([`WEB_LISTEN`] by
//! default). After the mission everything stays up, so more missions can be started from the
//! dashboard, until Ctrl-C; `--exit-when-done` exits after the mission instead (scripts). To add
//! another service, add an entry to [`Deployment::services`].

use std::collections::BTreeMap;
use std::net::{SocketAddr, TcpListener};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::Args;
use wire::keys::Pattern;
use wire::{
    launch, AgentId, AgentState, DecodeStats, Event, EventKind, MissionReply, MissionRequest, Prefix,
};

use crate::offline::Failure;
use crate::remote::{Remote, SpecArgs};
use crate::watch::event_line;

/// Fly path1 with H-infinity in realtime on loopback: one coordinator process (also the zenoh
/// router, on 127.0.0.1 at a free port) and one agent process per quadrotor, started from the
/// binaries next to this one; prints progress and the final metrics.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Router port on 127.0.0.1 (0: pick a free one).
    #[arg(long, default_value_t = 0)]
    port: u16,
    /// Where the web service (mission API and dashboard) listens.
    #[arg(long, default_value = WEB_LISTEN)]
    web_listen: SocketAddr,
    /// Exit once the mission is over instead of keeping the dashboard up until Ctrl-C.
    #[arg(long)]
    exit_when_done: bool,
    #[command(flatten)]
    spec: SpecArgs,
}

/// Where the demo's web service (mission API and dashboard) listens.
pub const WEB_LISTEN: &str = "127.0.0.1:8080";

/// One child process of the demo.
pub struct Service {
    pub name: String,
    pub binary: &'static str,
    pub args: Vec<String>,
}

/// The demo's processes; killed when dropped.
pub struct Deployment {
    pub endpoint: String,
    pub prefix: Prefix,
    children: Vec<(String, Child)>,
}

impl Deployment {
    /// What the demo starts, in order: the coordinator (router) first, then the agents.
    pub fn services(endpoint: &str, prefix: &Prefix, agents: u32, web_listen: SocketAddr) -> Vec<Service> {
        let mut services = vec![Service {
            name: "coordinator".into(),
            binary: "coordinator",
            args: launch::coordinator_args(prefix, endpoint),
        }];
        services.extend((1..=agents).map(|id| Service {
            name: format!("agent {id}"),
            binary: "agent",
            args: launch::agent_args(AgentId(id), prefix, endpoint),
        }));
        services.push(Service {
            name: "web".into(),
            binary: "web",
            args: launch::web_args(prefix, endpoint, &web_listen.to_string()),
        });
        services
    }

    pub fn start(port: u16, agents: u32, web_listen: SocketAddr) -> anyhow::Result<Self> {
        // Said here, before anything starts: the web process would only log it and exit.
        if let Err(error) = TcpListener::bind(web_listen) {
            bail!(
                "the dashboard's address {web_listen} is not free ({error}): is another `swarm demo` \
                 running? Pass --web-listen with another address, e.g. --web-listen 127.0.0.1:8081"
            );
        }
        let port = if port == 0 { wire::session::free_port().context("binding a free port")? } else { port };
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let prefix: Prefix = format!("demo-{}", std::process::id()).parse().context("prefix")?;
        let dir = std::env::current_exe()
            .context("current executable")?
            .parent()
            .map(PathBuf::from)
            .context("executable directory")?;
        let mut deployment =
            Self { endpoint: endpoint.clone(), prefix: prefix.clone(), children: Vec::new() };
        println!("open demo: no credentials or access control on {endpoint} (loopback only; README: secure deployment)");
        for service in Self::services(&endpoint, &prefix, agents, web_listen) {
            let path = dir.join(service.binary);
            if !path.exists() && service.binary == "web" {
                println!(
                    "no dashboard: {} not found next to swarm (`cargo build --bins` builds it)",
                    path.display()
                );
                continue;
            }
            if !path.exists() {
                bail!("{} not found next to swarm; build it with `cargo build --bins`", path.display());
            }
            let child = Command::new(&path)
                .args(&service.args)
                .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()))
                .stdin(Stdio::null())
                .spawn()
                .with_context(|| format!("starting {}", service.name))?;
            println!("started {} (pid {})", service.name, child.id());
            if service.binary == "web" {
                println!("dashboard: http://{web_listen}/");
            }
            deployment.children.push((service.name, child));
        }
        Ok(deployment)
    }
}

impl Drop for Deployment {
    fn drop(&mut self) {
        for (name, child) in self.children.iter_mut().rev() {
            if let Err(error) = child.kill().and_then(|()| child.wait().map(drop)) {
                eprintln!("stopping {name}: {error}");
            }
        }
    }
}

async fn demo_async(args: DemoArgs) -> anyhow::Result<()> {
    let spec = args.spec.to_spec();
    let deployment = Deployment::start(args.port, spec.followers + 1, args.web_listen)?;
    let remote = Remote {
        connect: vec![deployment.endpoint.clone()],
        prefix: deployment.prefix.clone(),
        timeout_ms: 2000,
        attempt_ms: 1000,
    };
    let session = wire::session::open(wire::session::client_config(&remote.connect)?).await?;
    let latest: Arc<Mutex<BTreeMap<u32, AgentState>>> = Arc::default();
    let stats = Arc::new(DecodeStats::new());
    let (l, st) = (latest.clone(), stats.clone());
    let _states = session
        .declare_subscriber(Pattern::States { prefix: remote.prefix.clone() }.to_keyexpr()?)
        .callback(move |s| {
            if let Some(state) = st.decode::<AgentState>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                l.lock().unwrap_or_else(std::sync::PoisonError::into_inner).insert(state.agent.get(), state);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe: {e}"))?;
    let (tx, mut events) = tokio::sync::mpsc::unbounded_channel();
    let st = stats.clone();
    let _events = session
        .declare_subscriber(Pattern::Events { prefix: remote.prefix.clone() }.to_keyexpr()?)
        .callback(move |s| {
            if let Some(e) = st.decode::<Event>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                let _ = tx.send(e);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe: {e}"))?;

    // Wait until every agent is in the roster, then start.
    let need = spec.followers as usize + 1;
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Ok(MissionReply::Status(r)) =
            crate::remote::ask(&remote, &MissionRequest::Status { mission: None }).await
        {
            if r.agents.len() >= need {
                break;
            }
        }
        if Instant::now() > deadline {
            bail!("the agents did not all join within 20 s");
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    match crate::remote::ask(&remote, &MissionRequest::Start(spec.clone())).await? {
        MissionReply::Accepted { mission, leader, .. } => {
            println!("mission {mission} accepted, leader {leader}")
        }
        MissionReply::Refused { reason } => bail!("mission refused: {reason}"),
        other => bail!("unexpected reply {other:?}"),
    }
    let mut progress = tokio::time::interval(Duration::from_secs(2));
    let limit = tokio::time::sleep(Duration::from_secs_f64(spec.duration_s.unwrap_or(160.0) + 60.0));
    tokio::pin!(limit);
    let interrupted = wire::session::terminated();
    tokio::pin!(interrupted);
    loop {
        tokio::select! {
            Some(e) = events.recv() => {
                println!("{}", event_line(&e));
                match e.kind {
                    EventKind::Completed { metrics_json } => {
                        print_metrics(&metrics_json);
                        break;
                    }
                    EventKind::MissionState(wire::Lifecycle::Aborted) => bail!("mission aborted"),
                    _ => {}
                }
            }
            _ = progress.tick() => {
                let latest = latest.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                let line: Vec<String> = latest.values().map(|s| match s.formation_error_m {
                    Some(e) => format!("{} {:?} err {:.3} m", s.agent, s.mode, e),
                    None => format!("{} {:?} {:?}", s.agent, s.role, s.mode),
                }).collect();
                let t = latest.values().map(|s| s.time_s).fold(0.0, f64::max);
                println!("t {t:>6.1} s | {}", line.join(" | "));
            }
            () = &mut limit => bail!("the mission did not complete in time"),
            () = &mut interrupted => bail!("interrupted"),
        }
    }
    if !args.exit_when_done {
        println!(
            "mission over; the dashboard stays up at http://{}/ to start more missions. Ctrl-C stops everything.",
            args.web_listen
        );
        interrupted.await;
    }
    let _ = session.close().await;
    drop(deployment);
    Ok(())
}

fn print_metrics(json: &str) {
    match serde_json::from_str::<serde_json::Value>(json).and_then(|v| serde_json::to_string_pretty(&v)) {
        Ok(pretty) => println!("final metrics:\n{pretty}"),
        Err(_) => println!("final metrics: {json}"),
    }
}

pub fn demo(args: DemoArgs) -> Result<(), Failure> {
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    Ok(runtime.block_on(demo_async(args))?)
}
