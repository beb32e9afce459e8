//! `web-bench`: WebSocket fan-out under a real mission.
//!
//! Starts a coordinator (the zenoh router), `1 + followers` agents and `web` as processes from
//! the binaries next to this one, connects `--clients` WebSocket clients to `/api/telemetry`,
//! starts a realtime mission over REST whose agents publish at `--hz`, and measures for
//! `--seconds`: frames delivered per second (all clients together and per client), frame age
//! (`receipt - oldest_sample_unix_ms`: from the oldest sample of a frame reaching `web` to the
//! client holding the frame) p50/p99/max, frames dropped for slow clients, and the web
//! process's resident memory. Prints a Markdown table.
//!
//! ```text
//! cargo build --bins && target/debug/web-bench --clients 50 --followers 9 --hz 50 --seconds 20
//! ```

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};
use clap::Parser;
use futures_util::StreamExt;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio::sync::Mutex;
use tokio_tungstenite::tungstenite::Message;

#[derive(Parser)]
#[command(name = "web-bench", about = "WebSocket telemetry fan-out of the web service under a real mission")]
struct Args {
    #[arg(long, default_value_t = 50)]
    clients: usize,
    #[arg(long, default_value_t = 9)]
    followers: u32,
    /// Agent publication rate (Hz); the control step is 1 ms.
    #[arg(long, default_value_t = 50)]
    hz: u32,
    /// Measurement window (s), after a 2 s warm-up.
    #[arg(long, default_value_t = 20)]
    seconds: u64,
    /// An extra argument for `web` (repeatable), e.g. `--web-arg=--no-record`.
    #[arg(long, allow_hyphen_values = true)]
    web_arg: Vec<String>,
}

/// CPU time (user + system) a process has used so far, from `/proc/PID/stat` (s).
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which may hold spaces) start after the last ')'.
    let fields: Vec<&str> = stat.rsplit_once(')').map_or("", |(_, rest)| rest).split_whitespace().collect();
    let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(0.0);
    // utime and stime are fields 14 and 15 of stat, 12 and 13 after the name; 100 ticks/s on Linux.
    (ticks(11) + ticks(12)) / 100.0
}

fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let dir = std::env::current_exe()?.parent().map(PathBuf::from).context("executable directory")?;
    let path = dir.join(name);
    if !path.exists() {
        bail!("{} not found; build it with `cargo build --bins`", path.display());
    }
    Ok(path)
}

fn spawn(name: &str, args: &[String]) -> anyhow::Result<Child> {
    Command::new(sibling(name)?)
        .args(args)
        .env("RUST_LOG", "error")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {name}"))
}

fn unix_ms() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

