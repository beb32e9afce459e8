//! Runtime benchmark (issue 3), one run, one table: `cargo bench -p coordinator --bench runtime`.
//!
//! 1. Round trip of a state-sized payload through a zenoh router: raw zenoh pub/sub (callback
//!    echo) vs the project's leader -> follower path (`net::Link` put from a stepping-style
//!    thread, decode into the `LeaderSlot`, answer through the other `Link`), p50 / p99; and
//!    the same with a stepping-thread wake-up on both sides, as a waiting lockstep follower.
//! 2. Lockstep control steps/s for 2, 4, 16, 64 agent processes (a mission needs a follower),
//!    exchanging every step and at 100 Hz.
//! 3. CPU per agent process in realtime at 100 Hz and 1 kHz exchange (1 + 3 agents, /proc).
//! 4. 100 agents at 100 Hz in realtime: CPU, missed deadlines, RSS of an agent and of the
//!    coordinator.
//!
//! The processes are the `agent` and `coordinator` binaries of this profile (built on demand).
//! `RUNTIME_BENCH=rtt,lockstep,realtime` (any subset) runs only those parts,
//! `LOCKSTEP_AGENTS=4,64` only those lockstep sizes, `LOCKSTEP_WINDOW_STEPS=N` sets the
//! coordinator's lockstep window. `RUNTIME_BENCH_LOGS=DIR` keeps each process's stderr (at
//! `RUST_LOG=info`) in `DIR/{n}-{name}.log` instead of discarding it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use agent::link::{Following, Outgoing, Sink, Waited, REALTIME_KEEP};
use agent::net::Link;
use agent::stepper::Inputs;
use wire::keys::Key;
use wire::{
    AgentId, AgentState, ClockMode, Event, EventKind, FormationSpec, Health, Lifecycle, MissionReply,
    MissionRequest, MissionSpec, Prefix,
};
use zenoh::{Session, Wait};

type Res<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

