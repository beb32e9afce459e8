//! Formation transitions: which member takes which slot of a new formation, and how the
//! geometry moves there without crossing (a reform, or a re-election after a leader loss).
//!
//! Positions are in the formation frame: the leader's heading frame with its origin on the
//! leader's reference (where the leader flies), follower slots at `-delta` (SPEC section 3).
//! Everyone starts on its current slot (the planned ones, not measured positions, so a lockstep
//! run stays deterministic) and moves on a straight line to its new slot, all on one
//! minimum-jerk profile of common duration: this is CAPT (Turpin, Michael, Kumar 2014,
//! "Concurrent assignment and planning of trajectories"): with the assignment minimising the sum
//! of *squared* distances (the total travel in the L2 sense) and synchronised straight lines, no
//! two paths come closer than `min(start, goal separation) / sqrt(2)`. A requested leader is not
//! assigned (it moves to the origin), so that bound holds for the followers only; the exact
//! minimum separation of the planned paths is computed ([`Transition::min_separation_m`]).
//!
//! The agents interpolate (`wire::Transition`): a follower its offset to the new leader, the new
//! leader its offset to the reference, from the step at which each takes the assignment. In
//! lockstep that step is the same for every agent (assignments go out between tick windows), so
//! the run stays deterministic; no intermediate epochs are sent.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use wire::{AgentId, Geometry};

/// Peak speed of the furthest-moving member during a transition (m/s, in the formation frame).
/// Half a metre per second keeps a 4 m swap under 15 s and stays well inside what the position
/// loop follows without saturating (SPEC gains track 1 m/s references within centimetres).
pub const TRANSITION_SPEED_MPS: f64 = 0.5;

/// A transition no member moves further than this is skipped (m).
const NEGLIGIBLE_M: f64 = 1e-6;

/// One member's move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// Formation-frame position before (on its old slot) and after (m).
    pub from_m: Vector3<f64>,
    pub to_m: Vector3<f64>,
}

/// The outcome of [`plan`]: the new formation order and the synchronised moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub leader: AgentId,
    /// In formation order: `followers[i]` flies `geometries[i]`.
    pub followers: Vec<AgentId>,
    pub geometries: Vec<Geometry>,
    /// Every member's move, the leader's included.
    pub moves: BTreeMap<AgentId, Move>,
    /// Common duration (s) of the minimum-jerk profile; 0 when nobody moves.
    pub duration_s: f64,
    /// Smallest distance between two members along the planned paths (m); infinite for fewer
    /// than two members.
    pub min_separation_m: f64,
}

impl Transition {
    /// What the assignment of `agent` carries: its offset at the start in the agent's own
    /// terms (a follower: `delta` to the new leader; the leader: `delta` from its reference),
    /// or `None` when nothing moves.
    pub fn wire_for(&self, agent: AgentId) -> Option<wire::Transition> {
        let m = self.moves.get(&agent)?;
        if self.duration_s <= 0.0 {
            return None;
        }
        let leader_from = self.moves.get(&self.leader)?.from_m;
        // delta points from the follower to the leader: leader minus follower position.
        let from = if agent == self.leader { -m.from_m } else { leader_from - m.from_m };
        Some(wire::Transition { from_delta_m: from.into(), duration_s: self.duration_s })
    }
}

/// Formation-frame positions of the current members: the leader at the origin, follower `i`
/// on the slot of geometry `i`.
pub fn slots(
    leader: AgentId,
    followers: &[AgentId],
    geometries: &[Geometry],
) -> BTreeMap<AgentId, Vector3<f64>> {
    std::iter::once((leader, Vector3::zeros()))
        .chain(followers.iter().zip(geometries).map(|(f, g)| (*f, control::Geometry::from(*g).offset())))
        .collect()
}

