//! [`SeqLoss`]: an agent's link loss as this service sees it, from the gaps in the `seq` of the
//! states it receives (`AgentState::seq` counts +1 per message). Together with the agent's own
//! `leader_age_ms` this is the dashboard's link health of the agent.

use std::collections::VecDeque;

use serde::Serialize;

/// The loss rate covers the newest this many expected messages (a few seconds of states).
pub const LOSS_WINDOW: usize = 500;
/// A `seq` this far below the newest one is a restarted agent (its counter began again), not
/// a late message: the window starts over.
pub const RESTART_BACKSTEP: u64 = LOSS_WINDOW as u64;

/// Received and lost messages of one agent.
#[derive(Debug, Clone, Default)]
pub struct SeqLoss {
    newest: Option<u64>,
    /// One entry per expected message of the window, oldest first: `true` if it was lost.
    window: VecDeque<bool>,
    lost_in_window: usize,
    received: u64,
    lost: u64,
}

/// What a frame says about an agent's link.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkView {
    /// Lost / expected over the newest [`LOSS_WINDOW`] messages; none before two arrived.
    pub loss_rate: Option<f64>,
    /// Totals since this service first heard of the agent (or it restarted).
    pub received: u64,
    pub lost: u64,
}

impl SeqLoss {
    /// A state numbered `seq` arrived. A gap counts as lost messages; a message older than
    /// the newest (reordered, or its gap already counted) is not counted twice, and a large
    /// step back starts over.
    pub fn on_seq(&mut self, seq: u64) {
        match self.newest {
            Some(n) if seq <= n => {
                if n - seq >= RESTART_BACKSTEP {
                    *self = Self::default();
                    self.on_seq(seq);
                }
            }
            Some(n) => {
                let gap = seq - n - 1;
                self.lost += gap;
                // A gap longer than the window only fills the window.
                for _ in 0..gap.min(LOSS_WINDOW as u64) {
                    self.push(true);
                }
                self.push(false);
                self.received += 1;
                self.newest = Some(seq);
            }
            None => {
                self.received += 1;
                self.newest = Some(seq);
            }
        }
    }

    fn push(&mut self, lost: bool) {
        self.window.push_back(lost);
        self.lost_in_window += usize::from(lost);
        if self.window.len() > LOSS_WINDOW && self.window.pop_front() == Some(true) {
            self.lost_in_window -= 1;
        }
    }

    #[must_use]
    pub fn view(&self) -> LinkView {
        LinkView {
            loss_rate: (!self.window.is_empty())
                .then(|| self.lost_in_window as f64 / self.window.len() as f64),
            received: self.received,
            lost: self.lost,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fed(seqs: impl IntoIterator<Item = u64>) -> LinkView {
        let mut l = SeqLoss::default();
        for s in seqs {
            l.on_seq(s);
        }
        l.view()
    }

    #[test]
    fn no_gaps_no_loss_and_one_sample_says_nothing() {
        assert_eq!(fed([7]).loss_rate, None);
        let v = fed(0..100);
        assert_eq!((v.loss_rate, v.received, v.lost), (Some(0.0), 100, 0));
    }

    #[test]
    fn every_tenth_message_lost_is_ten_percent() {
        let v = fed((0..1000).filter(|s| s % 10 != 5));
        assert_eq!((v.received, v.lost), (900, 100));
        let rate = v.loss_rate.expect("rate");
        assert!((rate - 0.1).abs() < 0.005, "{rate}");
    }

    #[test]
    fn the_rate_forgets_losses_older_than_the_window() {
        let mut seqs: Vec<u64> = (0..100).filter(|s| s % 2 == 0).collect();
        seqs.extend(100..100 + LOSS_WINDOW as u64);
        let v = fed(seqs);
        assert_eq!(v.loss_rate, Some(0.0));
        assert_eq!(v.lost, 50, "the totals keep them");
    }

    #[test]
    fn duplicates_and_late_messages_are_not_counted_and_a_restart_starts_over() {
        let v = fed([0, 1, 3, 2, 3, 4]);
        assert_eq!((v.received, v.lost), (4, 1), "2 came late: its loss was counted once");
        let v = fed([5000, 5001, 5003, 0, 1, 2]);
        assert_eq!((v.received, v.lost, v.loss_rate), (3, 0, Some(0.0)), "restarted at 0");
    }

    #[test]
    fn a_long_outage_fills_the_window_without_growing_it() {
        let v = fed([0, 1_000_000, 1_000_001]);
        assert_eq!(v.lost, 999_999);
        let rate = v.loss_rate.expect("rate");
        assert!(rate > 0.99, "{rate}");
    }
}
