//! Recording benchmark (issue 14), one run, one table. The dev build is what CI compiles, so:
//! `cargo build --workspace --bins --tests --benches`, then run `target/debug/deps/record_replay-*`
//! (the bench binary of this file); `cargo bench -p swarm --bench record_replay` builds it in release.
//!
//! 1. `load`: a synthetic publisher (this process, also the zenoh router) sends 100 agents'
//!    states at 100 Hz for [`LOAD_S`] s to a `swarm record` process; its CPU time (from
//!    /proc/PID/stat, after a warm-up) per second of wall time, its peak resident memory
//!    (VmHWM), what it dropped, and the file; once per chunk compression.
//! 2. `mission`: a lockstep 160 s path1 mission, leader + 3 followers publishing at 100 Hz
//!    (coordinator and agent processes), recorded by `swarm record --mission next`: the file
//!    size; then `swarm replay --speed 100` of that file into a fresh prefix: wall time against
//!    the recording's span / 100, and every state received.
//!
//! `RECORDING_BENCH=load,mission` (any subset) runs only those parts;
//! `RECORDING_COMPRESSIONS=zstd,lz4,none` the chunk compressions `load` compares (default
//! zstd and lz4); `RECORDING_KEEP=1` keeps the files.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use wire::keys::Key;
use wire::{
    AgentId, AgentState, ClockMode, FormationSpec, Health, MissionReply, MissionRequest, MissionSpec, Mode,
    Prefix, Role,
};

type Res<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

/// Seconds of synthetic load.
const LOAD_S: f64 = 20.0;
/// CPU is measured after this warm-up.
const WARM_UP_S: f64 = 5.0;
const AGENTS: u32 = 100;
const RATE_HZ: f64 = 100.0;

/// The directory of this profile's binaries (`target/debug` for `target/debug/deps/x`).
fn bin_dir() -> Res<PathBuf> {
    let exe = std::env::current_exe()?;
    Ok(exe.parent().and_then(|d| d.parent()).ok_or("target dir")?.to_path_buf())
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

fn spawn(dir: &Path, binary: &str, args: &[String]) -> Res<Child> {
    Ok(Command::new(dir.join(binary))
        .args(args)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()?)
}

/// utime + stime of `pid` in seconds (clock ticks of 1/100 s, Linux's USER_HZ).
fn cpu_s(pid: u32) -> Res<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    let after = stat.rsplit_once(')').ok_or("stat")?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: u64 = fields[11].parse::<u64>()? + fields[12].parse::<u64>()?;
    Ok(ticks as f64 / 100.0)
}

/// A line of /proc/PID/status in MB (`VmHWM`, `VmRSS`).
fn status_mb(pid: u32, field: &str) -> Res<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let line = status.lines().find(|l| l.starts_with(field)).ok_or("status field")?;
    let kb: f64 = line.split_whitespace().nth(1).ok_or("value")?.parse()?;
    Ok(kb / 1024.0)
}

fn sigterm(pid: u32) -> Res<()> {
    Command::new("kill").args(["-TERM", &pid.to_string()]).status()?;
    Ok(())
}

fn state(agent: u32, seq: u64, t_s: f64) -> AgentState {
    let (s, c) = (t_s * 0.3 + f64::from(agent)).sin_cos();
    let mut x = [0.0; 12];
    (x[0], x[1], x[2], x[3], x[4], x[8]) =
        (5.0 * c + f64::from(agent), 5.0 * s, 1.0 + 0.1 * t_s, -1.5 * s, 1.5 * c, 0.01 * t_s);
    AgentState {
        agent: AgentId(agent),
        mission: 1,
        seq,
        step: seq * 10,
        time_s: t_s,
        state: x,
        accel_mps2: [-0.45 * c, -0.45 * s, 0.0],
        yaw_rate_rad_s: 0.01,
        yaw_accel_rad_s2: 0.0,
        thrust_n: 4.9 + 0.01 * s,
        torque_nm: [1e-3 * s, -1e-3 * c, 0.0],
        mode: Mode::Flying,
        health: Health { leader_age_ms: (agent > 1).then_some(10), ..Health::default() },
        role: if agent == 1 { Role::Leader } else { Role::Follower },
        epoch: 1,
        formation_error_m: (agent > 1).then_some(0.01 * c.abs()),
    }
}

