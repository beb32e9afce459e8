//! A vehicle slot's lanes ([`Slot`]) built from the agents of its worlds: the true and the
//! nominal parameters, the gains of each law, the state and the disturbance models.

use super::lanes::{self, Ctrl, LawKind, MixerLanes, Plant, Slot};
use super::{lane_fn, LANES};
use crate::fleet::Agent;
use control::Law;
use nalgebra::Vector3;

fn v3(f: impl Fn(usize) -> Vector3<f64>) -> [[f64; LANES]; 3] {
    let vs: [Vector3<f64>; LANES] = core::array::from_fn(f);
    core::array::from_fn(|a| core::array::from_fn(|i| vs[i][a]))
}

pub(super) fn slot(agents: &[&Agent]) -> Slot {
    let a = |i: usize| agents[i.min(agents.len() - 1)];
    let law = LawKind::of(&a(0).controller.law);
    let gains = |i: usize| -> (Vector3<f64>, Vector3<f64>, [Vector3<f64>; 3], Vector3<f64>) {
        let z = Vector3::zeros();
        match a(i).controller.law {
            Law::Hinf(k) => (k.k_p, k.k_v, [z; 3], z),
            Law::Ibs(k) | Law::IbsUnprotected(k) => (z, z, [k.b, k.c, k.k], z),
            Law::HinfI(k) => {
                let dt = a(i).controller.dt_s;
                (k.hinf.k_p, k.hinf.k_v, [z; 3], k.observer_rad_s.map(|l| -(-l * dt).exp_m1()))
            }
        }
    };
    let mixer = |p: &dyn Fn(usize) -> plant::VehicleParams| MixerLanes {
        kf: lane_fn(|i| p(i).kf_n_s2),
        kd: lane_fn(|i| p(i).kd_nm_s2),
        lkf: lane_fn(|i| p(i).arm_m * p(i).kf_n_s2),
    };
    let truth = |i: usize| a(i).vehicle.params;
    let model = |i: usize| a(i).controller.model;
    let inv_mass = lane_fn(|i| 1.0 / truth(i).mass_kg);
    let plant = Plant {
        gravity: lane_fn(|i| truth(i).gravity_mps2),
        inertia: v3(|i| truth(i).inertia_kg_m2),
        inv_mass,
        inv_inertia: v3(|i| truth(i).inertia_kg_m2.map(|j| 1.0 / j)),
        rotor_inertia: lane_fn(|i| truth(i).rotor_inertia_kg_m2),
        hover_thrust: lane_fn(|i| truth(i).hover_thrust_n()),
        mixer: mixer(&|i| truth(i)),
    };
    let ctrl = Ctrl {
        k_p: v3(|i| gains(i).0),
        k_v: v3(|i| gains(i).1),
        ibs_b: v3(|i| gains(i).2[0]),
        ibs_c: v3(|i| gains(i).2[1]),
        ibs_k: v3(|i| gains(i).2[2]),
        k_zeta: v3(|i| a(i).controller.attitude.k_zeta),
        k_eta: v3(|i| a(i).controller.attitude.k_eta),
        alpha: v3(|i| gains(i).3),
        dt: lane_fn(|i| a(i).controller.dt_s),
        mass: lane_fn(|i| model(i).mass_kg),
        gravity: lane_fn(|i| model(i).gravity_mps2),
        rotor_inertia: lane_fn(|i| model(i).rotor_inertia_kg_m2),
        nominal_mixer: mixer(&|i| model(i).mixer),
        hover: lane_fn(|i| model(i).mass_kg * model(i).gravity_mps2),
        thrust_to_mass: lane_fn(|_| 1.0),
        ..Ctrl::default()
    };
    let disturbance: Vec<_> = (0..LANES).map(|i| a(i).disturbance.clone()).collect();
    let state = |i: usize| a(i).vehicle.state;
    Slot {
        law,
        p: v3(|i| state(i).p),
        v: v3(|i| state(i).v),
        zeta: v3(|i| state(i).zeta),
        eta: v3(|i| state(i).eta),
        omega_r: lane_fn(|i| a(i).vehicle.last.omega_r_rad_s),
        plant,
        ctrl,
        disturbance,
        forcing: lanes::ForceLanes::default(),
        attitude_id: [None; LANES],
    }
}