/// Plans the move from `current` (formation-frame positions of everyone who flies on, from
/// [`slots`]) to the formation with `leader` at the origin and `geometries` for the others.
/// `current` must hold `leader` and exactly `geometries.len()` others; `speed_mps` > 0.
pub fn plan(
    current: &BTreeMap<AgentId, Vector3<f64>>,
    leader: AgentId,
    geometries: &[Geometry],
    speed_mps: f64,
) -> Transition {
    let others: Vec<AgentId> = current.keys().copied().filter(|id| *id != leader).collect();
    let goals: Vec<Vector3<f64>> = geometries.iter().map(|&g| control::Geometry::from(g).offset()).collect();
    debug_assert_eq!(others.len(), goals.len(), "one slot per follower");
    let cost: Vec<Vec<f64>> =
        others.iter().map(|id| goals.iter().map(|g| (current[id] - g).norm_squared()).collect()).collect();
    let slot_of = hungarian(&cost);
    let mut followers = vec![leader; goals.len()];
    let mut moves = BTreeMap::new();
    let leader_from = current.get(&leader).copied().unwrap_or_else(Vector3::zeros);
    moves.insert(leader, Move { from_m: leader_from, to_m: Vector3::zeros() });
    for (member, slot) in others.iter().zip(&slot_of) {
        followers[*slot] = *member;
        moves.insert(*member, Move { from_m: current[member], to_m: goals[*slot] });
    }
    let longest = moves.values().map(|m| (m.to_m - m.from_m).norm()).fold(0.0, f64::max);
    let duration_s = if longest > NEGLIGIBLE_M {
        wire::Transition::PEAK_OVER_MEAN_SPEED * longest / speed_mps
    } else {
        0.0
    };
    let list: Vec<Move> = moves.values().copied().collect();
    let mut min_separation_m = f64::INFINITY;
    for (i, a) in list.iter().enumerate() {
        for b in &list[i + 1..] {
            min_separation_m = min_separation_m.min(closest_approach_m(a, b));
        }
    }
    Transition { leader, followers, geometries: geometries.to_vec(), moves, duration_s, min_separation_m }
}

/// Smallest distance of two members moving on one common progress `s` in [0, 1] (the
/// distance is `|d0 + s (d1 - d0)|`, a quadratic in `s`: exact, not sampled).
pub fn closest_approach_m(a: &Move, b: &Move) -> f64 {
    let d0 = a.from_m - b.from_m;
    let change = (a.to_m - b.to_m) - d0;
    let along = change.norm_squared();
    let s = if along > 0.0 { (-d0.dot(&change) / along).clamp(0.0, 1.0) } else { 0.0 };
    (d0 + change * s).norm()
}

