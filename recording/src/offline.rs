//! The offline runner's MCAP: [`OfflineRecorder`] observes `sim::runner`'s frames and writes
//! the decoded channels a live recording has (no raw channels: nothing went over the wire).
//!
//! Each vehicle of a frame becomes the `AgentState` an agent would publish (ids: the leader is
//! 1, follower `i` is `i + 2`, as in a deployment whose agents join in order; mission 0, epoch
//! 0, `Flying`; formation error `|p_Fd - p_F|` against the target the follower flew), fed to the
//! same [`Decoder`]. Sampled at the CSV log's rate and steps, so every CSV row has its
//! messages. Log and publish time are both the mission time (a deterministic file). The leader
//! sample age is not known offline (null).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use sim::fleet::Role as SimRole;
use sim::runner::{Frame, Observer};
use sim::RunSpec;
use wire::{AgentId, AgentState, Health, Mode, Role};

use crate::mcap::{McapError, McapWriter, WriterOptions};
use crate::{Decoder, DecoderConfig, Message};

/// The prefix offline channels are decoded under (no key carries it).
const OFFLINE_PREFIX: &str = "offline";

/// Agent id of vehicle `i` of a run (0 = leader).
#[must_use]
pub fn agent_id(vehicle: usize) -> AgentId {
    AgentId(vehicle as u32 + 1)
}

/// Records a run's frames into an MCAP file (see the module docs).
pub struct OfflineRecorder<W: Write> {
    decoder: Decoder,
    writer: Option<McapWriter<W>>,
    roles: Vec<SimRole>,
    every_steps: u64,
    scratch: Vec<Message>,
    error: Option<McapError>,
}

impl<W: Write> OfflineRecorder<W> {
    /// A recorder of `spec` sampling every `round(1 / (log_hz dt))` steps, as the CSV log does.
    pub fn new(out: W, spec: &RunSpec, log_hz: f64) -> Result<Self, McapError> {
        let roles: Vec<SimRole> = spec.agents(false).iter().map(|a| a.role).collect();
        let prefix = OFFLINE_PREFIX.parse().map_err(|e| McapError::Io(io::Error::other(format!("{e}"))))?;
        // Every sampled step decoded: the file follows the CSV row for row.
        let config = DecoderConfig {
            decoded_period_s: 0.0,
            telemetry_period_s: 0.0,
            max_decoded_per_s: 0.0,
            ..DecoderConfig::default()
        };
        let mut decoder = Decoder::new(prefix, config);
        for (i, role) in roles.iter().enumerate() {
            let geometry = match role {
                SimRole::Follower(g) => Some(wire::Geometry::from(*g)),
                SimRole::Leader => None,
            };
            decoder.set_member(0, agent_id(i), agent_id(0), geometry);
        }
        decoder.set_reference(0, crate::decode::reference_path(&spec.scenario.reference, spec.duration_s));
        let every_steps = ((1.0 / (log_hz * spec.dt_s)).round() as u64).max(1);
        Ok(Self {
            decoder,
            writer: Some(McapWriter::new(out, WriterOptions::default())?),
            roles,
            every_steps,
            scratch: Vec::new(),
            error: None,
        })
    }

    /// Completes the file (summary and footer); the first write error of the run, if any.
    pub fn finish(mut self) -> Result<W, McapError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.writer.take().ok_or(McapError::Io(io::Error::other("already finished")))?.finish()
    }

    fn record(&mut self, frame: &Frame<'_>) -> Result<(), McapError> {
        let t_ns = (frame.t_s * 1e9).round() as u64;
        for (i, o) in frame.outcomes.iter().enumerate() {
            let follower = matches!(self.roles.get(i), Some(SimRole::Follower(_)));
            let state = AgentState {
                agent: agent_id(i),
                mission: 0,
                seq: frame.k / self.every_steps,
                step: frame.k,
                time_s: frame.t_s,
                state: o.state.to_array(),
                accel_mps2: o.record.derivative.v.into(),
                yaw_rate_rad_s: o.state.eta[2],
                yaw_accel_rad_s2: o.record.derivative.eta[2],
                thrust_n: o.record.applied.thrust_n,
                torque_nm: o.record.applied.torque_nm.into(),
                mode: Mode::Flying,
                health: Health::default(),
                role: if follower { Role::Follower } else { Role::Leader },
                epoch: 0,
                formation_error_m: follower.then(|| (o.target.p - o.state.p).norm()),
            };
            self.decoder.state(&state, t_ns, &mut self.scratch);
        }
        if let Some(writer) = self.writer.as_mut() {
            for m in self.scratch.drain(..) {
                writer.write(&m)?;
            }
        }
        Ok(())
    }
}

impl<W: Write> Observer for OfflineRecorder<W> {
    fn observe(&mut self, frame: &Frame<'_>) {
        if self.error.is_some() || !frame.k.is_multiple_of(self.every_steps) {
            return;
        }
        if let Err(e) = self.record(frame) {
            self.error = Some(e);
        }
    }
}

/// An [`OfflineRecorder`] writing `path`, a [`sim::output::Recorder`] for `run_to_dir_recorded`.
pub struct FileRecorder {
    inner: OfflineRecorder<BufWriter<File>>,
    path: PathBuf,
}

impl FileRecorder {
    pub fn create(path: &Path, spec: &RunSpec, log_hz: f64) -> io::Result<Self> {
        let file = BufWriter::with_capacity(1 << 16, File::create(path)?);
        let inner = OfflineRecorder::new(file, spec, log_hz).map_err(io::Error::other)?;
        Ok(Self { inner, path: path.to_path_buf() })
    }
}

impl Observer for FileRecorder {
    fn observe(&mut self, frame: &Frame<'_>) {
        self.inner.observe(frame);
    }
}

impl sim::output::Recorder for FileRecorder {
    fn finish(self: Box<Self>) -> io::Result<()> {
        let path = self.path.clone();
        let file = self.inner.finish().map_err(|e| io::Error::other(format!("{}: {e}", path.display())))?;
        file.into_inner().map_err(|e| e.into_error())?.sync_all()
    }
}
