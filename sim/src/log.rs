//! The CSV log, written as the run goes (never held in memory), decimated to `log_hz`.
//!
//! Columns: `t_s`, then for each vehicle `i` (0 = leader), prefixed `v{i}_`:
//! `x y z vx vy vz phi theta psi dphi dtheta dpsi` (the 12 states at `t_k`),
//! `thrust_n tau_x tau_y tau_z` (applied after the mixer), `omega_r` (rotor residual),
//! `dfx dfy dfz` (disturbance force, N, world), `dtx dty dtz` (disturbance torque, N m),
//! `ref_x ref_y ref_z ref_psi` (the target the vehicle's controller tracked at this step).
//! Floats are written in Rust's shortest round-trip form, so a log is bit-exact.

use crate::runner::{Frame, Observer};
use std::io::{self, Write};

const FIELDS: [&str; 27] = [
    "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "dphi", "dtheta", "dpsi", "thrust_n", "tau_x",
    "tau_y", "tau_z", "omega_r", "dfx", "dfy", "dfz", "dtx", "dty", "dtz", "ref_x", "ref_y", "ref_z",
    "ref_psi",
];

pub struct CsvLog<W: Write> {
    out: W,
    every_steps: u64,
    vehicles: usize,
    header_written: bool,
    error: Option<io::Error>,
}

impl<W: Write> CsvLog<W> {
    /// Logs every `round(1 / (log_hz dt))` steps (at least every step).
    pub fn new(out: W, log_hz: f64, dt_s: f64, vehicles: usize) -> Self {
        let every_steps = ((1.0 / (log_hz * dt_s)).round() as u64).max(1);
        Self { out, every_steps, vehicles, header_written: false, error: None }
    }

    pub fn header(vehicles: usize) -> String {
        let mut h = String::from("t_s");
        for i in 0..vehicles {
            for f in FIELDS {
                h.push_str(&format!(",v{i}_{f}"));
            }
        }
        h
    }

    fn write_frame(&mut self, frame: &Frame<'_>) -> io::Result<()> {
        if !self.header_written {
            writeln!(self.out, "{}", Self::header(self.vehicles))?;
            self.header_written = true;
        }
        write!(self.out, "{}", frame.t_s)?;
        for o in frame.outcomes {
            let a = &o.record.applied;
            let d = &o.disturbance;
            for x in o.state.to_array() {
                write!(self.out, ",{x}")?;
            }
            write!(
                self.out,
                ",{},{},{},{},{}",
                a.thrust_n, a.torque_nm[0], a.torque_nm[1], a.torque_nm[2], a.omega_r_rad_s
            )?;
            write!(
                self.out,
                ",{},{},{},{},{},{}",
                d.force_n[0], d.force_n[1], d.force_n[2], d.torque_nm[0], d.torque_nm[1], d.torque_nm[2]
            )?;
            write!(self.out, ",{},{},{},{}", o.target.p[0], o.target.p[1], o.target.p[2], o.target.psi_rad)?;
        }
        writeln!(self.out)
    }

    /// Flushes and returns the first write error, if any happened during the run.
    pub fn finish(mut self) -> io::Result<W> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<W: Write> Observer for CsvLog<W> {
    fn observe(&mut self, frame: &Frame<'_>) {
        if self.error.is_some() || !frame.k.is_multiple_of(self.every_steps) {
            return;
        }
        if let Err(e) = self.write_frame(frame) {
            self.error = Some(e);
        }
    }
}
