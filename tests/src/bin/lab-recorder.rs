//! The run recorder of the fault tests (issue 12): a zenoh client that prints every state,
//! event and assignment of one prefix as a JSON line with its arrival time
//! (`integration_tests::deploy::record`). Started inside a lab namespace like any other client:
//!
//! `lab-recorder --connect tcp/10.77.0.1:7447 --prefix fleet`

use std::io::Write;

use anyhow::{bail, Context, Result};
use integration_tests::deploy::faults::wall_us;
use integration_tests::deploy::record::{Payload, Record};
use wire::keys::Pattern;
use wire::{AgentState, Assignment, DecodeStats, Event, Prefix};

fn print(what: Payload) {
    let line = Record { t_us: wall_us(), what }.to_line();
    // One locked write per record: lines of concurrent callbacks never interleave.
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let (Some(connect), Some(prefix)) = (value("--connect"), value("--prefix")) else {
        bail!("usage: lab-recorder --connect ENDPOINT --prefix PREFIX");
    };
    let prefix: Prefix = prefix.parse().context("--prefix")?;
    let config = wire::session::client_config(&[connect]).context("client config")?;
    let session = wire::session::open(config).await.context("zenoh session")?;
    let stats = std::sync::Arc::new(DecodeStats::new());
    let st = stats.clone();
    let _states = session
        .declare_subscriber(Pattern::States { prefix: prefix.clone() }.to_keyexpr()?)
        .callback(move |x| {
            if let Some(s) = st.decode::<AgentState>(x.key_expr().as_str(), &x.payload().to_bytes()) {
                print(Payload::State(s));
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe states: {e}"))?;
    let st = stats.clone();
    let _assignments = session
        .declare_subscriber(Pattern::Assignments { prefix: prefix.clone() }.to_keyexpr()?)
        .callback(move |x| {
            if let Some(a) = st.decode::<Assignment>(x.key_expr().as_str(), &x.payload().to_bytes()) {
                print(Payload::Assignment(a));
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe assignments: {e}"))?;
    let _events = session
        .declare_subscriber(Pattern::Events { prefix: prefix.clone() }.to_keyexpr()?)
        .callback(move |x| {
            if let Some(e) = stats.decode::<Event>(x.key_expr().as_str(), &x.payload().to_bytes()) {
                print(Payload::Event(e));
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe events: {e}"))?;
    eprintln!("lab-recorder: recording {prefix}");
    wire::session::terminated().await;
    Ok(())
}
