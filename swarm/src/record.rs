//! `swarm record`: everything published under a prefix (states, events, assignments, acks,
//! clock ticks, e-stops, the coordinator's command journal) into an MCAP file, raw and decoded
//! (`recording`).
//!
//! Zenoh's callback stamps each sample with its receipt time and hands it over a queue bounded
//! in bytes ([`MAX_QUEUED_BYTES`]; beyond it a sample is dropped and counted, the subscriber
//! never waits: a recorder must not slow the swarm down) to a writer thread that owns the
//! file; each key recorded is declared to the session once, so that zenoh caches its route.
//! The bound is in bytes because a lockstep mission publishes in bursts: a whole
//! 160 s four-agent mission (13 MB of states) can arrive within seconds. Ctrl-C, SIGTERM or, with `--mission`, the end of that
//! mission (its `Completed` event or `MissionState(Aborted)`, plus `--linger-ms` for the
//! samples still in flight) stop it; the writer then closes the file with its summary. In
//! lockstep nothing of the mission is still in flight then: every agent publishes its states
//! before it acknowledges the tick, the coordinator completes after the last acknowledgement,
//! and the router forwards one client's messages of one priority in order. Receipt times are
//! made non-decreasing in queue order (zenoh delivers one link's samples in order; this keeps
//! log times monotonic per channel whatever a clock step does). Query/reply traffic (`command`, `history`) is point to point in
//! zenoh and not seen by a subscriber: the commands and their replies come from the
//! coordinator's journal (`swarm/{prefix}/journal`, `wire::CommandJournal`, one sample per
//! command answered, recorded as a raw channel; with `--mission`, every journal sample).

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};
use clap::Args;
use recording::mcap::WriterOptions;
use recording::{DecoderConfig, McapRecorder};
use wire::keys::Key;
use wire::{Event, EventKind, Lifecycle, Prefix};
use zenoh::key_expr::KeyExpr;

use crate::offline::Failure;

/// Bytes of samples (key, payload and bookkeeping) waiting for the writer at most.
pub const MAX_QUEUED_BYTES: usize = 64 << 20;

/// Once the queue is empty, the writer lets samples gather this long before it waits on the
/// queue again: a writer blocked on the queue is woken (a futex call on each side and a
/// context switch) by every sample, and at 100 agents x 100 Hz those wake-ups cost more CPU
/// than compressing the file. Each wake-up also starts on cold caches, so fewer, larger
/// batches cost less (50 ms: 500 samples at that load, about 150 KB in the queue). Receipt
/// times are stamped in the callback, so batching only delays the write (and a stop by at
/// most this long).
const GATHER: Duration = Duration::from_millis(50);

/// What a queued sample counts against [`MAX_QUEUED_BYTES`].
fn queued_bytes(key: &str, payload: &[u8]) -> usize {
    key.len() + payload.len() + 64
}

#[derive(Args, Debug)]
pub struct RecordArgs {
    /// Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447.
    #[arg(long, required = true)]
    connect: Vec<String>,
    /// Deployment prefix to record (`swarm/{prefix}/**`).
    #[arg(long)]
    prefix: Prefix,
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    /// Record only this mission's samples (e-stops always) and stop once it completes or
    /// aborts: a mission number, or `next` for the next mission created (everything before it
    /// is recorded too).
    #[arg(long, value_parser = parse_mission)]
    mission: Option<Selected>,
    /// With --mission: how long to keep recording after its end (states still in flight).
    #[arg(long, default_value_t = 1000)]
    linger_ms: u64,
    /// Chunk compression: zstd (smallest files), lz4 (least CPU) or none.
    #[arg(long, default_value = "zstd")]
    compression: recording::mcap::Compression,
}

/// Which mission `--mission` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selected {
    Number(u64),
    Next,
}

fn parse_mission(s: &str) -> Result<Selected, String> {
    match s {
        "next" => Ok(Selected::Next),
        n => n.parse().map(Selected::Number).map_err(|e| format!("{n:?}: {e} (a mission number or `next`)")),
    }
}

