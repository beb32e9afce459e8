//! Campaigns over Zenoh: `swarm worker` serves sample ranges on its queryable; `swarm campaign
//! --connect` farms each chunk's ranges to every live worker (liveliness tokens), queues a
//! range again when its worker's token goes, and merges in sample order (WIRE.md, "Campaign
//! farming"). The bookkeeping is [`Ledger`], without I/O; the zenoh parts only move bytes.

use crate::offline::Failure;
use anyhow::{anyhow, Context};
use clap::Args;
use sim::campaign::eval::outcomes;
use sim::campaign::run::{run, RunError};
use sim::campaign::{Campaign, CampaignConfig, FlightMetrics, SampleOutcome};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;
use wire::campaign::{CampaignKey, CampaignResult, CampaignTask, FlightRow, SampleRow};
use wire::{AgentId, Bounded, DecodeStats, Prefix};
use zenoh::sample::SampleKind;

#[derive(Args)]
pub struct WorkerArgs {
    /// Zenoh endpoint to connect to (a router), e.g. tcp/127.0.0.1:7447.
    #[arg(long, required = true)]
    connect: Vec<String>,
    /// Deployment prefix the farmer uses.
    #[arg(long)]
    prefix: Prefix,
    /// Worker id (default: the process id).
    #[arg(long)]
    id: Option<u32>,
    /// Threads flying samples (default: every core).
    #[arg(long)]
    threads: Option<usize>,
}

/// Longest a task may take before its worker is presumed lost and the range queued again.
const TASK_TIMEOUT: Duration = Duration::from_secs(3600);
/// How long a farmer waits with no live worker at all before giving up.
const NO_WORKER_TIMEOUT: Duration = Duration::from_secs(60);

fn row(o: &SampleOutcome) -> SampleRow {
    let flight = |&FlightMetrics { rmse_m, peak_m, recovery_s, min_separation_m, finite }: &FlightMetrics| {
        FlightRow { rmse_m, peak_m, recovery_s, min_separation_m, finite }
    };
    SampleRow { sample: o.sample, values: o.values.clone(), flights: o.flights.iter().map(flight).collect() }
}

fn outcome(r: SampleRow) -> SampleOutcome {
    let flight = |FlightRow { rmse_m, peak_m, recovery_s, min_separation_m, finite }: FlightRow| {
        FlightMetrics { rmse_m, peak_m, recovery_s, min_separation_m, finite }
    };
    SampleOutcome { sample: r.sample, values: r.values, flights: r.flights.into_iter().map(flight).collect() }
}

/// A worker's answer to one task payload: the result, or why not.
fn serve(payload: &[u8], threads: usize) -> Result<CampaignResult, String> {
    let task: CampaignTask = wire::decode(payload).map_err(|e| format!("task: {e}"))?;
    task.check_bounds().map_err(|e| format!("task: {e}"))?;
    let c =
        CampaignConfig::from_toml(&task.campaign).and_then(|c| c.validate()).map_err(|e| e.to_string())?;
    let end = task.first + u64::from(task.count);
    if end > c.samples {
        return Err(format!("samples {}..{end} outside the campaign's {}", task.first, c.samples));
    }
    let done = outcomes(&c, task.first, u64::from(task.count), threads).map_err(|e| e.to_string())?;
    Ok(CampaignResult { rows: done.iter().map(row).collect() })
}

pub fn worker(args: WorkerArgs) -> Result<(), Failure> {
    let threads = crate::campaign::threads(args.threads);
    let id = AgentId(args.id.unwrap_or_else(std::process::id));
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    Ok(runtime.block_on(async move {
        let config = wire::session::client_config(&args.connect)?;
        let session = wire::session::open(config).await?;
        let z = |e: zenoh::Error| anyhow!("zenoh: {e}");
        let key = CampaignKey::Worker { prefix: args.prefix.clone(), worker: id };
        let queryable = session.declare_queryable(key.to_keyexpr()?).await.map_err(z)?;
        let presence = CampaignKey::Presence { prefix: args.prefix.clone(), worker: id };
        let _token = session.liveliness().declare_token(presence.to_keyexpr()?).await.map_err(z)?;
        eprintln!("worker {id} ready on {key} ({threads} threads)");
        let shutdown = wire::session::terminated();
        tokio::pin!(shutdown);
        loop {
            let query = tokio::select! {
                q = queryable.recv_async() => q.map_err(|e| anyhow!("queryable: {e}"))?,
                () = &mut shutdown => break,
            };
            let payload = query.payload().map(|p| p.to_bytes().to_vec()).unwrap_or_default();
            let answer = tokio::task::spawn_blocking(move || serve(&payload, threads))
                .await
                .unwrap_or_else(|e| Err(format!("worker thread: {e}")));
            match answer {
                Ok(result) => {
                    if let (Some(a), Some(b)) = (result.rows.first(), result.rows.last()) {
                        eprintln!("worker {id} served samples {}..={}", a.sample, b.sample);
                    }
                    query.reply(query.key_expr().clone(), wire::encode(&result)).await.map_err(z)?;
                }
                Err(reason) => {
                    eprintln!("worker {id} refused a task: {reason}");
                    query.reply_err(reason.into_bytes()).await.map_err(z)?;
                }
            }
        }
        anyhow::Ok(())
    })?)
}

