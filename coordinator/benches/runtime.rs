//! Runtime benchmark (issue 3), one run, one table: `cargo bench -p coordinator --bench runtime`.
//!
//! 1. Round trip of a state-sized payload through a zenoh router: raw zenoh pub/sub (callback
//!    echo) vs the project's leader -> follower path (outbox, publisher task, `net::follow`
//!    callback, `LeaderSlot`, stepping-thread wake-up), both ways, p50 / p99.
//! 2. Lockstep ticks/s for 1, 4, 16, 64 agent processes, exchanging every step and at 100 Hz.
//! 3. CPU per agent process in realtime at 100 Hz and 1 kHz exchange (1 + 3 agents, /proc).
//! 4. 100 agents at 100 Hz in realtime: CPU, missed deadlines, RSS of an agent and of the
//!    coordinator.
//!
//! The processes are the `agent` and `coordinator` binaries of this profile (built on demand).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use agent::link::{LeaderSlot, Outbox, Outgoing};
use agent::net::{follow, publish_loop, Publishers};
use wire::keys::Key;
use wire::{AgentId, AgentState, ClockMode, DecodeStats, Event, EventKind, FormationSpec, Health, Lifecycle, MissionReply, MissionRequest, MissionSpec, Mode, Prefix, Role};
use zenoh::{Session, Wait};

type Res<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

fn bin_dir() -> Res<PathBuf> {
    let dir = std::env::current_exe()?.parent().and_then(|d| d.parent()).ok_or("target dir")?.to_path_buf();
    let profile = if dir.ends_with("release") { "bench" } else { "dev" };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let ok = Command::new(cargo).args(["build", "--profile", profile, "--workspace", "--bins"]).status()?.success();
    if !ok {
        return Err("building the binaries failed".into());
    }
    Ok(dir)
}

fn free_port() -> Res<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

