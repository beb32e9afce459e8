//! `link-delay`: a TCP relay that delays what one side sends, for the realtime delay sweep
//! (issue 12) on kernels without `sch_netem` (this one has neither netem nor a tc action that
//! could stand in). A zenoh client connects to `--listen` instead of its router; everything it
//! sends reaches `--connect` `delay +- jitter` later (uniform, in order, as TCP delivers netem's
//! jittered packets), what comes back is relayed at once: on the leader's link that delays the
//! leader's states, not the assignments and events it receives.
//!
//! ```text
//! link-delay --listen 127.0.0.1:7447 --connect 10.77.0.1:7447 --control /tmp/delay
//! ```
//!
//! The control file holds `DELAY_MS JITTER_MS` and is read every 50 ms, so a test changes the
//! delay of a live link without breaking it (no file, or an unreadable one: no delay).

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use integration_tests::deploy::scenarios::Rng;

/// The delay and jitter in force, in microseconds, packed as `delay << 32 | jitter`.
type Setting = Arc<AtomicU64>;

fn read_control(path: &PathBuf) -> u64 {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut nums = text.split_whitespace().map(|x| x.parse::<f64>().unwrap_or(0.0));
    let (d, j) = (nums.next().unwrap_or(0.0), nums.next().unwrap_or(0.0));
    // Bounded: at most 60 s of delay and jitter.
    let us = |ms: f64| (ms.clamp(0.0, 60_000.0) * 1000.0) as u64;
    us(d) << 32 | us(j)
}

/// Copies `from` to `to`, each chunk released `delay +- jitter` after it was read, never
/// before the one read earlier.
fn delayed(mut from: TcpStream, mut to: TcpStream, setting: Setting, seed: u64) {
    let mut rng = Rng::new(seed);
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    std::thread::spawn(move || {
        for (at, chunk) in rx {
            if let Some(wait) = at.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            if to.write_all(&chunk).is_err() {
                break;
            }
        }
        let _ = to.shutdown(std::net::Shutdown::Both);
    });
    let mut last = Instant::now();
    let mut buf = vec![0u8; 64 * 1024];
    while let Ok(n) = from.read(&mut buf) {
        if n == 0 {
            break;
        }
        let s = setting.load(Ordering::Relaxed);
        let (delay_us, jitter_us) = ((s >> 32) as f64, (s & 0xFFFF_FFFF) as f64);
        let us = (delay_us + jitter_us * rng.uniform(-1.0, 1.0)).max(0.0);
        last = last.max(Instant::now() + Duration::from_micros(us as u64));
        if tx.send((last, buf[..n].to_vec())).is_err() {
            break;
        }
    }
}

fn plain(mut from: TcpStream, mut to: TcpStream) {
    let _ = std::io::copy(&mut from, &mut to);
    let _ = to.shutdown(std::net::Shutdown::Both);
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut listen, mut connect, mut control) = (None, None, None);
    while let Some(flag) = args.next() {
        let value = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--listen" => listen = Some(value),
            "--connect" => connect = Some(value),
            "--control" => control = Some(PathBuf::from(value)),
            _ => return Err(format!("unknown flag {flag}").into()),
        }
    }
    let (listen, connect) = (listen.ok_or("--listen ADDR:PORT")?, connect.ok_or("--connect ADDR:PORT")?);
    let setting: Setting = Arc::default();
    if let Some(path) = control {
        let s = setting.clone();
        std::thread::spawn(move || loop {
            s.store(read_control(&path), Ordering::Relaxed);
            std::thread::sleep(Duration::from_millis(50));
        });
    }
    let listener = TcpListener::bind(&listen)?;
    println!("link-delay {listen} -> {connect}");
    for (n, client) in listener.incoming().enumerate() {
        let Ok(client) = client else { continue };
        let Ok(upstream) = TcpStream::connect(&connect) else { continue };
        let _ = (client.set_nodelay(true), upstream.set_nodelay(true));
        let (c2, u2) = (client.try_clone()?, upstream.try_clone()?);
        let s = setting.clone();
        std::thread::spawn(move || delayed(client, upstream, s, n as u64 + 1));
        std::thread::spawn(move || plain(u2, c2));
    }
    Ok(())
}