/// Where each task range of one chunk stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Task {
    Pending,
    Running(AgentId),
    Done,
}

/// The farmer's bookkeeping for one chunk: ranges, live workers, who runs what. Sans-IO.
#[derive(Debug)]
pub struct Ledger {
    tasks: BTreeMap<u64, (u32, Task)>,
    queue: VecDeque<u64>,
    results: BTreeMap<u64, Vec<SampleRow>>,
}

impl Ledger {
    /// Samples `first .. first + count` in tasks of at most `per_task`.
    pub fn new(first: u64, count: u64, per_task: u32) -> Self {
        let mut tasks = BTreeMap::new();
        let mut s = first;
        while s < first + count {
            let n = u64::from(per_task.max(1)).min(first + count - s) as u32;
            tasks.insert(s, (n, Task::Pending));
            s += u64::from(n);
        }
        Self { queue: tasks.keys().copied().collect(), tasks, results: BTreeMap::new() }
    }

    /// The next range for an idle live worker, marked as running there.
    pub fn assign(&mut self, worker: AgentId) -> Option<(u64, u32)> {
        if self.tasks.values().any(|(_, t)| *t == Task::Running(worker)) {
            return None;
        }
        while let Some(first) = self.queue.pop_front() {
            if let Some((n, t @ Task::Pending)) = self.tasks.get_mut(&first) {
                *t = Task::Running(worker);
                return Some((first, *n));
            }
        }
        None
    }

    /// A worker's token went: its range goes back to the front of the queue.
    pub fn handle_gone(&mut self, worker: AgentId) {
        for (first, (_, t)) in self.tasks.iter_mut() {
            if *t == Task::Running(worker) {
                *t = Task::Pending;
                self.queue.push_front(*first);
            }
        }
    }

    /// A task came back: rows, or lost (no reply). A late or repeated result of a range
    /// already done is dropped (every worker computes the same rows).
    pub fn handle_result(&mut self, worker: AgentId, first: u64, rows: Option<Vec<SampleRow>>) {
        let Some((n, t)) = self.tasks.get_mut(&first) else { return };
        match rows {
            Some(rows) if *t != Task::Done && rows.len() == *n as usize => {
                *t = Task::Done;
                self.results.insert(first, rows);
            }
            _ if *t == Task::Running(worker) => {
                *t = Task::Pending;
                self.queue.push_front(first);
            }
            _ => {}
        }
    }

    pub fn running(&self) -> bool {
        self.tasks.values().any(|(_, t)| matches!(t, Task::Running(_)))
    }

    pub fn finished(&self) -> bool {
        self.tasks.values().all(|(_, t)| *t == Task::Done)
    }

    /// Every row in sample order (once [`Ledger::finished`]).
    pub fn rows(self) -> Vec<SampleRow> {
        self.results.into_values().flatten().collect()
    }
}

enum Reply {
    Rows(Vec<SampleRow>),
    Lost,
    Refused(String),
}