struct Procs(Vec<Child>);
impl Drop for Procs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn spawn(dir: &PathBuf, name: &str, args: &[String]) -> Res<Child> {
    Ok(Command::new(dir.join(name)).args(args).env("RUST_LOG", "error").stdin(Stdio::null()).stderr(Stdio::null()).spawn()?)
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

fn state(agent: u32, seq: u64) -> AgentState {
    AgentState {
        agent: AgentId(agent), mission: 1, seq, step: seq, time_s: seq as f64 * 1e-3, state: [0.5; 12], accel_mps2: [0.1; 3],
        yaw_rate_rad_s: 0.1, yaw_accel_rad_s2: 0.0, thrust_n: 4.9, torque_nm: [0.0; 3], mode: Mode::Flying,
        health: Health { decode_errors: 0, missed_deadlines: 0, leader_age_ms: Some(3) }, role: Role::Leader, epoch: 1, formation_error_m: Some(0.01),
    }
}

async fn client(endpoint: &str) -> Res<Session> {
    Ok(wire::session::open(wire::session::client_config(&[endpoint.to_owned()])?).await?)
}

/// Raw zenoh: A puts on ping, B's callback puts the same bytes on pong, A's callback reports.
async fn raw_rtt(endpoint: &str, n: usize) -> Res<Vec<f64>> {
    let (a, b) = (client(endpoint).await?, client(endpoint).await?);
    let pong_pub = b.declare_publisher("bench/raw/pong").express(true).await?;
    let _echo = b.declare_subscriber("bench/raw/ping").callback(move |s| { let _ = pong_pub.put(s.payload().clone()).wait(); }).await?;
    let (tx, rx) = mpsc::channel();
    let _back = a.declare_subscriber("bench/raw/pong").callback(move |_| { let _ = tx.send(Instant::now()); }).await?;
    let ping = a.declare_publisher("bench/raw/ping").express(true).await?;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let payload = wire::encode(&state(1, 0));
    let mut rtts = Vec::with_capacity(n);
    for _ in 0..n {
        let t0 = Instant::now();
        ping.put(payload.clone()).await?;
        let t1 = tokio::task::block_in_place(|| rx.recv_timeout(Duration::from_secs(1)))?;
        rtts.push((t1 - t0).as_secs_f64() * 1e6);
    }
    Ok(rtts)
}

/// The project's path both ways: a stepping-style thread hands an `AgentState` to its outbox,
/// the publisher task puts it, the other side's `follow` callback fills its `LeaderSlot`, and a
/// waiting thread wakes and answers the same way.
async fn project_rtt(endpoint: &str, n: usize) -> Res<Vec<f64>> {
    let prefix: Prefix = "bench-path".parse()?;
    let (a, b) = (client(endpoint).await?, client(endpoint).await?);
    let decode = Arc::new(DecodeStats::new());
    let mut sides = Vec::new();
    for (session, me, other) in [(a.clone(), 1u32, 2u32), (b.clone(), 2, 1)] {
        let slot = Arc::new(LeaderSlot::default());
        slot.follow(Some((AgentId(other), 1)));
        let sub = follow(&session, &prefix, AgentId(other), &slot, &decode).await?;
        let (outbox, rx) = Outbox::new(1024);
        let pubs = Publishers::declare(&session, &prefix, AgentId(me)).await?;
        let (s, p, sl, d) = (session.clone(), prefix.clone(), slot.clone(), decode.clone());
        tokio::spawn(async move { let _ = publish_loop(&s, &p, pubs, rx, sl, d, std::future::pending()).await; });
        sides.push((slot, outbox, sub));
    }
    let (b_slot, b_out, _b_sub) = sides.pop().ok_or("side")?;
    let (a_slot, a_out, _a_sub) = sides.pop().ok_or("side")?;
    let echo = std::thread::spawn(move || {
        for seq in 1..=n as u64 {
            if b_slot.wait_for(seq, seq, Duration::from_secs(2)).is_none() { return; }
            b_out.send(Outgoing::State(Box::new(state(2, seq))));
        }
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let rtts = tokio::task::spawn_blocking(move || {
        let mut rtts = Vec::with_capacity(n);
        for seq in 1..=n as u64 {
            let t0 = Instant::now();
            a_out.send(Outgoing::State(Box::new(state(1, seq))));
            if a_slot.wait_for(seq, seq, Duration::from_secs(2)).is_none() { break; }
            rtts.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        rtts
    }).await?;
    let _ = echo.join();
    Ok(rtts)
}

/// A deployment of a coordinator (router) and `agents` agent processes, plus a probe client.
struct Deployment { procs: Procs, probe: Session, prefix: Prefix, events: mpsc::Receiver<(Instant, Event)>, _sub: zenoh::pubsub::Subscriber<()> }

async fn deploy(dir: &PathBuf, tag: &str, agents: u32) -> Res<Deployment> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let prefix: Prefix = format!("bench-{tag}-{}", std::process::id()).parse()?;
    let mut procs = Procs(vec![spawn(dir, "coordinator", &["--prefix".into(), prefix.to_string(), "--listen".into(), endpoint.clone()])?]);
    for id in 1..=agents {
        procs.0.push(spawn(dir, "agent", &["--id".into(), id.to_string(), "--prefix".into(), prefix.to_string(), "--connect".into(), endpoint.clone()])?);
    }
    let probe = client(&endpoint).await?;
    let (tx, events) = mpsc::channel();
    let _sub = probe.declare_subscriber(Key::event(&prefix).to_keyexpr()?).callback(move |s| {
        if let Ok(e) = wire::decode::<Event>(&s.payload().to_bytes()) { let _ = tx.send((Instant::now(), e)); }
    }).await?;
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(MissionReply::Status(r)) = wire::session::request(&probe, &prefix, &MissionRequest::Status { mission: None }, Duration::from_millis(500)).await {
            if r.agents.len() >= agents as usize { break; }
        }
        if Instant::now() > deadline { return Err("agents did not join".into()); }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    Ok(Deployment { procs, probe, prefix, events, _sub })
}

impl Deployment {
    /// Runs a mission; returns (wall time Running -> Completed, completed metrics).
    async fn fly(&self, spec: MissionSpec) -> Res<(Duration, String)> {
        let mission = match wire::session::request(&self.probe, &self.prefix, &MissionRequest::Start(spec), Duration::from_secs(5)).await? {
            MissionReply::Accepted { mission, .. } => mission,
            other => return Err(format!("refused: {other:?}").into()),
        };
        let mut running = None;
        loop {
            let (at, e) = tokio::task::block_in_place(|| self.events.recv_timeout(Duration::from_secs(300)))?;
            if e.mission != mission { continue; }
            match e.kind {
                EventKind::MissionState(Lifecycle::Running) => running = Some(at),
                EventKind::Completed { metrics_json } => return Ok((at - running.unwrap_or(at), metrics_json)),
                EventKind::MissionState(Lifecycle::Aborted) => return Err("aborted".into()),
                _ => {}
            }
        }
    }
}

fn spec(followers: u32, clock: ClockMode, duration_s: f64, every: u32) -> MissionSpec {
    let formation = if followers > 8 { FormationSpec::Shape { name: "ring".into(), spacing_m: 10.0 } } else { FormationSpec::Shape { name: "scenario".into(), spacing_m: 1.0 } };
    MissionSpec { scenario: "path1".into(), controller: "hinf".into(), gamma: None, formation, followers, leader: None, clock, duration_s: Some(duration_s), circumstance: "nominal".into(), publish_every_steps: every, reference: None, weights: None, hinf_gains: None, ibs_gains: None }
}

/// utime + stime of a process (s) and its resident set (MB), from /proc.
fn usage(pid: u32) -> (f64, f64) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let ticks: f64 = fields.get(11).and_then(|u| u.parse::<f64>().ok()).unwrap_or(0.0) + fields.get(12).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let rss_kb: f64 = status.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    (ticks / 100.0, rss_kb / 1024.0)
}

async fn realtime_cpu(dir: &PathBuf, agents: u32, every: u32, duration_s: f64) -> Res<(f64, f64, f64, f64, f64)> {
    let d = deploy(dir, &format!("rt{agents}-{every}"), agents).await?;
    let before: Vec<f64> = d.procs.0.iter().map(|c| usage(c.id()).0).collect();
    let (wall, metrics) = d.fly(spec(agents - 1, ClockMode::Realtime, duration_s, every)).await?;
    let formation = serde_json::from_str::<serde_json::Value>(&metrics)?["formation_rmse_after_m"].as_f64().unwrap_or(f64::NAN);
    let after: Vec<(f64, f64)> = d.procs.0.iter().map(|c| usage(c.id())).collect();
    let per_agent: Vec<f64> = (1..after.len()).map(|i| (after[i].0 - before[i]) / wall.as_secs_f64() * 100.0).collect();
    let mean = per_agent.iter().sum::<f64>() / per_agent.len() as f64;
    let agent_rss = after[1..].iter().map(|a| a.1).fold(0.0, f64::max);
    Ok((mean, per_agent.iter().sum(), agent_rss, after[0].1, formation))
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Res<()> {
    let dir = bin_dir()?;
    let mut table = Vec::new();
    {
        let port = free_port()?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let router = wire::session::open(wire::session::router_config(&[endpoint.clone()], &[])?).await?;
        let mut raw = raw_rtt(&endpoint, 2000).await?;
        let mut path = project_rtt(&endpoint, 2000).await?;
        let (r50, r99, p50, p99) = (percentile(&mut raw, 0.5), percentile(&mut raw, 0.99), percentile(&mut path, 0.5), percentile(&mut path, 0.99));
        table.push(format!("| round trip, raw zenoh pub/sub ({} B) | p50 {r50:.0} us, p99 {r99:.0} us | |", wire::encode(&state(1, 0)).len()));
        table.push(format!("| round trip, leader -> follower path | p50 {p50:.0} us, p99 {p99:.0} us | {:.2}x / {:.2}x of raw (target 1.3x / 1.5x) |", p50 / r50, p99 / r99));
        let _ = router.close().await;
    }
    for n in [1u32, 4, 16, 64] {
        let d = deploy(&dir, &format!("ls{n}"), n).await?;
        for (every, duration_s) in [(1u32, if n >= 16 { 1.0 } else { 2.0 }), (10, if n >= 16 { 10.0 } else { 20.0 })] {
            let (wall, _) = d.fly(spec(n - 1, ClockMode::Lockstep, duration_s, every)).await?;
            let ticks = (duration_s * 1000.0 / f64::from(every)).ceil();
            let rt = duration_s / wall.as_secs_f64();
            table.push(format!("| lockstep, {n} agents, exchange every {every} step(s) | {:.0} ticks/s | {rt:.1}x real time |", ticks / wall.as_secs_f64()));
            eprintln!("{}", table.last().map_or("", |s| s.as_str()));
        }
        if n == 64 {
            let (_, rss) = usage(d.procs.0[0].id());
            table.push(format!("| coordinator RSS, 64 agents (after lockstep) | {rss:.1} MB | |"));
        }
    }
    for every in [10u32, 1] {
        let (mean, _, rss, _, formation) = realtime_cpu(&dir, 4, every, 15.0).await?;
        table.push(format!("| realtime CPU per agent, 1 + 3 agents, {} Hz exchange | {mean:.1} % of a core | agent RSS {rss:.1} MB, worst formation RMSE {:.1} mm |", 1000 / every, formation * 1e3));
        eprintln!("{}", table.last().map_or("", |s| s.as_str()));
    }
    let (mean, total, rss, coord_rss, formation) = realtime_cpu(&dir, 100, 10, 20.0).await?;
    table.push(format!("| realtime, 100 agents, 100 Hz exchange | {mean:.1} % per agent, {total:.0} % total (2 cores = 200 %) | worst formation RMSE after transient {:.1} mm |", formation * 1e3));
    table.push(format!("| RSS with 100 agents | agent {rss:.1} MB (max), coordinator {coord_rss:.1} MB | target 20 / 50 MB |"));
    println!("| measurement | result | note |\n|---|---|---|");
    for row in table {
        println!("{row}");
    }
    Ok(())
}