/// Minimum-cost perfect matching of a square cost matrix (`cost[row][col]`, finite): for each
/// row its column. The O(n^3) Hungarian algorithm with row and column potentials (Kuhn-Munkres
/// in the shortest-augmenting-path form): each row is added by a Dijkstra-like search over
/// reduced costs, which the potentials keep non-negative.
pub fn hungarian(cost: &[Vec<f64>]) -> Vec<usize> {
    let n = cost.len();
    // 1-based columns; column 0 is the virtual start of each augmenting path.
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; n + 1];
    let mut row_of = vec![0usize; n + 1];
    let mut way = vec![0usize; n + 1];
    for row in 1..=n {
        row_of[0] = row;
        let mut col = 0;
        let mut min_to = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[col] = true;
            let r = row_of[col];
            let (mut delta, mut next) = (f64::INFINITY, 0);
            for j in 1..=n {
                if used[j] {
                    continue;
                }
                let reduced = cost[r - 1][j - 1] - u[r] - v[j];
                if reduced < min_to[j] {
                    min_to[j] = reduced;
                    way[j] = col;
                }
                if min_to[j] < delta {
                    delta = min_to[j];
                    next = j;
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[row_of[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            col = next;
            if row_of[col] == 0 {
                break;
            }
        }
        while col != 0 {
            let prev = way[col];
            row_of[col] = row_of[prev];
            col = prev;
        }
    }
    let mut col_of = vec![0; n];
    for j in 1..=n {
        if row_of[j] > 0 {
            col_of[row_of[j] - 1] = j - 1;
        }
    }
    col_of
}

#[cfg(test)]
mod tests {
    use super::*;

    fn total(cost: &[Vec<f64>], assignment: &[usize]) -> f64 {
        assignment.iter().enumerate().map(|(r, c)| cost[r][*c]).sum()
    }

    fn brute_force(cost: &[Vec<f64>]) -> f64 {
        fn go(cost: &[Vec<f64>], row: usize, used: &mut Vec<bool>) -> f64 {
            if row == cost.len() {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..cost.len() {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost[row][c] + go(cost, row + 1, used));
                    used[c] = false;
                }
            }
            best
        }
        go(cost, 0, &mut vec![false; cost.len()])
    }

    /// A small deterministic generator (xorshift), so the cases are the same on every run.
    fn costs(seed: u64, n: usize) -> Vec<Vec<f64>> {
        let mut x = seed.max(1);
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 1000) as f64 / 10.0
        };
        (0..n).map(|_| (0..n).map(|_| next()).collect()).collect()
    }

    #[test]
    fn the_hungarian_assignment_is_optimal_against_brute_force() {
        for n in 0..=7 {
            for seed in 1..=40 {
                let cost = costs(seed * 31 + n as u64, n);
                let a = hungarian(&cost);
                let mut cols = a.clone();
                cols.sort_unstable();
                assert_eq!(cols, (0..n).collect::<Vec<_>>(), "a permutation");
                let (got, best) = (total(&cost, &a), brute_force(&cost));
                assert!((got - best).abs() < 1e-9, "n {n} seed {seed}: {got} vs optimum {best}");
            }
        }
    }

    #[test]
    fn ties_and_negative_costs_still_give_a_permutation_of_minimum_cost() {
        let cost = vec![vec![1.0; 4]; 4];
        let mut a = hungarian(&cost);
        a.sort_unstable();
        assert_eq!(a, vec![0, 1, 2, 3]);
        let cost = vec![vec![-5.0, 0.0], vec![0.0, -5.0]];
        assert_eq!(hungarian(&cost), vec![0, 1]);
    }

    fn shape(name: &str, n: usize, spacing_m: f64) -> Vec<Geometry> {
        control::formation::shape(name, n, spacing_m)
            .expect("shape")
            .into_iter()
            .map(Geometry::from)
            .collect()
    }

    fn ids(list: &[u32]) -> Vec<AgentId> {
        list.iter().copied().map(AgentId).collect()
    }

    #[test]
    fn a_shape_change_keeps_everyone_apart_and_is_speed_bounded() {
        let followers = ids(&[2, 3, 4]);
        let current = slots(AgentId(1), &followers, &shape("v", 3, 2.0));
        let t = plan(&current, AgentId(1), &shape("ring", 3, 2.0), TRANSITION_SPEED_MPS);
        assert_eq!(t.leader, AgentId(1));
        let mut members = t.followers.clone();
        members.sort_unstable();
        assert_eq!(members, followers, "every follower gets one slot");
        let longest = t.moves.values().map(|m| (m.to_m - m.from_m).norm()).fold(0.0, f64::max);
        let peak_mps = wire::Transition::PEAK_OVER_MEAN_SPEED * longest / t.duration_s;
        assert!((peak_mps - TRANSITION_SPEED_MPS).abs() < 1e-12, "{peak_mps}");
        // CAPT: at least min(start, goal separation) / sqrt(2) (the leader did not move).
        assert!(t.min_separation_m >= 1.4 / std::f64::consts::SQRT_2, "{}", t.min_separation_m);
    }

    #[test]
    fn a_new_leader_moves_to_the_origin_and_the_others_take_the_nearest_slots() {
        let followers = ids(&[2, 3, 4]);
        let v = shape("v", 3, 2.0);
        let current = slots(AgentId(1), &followers, &v);
        let t = plan(&current, AgentId(3), &shape("ring", 3, 2.0), TRANSITION_SPEED_MPS);
        assert_eq!(t.moves[&AgentId(3)].to_m, Vector3::zeros());
        assert_eq!(t.moves[&AgentId(3)].from_m, current[&AgentId(3)]);
        let mut members = t.followers.clone();
        members.sort_unstable();
        assert_eq!(members, ids(&[1, 2, 4]));
        // Optimal among all orders of the followers over the slots.
        let goals: Vec<Vector3<f64>> =
            t.geometries.iter().map(|&g| control::Geometry::from(g).offset()).collect();
        let sum = |order: &[AgentId]| -> f64 {
            order.iter().zip(&goals).map(|(id, g)| (current[id] - g).norm_squared()).sum()
        };
        let best = [[1, 2, 4], [1, 4, 2], [2, 1, 4], [2, 4, 1], [4, 1, 2], [4, 2, 1]]
            .iter()
            .map(|o| sum(&ids(o)))
            .fold(f64::INFINITY, f64::min);
        assert!((sum(&t.followers) - best).abs() < 1e-12);
        assert!(t.min_separation_m > 0.5, "{}", t.min_separation_m);
        let w = t.wire_for(AgentId(3)).expect("the leader moves");
        assert_eq!(Vector3::from(w.from_delta_m), -current[&AgentId(3)], "delta from its reference");
        let f = t.followers[0];
        let w = t.wire_for(f).expect("a follower moves");
        assert_eq!(Vector3::from(w.from_delta_m), current[&AgentId(3)] - current[&f]);
    }

    #[test]
    fn nothing_moves_when_the_formation_stays() {
        let followers = ids(&[2, 3]);
        let line = shape("line", 2, 1.5);
        let t = plan(&slots(AgentId(1), &followers, &line), AgentId(1), &line, TRANSITION_SPEED_MPS);
        assert_eq!((t.followers.clone(), t.duration_s), (followers, 0.0));
        assert_eq!(t.wire_for(AgentId(2)), None);
    }

    #[test]
    fn closest_approach_is_exact_for_crossing_paths() {
        let m = |from: [f64; 3], to: [f64; 3]| Move { from_m: from.into(), to_m: to.into() };
        let a = m([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        let b = m([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]);
        assert!(closest_approach_m(&a, &b) < 1e-12, "a head-on swap meets in the middle");
        let c = m([-1.0, 1.0, 0.0], [1.0, 1.0, 0.0]);
        assert!((closest_approach_m(&a, &c) - 1.0).abs() < 1e-12, "parallel, 1 m apart");
    }
}
