"""Throughput of the batched peers, for `cargo bench -p sim --bench batch` (BENCHMARKS.md).

Prints one JSON object per line: {"peer", "config", "worlds", "steps", "agent_steps_per_s"}.
Run with the venv of target/bench-venv (`jax[cpu]`, `crazyflow`, `rotorpy`); arguments are
the crazyflow world counts, e.g. `peers.py 10000 100000`.

- crazyflow (JAX on the CPU, `Sim(n_worlds, n_drones=1)`, state control, one jitted
  `lax.scan` over the steps): its default configuration (500 Hz dynamics, 100 Hz state
  controller) and with dynamics and every controller at 1 kHz like ours; compilation and a
  warm-up run are excluded, `block_until_ready` ends the timing.
- RotorPy (numpy, one vehicle, SE3 controller, hover): `Multirotor.step` + `SE3Control.update`
  at 1 kHz, the loop its `simulate` runs without sensors.
"""

import json
import os
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")


def crazyflow(n_worlds, steps, freq, state_freq):
    import jax
    import jax.numpy as jnp
    from crazyflow.control import Control
    from crazyflow.sim import Sim

    rates = dict(freq=freq, state_freq=state_freq, attitude_freq=freq, force_torque_freq=freq)
    if freq != 500:
        rates["body_rate_freq"] = freq
    sim = Sim(n_worlds=n_worlds, n_drones=1, control=Control.state, device="cpu", **rates)
    width = 16 if hasattr(Control, "body_rate") else 13  # [pos, vel, acc, yaw, ...]: hover at 1 m
    cmd = jnp.zeros((n_worlds, 1, width)).at[..., 2].set(1.0)
    if width == 16:
        cmd = cmd.at[..., 12].set(1.0)  # the identity quaternion
    sim.state_control(cmd)
    sim.step(steps)  # compile and warm up
    jax.block_until_ready(sim.data)
    start = time.perf_counter()
    sim.step(steps)
    jax.block_until_ready(sim.data)
    wall = time.perf_counter() - start
    return n_worlds * steps / wall


def rotorpy(steps):
    import numpy as np
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    vehicle = Multirotor(quad_params)
    controller = SE3Control(quad_params)
    trajectory = HoverTraj(x0=np.array([0.0, 0.0, 1.0]))
    state = dict(vehicle.initial_state)
    dt = 1e-3
    start = time.perf_counter()
    for i in range(steps):
        t = i * dt
        control = controller.update(t, state, trajectory.update(t))
        state = vehicle.step(state, control, dt)
    return steps / (time.perf_counter() - start)


def emit(peer, config, worlds, steps, rate):
    print(json.dumps({"peer": peer, "config": config, "worlds": worlds, "steps": steps,
                      "agent_steps_per_s": rate}), flush=True)


def main():
    counts = [int(a) for a in sys.argv[1:]] or [10_000, 100_000]
    for n in counts:
        steps = max(200, 20_000_000 // n)
        emit("crazyflow", "default (500 Hz dynamics, 100 Hz state control)", n, steps,
             crazyflow(n, steps, 500, 100))
        emit("crazyflow", "1 kHz dynamics and control", n, steps, crazyflow(n, steps, 1000, 1000))
    emit("rotorpy", "1 kHz, SE3 control, one vehicle", 1, 3000, rotorpy(3000))


if __name__ == "__main__":
    main()