/// What the zenoh callback hands to the writer. The key is zenoh's own (a declared key's is
/// shared, so passing it costs no allocation); the payload is copied out of the receive batch,
/// which a sample would otherwise keep alive whole.
enum Item {
    Sample { key: KeyExpr<'static>, payload: Vec<u8>, receipt_ns: u64 },
    Stop,
}

/// ns since the Unix epoch.
fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// The mission a payload on `key` belongs to, for the messages that carry one.
fn mission_of(key: &Key, payload: &[u8]) -> Option<u64> {
    match key {
        Key::State { .. } => wire::decode::<wire::AgentState>(payload).ok().map(|s| s.mission),
        Key::Assignment { .. } => wire::decode::<wire::Assignment>(payload).ok().map(|a| a.mission),
        Key::Ack { .. } => wire::decode::<wire::TickAck>(payload).ok().map(|a| a.mission),
        Key::Clock { .. } => wire::decode::<wire::ClockTick>(payload).ok().map(|t| t.mission),
        Key::Event { .. } | Key::AgentEvent { .. } => wire::decode::<Event>(payload).ok().map(|e| e.mission),
        _ => None,
    }
}

/// Whether `payload` on `key` is the event that ends `mission`.
fn ends(key: &Key, payload: &[u8], mission: u64) -> bool {
    matches!(key, Key::Event { .. })
        && wire::decode::<Event>(payload).is_ok_and(|e| {
            e.mission == mission
                && matches!(e.kind, EventKind::Completed { .. } | EventKind::MissionState(Lifecycle::Aborted))
        })
}

/// What the writer did.
struct Written {
    messages: u64,
    channels: usize,
    bytes: u64,
    undecodable: u64,
    mission_ended: bool,
}

/// The mission a `next` selection takes: the one a `Created` event or an assignment names.
fn created(key: &Key, payload: &[u8]) -> Option<u64> {
    match key {
        Key::Event { .. } => wire::decode::<Event>(payload)
            .ok()
            .filter(|e| e.kind == EventKind::MissionState(Lifecycle::Created))
            .map(|e| e.mission),
        Key::Assignment { .. } => wire::decode::<wire::Assignment>(payload).ok().map(|a| a.mission),
        _ => None,
    }
}

/// The writer thread: samples into `recorder` until `Stop`, the queue closing, or the end of
/// the selected mission plus `linger`.
fn write_loop(
    items: Receiver<Item>,
    queued: &AtomicUsize,
    mut recorder: McapRecorder<BufWriter<File>>,
    mut selected: Option<Selected>,
    linger: Duration,
    mut on_new_channel: impl FnMut(String),
) -> anyhow::Result<Written> {
    let mut stop_at: Option<Instant> = None;
    let mut last_ns = 0u64;
    'gather: loop {
        let wait =
            stop_at.map_or(Duration::from_millis(200), |t| t.saturating_duration_since(Instant::now()));
        let mut next = items.recv_timeout(wait);
        let mut handled = false;
        // Everything queued meanwhile, then a pause (GATHER) before waiting again.
        loop {
            match next {
                Ok(Item::Sample { key, payload, receipt_ns }) => {
                    handled = true;
                    queued.fetch_sub(queued_bytes(key.as_str(), &payload), Ordering::Relaxed);
                    // Parsed only to select a mission (the decoder parses the key itself).
                    let parsed = selected.and_then(|_| key.as_str().parse::<Key>().ok());
                    if let (Some(Selected::Next), Some(k)) = (selected, parsed.as_ref()) {
                        selected = created(k, &payload).map(Selected::Number).or(selected);
                    }
                    let mut keep = true;
                    if let (Some(Selected::Number(m)), Some(k)) = (selected, parsed.as_ref()) {
                        keep = mission_of(k, &payload).is_none_or(|of| of == m);
                        if keep && stop_at.is_none() && ends(k, &payload, m) {
                            stop_at = Some(Instant::now() + linger);
                        }
                    }
                    if keep {
                        last_ns = last_ns.max(receipt_ns);
                        let known = recorder.decoder().channel_count();
                        recorder
                            .sample_owned(key.as_str(), payload, last_ns)
                            .context("writing the recording")?;
                        if recorder.decoder().channel_count() > known {
                            on_new_channel(key.as_str().to_owned());
                        }
                    }
                }
                Ok(Item::Stop) | Err(RecvTimeoutError::Disconnected) => break 'gather,
                Err(RecvTimeoutError::Timeout) => break,
            }
            if stop_at.is_some_and(|t| Instant::now() >= t) {
                break 'gather;
            }
            match items.try_recv() {
                Ok(item) => next = Ok(item),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => break 'gather,
            }
        }
        if stop_at.is_some_and(|t| Instant::now() >= t) {
            break;
        }
        if handled {
            std::thread::sleep(GATHER);
        }
    }
    let counts = recorder.decoder().decode_counts().total();
    let (messages, channels) = (recorder.writer().message_count(), recorder.decoder().channels().len());
    let file = recorder.finish().context("closing the recording")?;
    let file = file.into_inner().map_err(|e| e.into_error()).context("flushing the recording")?;
    file.sync_all().context("syncing the recording")?;
    let bytes = file.metadata().map_or(0, |m| m.len());
    Ok(Written { messages, channels, bytes, undecodable: counts, mission_ended: stop_at.is_some() })
}

