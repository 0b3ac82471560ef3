#!/usr/bin/env python3
"""Headless closed-loop runner for judo's (PyPI judo-rai 0.1.0) CEM on its cylinder_push task.

    python3 -m venv target/judo-venv && target/judo-venv/bin/pip install judo-rai
    target/judo-venv/bin/python benches/judo_push.py --episodes 20 --seed 0          # judo's own starts
    target/judo-venv/bin/python benches/judo_push.py --starts starts.json --seed 300  # given starts
    target/judo-venv/bin/python benches/judo_push.py --make-starts 20 --seed 300 > starts.json

It wires judo's own pieces together the way its dora app does, minus the middleware and the
wall-clock pacing: `judo.simulation.MJSimulation("cylinder_push")` is the plant (mj_step on the
task's model, no plant noise) and `judo.controller.make_controller("cylinder_push", "cem")` the
controller, with judo's task-specific overrides (CEM: 32 rollouts, 2 elites, 4 knots, noise ramp;
controller: 1 s horizon, zero-order spline, 20 Hz, 1 iteration). Every 1/control_freq s of
simulated time the controller gets the plant's state (`update_states(sim.sim_state)`) and runs
`update_action()` (timed with perf_counter, like judo's plan_time); between plans the plant
applies the nominal spline at its own time, as judo's SimulationNode does.

Offline stubs (no site-packages edits): `judo.tasks.base.download_and_extract_meshes` (called by
every Task.__init__, fetches meshes.zip from GitHub) is replaced by a no-op; cylinder_push uses
no meshes. Threads: judo's MJRolloutBackend opens a mujoco.rollout pool of num_rollouts (32)
threads; here it is replaced by a subclass with a pool of --rollout-threads (default 2) threads
and as many MjData, same model, same initial-state layout (time, qpos, qvel). The process is
pinned to at most 2 CPUs and BLAS/OpenMP pools are set to --rollout-threads.

Per episode seed s (= --seed + episode index) seeds numpy's global RNG (judo's reset and CEM both
draw from it) right before the start is drawn (judo's CylinderPush.reset: pusher at angle
2*pi*U on the 1 m ring, cart at angle 2*pi*U on the 2 m ring) or set from the JSON file.
"""

import argparse
import json
import os
import sys
import time

THREADS = 2
for _i, _a in enumerate(sys.argv):
    if _a == "--rollout-threads" and _i + 1 < len(sys.argv):
        THREADS = max(1, int(sys.argv[_i + 1]))
    elif _a.startswith("--rollout-threads="):
        THREADS = max(1, int(_a.split("=", 1)[1]))
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = str(THREADS)
try:
    _cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, _cpus[:2])
except (AttributeError, OSError):
    pass

import numpy as np  # noqa: E402
import mujoco  # noqa: E402
from mujoco.rollout import Rollout  # noqa: E402

import judo.tasks.base as _judo_task_base  # noqa: E402

_judo_task_base.download_and_extract_meshes = lambda *a, **k: None  # offline stub

from judo.app.structs import SplineData  # noqa: E402
from judo.controller import make_controller  # noqa: E402
from judo.simulation import MJSimulation  # noqa: E402
from judo.utils.mj_rollout_backend import MJRolloutBackend  # noqa: E402

GOAL = np.zeros(2)


class PooledRolloutBackend(MJRolloutBackend):
    """judo's MJRolloutBackend with a fixed-size thread pool instead of one thread per rollout.

    num_threads stays the batch size (the controller compares it to num_rollouts)."""

    def __init__(self, model, num_threads, pool_threads):
        self.num_threads = num_threads
        self.model = model
        self.pool_threads = pool_threads
        self._datas = [mujoco.MjData(model) for _ in range(pool_threads)]
        self._rollout_obj = Rollout(nthread=pool_threads if pool_threads > 1 else 0)

    def rollout(self, x0, controls, last_policy_output=None):
        if x0.ndim == 1:
            x0 = np.tile(x0, (self.num_threads, 1))
        # judo prepends wall-clock time to the state; kept as is (nothing here depends on time)
        full_states = np.concatenate([time.time() * np.ones((x0.shape[0], 1)), x0], axis=-1)
        assert full_states.shape[-1] == self.model.nq + self.model.nv + 1
        assert controls.shape == (x0.shape[0], controls.shape[1], self.model.nu)
        _states, _sensors = self._rollout_obj.rollout(self.model, self._datas, full_states, controls)
        return np.array(_states)[..., 1:], np.array(_sensors), None

    def update(self, num_threads):
        self.num_threads = num_threads

    def close(self):
        self._rollout_obj.close()


