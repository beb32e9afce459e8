//! The two clocks of the stepping thread (the module docs of [`super`]): lockstep windows that
//! wait for the leader's sample of the newest exchange step `<= k - 1`, and realtime wakes that
//! catch up every control step that is due.

use super::*;

impl<S: Sink> Stepper<S> {
    pub(super) fn tick(&mut self, t: ClockTick) {
        let Some(f) = self.flight.as_mut() else { return };
        let a = &f.plan.assignment;
        if t.mission != a.mission || a.clock != ClockMode::Lockstep || f.mode() == Mode::Done {
            return;
        }
        if f.own_clock {
            // Landing on its own clock: never hold up the others' window.
            self.sink.send(Outgoing::Ack(TickAck { mission: t.mission, agent: self.id, step: t.step }));
            return;
        }
        f.machine.handle_start();
        // A re-sent tick of a window already done is acknowledged again.
        f.horizon = Some(f.horizon.map_or(t.step, |h| h.max(t.step)));
    }

    /// Fault injection: the configured last step is done.
    pub(super) fn fault_exit(&self, f: &Flight) -> bool {
        self.timing.exit_after_step.is_some_and(|n| f.next_k > n)
    }

    /// Whether a lockstep window has steps (or its acknowledgement) outstanding.
    pub(super) fn lockstep_due(&self) -> bool {
        self.flight.as_ref().is_some_and(|f| f.horizon.is_some() && !f.own_clock)
    }

    /// Lockstep: computes the steps of the current window, then acknowledges it. Returns early
    /// (window still due) when a command interrupts a wait for the leader.
    pub(super) fn lockstep(&mut self) {
        let Some(mut f) = self.flight.take() else { return };
        if let (Some(horizon), false) = (f.horizon, f.own_clock) {
            let last = horizon.min(f.plan.steps.saturating_sub(1));
            let mut interrupted = false;
            while f.next_k <= last && f.next_k < f.plan.steps {
                if self.fault_exit(&f) || f.own_clock {
                    self.flight = Some(f);
                    return;
                }
                let k = f.next_k;
                let Some(target) = self.lockstep_target(&mut f, k) else {
                    interrupted = true;
                    break;
                };
                self.step(&mut f, k, &target);
            }
            if !interrupted && !f.own_clock {
                f.horizon = None;
                // The wait for the next tick starts: its heartbeat comes a period from now.
                self.last_heartbeat = Some(Instant::now());
                let mission = f.plan.assignment.mission;
                self.sink.send(Outgoing::Ack(TickAck { mission, agent: self.id, step: horizon }));
            }
        }
        self.flight = Some(f);
    }

    /// The follower's target at lockstep step `k`: the sample of the newest publishing step
    /// `j <= k - 1`, waited for when it has not arrived yet; `None` when a command interrupted
    /// the wait.
    pub(super) fn lockstep_target(&mut self, f: &mut Flight, k: u64) -> Option<Target> {
        let SimRole::Follower(g) = f.agent.role else {
            let reference = f.plan.scenario.reference.sample(k as f64 * f.dt());
            return Some(transition::leader_target(f.transition.as_ref(), reference, k, f.dt()));
        };
        if k == 0 {
            return Some(Agent::follower_target(&g, None, &f.hold));
        }
        let need = (k - 1) / f.plan.publish_every * f.plan.publish_every;
        let awaited = if f.new_leader { 0 } else { need };
        let now = Instant::now();
        let since = f.waiting.filter(|(step, _)| *step == k).map_or(now, |(_, t)| t);
        f.waiting = Some((k, since));
        let left = (since + self.timing.lockstep_wait).saturating_duration_since(now);
        let waited = self.slot.wait_for(awaited, k - 1, left);
        if waited != Waited::Interrupted {
            f.waiting = None;
        }
        let got: Option<Received> = match waited {
            Waited::Ready(got) => {
                f.new_leader = false;
                got
            }
            Waited::Interrupted => return None,
            Waited::TimedOut => {
                self.missed += 1;
                tracing::warn!(k, need, "leader sample did not arrive in time");
                self.slot.newest_up_to(k - 1)
            }
        };
        self.slot.release_before(need);
        // The law's view of the sample (hinf-i bounds the leader's yaw acceleration), as offline.
        let got = got.map(|r| Received { sample: f.agent.controller.law.leader_sample(&r.sample), ..r });
        self.leader_age_ms = got.map(|r| ((k - r.step) as f64 * f.dt() * 1e3) as u32);
        let moving =
            got.and_then(|r| transition::follower_target(f.transition.as_ref(), &g, &r.sample, k, f.dt()));
        Some(moving.unwrap_or_else(|| Agent::follower_target(&g, got.as_ref().map(|r| &r.sample), &f.hold)))
    }