/// Declares each recorded key to the session as a key expression. Without it zenoh's client
/// computes every sample's route afresh (the key is no resource of its routing tables: matched
/// against every subscription, then intersected once more with each subscriber of the
/// session), which at 100 agents x 100 Hz was a fifth of the recorder's CPU (perf); a
/// declared key's route is computed once and cached. Keys come from the writer, one per new
/// channel (at most [`wire::bounds::MAX_AGENTS`] agents' keys: the decoder refuses more). A key
/// that fails to declare is only routed the slow way.
async fn declare_keys(session: zenoh::Session, mut keys: tokio::sync::mpsc::UnboundedReceiver<String>) {
    let mut declared = std::collections::HashMap::new();
    while let Some(key) = keys.recv().await {
        if declared.contains_key(&key) {
            continue;
        }
        if let Ok(expr) = session.declare_keyexpr(key.clone()).await {
            declared.insert(key, expr);
        }
    }
}

async fn record_async(args: RecordArgs) -> anyhow::Result<()> {
    let file = File::create(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let recorder = McapRecorder::new(
        BufWriter::with_capacity(1 << 16, file),
        args.prefix.clone(),
        DecoderConfig::default(),
        WriterOptions { compression: args.compression, ..WriterOptions::default() },
    )?;
    // Registered before anything is subscribed: a SIGTERM from the moment samples can arrive
    // closes the file properly.
    #[cfg(unix)]
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("SIGTERM handler")?;
    let (tx, rx): (Sender<Item>, Receiver<Item>) = channel();
    let queued = Arc::new(AtomicUsize::new(0));
    let in_queue = queued.clone();
    let (mission, linger) = (args.mission, Duration::from_millis(args.linger_ms));
    let config = wire::session::client_config(&args.connect).context("zenoh configuration")?;
    let session = wire::session::open(config).await.context("zenoh session")?;
    let (declare, keys) = tokio::sync::mpsc::unbounded_channel();
    let declarer = tokio::spawn(declare_keys(session.clone(), keys));
    let writer = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || {
            // Fails only once the declarer is gone (shutting down).
            write_loop(rx, &in_queue, recorder, mission, linger, |key| drop(declare.send(key)))
        })
        .context("starting the writer")?;
    let dropped = Arc::new(AtomicU64::new(0));
    let (sender, lost) = (tx.clone(), dropped.clone());
    let all = format!("{}/{}/**", wire::keys::ROOT, args.prefix);
    let subscriber = session
        .declare_subscriber(all.clone())
        .callback(move |sample| {
            let receipt_ns = now_ns();
            let (key, payload) = (sample.key_expr(), sample.payload().to_bytes());
            let size = queued_bytes(key.as_str(), &payload);
            if queued.fetch_add(size, Ordering::Relaxed) + size > MAX_QUEUED_BYTES {
                queued.fetch_sub(size, Ordering::Relaxed);
                lost.fetch_add(1, Ordering::Relaxed);
                return;
            }
            let item = Item::Sample { key: key.clone(), payload: payload.into_owned(), receipt_ns };
            // Fails only once the writer is gone (shutting down).
            let _ = sender.send(item);
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe {all}: {e}"))?;
    eprintln!("recording {all} into {} (ctrl-c to stop)", args.out.display());
    let done = tokio::task::spawn_blocking(move || writer.join());
    tokio::pin!(done);
    #[cfg(unix)]
    let stopped = async move {
        tokio::select! {
            _ = term.recv() => {}
            _ = tokio::signal::ctrl_c() => {}
        }
    };
    #[cfg(not(unix))]
    let stopped = wire::session::terminated();
    let joined = tokio::select! {
        () = stopped => {
            let _ = tx.send(Item::Stop);
            (&mut done).await
        }
        joined = &mut done => joined,
    };
    let _ = subscriber.undeclare().await;
    declarer.abort();
    let _ = session.close().await;
    let written = match joined {
        Ok(Ok(result)) => result?,
        _ => bail!("the writer thread failed"),
    };
    println!(
        "wrote {}: {} messages on {} channels, {} bytes; {} samples dropped (writer 64 MB behind), {} did not decode{}",
        args.out.display(),
        written.messages,
        written.channels,
        written.bytes,
        dropped.load(Ordering::Relaxed),
        written.undecodable,
        if written.mission_ended { "; the mission ended" } else { "" }
    );
    Ok(())
}

pub fn record(args: RecordArgs) -> Result<(), Failure> {
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    Ok(runtime.block_on(record_async(args))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use recording::mcap::McapReader;
    use wire::{encode, AgentId, TickAck};

    fn event(mission: u64, kind: EventKind) -> Vec<u8> {
        encode(&Event { mission, epoch: 1, time_s: 0.0, kind })
    }

    fn ack(mission: u64, step: u64) -> Vec<u8> {
        encode(&TickAck { mission, agent: AgentId(1), step })
    }

    #[test]
    fn next_records_the_next_mission_and_stops_at_its_end() {
        let path = std::env::temp_dir().join(format!("swarm-record-{}.mcap", std::process::id()));
        let file = BufWriter::new(File::create(&path).expect("file"));
        let prefix: Prefix = "p".parse().expect("prefix");
        let recorder = McapRecorder::new(file, prefix, DecoderConfig::default(), WriterOptions::default())
            .expect("recorder");
        let (tx, rx) = channel();
        let sample = |key: &str, payload: Vec<u8>, receipt_ns| Item::Sample {
            key: KeyExpr::try_from(key.to_owned()).expect("key"),
            payload,
            receipt_ns,
        };
        for item in [
            sample("swarm/p/agent/1/ack", ack(6, 1), 10),
            sample("swarm/p/event", event(7, EventKind::MissionState(Lifecycle::Created)), 20),
            sample("swarm/p/agent/1/ack", ack(6, 2), 30),
            // A clock step backwards: the log time stays at 20.
            sample("swarm/p/agent/1/ack", ack(7, 3), 5),
            sample("swarm/p/event", event(7, EventKind::Completed { metrics_json: "{}".into() }), 40),
            sample("swarm/p/agent/1/ack", ack(7, 4), 50),
        ] {
            tx.send(item).expect("queue");
        }
        let queued = AtomicUsize::new(usize::MAX / 2);
        let written =
            write_loop(rx, &queued, recorder, Some(Selected::Next), Duration::ZERO, |_| {}).expect("written");
        assert!(written.mission_ended);
        let file = File::open(&path).expect("open");
        let raw: Vec<(String, u64, Vec<u8>)> = McapReader::new(std::io::BufReader::new(file))
            .expect("mcap")
            .map(|m| m.expect("message"))
            .filter(|m| m.channel.topic.starts_with("swarm/"))
            .map(|m| (m.channel.topic.clone(), m.log_time_ns, m.data))
            .collect();
        let _ = std::fs::remove_file(&path);
        let acks: Vec<(u64, Vec<u8>)> =
            raw.iter().filter(|(t, ..)| t.ends_with("/ack")).map(|(_, t, d)| (*t, d.clone())).collect();
        assert_eq!(
            acks,
            [(10, ack(6, 1)), (20, ack(7, 3))],
            "before the selection everything, then mission 7 only"
        );
        assert_eq!(raw.iter().filter(|(t, ..)| t == "swarm/p/event").count(), 2, "nothing after the end");
    }

    #[test]
    fn a_mission_is_a_number_or_next() {
        assert_eq!(parse_mission("next"), Ok(Selected::Next));
        assert_eq!(parse_mission("42"), Ok(Selected::Number(42)));
        assert!(parse_mission("-1").is_err());
    }
}
