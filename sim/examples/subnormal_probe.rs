//! Times agent steps while a hovering vehicle's errors decay towards the subnormal range.
use control::Target;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for kind in [ControllerKind::Hinf, ControllerKind::Ibs] {
        let spec = RunSpec::new(Scenario::named("path1")?, Circumstance::Nominal, kind, 1)?;
        let mut agent = spec.agents(true).remove(0);
        let target = Target::hold(agent.vehicle.state.p + nalgebra::Vector3::new(0.1, -0.1, 0.2), 0.1);
        let mut k = 0u64;
        for window in 0..12 {
            let t0 = Instant::now();
            let mut smallest = f64::MAX;
            for _ in 0..100_000 {
                let o = agent.step(k, &target, 1e-3);
                k += 1;
                for x in o.state.to_array() {
                    if x != 0.0 {
                        smallest = smallest.min(x.abs());
                    }
                }
                let e = (o.target.p - o.state.p).norm();
                if e != 0.0 {
                    smallest = smallest.min(e * e);
                }
            }
            println!(
                "{kind} t={:>5} s: {:>6.1} ns/step, smallest nonzero |x| {:e}",
                (window + 1) * 100,
                t0.elapsed().as_nanos() as f64 / 1e5,
                smallest
            );
        }
    }
    Ok(())
}
