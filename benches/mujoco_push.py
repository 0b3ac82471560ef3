#!/usr/bin/env python3
"""MuJoCo rollout throughput on cylinder_push's scene: the reference numbers for
`cargo bench --bench arms -- --push`.

    python3 -m venv target/mujoco-venv && target/mujoco-venv/bin/pip install mujoco numpy
    target/mujoco-venv/bin/python benches/mujoco_push.py [--serve]

The scene is scenarios/cylinder_push.toml's: two upright cylinders of radius 0.25 m, half
height 0.1 m and 1 kg on a plane without gravity (the plane's own contact does not enter: the
bodies move on slide joints), each slide joint damped by 4 N s/m, friction 0.01 between them.
The pusher has slide joints along x and y, each with a force motor (gear 1, no control
limit); the cart has slide joints along x and y and a free hinge about z. Timestep 0.02 s,
MuJoCo's defaults otherwise (Euler integrator, Newton solver, pyramidal cones).

Every rollout starts at rest with the pusher touching the cart from the left (pusher at
x = -0.5, cart at the origin) and pushes it: the force on each axis is a drift of (2, 0) N
plus i.i.d. Gaussian noise of standard deviation sqrt(nu / dt) with nu = 0.3 N^2 s, per step
and axis (the scenario's noise), drawn once from `--seed`. One timed call is one
`mujoco.rollout.rollout(model, datas, initial_state, control)` over all N rollouts;
throughput is N * steps / wall time of the call. With `--serve` it answers requests
`ROLLOUTS THREADS` on stdin with the seconds of one call (after one untimed warm-up call per
configuration), so that a caller can interleave its own calls; without, it prints a table.
Before anything it replays a few rollouts with mj_step and prints, on stderr, the fraction of
steps with a contact between the two bodies (the workload is a push, not free flight).
"""

import argparse
import statistics
import sys
import time

import mujoco
import mujoco.rollout
import numpy as np

SCENE = """<mujoco model="cylinder_push">
  <option timestep="{dt}" gravity="0 0 0"/>
  <worldbody>
    <body name="pusher" pos="-0.5 0 0">
      <joint name="pusher_x" type="slide" axis="1 0 0" damping="4"/>
      <joint name="pusher_y" type="slide" axis="0 1 0" damping="4"/>
      <geom type="cylinder" size="0.25 0.1" mass="1" friction="0.01 0.005 0.0001"/>
    </body>
    <body name="cart" pos="0 0 0">
      <joint name="cart_x" type="slide" axis="1 0 0" damping="4"/>
      <joint name="cart_y" type="slide" axis="0 1 0" damping="4"/>
      <joint name="cart_yaw" type="hinge" axis="0 0 1"/>
      <geom type="cylinder" size="0.25 0.1" mass="1" friction="0.01 0.005 0.0001"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="pusher_x"/>
    <motor joint="pusher_y"/>
  </actuator>
</mujoco>
"""
DT = 0.02
NU = 0.3
DRIFT = (2.0, 0.0)


def model():
    return mujoco.MjModel.from_xml_string(SCENE.format(dt=DT))


def initial_state(m):
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    return state


def controls(rollouts, steps, seed):
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, np.sqrt(NU / DT), size=(rollouts, steps, 2))
    return noise + np.array(DRIFT)


def contact_fraction(m, control):
    """The fraction of steps at which the two bodies touch, over mj_step replays."""
    touching = total = 0
    for u in control:
        d = mujoco.MjData(m)
        for k in range(u.shape[0]):
            d.ctrl[:] = u[k]
            mujoco.mj_step(m, d)
            touching += d.ncon > 0
            total += 1
    return touching / total


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--serve", action="store_true", help="answer 'ROLLOUTS THREADS' requests on stdin")
    args = ap.parse_args()
    m = model()
    state0 = initial_state(m)
    print("contact in %.0f%% of the steps of 20 replayed rollouts"
          % (100 * contact_fraction(m, controls(20, args.steps, args.seed))), file=sys.stderr)
    inputs, datas, outputs, warm = {}, {}, {}, set()

    def call(rollouts, threads):
        if rollouts not in inputs:
            inputs[rollouts] = controls(rollouts, args.steps, args.seed)
            outputs[rollouts] = np.empty((rollouts, args.steps, state0.size))
        if threads not in datas:
            datas[threads] = [mujoco.MjData(m) for _ in range(threads)]
        run = lambda: mujoco.rollout.rollout(m, datas[threads], state0, inputs[rollouts],
                                             state=outputs[rollouts], persistent_pool=True)
        if (rollouts, threads) not in warm:
            warm.add((rollouts, threads))
            run()
        t0 = time.perf_counter()
        run()
        secs = time.perf_counter() - t0
        if not np.isfinite(outputs[rollouts]).all():
            sys.exit("non-finite state in a rollout")
        return secs

    if args.serve:
        print("ready", flush=True)
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            if len(words) != 2 or not all(w.isdigit() for w in words):
                sys.exit("bad request %r: expected 'ROLLOUTS THREADS'" % line)
            print("%.9f" % call(int(words[0]), int(words[1])), flush=True)
    else:
        print("| rollouts | threads | MuJoCo rollout-steps/s |")
        print("| --- | --- | --- |")
        for rollouts in (32, 1000):
            for threads in (1, 2):
                secs = statistics.median(call(rollouts, threads) for _ in range(args.repeats))
                print("| %d | %d | %.0f |" % (rollouts, threads, rollouts * args.steps / secs))
    mujoco.rollout.shutdown_persistent_pool()


if __name__ == "__main__":
    main()
