//! `udp-probe`: numbered UDP datagrams through a lab link, to measure what an impairment did
//! to them (`tests/tests/link_netem.rs`).
//!
//! ```text
//! udp-probe recv --bind 10.77.0.1:9000 --for-ms 3000     # prints one summary line at the end
//! udp-probe send --to 10.77.0.1:9000 --count 2000 --gap-us 500
//! ```
//!
//! Each datagram carries its number and its send time on the wall clock, which every
//! namespace of the machine shares, so the receiver knows each one's one-way delay. The summary
//! is `received N distinct N duplicates N overtaken N lost_runs N delay_p50_us N delay_min_us
//! N`: `overtaken` counts datagrams that arrived after a higher-numbered one, `lost_runs` the
//! runs of consecutive missing numbers below the highest seen.

use std::net::UdpSocket;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};

/// Microseconds of the wall clock, which every namespace of the machine shares.
fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

fn flag<T: std::str::FromStr>(args: &[String], name: &str) -> Result<T> {
    let i = args.iter().position(|a| a == name).with_context(|| format!("{name} is needed"))?;
    args.get(i + 1).and_then(|v| v.parse().ok()).with_context(|| format!("{name} needs a value"))
}

fn send(args: &[String]) -> Result<()> {
    let to: String = flag(args, "--to")?;
    let count: u64 = flag(args, "--count")?;
    let gap = Duration::from_micros(flag(args, "--gap-us")?);
    let socket = UdpSocket::bind("0.0.0.0:0").context("bind")?;
    let start = Instant::now();
    for n in 0..count {
        let mut datagram = [0u8; 16];
        datagram[..8].copy_from_slice(&n.to_le_bytes());
        datagram[8..].copy_from_slice(&wall_us().to_le_bytes());
        socket.send_to(&datagram, &to).with_context(|| format!("send to {to}"))?;
        // Paced against the start, so the rate does not drift with the sends' own cost.
        if let Some(wait) =
            (start + gap * u32::try_from(n + 1).unwrap_or(u32::MAX)).checked_duration_since(Instant::now())
        {
            std::thread::sleep(wait);
        }
    }
    Ok(())
}

fn recv(args: &[String]) -> Result<()> {
    let bind: String = flag(args, "--bind")?;
    let for_ms: u64 = flag(args, "--for-ms")?;
    let socket = UdpSocket::bind(&bind).with_context(|| format!("bind {bind}"))?;
    socket.set_read_timeout(Some(Duration::from_millis(20)))?;
    println!("udp-probe listening on {bind}");
    let deadline = Instant::now() + Duration::from_millis(for_ms);
    let (mut seen, mut delays) = (Vec::<u64>::new(), Vec::<u64>::new());
    let mut buf = [0u8; 64];
    while Instant::now() < deadline {
        let Ok(n) = socket.recv(&mut buf) else { continue };
        if n < 16 {
            continue;
        }
        let number = u64::from_le_bytes(buf[..8].try_into()?);
        let sent = u64::from_le_bytes(buf[8..16].try_into()?);
        seen.push(number);
        delays.push(wall_us().saturating_sub(sent));
    }
    let mut distinct = seen.clone();
    distinct.sort_unstable();
    distinct.dedup();
    let mut highest = None;
    let overtaken = seen
        .iter()
        .filter(|&&n| {
            let late = highest.is_some_and(|h| n < h);
            highest = highest.max(Some(n));
            late
        })
        .count();
    let lost_runs = distinct.windows(2).filter(|w| w[1] > w[0] + 1).count()
        + usize::from(distinct.first().is_some_and(|f| *f > 0));
    delays.sort_unstable();
    let p50 = delays.get(delays.len() / 2).copied().unwrap_or(0);
    println!(
        "received {} distinct {} duplicates {} overtaken {overtaken} lost_runs {lost_runs} delay_p50_us {p50} delay_min_us {}",
        seen.len(),
        distinct.len(),
        seen.len() - distinct.len(),
        delays.first().copied().unwrap_or(0)
    );
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("send") => send(&args),
        Some("recv") => recv(&args),
        _ => bail!("udp-probe send|recv ..."),
    }
}