async fn until_matched(session: &zenoh::Session, key: &str) -> Res<()> {
    let publisher = session.declare_publisher(key.to_owned()).await?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while !publisher.matching_status().await?.matching() {
        if Instant::now() > deadline {
            return Err(format!("nobody subscribed {key}").into());
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    Ok(())
}

async fn load(dir: &Path, tmp: &Path, compression: &str) -> Res<()> {
    let port = wire::session::free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let router =
        wire::session::open(wire::session::router_config(std::slice::from_ref(&endpoint), &[])?).await?;
    let prefix: Prefix = format!("bench-rec-{}", std::process::id()).parse()?;
    let file = tmp.join(format!("load-{compression}.mcap"));
    let out = file.to_string_lossy();
    let args = [
        "record",
        "--connect",
        &endpoint,
        "--prefix",
        prefix.as_str(),
        "--out",
        &out,
        "--compression",
        compression,
    ];
    let mut procs = Procs(vec![spawn(dir, "swarm", &args.map(String::from))?]);
    let pid = procs.0[0].id();
    until_matched(&router, &format!("swarm/{prefix}/bench-probe")).await?;
    let mut publishers = Vec::new();
    for id in 1..=AGENTS {
        publishers.push(router.declare_publisher(Key::state(&prefix, AgentId(id)).to_keyexpr()?).await?);
    }
    let sent = Arc::new(AtomicU64::new(0));
    let started = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / RATE_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut seq = 0u64;
    let mut warm: Option<(Instant, f64)> = None;
    while started.elapsed().as_secs_f64() < LOAD_S {
        tick.tick().await;
        let t_s = seq as f64 / RATE_HZ;
        for (i, p) in publishers.iter().enumerate() {
            p.put(wire::encode(&state(i as u32 + 1, seq, t_s))).await?;
            sent.fetch_add(1, Ordering::Relaxed);
        }
        seq += 1;
        if warm.is_none() && started.elapsed().as_secs_f64() >= WARM_UP_S {
            warm = Some((Instant::now(), cpu_s(pid)?));
        }
    }
    let (since, cpu0) = warm.ok_or("no warm-up")?;
    let cpu = (cpu_s(pid)? - cpu0) / since.elapsed().as_secs_f64();
    let (hwm, rss) = (status_mb(pid, "VmHWM:")?, status_mb(pid, "VmRSS:")?);
    sigterm(pid)?;
    let child = procs.0.remove(0);
    let out = child.wait_with_output()?;
    let summary = String::from_utf8_lossy(&out.stdout);
    let size = std::fs::metadata(&file)?.len() as f64 / 1e6;
    let messages =
        recording::mcap::McapReader::new(std::io::BufReader::new(std::fs::File::open(&file)?))?.count();
    let (cpu_pct, sent) = (cpu * 100.0, sent.load(Ordering::Relaxed));
    println!(
        "| recorder ({compression}), {AGENTS} agents x {RATE_HZ} Hz for {LOAD_S} s \
         | CPU {cpu_pct:.1} % of one core (after {WARM_UP_S} s) | peak RSS {hwm:.1} MB (now {rss:.1} MB) \
         | {sent} states sent | file {size:.2} MB, {messages} messages |"
    );
    println!("recorder said: {}", summary.trim());
    if std::env::var_os("RECORDING_KEEP").is_none() {
        let _ = std::fs::remove_file(&file);
    }
    let _ = router.close().await;
    Ok(())
}

async fn mission(dir: &Path, tmp: &Path) -> Res<()> {
    let port = wire::session::free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let prefix: Prefix = format!("bench-mission-{}", std::process::id()).parse()?;
    let p = prefix.to_string();
    let mut procs =
        Procs(vec![spawn(dir, "coordinator", &["--prefix", &p, "--listen", &endpoint].map(String::from))?]);
    for id in 1..=4 {
        let args = ["--id", &id.to_string(), "--prefix", &p, "--connect", &endpoint].map(String::from);
        procs.0.push(spawn(dir, "agent", &args)?);
    }
    let file = tmp.join("mission.mcap");
    let args = [
        "record",
        "--connect",
        &endpoint,
        "--prefix",
        &p,
        "--out",
        &file.to_string_lossy(),
        "--mission",
        "next",
        "--linger-ms",
        "0",
    ];
    let recorder = spawn(dir, "swarm", &args.map(String::from))?;
    let session = wire::session::open(wire::session::client_config(std::slice::from_ref(&endpoint))?).await?;
    until_matched(&session, &format!("swarm/{p}/bench-probe")).await?;
    let ask = |r: MissionRequest| {
        let (session, prefix) = (&session, &prefix);
        async move { wire::session::request(session, prefix, &r, Duration::from_secs(2)).await }
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(MissionReply::Status(s)) = ask(MissionRequest::Status { mission: None }).await {
            if s.agents.len() >= 4 {
                break;
            }
        }
        if Instant::now() > deadline {
            return Err("the agents did not join".into());
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let spec = MissionSpec {
        scenario: "path1".into(),
        controller: "hinf".into(),
        gamma: None,
        formation: FormationSpec::Shape { name: "scenario".into(), spacing_m: 1.0 },
        followers: 3,
        leader: None,
        clock: ClockMode::Lockstep,
        duration_s: Some(160.0),
        circumstance: "nominal".into(),
        publish_every_steps: 10,
        reference: None,
        weights: None,
        hinf_gains: None,
        ibs_gains: None,
        failsafe: None,
        observer_rad_s: None,
    };
    let started = Instant::now();
    match ask(MissionRequest::Start(spec)).await? {
        MissionReply::Accepted { .. } => {}
        other => return Err(format!("not accepted: {other:?}").into()),
    }
    let out = tokio::task::spawn_blocking(move || recorder.wait_with_output()).await??;
    let flown = started.elapsed().as_secs_f64();
    let size = std::fs::metadata(&file)?.len() as f64 / 1e6;
    let (mut states, mut first, mut last) = (0u64, u64::MAX, 0u64);
    for m in recording::mcap::McapReader::new(std::io::BufReader::new(std::fs::File::open(&file)?))? {
        let m = m?;
        if matches!(m.channel.topic.parse::<Key>(), Ok(Key::State { .. })) {
            states += 1;
            (first, last) = (first.min(m.log_time_ns), last.max(m.log_time_ns));
        }
    }
    println!(
        "| lockstep path1, 160 s, 1 + 3 agents at 100 Hz | flown and recorded in {flown:.1} s \
         | file {size:.2} MB | {states} states |"
    );
    println!("recorder said: {}", String::from_utf8_lossy(&out.stdout).trim());

    let fresh = format!("{p}-replay");
    let received = Arc::new(AtomicU64::new(0));
    let r = received.clone();
    let _sub = session
        .declare_subscriber(format!("swarm/{fresh}/agent/*/state"))
        .callback(move |_| {
            r.fetch_add(1, Ordering::Relaxed);
        })
        .await?;
    let span_s = (last - first) as f64 / 1e9;
    let started = Instant::now();
    let args =
        ["replay", &file.to_string_lossy(), "--connect", &endpoint, "--prefix", &fresh, "--speed", "100"];
    let status = spawn(dir, "swarm", &args.map(String::from))?.wait()?;
    let wall = started.elapsed().as_secs_f64();
    let deadline = Instant::now() + Duration::from_secs(10);
    while received.load(Ordering::Relaxed) < states && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    println!(
        "| replay --speed 100 of that file | {wall:.2} s for a {span_s:.1} s span \
         ({:.0} x real time; process start and session included) | {} of {states} states received | {status} |",
        span_s / wall,
        received.load(Ordering::Relaxed)
    );
    if std::env::var_os("RECORDING_KEEP").is_none() {
        let _ = std::fs::remove_file(&file);
    }
    let _ = session.close().await;
    drop(procs);
    Ok(())
}

fn main() -> Res<()> {
    let parts = std::env::var("RECORDING_BENCH").unwrap_or_else(|_| "load,mission".into());
    let dir = bin_dir()?;
    for binary in ["swarm", "coordinator", "agent"] {
        if !dir.join(binary).exists() {
            return Err(format!(
                "{} missing: cargo build --workspace --bins first",
                dir.join(binary).display()
            )
            .into());
        }
    }
    let tmp = std::env::temp_dir().join(format!("recording-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    runtime.block_on(async {
        if parts.contains("load") {
            let compressions = std::env::var("RECORDING_COMPRESSIONS").unwrap_or_else(|_| "zstd,lz4".into());
            for compression in compressions.split(',') {
                load(&dir, &tmp, compression).await?;
            }
        }
        if parts.contains("mission") {
            mission(&dir, &tmp).await?;
        }
        Res::Ok(())
    })?;
    if std::env::var_os("RECORDING_KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    Ok(())
}