/// Resident and peak resident memory of a process (KiB), from `/proc`.
fn rss_kib(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

#[derive(Default)]
struct ClientStats {
    frames: u64,
    dropped: u64,
    ages_ms: Vec<f64>,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

async fn client(
    addr: SocketAddr,
    measuring: Arc<Mutex<bool>>,
    stats: Arc<Mutex<ClientStats>>,
) -> anyhow::Result<()> {
    let (mut ws, _) =
        tokio_tungstenite::connect_async(format!("ws://{addr}/api/telemetry")).await.context("ws connect")?;
    while let Some(msg) = ws.next().await {
        let Message::Text(text) = msg? else { continue };
        let received = unix_ms();
        let frame: serde_json::Value = serde_json::from_str(&text)?;
        if !*measuring.lock().await {
            continue;
        }
        let mut s = stats.lock().await;
        s.frames += 1;
        s.dropped = s.dropped.max(frame["dropped"].as_u64().unwrap_or(0));
        if let Some(oldest) = frame["oldest_sample_unix_ms"].as_f64() {
            s.ages_ms.push(received - oldest);
        }
    }
    Ok(())
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if args.hz == 0 || 1000 % args.hz != 0 {
        bail!("--hz must divide 1000 (the control rate), got {}", args.hz);
    }
    let endpoint = format!("tcp/127.0.0.1:{}", wire::session::free_port()?);
    let prefix: wire::Prefix = format!("bench-{}", std::process::id()).parse()?;
    let _coordinator = spawn("coordinator", &wire::launch::coordinator_args(&prefix, &endpoint))?;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let agents = args.followers + 1;
    let mut _agents = Vec::new();
    for id in 1..=agents {
        _agents.push(spawn("agent", &wire::launch::agent_args(wire::AgentId(id), &prefix, &endpoint))?);
    }
    let mut web = spawn(
        "web",
        &wire::launch::web_args(&prefix, &endpoint, "127.0.0.1:0")
            .into_iter()
            // A free port for the Foxglove server, unless it is turned off.
            .chain(
                (!args.web_arg.iter().any(|a| a == "--no-foxglove"))
                    .then(|| ["--foxglove".to_string(), "127.0.0.1:0".to_string()])
                    .into_iter()
                    .flatten(),
            )
            .chain(args.web_arg.iter().cloned())
            .collect::<Vec<String>>(),
    )?;
    let web_pid = web.id().context("web pid")?;
    let mut lines = BufReader::new(web.stdout.take().context("web stdout")?).lines();
    let addr: SocketAddr = tokio::time::timeout(Duration::from_secs(30), async {
        while let Ok(Some(line)) = lines.next_line().await {
            if let Some(a) = line.strip_prefix("web: listening on http://") {
                return a.parse().ok();
            }
        }
        None
    })
    .await
    .ok()
    .flatten()
    .context("web did not start")?;
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let roster =
            web::client::request(addr, "GET", "/api/agents", "", &[], Duration::from_secs(5)).await?.json();
        let present = roster.as_array().map_or(0, |a| a.iter().filter(|x| x["present"] == true).count());
        if present >= agents as usize {
            break;
        }
        if Instant::now() > deadline {
            bail!("only {present} of {agents} agents joined");
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let (rss_idle, _) = rss_kib(web_pid);
    let measuring = Arc::new(Mutex::new(false));
    let mut all = Vec::new();
    for _ in 0..args.clients {
        let stats = Arc::new(Mutex::new(ClientStats::default()));
        all.push(stats.clone());
        let m = measuring.clone();
        tokio::spawn(async move {
            if let Err(e) = client(addr, m, stats).await {
                eprintln!("client: {e:#}");
            }
        });
    }
    let body = serde_json::json!({
        "scenario": "path1", "followers": args.followers, "clock": "realtime",
        "duration_s": args.seconds as f64 + 10.0, "publish_every_steps": 1000 / args.hz,
        "formation": {"shape": "ring", "spacing_m": 3.0},
    });
    let started =
        web::client::request(addr, "POST", "/api/missions", &body.to_string(), &[], Duration::from_secs(10))
            .await?;
    if started.status != 201 {
        bail!("mission not started: {} {}", started.status, started.body);
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    *measuring.lock().await = true;
    let t0 = Instant::now();
    let cpu0 = cpu_s(web_pid);
    let mut peak_rss = 0;
    while t0.elapsed() < Duration::from_secs(args.seconds) {
        tokio::time::sleep(Duration::from_millis(500)).await;
        peak_rss = peak_rss.max(rss_kib(web_pid).0);
    }
    *measuring.lock().await = false;
    let window = t0.elapsed().as_secs_f64();
    let cpu_pct = (cpu_s(web_pid) - cpu0) / window * 100.0;
    let (rss_end, hwm) = rss_kib(web_pid);
    let mut frames = 0;
    let mut dropped = 0;
    let mut ages = Vec::new();
    let mut slowest = f64::INFINITY;
    for s in &all {
        let s = s.lock().await;
        frames += s.frames;
        dropped += s.dropped;
        slowest = slowest.min(s.frames as f64 / window);
        ages.extend_from_slice(&s.ages_ms);
    }
    ages.sort_by(f64::total_cmp);
    println!(
        "| clients | agents | agent rate | frames/s (all clients) | frames/s per client (min) | \
        frame age p50 / p99 / max | dropped | web RSS idle / end / peak | web CPU | web flags |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    println!(
        "| {} | 1 + {} | {} Hz | {:.0} | {:.1} ({:.1}) | {:.1} / {:.1} / {:.1} ms | {} | {:.1} / {:.1} / {:.1} MiB | {:.1} % | {} |",
        args.clients,
        args.followers,
        args.hz,
        frames as f64 / window,
        frames as f64 / window / args.clients as f64,
        slowest,
        percentile(&ages, 0.5),
        percentile(&ages, 0.99),
        ages.last().copied().unwrap_or(f64::NAN),
        dropped,
        rss_idle as f64 / 1024.0,
        rss_end as f64 / 1024.0,
        peak_rss.max(hwm) as f64 / 1024.0,
        cpu_pct,
        if args.web_arg.is_empty() { "(defaults)".to_string() } else { args.web_arg.join(" ") },
    );
    Ok(())
}
