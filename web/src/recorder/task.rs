//! The recorder thread: the one owner of the [`Library`] and the open files. It is a plain
//! thread, not a task, because every file write blocks; the async side only ever hands it
//! samples without waiting ([`crate::tap::Outlet`]) and asks it questions over a channel.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::{oneshot, watch};

use super::library::{self, Action, Library};
use super::seal;
use crate::error::AppError;
use crate::tap::{Outlet, RawSample};

/// Samples queued for the recorder before the tap starts dropping them (about a second of a
/// 100-agent swarm at 100 Hz with its commands and events).
pub const QUEUE: usize = 16_384;
/// How often sizes are re-read, quiet and finished missions closed and the budget enforced.
pub const TICK: Duration = Duration::from_secs(1);
/// A live file served again within this long reuses the previous flush instead of cutting
/// another small chunk.
const REFLUSH: Duration = Duration::from_secs(1);

/// Where recordings go and how many bytes they may take.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordOptions {
    pub dir: PathBuf,
    pub max_bytes: u64,
}

/// One mission's MCAP file, as the `recording` crate writes it.
pub trait MissionFile: Send {
    /// Writes one wire sample: its raw channel and the decoded ones.
    fn write(&mut self, sample: &RawSample) -> Result<(), String>;
    /// Closes the chunk being filled; every byte before the returned length is final.
    fn flush(&mut self) -> Result<u64, String>;
    /// Bytes written so far, the open chunk included.
    fn bytes(&self) -> u64;
    /// Writes the summary and the footer; returns the file's length.
    fn finish(self: Box<Self>) -> Result<u64, String>;
}

/// Creates the file of a new recording at the given path.
pub type Opener = Box<dyn Fn(&Path) -> Result<Box<dyn MissionFile>, String> + Send>;

/// What a mission's sample means to the recorder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Belongs {
    /// To this mission; `true` if it says the mission is over.
    Mission(u64, bool),
    /// To every mission recording now (an e-stop).
    All,
    /// To none (idle heartbeats, unknown keys, undecodable payloads).
    None,
}

/// A recording as served.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Served {
    pub path: PathBuf,
    /// Bytes of the file to send; everything before is final.
    pub len: u64,
    /// Still being written: the sender appends [`seal::trailer`].
    pub live: bool,
}

/// What the thread is sent.
#[derive(Debug)]
pub enum Input {
    Sample(Arc<RawSample>),
    File(u64, oneshot::Sender<Option<Served>>),
    Stop,
}

/// The async side of the recorder.
#[derive(Debug, Clone)]
pub struct RecorderHandle {
    samples: Outlet<Input>,
    control: mpsc::SyncSender<Input>,
    stopped: watch::Receiver<bool>,
}

impl RecorderHandle {
    /// Hands a sample to the recorder without waiting (dropped and counted if it is behind).
    pub fn offer(&self, sample: &Arc<RawSample>) -> bool {
        self.samples.offer(Input::Sample(Arc::clone(sample)))
    }

    /// Samples the recorder lost for being behind.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.samples.dropped()
    }

    async fn control(&self, input: Input) -> Result<(), AppError> {
        let tx = self.control.clone();
        // The queue may be full of samples: wait for room off the runtime.
        tokio::task::spawn_blocking(move || tx.send(input))
            .await
            .map_err(|e| AppError::Internal(format!("recorder hand-over: {e}")))?
            .map_err(|_| AppError::Internal("the recorder stopped".into()))
    }

    /// The recording of `mission` to serve: the newest one, flushed if still open.
    pub async fn file(&self, mission: u64) -> Result<Option<Served>, AppError> {
        let (tx, rx) = oneshot::channel();
        self.control(Input::File(mission, tx)).await?;
        rx.await.map_err(|_| AppError::Internal("the recorder dropped a question".into()))
    }

    /// Finishes every open file and stops the thread; returns once it has.
    pub async fn stop(&self) {
        if self.control(Input::Stop).await.is_ok() {
            let mut stopped = self.stopped.clone();
            let _ = stopped.wait_for(|s| *s).await;
        }
    }
}

/// The files of a directory that are recordings, repaired if a crash cut them short.
fn scan(dir: &Path) -> std::io::Result<Vec<(u64, u64, u64)>> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let Some((mission, started)) = entry.file_name().to_str().and_then(library::parse_name) else {
            continue;
        };
        match seal::repair(&entry.path()) {
            Ok(Some(bytes)) => found.push((mission, started, bytes)),
            // Named by us but killed before its header reached the disk: nothing to keep.
            Ok(None) if seal::size(&entry.path()) < seal::MAGIC.len() as u64 => {
                let _ = std::fs::remove_file(entry.path());
            }
            Ok(None) => tracing::warn!(path = %entry.path().display(), "not an MCAP file; left alone"),
            Err(e) => tracing::warn!(path = %entry.path().display(), error = %e, "unreadable recording"),
        }
    }
    Ok(found)
}