    /// Realtime: catch up every control step due by `now`.
    pub(super) fn realtime(&mut self, now: Instant) {
        let Some(mut f) = self.flight.take() else { return };
        let (Some(t0), true) = (f.started, f.machine.is_stepping() && f.wall_clock()) else {
            self.flight = Some(f);
            return;
        };
        let dt = f.dt();
        let elapsed = now.saturating_duration_since(t0).as_secs_f64();
        let due = ((elapsed / dt).floor() as u64 + 1).min(f.end_k());
        if due > f.next_k {
            let period = f.plan.publish_every as f64 * dt;
            let behind_s = elapsed - f.next_k as f64 * dt;
            if behind_s > 2.0 * period {
                self.missed += 1;
            }
            let stall_s = f64::from(f.plan.assignment.leader_timeout_ms) * 1e-3;
            if behind_s > stall_s.max(2.0 * period) {
                // The process stood still (stopped, starved of CPU) and its simulated vehicle
                // with it. Flying the missed steps now would fly them blind, on the leader
                // sample and neighbours from before the stall, into where the others went
                // meanwhile: the soak found a leader stopped for 9.5 s replaying the reference
                // onto the leader elected in its place (0.14 m). It goes on from where it stood.
                tracing::warn!(behind_ms = (behind_s * 1e3) as u64, "stalled: the missed steps are skipped");
                f.next_k = due - 1;
            }
            let target = if f.is_follower() {
                self.realtime_target(&mut f, now)
            } else {
                self.realtime_isolation(&mut f, now);
                None
            };
            for k in f.next_k..due {
                if self.fault_exit(&f) || !f.machine.is_stepping() {
                    break;
                }
                let target = target.unwrap_or_else(|| {
                    let reference = f.plan.scenario.reference.sample(k as f64 * dt);
                    transition::leader_target(f.transition.as_ref(), reference, k, dt)
                });
                self.step(&mut f, k, &target);
            }
        }
        self.flight = Some(f);
    }

    /// A realtime leader that heard from members of its mission and then hears nobody for
    /// `leader_timeout_ms` is cut off (its link is down): it holds where it is, and lands
    /// after `land_after_ms`, as a follower of a stale leader does. Flying on along the
    /// reference would take it where the coordinator, which lost it, sends the new leader.
    ///
    /// Silence that began while the process itself stood still (stopped, starved of CPU) is
    /// its own stall, not a cut link: it counts from the first wake after it, so that a
    /// continued leader does not catch up a whole stop in a hold (and land) before it hears
    /// the others again.
    pub(super) fn realtime_isolation(&mut self, f: &mut Flight, now: Instant) {
        let timeout = Duration::from_millis(u64::from(f.plan.assignment.leader_timeout_ms));
        if self.last_wake.is_none_or(|t| now.saturating_duration_since(t) > timeout) {
            self.awake_since = Some(now);
        }
        self.last_wake = Some(now);
        let Some(heard) = self.neighbours.last_heard(f.plan.assignment.mission) else { return };
        let heard = self.awake_since.map_or(heard, |t| heard.max(t));
        let state = f.agent.vehicle.state;
        f.machine.handle_isolation(f.now_s(), &state, now.saturating_duration_since(heard) > timeout);
        self.events(f);
    }

    /// Realtime follower target for one wake; tells the mode machine whether the leader's
    /// newest state is stale.
    pub(super) fn realtime_target(&mut self, f: &mut Flight, now: Instant) -> Option<Target> {
        let SimRole::Follower(g) = f.agent.role else { return None };
        let law = &f.agent.controller.law;
        let latest = self.slot.latest().map(|r| Received { sample: law.leader_sample(&r.sample), ..r });
        let age = latest.map_or(now.saturating_duration_since(f.since), |r| {
            sample_age(now.saturating_duration_since(r.at), f.now_s(), r.step as f64 * f.dt())
        });
        self.leader_age_ms = latest.map(|_| age.as_millis().min(u128::from(u32::MAX)) as u32);
        let timeout = Duration::from_millis(u64::from(f.plan.assignment.leader_timeout_ms));
        let state = f.agent.vehicle.state;
        f.machine.handle_leader(f.now_s(), &state, age > timeout);
        self.events(f);
        let moving = latest.and_then(|r| {
            transition::follower_target(f.transition.as_ref(), &g, &r.sample, f.next_k, f.dt())
        });
        Some(
            moving.unwrap_or_else(|| Agent::follower_target(&g, latest.as_ref().map(|r| &r.sample), &f.hold)),
        )
    }
}

/// How old a realtime follower's newest leader sample is: the time since it arrived, or, when
/// longer, how far the leader's mission time (`sample_time_s`, its step) lags this agent's
/// (`own_time_s`). Both mission clocks start from the `Running` event, so a sample that took
/// 700 ms on its way is 700 ms old even when samples arrive at a steady rate: against
/// `leader_timeout_ms` it makes the follower hold rather than chase a stale leader.
pub(crate) fn sample_age(since_arrival: Duration, own_time_s: f64, sample_time_s: f64) -> Duration {
    let lag_s = own_time_s - sample_time_s;
    let lag = if lag_s.is_finite() && lag_s > 0.0 {
        Duration::from_secs_f64(lag_s.min(1e6))
    } else {
        Duration::ZERO
    };
    since_arrival.max(lag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_as_old_as_its_arrival_or_its_lag_behind_the_mission_clock() {
        let ms = Duration::from_millis;
        // Arrived 5 ms ago and 12 ms behind: one exchange period and the network, fresh.
        assert_eq!(sample_age(ms(5), 10.012, 10.0), ms(12));
        // Arriving steadily but 700 ms behind: stale against a 500 ms timeout.
        assert!(sample_age(ms(3), 20.7, 20.0) > ms(500));
        // Nothing new for a second: the arrival age says so.
        assert_eq!(sample_age(ms(1000), 20.0, 19.99), ms(1000));
        // A leader a little ahead (its clock started first) or garbage times lag nothing.
        assert_eq!(sample_age(ms(2), 10.0, 10.004), ms(2));
        assert_eq!(sample_age(ms(2), f64::NAN, 10.0), ms(2));
    }
}

#[cfg(test)]
#[path = "lockstep_tests.rs"]
mod lockstep_tests;
