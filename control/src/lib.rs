//! Formation controllers: pure functions of (state, reference, gains) plus the little state a
//! controller owns (the IBS integral, the hinf-i observer). No I/O, no async; the Zenoh agent wraps this crate.
//!
//! # Layout
//! - [`gains`]: H-infinity gains designed from gamma and W1..W4 by Theorem 2, or checked when
//!   given; IBS gains; every violated condition is an error that names it and the axis.
//! - [`formation`]: the follower target `p_Fd, v_Fd, a_Fd, psi_Fd` from the leader's sample
//!   and `(d, rho, sigma)` (MODEL.md section 3), and named shapes for N followers.
//! - [`cascade`]: desired specific thrust -> thrust and desired tilt; the attitude law
//!   (MODEL.md section 4), shared by both controllers.
//! - [`hinf_i`]: hinf-i, H-infinity with integral action through a disturbance observer:
//!   its design (Theorem 2 extended, conditions (D1), (D2)), the observer and its thrust-to-mass
//!   estimate (projected to the documented mass range, (D3), (D4)).
//! - [`controller`]: the H-infinity, IBS (protected against windup or as the paper has it)
//!   and hinf-i translational laws and the [`Controller`] that runs one of them.

pub mod cascade;
pub mod controller;
pub mod formation;
pub mod gains;
pub mod hinf_i;

pub use controller::{ControlOutput, Controller, Law, NominalModel, Target};
pub use formation::{follower_target, Geometry, LeaderSample};
pub use gains::{AttitudeGains, GainError, HinfDesign, HinfGains, IbsGains, Violation};
pub use hinf_i::{HinfIDesign, HinfIGains};