/// Creates the directory, takes stock of the recordings in it and starts the thread.
/// `belongs` tells which mission a sample is part of.
pub fn start(
    options: &RecordOptions,
    opener: Opener,
    belongs: fn(&RawSample) -> Belongs,
) -> std::io::Result<RecorderHandle> {
    std::fs::create_dir_all(&options.dir)?;
    let found = scan(&options.dir)?;
    let mut library = Library::new(options.max_bytes, found);
    let (tx, rx) = mpsc::sync_channel(QUEUE);
    let (done_tx, done_rx) = watch::channel(false);
    let mut recorder =
        Recorder { dir: options.dir.clone(), opener, belongs, open: BTreeMap::new(), origin: Instant::now() };
    // Found files may already be over a smaller budget than last time.
    let actions = library.enforce_budget();
    recorder.carry_out(&mut library, actions);
    std::thread::Builder::new().name("recorder".into()).spawn(move || {
        recorder.run(&mut library, &rx);
        let _ = done_tx.send(true);
    })?;
    Ok(RecorderHandle { samples: Outlet::new(tx.clone()), control: tx, stopped: done_rx })
}

struct Open {
    started_unix_ms: u64,
    file: Box<dyn MissionFile>,
    /// The last flush: when, and the final length it gave.
    flushed: Option<(Instant, u64)>,
}

struct Recorder {
    dir: PathBuf,
    opener: Opener,
    belongs: fn(&RawSample) -> Belongs,
    open: BTreeMap<u64, Open>,
    origin: Instant,
}

fn unix_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

impl Recorder {
    fn now_s(&self) -> f64 {
        self.origin.elapsed().as_secs_f64()
    }

    fn run(&mut self, library: &mut Library, rx: &Receiver<Input>) {
        let mut next_tick = Instant::now() + TICK;
        loop {
            match rx.recv_timeout(next_tick.saturating_duration_since(Instant::now())) {
                Ok(Input::Sample(s)) => self.on_sample(library, &s),
                Ok(Input::File(mission, reply)) => drop(reply.send(self.served(library, mission))),
                Ok(Input::Stop) | Err(RecvTimeoutError::Disconnected) => break,
                Err(RecvTimeoutError::Timeout) => {}
            }
            if Instant::now() >= next_tick {
                next_tick = Instant::now() + TICK;
                for (mission, open) in &self.open {
                    library.on_size(*mission, open.file.bytes());
                }
                let actions = library.on_tick(self.now_s());
                self.carry_out(library, actions);
            }
        }
        let actions = library.close_all();
        self.carry_out(library, actions);
    }

    fn on_sample(&mut self, library: &mut Library, sample: &RawSample) {
        let now_s = self.now_s();
        let missions: Vec<u64> = match (self.belongs)(sample) {
            Belongs::None => return,
            Belongs::All => self.open.keys().copied().collect(),
            Belongs::Mission(m, over) => {
                let (actions, write) = library.on_sample(m, now_s, unix_ms());
                self.carry_out(library, actions);
                if over {
                    library.on_finished(m, now_s);
                }
                if write {
                    vec![m]
                } else {
                    vec![]
                }
            }
        };
        for m in missions {
            if let Some(open) = self.open.get_mut(&m) {
                if let Err(e) = open.file.write(sample) {
                    tracing::error!(mission = m, error = %e, "recording a sample failed");
                }
            }
        }
    }

    fn served(&mut self, library: &Library, mission: u64) -> Option<Served> {
        let entry = library.newest(mission)?;
        let path = self.dir.join(entry.file_name());
        let Some(open) = self.open.get_mut(&mission).filter(|_| entry.open) else {
            return Some(Served { path, len: entry.bytes, live: false });
        };
        let len = match open.flushed {
            Some((at, len)) if at.elapsed() < REFLUSH => len,
            _ => match open.file.flush() {
                Ok(len) => {
                    open.flushed = Some((Instant::now(), len));
                    len
                }
                Err(e) => {
                    tracing::error!(mission, error = %e, "flushing a live recording failed");
                    open.flushed.map_or(0, |(_, len)| len)
                }
            },
        };
        Some(Served { path, len, live: true })
    }

    fn carry_out(&mut self, library: &mut Library, actions: Vec<Action>) {
        for action in actions {
            match action {
                Action::Open { mission, started_unix_ms } => {
                    let path = self.dir.join(library::file_name(mission, started_unix_ms));
                    match (self.opener)(&path) {
                        Ok(file) => {
                            self.open.insert(mission, Open { started_unix_ms, file, flushed: None });
                        }
                        Err(e) => {
                            tracing::error!(path = %path.display(), error = %e, "cannot create a recording");
                            library.forget(mission, started_unix_ms);
                        }
                    }
                }
                Action::Close { mission } => {
                    let Some(open) = self.open.remove(&mission) else { continue };
                    let path = self.dir.join(library::file_name(mission, open.started_unix_ms));
                    let bytes = match open.file.finish() {
                        Ok(bytes) => bytes,
                        Err(e) => {
                            tracing::error!(path = %path.display(), error = %e, "finishing a recording failed");
                            seal::repair(&path).ok().flatten().unwrap_or_else(|| seal::size(&path))
                        }
                    };
                    library.on_closed(mission, open.started_unix_ms, bytes);
                }
                Action::Delete { mission, started_unix_ms } => {
                    let path = self.dir.join(library::file_name(mission, started_unix_ms));
                    if let Err(e) = std::fs::remove_file(&path) {
                        tracing::warn!(path = %path.display(), error = %e, "deleting an old recording failed");
                    }
                }
            }
        }
    }
}