def make_starts(n, seed):
    """pathint-style starts: pusher on the 1 m ring, cart on the 2 m ring, uniform angles."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a, b = rng.uniform(0.0, 2 * np.pi, size=2)
        out.append({"pusher": [float(np.cos(a)), float(np.sin(a))], "cart": [float(2 * np.cos(b)), float(2 * np.sin(b))]})
    return out


def run_episode(seed, start, duration, control_freq, pool_threads, iters=None):
    sim = MJSimulation(init_task="cylinder_push")
    ctrl = make_controller("cylinder_push", "cem")
    if control_freq is not None:
        ctrl.controller_cfg.control_freq = control_freq
    if iters is not None:
        ctrl.controller_cfg.max_opt_iters = iters
    if pool_threads is not None:
        ctrl.rollout_backend._rollout_obj.close()
        ctrl.rollout_backend = PooledRolloutBackend(ctrl.model, ctrl.optimizer_cfg.num_rollouts, pool_threads)

    np.random.seed(seed)
    task = sim.task
    if start is None:
        task.reset()  # judo's own start distribution
    else:
        task.data.qpos[:] = np.r_[start["pusher"], start["cart"]]
        task.data.qvel[:] = 0.0
        task.data.time = 0.0
        mujoco.mj_forward(task.model, task.data)
    ctrl.reset()  # fresh nominal (zeros), spline at t = 0
    m, d = task.model, task.data
    start_used = {"pusher": d.qpos[0:2].tolist(), "cart": d.qpos[2:4].tolist()}

    dt = sim.timestep
    nsteps = int(round(duration / dt))
    period = 1.0 / ctrl.controller_cfg.control_freq
    next_plan = 0.0
    spline = None
    plan_ms = []
    plan_cpu_ms = []  # process CPU (all threads) per plan
    peak_ctrl = np.zeros(m.nu)
    peak_force = np.zeros(m.nu)
    first_5cm = None
    last_out_5cm = 0.0
    contact_steps = 0
    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    for k in range(nsteps):
        if d.time >= next_plan - 1e-9:
            ctrl.update_states(sim.sim_state)
            t0, c0 = time.perf_counter(), time.process_time()
            ctrl.update_action()
            plan_ms.append(1e3 * (time.perf_counter() - t0))
            plan_cpu_ms.append(1e3 * (time.process_time() - c0))
            spline = SplineData(ctrl.times, ctrl.nominal_knots, kind=ctrl.spline_order).spline()
            next_plan += period
        u = spline(d.time)
        sim.step(u)
        peak_ctrl = np.maximum(peak_ctrl, np.abs(d.ctrl))
        peak_force = np.maximum(peak_force, np.abs(d.actuator_force))
        contact_steps += d.ncon > 0
        dist = float(np.linalg.norm(d.qpos[2:4] - GOAL))
        if dist < 0.05:
            if first_5cm is None:
                first_5cm = float(d.time)
        else:
            last_out_5cm = float(d.time)
        if not np.isfinite(d.qpos).all():
            break
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    sim_s = nsteps * dt
    ctrl.rollout_backend.close() if hasattr(ctrl.rollout_backend, "close") else None
    final = float(np.linalg.norm(d.qpos[2:4] - GOAL))
    pt = np.array(plan_ms)
    return {
        "seed": seed,
        "start": start_used,
        "final_cart_dist_m": final,
        "within_0.3m": final < 0.3,
        "first_within_5cm_s": first_5cm,
        "settled_within_5cm_s": (last_out_5cm + dt) if final < 0.05 else None,
        "final_pusher": d.qpos[0:2].tolist(),
        "peak_abs_ctrl": peak_ctrl.tolist(),  # position targets (m), ctrlrange +-10
        "peak_abs_actuator_force_N": peak_force.tolist(),  # kp*(ctrl - q), forcerange +-1000
        "contact_fraction": contact_steps / nsteps,
        "plans": len(plan_ms),
        "plan_ms": {"median": float(np.median(pt)), "p99": float(np.percentile(pt, 99)), "max": float(pt.max())},
        "plan_cpu_ms": {"median": float(np.median(plan_cpu_ms)), "p99": float(np.percentile(plan_cpu_ms, 99)),
                        "max": float(np.max(plan_cpu_ms))},
        "cpu_s_per_sim_s": cpu / sim_s,
        "wall_s_per_sim_s": wall / sim_s,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--starts", help="JSON file: list of {'pusher': [x, y], 'cart': [x, y]}")
    ap.add_argument("--episodes", type=int, default=20, help="episodes on judo's own starts (without --starts)")
    ap.add_argument("--seed", type=int, default=0, help="episode i uses numpy seed SEED + i")
    ap.add_argument("--duration", type=float, default=15.0, help="simulated seconds per episode")
    ap.add_argument("--control-freq", type=float, default=None, help="replan rate, Hz (judo default 20)")
    ap.add_argument("--iters", type=int, default=None, help="CEM iterations per plan (judo default 1)")
    ap.add_argument("--rollout-threads", type=int, default=2,
                    help="mujoco.rollout pool threads; 0 = judo's stock backend (one thread per rollout)")
    ap.add_argument("--make-starts", type=int, default=None, help="print N pathint-style starts (seeded) and exit")
    ap.add_argument("--full", action="store_true", help="print every episode's record (default: summary + compact rows)")
    args = ap.parse_args()

    if args.make_starts is not None:
        print(json.dumps(make_starts(args.make_starts, args.seed), indent=1))
        return

    starts = json.load(open(args.starts)) if args.starts else [None] * args.episodes
    pool = None if args.rollout_threads == 0 else args.rollout_threads
    eps = []
    load0 = os.getloadavg()[0]
    for i, s in enumerate(starts):
        r = run_episode(args.seed + i, s, args.duration, args.control_freq, pool, args.iters)
        eps.append(r)
        print("ep %2d seed %d final %.4f m first5cm %s plan med %.2f ms (cpu %.2f) cpu/sim %.3f" % (
            i, r["seed"], r["final_cart_dist_m"], r["first_within_5cm_s"], r["plan_ms"]["median"],
            r["plan_cpu_ms"]["median"],
            r["cpu_s_per_sim_s"]), file=sys.stderr, flush=True)

    finals = np.array([e["final_cart_dist_m"] for e in eps])
    allplans = [e["plan_ms"] for e in eps]
    f5 = [e["first_within_5cm_s"] for e in eps if e["first_within_5cm_s"] is not None]
    summary = {
        "episodes": len(eps),
        "source": args.starts or "judo CylinderPush.reset",
        "seeds": [args.seed, args.seed + len(eps) - 1],
        "duration_s": args.duration,
        "control_freq_hz": args.control_freq or 20.0,
        "rollout_pool_threads": args.rollout_threads,
        "within_0.3m": int(sum(e["within_0.3m"] for e in eps)),
        "final_cart_dist_cm": {"median": 100 * float(np.median(finals)), "max": 100 * float(finals.max()),
                               "min": 100 * float(finals.min())},
        "reached_5cm": len(f5),
        "first_within_5cm_s": {"median": float(np.median(f5)), "max": float(max(f5))} if f5 else None,
        "peak_abs_ctrl_max": np.max([e["peak_abs_ctrl"] for e in eps], axis=0).tolist(),
        "peak_abs_force_N": {"median": np.median([e["peak_abs_actuator_force_N"] for e in eps], axis=0).tolist(),
                             "max": np.max([e["peak_abs_actuator_force_N"] for e in eps], axis=0).tolist()},
        "plan_ms": {"median_of_medians": float(np.median([p["median"] for p in allplans])),
                    "p99_max": float(max(p["p99"] for p in allplans)),
                    "max": float(max(p["max"] for p in allplans))},
        "plan_cpu_ms_median_of_medians": float(np.median([e["plan_cpu_ms"]["median"] for e in eps])),
        "wall_s_per_sim_s_median": float(np.median([e["wall_s_per_sim_s"] for e in eps])),
        "loadavg_start_end": [load0, os.getloadavg()[0]],
        "cpu_s_per_sim_s": {"median": float(np.median([e["cpu_s_per_sim_s"] for e in eps])),
                            "max": float(max(e["cpu_s_per_sim_s"] for e in eps))},
    }
    out = {"summary": summary}
    if args.full:
        out["episodes"] = eps
    else:
        out["episodes"] = [{k: e[k] for k in ("seed", "final_cart_dist_m", "within_0.3m", "first_within_5cm_s",
                                              "settled_within_5cm_s", "peak_abs_ctrl", "peak_abs_actuator_force_N",
                                              "plan_ms", "plan_cpu_ms", "cpu_s_per_sim_s")} for e in eps]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