fn bin_dir() -> Res<PathBuf> {
    let dir = std::env::current_exe()?.parent().and_then(|d| d.parent()).ok_or("target dir")?.to_path_buf();
    let profile = if dir.ends_with("release") { "bench" } else { "dev" };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(cargo);
    // Variables cargo sets for this bench would make ring's build script rerun (it watches
    // CARGO_MANIFEST_DIR) and rebuild zenoh's TLS stack for nothing.
    let crate_env = |k: &str| {
        k.starts_with("CARGO_MANIFEST_")
            || k.starts_with("CARGO_PKG_")
            || k.starts_with("CARGO_CRATE_")
            || k == "OUT_DIR"
    };
    for (key, _) in std::env::vars().filter(|(k, _)| crate_env(k)) {
        build.env_remove(key);
    }
    let ok = build.args(["build", "--profile", profile, "--workspace", "--bins"]).status()?.success();
    if !ok {
        return Err("building the binaries failed".into());
    }
    Ok(dir)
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

fn spawn(dir: &Path, name: &str, args: &[String]) -> Res<Child> {
    let mut cmd = Command::new(dir.join(name));
    cmd.args(args).stdin(Stdio::null());
    match std::env::var_os("RUNTIME_BENCH_LOGS") {
        Some(logs) => {
            static SEQ: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
            let n = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let file = std::fs::File::create(Path::new(&logs).join(format!("{n:03}-{name}.log")))?;
            cmd.env("RUST_LOG", "info").stderr(file);
        }
        None => {
            cmd.env("RUST_LOG", "error").stderr(Stdio::null());
        }
    }
    Ok(cmd.spawn()?)
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

fn state(agent: u32, seq: u64) -> AgentState {
    AgentState {
        state: [0.5; 12],
        accel_mps2: [0.1; 3],
        yaw_rate_rad_s: 0.1,
        thrust_n: 4.9,
        health: Health { leader_age_ms: Some(3), ..Health::default() },
        formation_error_m: Some(0.01),
        ..AgentState::at_rest(AgentId(agent), 1, seq)
    }
}

async fn client(endpoint: &str) -> Res<Session> {
    Ok(wire::session::open(wire::session::client_config(&[endpoint.to_owned()])?).await?)
}

/// One side of a round-trip measurement: `n` round trips (us) per call, and what must stay
/// alive meanwhile (sessions, subscribers).
struct RoundTrips {
    round: Box<dyn FnMut(usize) -> Vec<f64> + Send>,
    _keep: Vec<Box<dyn std::any::Any + Send>>,
}

/// Raw zenoh: A puts on ping, B's callback puts the same bytes on pong, A's callback hands the
/// arrival to the measuring thread.
async fn raw_rtt(endpoint: &str) -> Res<RoundTrips> {
    let (a, b) = (client(endpoint).await?, client(endpoint).await?);
    let pong_pub = b.declare_publisher("bench/raw/pong").express(true).await?;
    let echo = b
        .declare_subscriber("bench/raw/ping")
        .callback(move |s| {
            let _ = pong_pub.put(s.payload().clone()).wait();
        })
        .await?;
    let (tx, rx) = mpsc::channel();
    let back = a
        .declare_subscriber("bench/raw/pong")
        .callback(move |_| {
            let _ = tx.send(Instant::now());
        })
        .await?;
    let ping = a.declare_publisher("bench/raw/ping").express(true).await?;
    let payload = wire::encode(&state(1, 0));
    let round = move |n: usize| {
        let mut rtts = Vec::with_capacity(n);
        for _ in 0..n {
            let t0 = Instant::now();
            if ping.put(payload.clone()).wait().is_err() {
                break;
            }
            let Ok(t1) = rx.recv_timeout(Duration::from_secs(1)) else { break };
            rtts.push((t1 - t0).as_secs_f64() * 1e6);
        }
        rtts
    };
    Ok(RoundTrips {
        round: Box::new(round),
        _keep: vec![Box::new(a), Box::new(b), Box::new(echo), Box::new(back)],
    })
}

/// How the far side of the project's round trip answers.
#[derive(Clone, Copy, PartialEq)]
enum Echo {
    /// From its follow callback, right after the sample is in its `LeaderSlot` (the realtime
    /// path: the control loop reads the slot on its own clock, nothing waits for the sample).
    InCallback,
    /// From a stepping-style thread woken by the sample (a lockstep follower waiting).
    FromThread,
}

fn following(leader: u32) -> Option<Following> {
    Some(Following { leader: AgentId(leader), mission: 1, epoch: 1, keep: REALTIME_KEEP, backfill: false })
}

/// The project's path both ways: a stepping-style thread publishes an `AgentState` through
/// its `Link`, the far side decodes it into its `LeaderSlot` and answers through its own
/// `Link` (see [`Echo`]); the first thread waits on its slot for the answer.
async fn project_rtt(endpoint: &str, echo: Echo) -> Res<RoundTrips> {
    let prefix: Prefix = format!("bench-path-{}", echo as u8).parse()?;
    let (a, b) = (client(endpoint).await?, client(endpoint).await?);
    let (a_inputs, b_inputs) = (Inputs::new(AgentId(1)), Inputs::new(AgentId(2)));
    let (a_slot, b_slot, decode) = (a_inputs.slot.clone(), b_inputs.slot.clone(), b_inputs.decode.clone());
    let mut a_link = Link::declare(&a, &prefix, AgentId(1), &a_inputs).await?;
    a_link.send(Outgoing::Follow(following(2)));
    let mut b_link = Link::declare(&b, &prefix, AgentId(2), &b_inputs).await?;
    let mut keep: Vec<Box<dyn std::any::Any + Send>> = vec![Box::new(a), Box::new(b.clone())];
    match echo {
        Echo::InCallback => {
            b_slot.follow(following(1));
            let (slot, stats, link) = (b_slot.clone(), decode.clone(), std::sync::Mutex::new(b_link));
            keep.push(Box::new(
                b.declare_subscriber(Key::state(&prefix, AgentId(1)).to_keyexpr()?)
                    .callback(move |s| {
                        if let Some(state) =
                            stats.decode::<AgentState>(s.key_expr().as_str(), &s.payload().to_bytes())
                        {
                            slot.offer(&state, Instant::now());
                            if let Ok(mut link) = link.lock() {
                                link.send(Outgoing::State {
                                    state: Box::new(self::state(2, state.step)),
                                    reliable: false,
                                });
                            }
                        }
                    })
                    .await?,
            ));
        }
        Echo::FromThread => {
            b_link.send(Outgoing::Follow(following(1)));
            // Answers until nothing comes for 2 s (the measurement is over).
            std::thread::spawn(move || {
                for seq in 1.. {
                    if !matches!(b_slot.wait_for(seq, seq, Duration::from_secs(2)), Waited::Ready(_)) {
                        return;
                    }
                    b_link.send(Outgoing::State { state: Box::new(state(2, seq)), reliable: false });
                }
            });
        }
    }
    let mut seq = 0;
    let round = move |n: usize| {
        let mut rtts = Vec::with_capacity(n);
        for _ in 0..n {
            seq += 1;
            let t0 = Instant::now();
            a_link.send(Outgoing::State { state: Box::new(state(1, seq)), reliable: false });
            if !matches!(a_slot.wait_for(seq, seq, Duration::from_secs(2)), Waited::Ready(_)) {
                break;
            }
            rtts.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        rtts
    };
    Ok(RoundTrips { round: Box::new(round), _keep: keep })
}

/// Raw, project and woken round trips, interleaved in rounds so that all three see the same
/// machine load.
async fn round_trips(endpoint: &str) -> Res<[Vec<f64>; 3]> {
    let mut sides = [
        raw_rtt(endpoint).await?,
        project_rtt(endpoint, Echo::InCallback).await?,
        project_rtt(endpoint, Echo::FromThread).await?,
    ];
    tokio::time::sleep(Duration::from_millis(300)).await;
    tokio::task::spawn_blocking(move || {
        let mut all: [Vec<f64>; 3] = Default::default();
        for _ in 0..20 {
            for (side, out) in sides.iter_mut().zip(all.iter_mut()) {
                out.extend((side.round)(250));
            }
        }
        all
    })
    .await
    .map_err(Into::into)
}

/// A deployment of a coordinator (router) and `agents` agent processes, plus a probe client.
struct Deployment {
    procs: Procs,
    probe: Session,
    prefix: Prefix,
    events: mpsc::Receiver<(Instant, Event)>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

async fn deploy(dir: &Path, tag: &str, agents: u32) -> Res<Deployment> {
    let endpoint = format!("tcp/127.0.0.1:{}", wire::session::free_port()?);
    let prefix: Prefix = format!("bench-{tag}-{}", std::process::id()).parse()?;
    let mut args = wire::launch::coordinator_args(&prefix, &endpoint);
    if let Ok(w) = std::env::var("LOCKSTEP_WINDOW_STEPS") {
        args.extend(["--lockstep-window-steps".into(), w]);
    }
    let mut procs = Procs(vec![spawn(dir, "coordinator", &args)?]);
    for id in 1..=agents {
        procs.0.push(spawn(dir, "agent", &wire::launch::agent_args(wire::AgentId(id), &prefix, &endpoint))?);
    }
    let probe = client(&endpoint).await?;
    let (tx, events) = mpsc::channel();
    let _sub = probe
        .declare_subscriber(Key::event(&prefix).to_keyexpr()?)
        .callback(move |s| {
            if let Ok(e) = wire::decode::<Event>(&s.payload().to_bytes()) {
                let _ = tx.send((Instant::now(), e));
            }
        })
        .await?;
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(MissionReply::Status(r)) = wire::session::request(
            &probe,
            &prefix,
            &MissionRequest::Status { mission: None },
            Duration::from_millis(500),
        )
        .await
        {
            if r.agents.len() >= agents as usize {
                break;
            }
        }
        if Instant::now() > deadline {
            return Err("agents did not join".into());
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    Ok(Deployment { procs, probe, prefix, events, _sub })
}

impl Deployment {
    /// Runs a mission; returns (wall time Running -> Completed, completed metrics).
    async fn fly(&self, spec: MissionSpec) -> Res<(Duration, String)> {
        let mission = match wire::session::request(
            &self.probe,
            &self.prefix,
            &MissionRequest::Start(spec),
            Duration::from_secs(5),
        )
        .await?
        {
            MissionReply::Accepted { mission, .. } => mission,
            other => return Err(format!("refused: {other:?}").into()),
        };
        let mut running = None;
        loop {
            let (at, e) = tokio::task::block_in_place(|| self.events.recv_timeout(Duration::from_secs(300)))?;
            if e.mission != mission {
                continue;
            }
            match e.kind {
                EventKind::MissionState(Lifecycle::Running) => running = Some(at),
                EventKind::Completed { metrics_json } => {
                    return Ok((at - running.unwrap_or(at), metrics_json))
                }
                EventKind::MissionState(Lifecycle::Aborted) => return Err("aborted".into()),
                _ => {}
            }
        }
    }
}

fn spec(followers: u32, clock: ClockMode, duration_s: f64, every: u32) -> MissionSpec {
    let formation = if followers > 8 {
        FormationSpec::Shape { name: "ring".into(), spacing_m: 10.0 }
    } else {
        FormationSpec::Shape { name: "scenario".into(), spacing_m: 1.0 }
    };
    MissionSpec {
        scenario: "path1".into(),
        controller: "hinf".into(),
        gamma: None,
        formation,
        followers,
        leader: None,
        clock,
        duration_s: Some(duration_s),
        circumstance: "nominal".into(),
        publish_every_steps: every,
        reference: None,
        weights: None,
        hinf_gains: None,
        ibs_gains: None,
        failsafe: None,
        observer_rad_s: None,
    }
}

/// utime + stime of a process (s) and its resident set (MB), from /proc.
fn usage(pid: u32) -> (f64, f64) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let ticks: f64 = fields.get(11).and_then(|u| u.parse::<f64>().ok()).unwrap_or(0.0)
        + fields.get(12).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let rss_kb: f64 = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    (ticks / 100.0, rss_kb / 1024.0)
}

async fn realtime_cpu(
    dir: &Path,
    agents: u32,
    every: u32,
    duration_s: f64,
) -> Res<(f64, f64, f64, f64, f64)> {
    let d = deploy(dir, &format!("rt{agents}-{every}"), agents).await?;
    let before: Vec<f64> = d.procs.0.iter().map(|c| usage(c.id()).0).collect();
    let (wall, metrics) = d.fly(spec(agents - 1, ClockMode::Realtime, duration_s, every)).await?;
    let formation = serde_json::from_str::<serde_json::Value>(&metrics)?["formation_rmse_after_m"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let after: Vec<(f64, f64)> = d.procs.0.iter().map(|c| usage(c.id())).collect();
    let per_agent: Vec<f64> =
        (1..after.len()).map(|i| (after[i].0 - before[i]) / wall.as_secs_f64() * 100.0).collect();
    let mean = per_agent.iter().sum::<f64>() / per_agent.len() as f64;
    let agent_rss = after[1..].iter().map(|a| a.1).fold(0.0, f64::max);
    Ok((mean, per_agent.iter().sum(), agent_rss, after[0].1, formation))
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Res<()> {
    let dir = bin_dir()?;
    let parts = std::env::var("RUNTIME_BENCH").unwrap_or_else(|_| "rtt,lockstep,realtime".into());
    let mut table = Vec::new();
    if parts.contains("rtt") {
        let port = wire::session::free_port()?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let router =
            wire::session::open(wire::session::router_config(std::slice::from_ref(&endpoint), &[])?).await?;
        let [mut raw, mut path, mut woken] = round_trips(&endpoint).await?;
        let (r50, r99) = (percentile(&mut raw, 0.5), percentile(&mut raw, 0.99));
        table.push(format!(
            "| round trip, raw zenoh pub/sub ({} B) | p50 {r50:.0} us, p99 {r99:.0} us | |",
            wire::encode(&state(1, 0)).len()
        ));
        let (p50, p99) = (percentile(&mut path, 0.5), percentile(&mut path, 0.99));
        table.push(format!(
            "| round trip, leader -> follower path (realtime: into the slot) | p50 {p50:.0} us, p99 {p99:.0} us \
             | {:.2}x / {:.2}x of raw (target 1.3x / 1.5x) |",
            p50 / r50,
            p99 / r99
        ));
        let (w50, w99) = (percentile(&mut woken, 0.5), percentile(&mut woken, 0.99));
        table.push(format!(
            "| round trip, with a stepping-thread wake-up on both sides (lockstep wait) \
             | p50 {w50:.0} us, p99 {w99:.0} us | {:.2}x / {:.2}x of raw |",
            w50 / r50,
            w99 / r99
        ));
        let _ = router.close().await;
    }
    let sizes = std::env::var("LOCKSTEP_AGENTS").unwrap_or_else(|_| "2,4,16,64".into());
    for n in sizes.split(',').filter_map(|n| n.parse::<u32>().ok()).filter(|_| parts.contains("lockstep")) {
        let d = deploy(&dir, &format!("ls{n}"), n).await?;
        // Longer than the 10 s transient, so the formation error is measured.
        for (every, duration_s) in [(1u32, 15.0), (10, 20.0)] {
            let (wall, metrics) = d.fly(spec(n - 1, ClockMode::Lockstep, duration_s, every)).await?;
            let formation = serde_json::from_str::<serde_json::Value>(&metrics)?["formation_rmse_after_m"]
                .as_f64()
                .unwrap_or(f64::NAN);
            let steps_per_s = duration_s * 1000.0 / wall.as_secs_f64();
            let rt = duration_s / wall.as_secs_f64();
            table.push(format!(
                "| lockstep, {n} agents, exchange every {every} step(s) \
                 | {steps_per_s:.0} steps/s, {:.0} agent-steps/s | {rt:.1}x real time, formation RMSE {:.1} um |",
                steps_per_s * f64::from(n),
                formation * 1e6
            ));
            eprintln!("{}", table.last().map_or("", |s| s.as_str()));
        }
        if n == 64 {
            let (_, rss) = usage(d.procs.0[0].id());
            let agent_rss = d.procs.0[1..].iter().map(|c| usage(c.id()).1).fold(0.0, f64::max);
            table.push(format!("| RSS after lockstep, 64 agents | coordinator {rss:.1} MB, agent {agent_rss:.1} MB (max) | |"));
        }
    }
    if !parts.contains("realtime") {
        return print_table(table);
    }
    for every in [10u32, 1] {
        let (mean, _, rss, _, formation) = realtime_cpu(&dir, 4, every, 15.0).await?;
        table.push(format!(
            "| realtime CPU per agent, 1 + 3 agents, {} Hz exchange | {mean:.1} % of a core \
             | agent RSS {rss:.1} MB, worst formation RMSE {:.1} um |",
            1000 / every,
            formation * 1e6
        ));
        eprintln!("{}", table.last().map_or("", |s| s.as_str()));
    }
    let (mean, total, rss, coord_rss, formation) = realtime_cpu(&dir, 100, 10, 20.0).await?;
    table.push(format!(
        "| realtime, 100 agents, 100 Hz exchange | {mean:.1} % per agent, {total:.0} % total (2 cores = 200 %) \
         | worst formation RMSE after transient {:.1} um |",
        formation * 1e6
    ));
    table.push(format!("| RSS with 100 agents | agent {rss:.1} MB (max), coordinator {coord_rss:.1} MB | target 20 / 50 MB |"));
    print_table(table)
}

fn print_table(table: Vec<String>) -> Res<()> {
    println!("| measurement | result | note |\n|---|---|---|");
    for row in table {
        println!("{row}");
    }
    Ok(())
}