async fn ask(session: zenoh::Session, key: CampaignKey, task: CampaignTask) -> Reply {
    let Ok(key) = key.to_keyexpr() else { return Reply::Lost };
    let Ok(replies) = session.get(key.clone()).payload(wire::encode(&task)).timeout(TASK_TIMEOUT).await
    else {
        return Reply::Lost;
    };
    let Ok(reply) = replies.recv_async().await else { return Reply::Lost };
    match reply.result() {
        Ok(sample) => {
            match DecodeStats::new().accept::<CampaignResult>(key.as_str(), &sample.payload().to_bytes()) {
                Some(r) => Reply::Rows(r.rows),
                None => Reply::Lost,
            }
        }
        Err(e) => Reply::Refused(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
    }
}

/// The live workers and the presence events that change them.
struct Farm {
    session: zenoh::Session,
    prefix: Prefix,
    text: String,
    per_task: u32,
    live: BTreeSet<AgentId>,
    presence: tokio::sync::mpsc::UnboundedReceiver<(AgentId, bool)>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Farm {
    async fn chunk(&mut self, first: u64, count: u64) -> Result<Vec<SampleOutcome>, RunError> {
        let evaluate_err = |reason: String| RunError::Evaluate { first, end: first + count, reason };
        let mut ledger = Ledger::new(first, count, self.per_task);
        let mut flying = tokio::task::JoinSet::new();
        while !ledger.finished() {
            for &w in &self.live {
                if let Some((s, n)) = ledger.assign(w) {
                    let key = CampaignKey::Worker { prefix: self.prefix.clone(), worker: w };
                    let task = CampaignTask { campaign: self.text.clone(), first: s, count: n };
                    let session = self.session.clone();
                    flying.spawn(async move { (w, s, ask(session, key, task).await) });
                }
            }
            let idle = self.live.is_empty() && !ledger.running();
            tokio::select! {
                event = self.presence.recv() => {
                    let Some((w, alive)) = event else { return Err(evaluate_err("presence subscriber closed".into())) };
                    if alive {
                        self.live.insert(w);
                    } else {
                        self.live.remove(&w);
                        ledger.handle_gone(w);
                    }
                }
                Some(done) = flying.join_next(), if !flying.is_empty() => {
                    let (w, s, reply) = done.map_err(|e| evaluate_err(e.to_string()))?;
                    match reply {
                        Reply::Rows(rows) => ledger.handle_result(w, s, Some(rows)),
                        Reply::Lost => ledger.handle_result(w, s, None),
                        Reply::Refused(reason) => return Err(evaluate_err(format!("worker {w}: {reason}"))),
                    }
                }
                () = tokio::time::sleep(NO_WORKER_TIMEOUT), if idle => {
                    return Err(evaluate_err(format!("no live worker for {} s", NO_WORKER_TIMEOUT.as_secs())));
                }
            }
        }
        Ok(ledger.rows().into_iter().map(outcome).collect())
    }
}

/// `swarm campaign --connect`: the campaign flown by every live worker of `prefix`.
pub fn farmed(
    c: &Campaign,
    connect: &[String],
    prefix: &Prefix,
    per_task: u32,
    out: &std::path::Path,
    title: &str,
) -> Result<sim::campaign::summary::Summary, Failure> {
    let runtime = tokio::runtime::Runtime::new().context("async runtime")?;
    let text = c.config.to_toml().map_err(|e| Failure::Run(e.into()))?;
    let mut farm = runtime.block_on(async {
        let session = wire::session::open(wire::session::client_config(connect)?).await?;
        let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
        let subscriber = session
            .liveliness()
            .declare_subscriber(CampaignKey::presence_pattern(prefix))
            .history(true)
            .callback(move |sample| {
                if let Ok(key) = sample.key_expr().as_str().parse::<CampaignKey>() {
                    let _ = tx.send((key.worker(), sample.kind() == SampleKind::Put));
                }
            })
            .await
            .map_err(|e| anyhow!("zenoh: {e}"))?;
        anyhow::Ok(Farm {
            session,
            prefix: prefix.clone(),
            text,
            per_task,
            live: BTreeSet::new(),
            presence: rx,
            _subscriber: subscriber,
        })
    })?;
    let mut evaluate = |first, count| runtime.block_on(farm.chunk(first, count));
    let summary = run(c, out, title, &mut evaluate, &mut crate::campaign::progress)
        .with_context(|| format!("running the campaign into {}", out.display()))?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(first: u64, n: u64) -> Vec<SampleRow> {
        (first..first + n).map(|sample| SampleRow { sample, values: vec![], flights: vec![] }).collect()
    }

    #[test]
    fn ranges_split_and_go_to_idle_workers_only() {
        let mut l = Ledger::new(10, 5, 2);
        assert_eq!(l.assign(AgentId(1)), Some((10, 2)));
        assert_eq!(l.assign(AgentId(1)), None, "one task per worker");
        assert_eq!(l.assign(AgentId(2)), Some((12, 2)));
        assert_eq!(l.assign(AgentId(3)), Some((14, 1)));
        assert_eq!(l.assign(AgentId(4)), None);
        for (w, s, n) in [(1, 10, 2), (2, 12, 2), (3, 14, 1)] {
            l.handle_result(AgentId(w), s, Some(rows(s, n)));
        }
        assert!(l.finished());
        assert_eq!(l.rows().iter().map(|r| r.sample).collect::<Vec<_>>(), [10, 11, 12, 13, 14]);
    }

    #[test]
    fn a_gone_workers_range_is_queued_first_and_its_late_answer_changes_nothing() {
        let mut l = Ledger::new(0, 6, 2);
        assert_eq!(l.assign(AgentId(1)), Some((0, 2)));
        assert_eq!(l.assign(AgentId(2)), Some((2, 2)));
        l.handle_gone(AgentId(1));
        assert!(l.running());
        assert_eq!(l.assign(AgentId(2)), None, "still busy");
        l.handle_result(AgentId(2), 2, Some(rows(2, 2)));
        assert_eq!(l.assign(AgentId(2)), Some((0, 2)), "the lost range first");
        l.handle_result(AgentId(1), 0, None);
        assert_eq!(l.assign(AgentId(3)), Some((4, 2)), "a stale loss does not requeue a running range");
        l.handle_result(AgentId(2), 0, Some(rows(0, 2)));
        l.handle_result(AgentId(1), 0, Some(rows(0, 2)));
        l.handle_result(AgentId(3), 4, None);
        assert!(!l.finished());
        assert_eq!(l.assign(AgentId(3)), Some((4, 2)), "a lost task goes again");
        l.handle_result(AgentId(3), 4, Some(rows(4, 2)));
        assert!(l.finished());
        assert_eq!(l.rows().len(), 6);
    }

    #[test]
    fn a_short_answer_counts_as_lost() {
        let mut l = Ledger::new(0, 4, 4);
        assert_eq!(l.assign(AgentId(1)), Some((0, 4)));
        l.handle_result(AgentId(1), 0, Some(rows(0, 3)));
        assert!(!l.finished());
        assert_eq!(l.assign(AgentId(1)), Some((0, 4)));
    }
}
