#!/usr/bin/env python3
"""MuJoCo rollout throughput on the project's two 7-dof arms: the reference numbers for
`cargo bench --bench arms`.

    python3 -m venv target/mujoco-venv && target/mujoco-venv/bin/pip install mujoco numpy
    target/mujoco-venv/bin/python benches/mujoco_arms.py [--json FILE] [--help for the options]

What it measures
----------------
The sampling job of a path-integral controller, done by MuJoCo: N open-loop rollouts of
`steps` steps each from one start state, every rollout with its own random joint torques.
One timed call is one `mujoco.rollout.rollout(model, datas, initial_state, control)` over all
N rollouts (the states of every step are written to a preallocated array, as the call always
does). Throughput is rollout-steps per second, N * steps / wall time of the call. Each
configuration gets one untimed warm-up call and then `--repeats` timed calls (at least 5);
the table gives the median (and the median process CPU time over wall time: about the thread
count on an idle machine, less when other work shares the cores). Configurations: 1 and 2 threads (1 MjData: the calling thread;
2 MjData: MuJoCo's rollout thread pool with 2 threads, created once by the warm-up
and kept, `persistent_pool=True`), contacts on and off (off:
`model.opt.disableflags |= mjDSBL_CONTACT`, which skips collision detection and contact
constraints; joint limits stay on in both). The torques, N(0, `--torque-std`) i.i.d. per
rollout, step and joint, are drawn once from `--seed` and are the same for every robot and
configuration.

Gravity compensation (`--gravity-compensation`, default on): every body of the arm gets
`gravcomp = 1` through the spec (`MjSpec` body attribute, compiled to `model.body_gravcomp`),
so MuJoCo adds each body's weight, mapped to joint torques through its Jacobian, as a passive
force at every step: the exact holding torque at the current pose. The random torques act on
top of it. This is the Rust side's workload: its rollouts apply the holding torque (gravity
compensation) plus the random torques, so the arms wobble around the ready pose instead of
falling. Before timing, each robot gets a check: a rollout of 50 steps with zero torques from
the ready pose (contacts on) must stay within 1e-3 rad of it (the script stops otherwise); the
report prints that largest deviation (about 1e-15 rad or less: the arms hover). With `off`
the arms fall under gravity (the same check then reports deviations of about 2 rad).

Why: the Rust engine samples the same kind of rollouts on Rapier; this script gives the
same workload on a mainstream engine, on this machine, for comparison.

The models
----------
Built from the URDF files in this repository with `mujoco.MjSpec.from_file`, then edited
through the spec:

- panda: `robots/example-robot-data/robots/panda_description/urdf/panda.urdf` (fetched by
  `robots/tools/fetch_example_robot_data.py`). Its `package://` mesh paths are rewritten to
  absolute paths in a temporary copy of the URDF. MuJoCo reads STL and OBJ, not Collada: the
  visual meshes (.dae) are dropped (`discardvisual`), the collision meshes (STL) are kept,
  and MuJoCo collides with their convex hulls. The fingers' collision shapes are boxes. The
  two finger joints are deleted, so the fingers are rigid parts of the hand (closed, q = 0).
  The SRDF's `disable_collisions` pairs (`srdf/panda.srdf`) become `<exclude>` body pairs.
- arm7: `robots/arm7_description/urdf/arm7.urdf`, each link's collision mesh a 16-sided
  cylinder (STL), replaced by the capsule inscribed in it: the cylinder's axis and radius
  (0.06 m, wrist links 0.04 m) are read from the STL, and the capsule's segment is the axis
  shortened by one radius at each end, so the capsule lies inside the cylinder and no new
  overlap appears; a cylinder shorter than its diameter (link3, the elbow) becomes a sphere
  of the cylinder's radius at its centre.
- arm7-mesh: the same URDF with its STL meshes kept (MuJoCo collides with their convex
  hulls, which for these cylinders are the meshes themselves).
  For both arm7 models the joints, limits, masses and inertias are the URDF's.

Both: `fusestatic` off (every URDF link stays a body, so the SRDF names resolve), a floor
plane at z = 0, one sphere obstacle of radius 0.05 m (at (0.5, 0, 0.3) unless `--obstacle`
says otherwise), one torque motor per arm joint (gear 1, no control limit), timestep 0.02 s,
gravity -9.81 m/s^2 along z, and MuJoCo's defaults for everything else (Euler integrator,
Newton solver, pyramidal friction cones, default solref/solimp). Every rollout starts at
rest at the Panda's ready pose q = [0, -0.785, 0, -2.356, 0, 1.571, 0.785].

With gravity compensation (the default) the arms stay up: over a second of N(0, 1 N m)
torques joints 1-4 wander by a few tenths of a rad from the ready pose (at most about 1.4
rad), while the light wrist joints 5-7 swing by one to a few rad (joint 7 even past its
+-2.9 rad limit, on arm7 by several rad: MuJoCo's joint limits are soft, default solref, at
dt 0.02 s). The arms
reach neither the floor nor the obstacle, so the contacts-on runs see few contacts, all
link-link: a replay of 200 rollouts (seed 0) counts about 0.008 contacts per step on the
Panda (link5 against the fingers), 0.014 on arm7 (link5-link7) and 0.76 on arm7-mesh
(link5-link7: the meshes' hulls touch at the wrist in about half of all steps, the inscribed
capsules rarely). Without it (`off`) torques of about 1 N m do not hold the arms up: they
sag and fold (shoulder to its limit, elbow closed, the Panda's hand onto the floor), and the
same replay counts about 1.0 contacts per step on the Panda (0.45 link-floor, 0.57
link-link), 0.74 on arm7 and 2.6 on arm7-mesh (all link-link); the arms fall away from the
obstacle, which they do not reach in one second.

What "contacts on" counts
-------------------------
MuJoCo's default contact filter, unchanged: all geoms have contype = conaffinity = 1, and
a geom pair is tested unless both geoms sit on the same rigid group of bodies (bodies welded
together without joints: the hand, its fingers and link7 are one; link0 is welded to the
world, as are the floor and the obstacle), or one body is the other's parent (not applied
when the parent is the world group: link1 against link0 is tested), or the body pair is
excluded (the Panda's SRDF pairs; arm7 has none). That leaves link-floor, link-obstacle and
link-link pairs; the script lists their numbers per robot, and replays `--replay` of the
rollouts with `mj_step` to report how many contacts are active per step (and checks that the
replay reproduces the rollout's states, and that every contact it sees is one of the listed
pairs).
"""

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

REPO = Path(__file__).resolve().parent.parent
PANDA_DIR = REPO / "robots" / "example-robot-data" / "robots" / "panda_description"
ARM7_DIR = REPO / "robots" / "arm7_description"
READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
OBSTACLE_POS = (0.5, 0.0, 0.3)
OBSTACLE_RADIUS = 0.05
TIMESTEP = 0.02
HOVER_STEPS = 50  # zero-torque check of the gravity compensation
HOVER_TOL = 1e-3  # rad

ROBOTS = {
    "panda": {
        "urdf": PANDA_DIR / "urdf" / "panda.urdf",
        "srdf": PANDA_DIR / "srdf" / "panda.srdf",
        "package_uri": "package://example-robot-data/robots/panda_description/",
        "package_dir": PANDA_DIR,
        "arm_joints": ["panda_joint%d" % i for i in range(1, 8)],
        "welded_joints": ["panda_finger_joint1", "panda_finger_joint2"],
    },
}
for _geometry in ("capsule", "mesh"):
    ROBOTS["arm7" if _geometry == "capsule" else "arm7-mesh"] = {
        "urdf": ARM7_DIR / "urdf" / "arm7.urdf",
        "srdf": None,
        "package_uri": "package://arm7_description/",
        "package_dir": ARM7_DIR,
        "arm_joints": ["joint%d" % i for i in range(1, 8)],
        "welded_joints": [],
        "geometry": _geometry,
    }


def mujoco_urdf(robot, out_dir):
    """A copy of the robot's URDF that MuJoCo's URDF compiler reads: `package://` paths made
    absolute, and a <mujoco><compiler/> element (keep the path, drop visuals, keep bodies)."""
    urdf = robot["urdf"]
    if not urdf.is_file():
        hint = " (run python3 robots/tools/fetch_example_robot_data.py)" if "example-robot-data" in str(urdf) else ""
        sys.exit("missing %s%s" % (urdf, hint))
    text = urdf.read_text()
    text = text.replace(robot["package_uri"], str(robot["package_dir"]) + "/")
    if "package://" in text:
        sys.exit("%s: a package:// path is left after the rewrite" % urdf)
    end = text.rfind("</robot>")
    compiler = '<mujoco><compiler strippath="false" discardvisual="true" fusestatic="false"/></mujoco>\n'
    out = Path(out_dir) / urdf.name
    out.write_text(text[:end] + compiler + text[end:])
    return out


def srdf_disabled_pairs(srdf):
    """The (link1, link2) pairs of an SRDF's <disable_collisions> elements."""
    root = ET.parse(srdf).getroot()
    return [(e.get("link1"), e.get("link2")) for e in root.iter("disable_collisions")]


def read_stl(path):
    """Vertices (n x 3 x 3) of a binary STL file."""
    data = Path(path).read_bytes()
    (count,) = np.frombuffer(data, dtype="<u4", count=1, offset=80)
    if len(data) != 84 + 50 * int(count):
        raise ValueError("%s: not a binary STL" % path)
    rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    return np.frombuffer(data, dtype=rec, count=int(count), offset=84)["v"].astype(float)


def cylinder_of_stl(path):
    """(a, b, r): axis end points and radius of a mesh that is a straight prism with flat caps.

    The axis is the facet normal along which all vertices project onto just two values (the
    two caps); r is the largest distance of a vertex from the axis."""
    tri = read_stl(path)
    verts = tri.reshape(-1, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    for n in normals:
        length = np.linalg.norm(n)
        if length < 1e-12:
            continue
        u = n / length
        s = verts @ u
        if np.unique(np.round(s, 6)).size == 2:
            lo, hi = s.min(), s.max()
            a = verts[np.isclose(s, lo, atol=1e-6)].mean(axis=0)
            b = verts[np.isclose(s, hi, atol=1e-6)].mean(axis=0)
            axis = (b - a) / np.linalg.norm(b - a)
            rel = verts - a
            r = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1).max()
            return a, b, float(r)
    raise ValueError("%s: not a prism with flat caps" % path)


def capsules_for_meshes(spec):
    """Replace every mesh geom by the capsule inscribed in its cylinder (see the docstring).
    Returns [(body, radius, segment length)]."""
    meshes = {m.name: m for m in spec.meshes}
    out = []
    for g in spec.geoms:
        if g.type != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = meshes[g.meshname]
        a, b, r = cylinder_of_stl(mesh.file)
        # Mesh vertices are in the geom's frame (the URDF collision origin) inside the link.
        pos, quat = np.array(g.pos, dtype=float), np.array(g.quat, dtype=float)
        ends = []
        for p in (a, b):
            w = np.zeros(3)
            mujoco.mju_rotVecQuat(w, p, quat)
            ends.append(w + pos)
        a, b = ends
        length = np.linalg.norm(b - a)
        u = (b - a) / length
        g.meshname = ""
        g.pos = [0.0, 0.0, 0.0]
        g.quat = [1.0, 0.0, 0.0, 0.0]
        if length > 2 * r:
            g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            g.size = [r, 0.0, 0.0]
            g.fromto = np.concatenate([a + r * u, b - r * u])
            out.append((g.parent.name, r, length - 2 * r))
        else:
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [r, 0.0, 0.0]
            g.pos = (a + b) / 2
            out.append((g.parent.name, r, 0.0))
    for m in list(spec.meshes):
        spec.delete(m)
    return out


def build(name, obstacle_pos, gravcomp):
    """Compile one robot's benchmark model, with gravity compensation on every body of the arm
    if `gravcomp`. Returns (model, info dict)."""
    robot = ROBOTS[name]
    info = {"urdf": str(robot["urdf"].relative_to(REPO))}
    with tempfile.TemporaryDirectory() as tmp:
        spec = mujoco.MjSpec.from_file(str(mujoco_urdf(robot, tmp)))
        # Weld the fingers: delete their joints and the equality of the URDF's <mimic>.
        welded = set(robot["welded_joints"])
        for eq in list(spec.equalities):
            if eq.type == mujoco.mjtEq.mjEQ_JOINT and {eq.name1, eq.name2} & welded:
                spec.delete(eq)
        for jname in robot["welded_joints"]:
            spec.delete(spec.joint(jname))
        info["welded_joints"] = robot["welded_joints"]
        if robot.get("geometry") == "capsule":
            info["geometry"] = "capsules inscribed in the STL cylinders"
            info["capsules"] = [
                {"body": body, "radius": round(float(r), 6), "segment": round(float(seg), 6)}
                for body, r, seg in capsules_for_meshes(spec)
            ]
        elif robot.get("geometry") == "mesh":
            info["geometry"] = "STL meshes (convex hulls)"
        else:
            info["geometry"] = "collision STL meshes (convex hulls), finger boxes"
        excludes = 0
        if robot["srdf"] is not None:
            for l1, l2 in srdf_disabled_pairs(robot["srdf"]):
                if spec.body(l1) is None or spec.body(l2) is None:
                    sys.exit("%s: SRDF link %s or %s is not a body" % (name, l1, l2))
                spec.add_exclude(bodyname1=l1, bodyname2=l2)
                excludes += 1
        info["exclude_pairs"] = excludes
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
        spec.worldbody.add_geom(
            name="obstacle",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[OBSTACLE_RADIUS, 0, 0],
            pos=list(obstacle_pos),
            contype=1,
            conaffinity=1,
        )
        for jname in robot["arm_joints"]:
            act = spec.add_actuator(name="motor_" + jname, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_motor()
            act.gear = [1, 0, 0, 0, 0, 0]
        spec.option.timestep = TIMESTEP
        spec.option.gravity = [0, 0, -9.81]
        arm_bodies = [b for b in spec.bodies if b.name != spec.worldbody.name]
        if gravcomp:
            for b in arm_bodies:
                b.gravcomp = 1.0
        model = spec.compile()
    if model.nq != 7 or model.nv != 7 or model.nu != 7:
        sys.exit("%s: expected 7 dofs and 7 motors, got nq %d nv %d nu %d" % (name, model.nq, model.nv, model.nu))
    want = 1.0 if gravcomp else 0.0
    if model.body_gravcomp[0] != 0 or not np.all(model.body_gravcomp[1:] == want):
        sys.exit("%s: body_gravcomp %s, expected %g on every arm body" % (name, model.body_gravcomp, want))
    info["gravcomp_bodies"] = len(arm_bodies) if gravcomp else 0
    info.update(nq=model.nq, nv=model.nv, nu=model.nu, nbody=model.nbody, ngeom=model.ngeom)
    info["candidate_pairs"] = {k: len(v) for k, v in candidate_pairs(model).items()}
    return model, info


def candidate_pairs(model):
    """The geom pairs MuJoCo's default filter lets through to collision tests (mj_collision's
    body-pair filter, contype/conaffinity and the exclude list), by kind."""
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    obstacle = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "obstacle")
    excluded = set(int(s) for s in model.exclude_signature)
    filterparent = not (model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    out = {"floor": [], "obstacle": [], "self": []}
    for g1 in range(model.ngeom):
        for g2 in range(g1 + 1, model.ngeom):
            if not (model.geom_contype[g1] & model.geom_conaffinity[g2] or model.geom_contype[g2] & model.geom_conaffinity[g1]):
                continue
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            w1, w2 = int(model.body_weldid[b1]), int(model.body_weldid[b2])
            if w1 == w2 or (model.body_dofnum[w1] == 0 and model.body_dofnum[w2] == 0):
                continue
            if filterparent and w1 and w2:
                p1 = model.body_weldid[model.body_parentid[w1]]
                p2 = model.body_weldid[model.body_parentid[w2]]
                if w1 == p2 or w2 == p1:
                    continue
            lo, hi = min(b1, b2), max(b1, b2)
            if (lo << 16) + hi in excluded or (hi << 16) + lo in excluded:
                continue
            kind = "floor" if floor in (g1, g2) else "obstacle" if obstacle in (g1, g2) else "self"
            out[kind].append((g1, g2))
    return out


def start_state(model):
    data = mujoco.MjData(model)
    data.qpos[:] = READY
    mujoco.mj_forward(model, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state, data.ncon


def hover_check(model, state0, steps):
    """Largest |q - ready pose| (rad) over a rollout of `steps` steps with zero torques from
    the start state, contacts on."""
    disableflags = model.opt.disableflags
    set_contacts(model, True)
    states, _ = mujoco.rollout.rollout(model, mujoco.MjData(model), state0, np.zeros((1, steps, model.nu)))
    model.opt.disableflags = disableflags
    data = mujoco.MjData(model)
    dev = 0.0
    for state in states[0]:
        mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        dev = max(dev, float(np.abs(data.qpos - READY).max()))
    return dev


def set_contacts(model, on):
    bit = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    if on:
        model.opt.disableflags &= ~bit
    else:
        model.opt.disableflags |= bit


def time_rollouts(model, threads, state0, control, out, repeats):
    """One warm-up call, then `repeats` timed calls; returns the wall times (s), the process
    CPU times (s: all threads; below threads x wall time when other work shares the cores)
    and the number of bad-acceleration warnings (MuJoCo resets a diverging rollout to qpos0)."""
    datas = [mujoco.MjData(model) for _ in range(threads)]

    def call():
        mujoco.rollout.rollout(model, datas, state0, control, state=out, persistent_pool=True)

    call()
    times, cpu = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    if not np.isfinite(out).all():
        sys.exit("non-finite state in a rollout")
    bad = sum(int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) for d in datas)
    return times, cpu, bad


def replay(model, state0, control, rollout_states):
    """Replay rollouts with mj_step (contacts on): contacts per step by kind, the largest
    difference to the rollout's states, and whether every contact is a listed candidate."""
    pairs = candidate_pairs(model)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    obstacle = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "obstacle")
    kind_of = {p: k for k, v in pairs.items() for p in v}
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, spec))
    counts = {"floor": 0, "obstacle": 0, "self": 0}
    by_bodies = {}
    steps_with_contact = 0
    rollouts_with_contact = 0
    unknown = 0
    diff = 0.0
    for i in range(control.shape[0]):
        mujoco.mj_resetData(model, data)
        mujoco.mj_setState(model, data, state0, spec)
        touched = False
        for t in range(control.shape[1]):
            data.ctrl[:] = control[i, t]
            mujoco.mj_step(model, data)
            mujoco.mj_getState(model, data, state, spec)
            diff = max(diff, float(np.abs(state - rollout_states[i, t]).max()))
            if data.ncon:
                steps_with_contact += 1
                touched = True
            for c in data.contact[: data.ncon] if data.ncon else []:
                key = (min(c.geom1, c.geom2), max(c.geom1, c.geom2))
                if key in kind_of:
                    counts[kind_of[key]] += 1
                else:
                    unknown += 1
                names = [model.body(model.geom_bodyid[g]).name for g in key]
                for g, label in ((floor, "floor"), (obstacle, "obstacle")):
                    if g in key:
                        names = [label, names[1 - key.index(g)]]
                pair = "-".join(names)
                by_bodies[pair] = by_bodies.get(pair, 0) + 1
        rollouts_with_contact += touched
    total = control.shape[0] * control.shape[1]
    return {
        "rollouts": int(control.shape[0]),
        "mean_contacts_per_step": {k: v / total for k, v in counts.items()},
        "mean_contacts_per_step_by_bodies": {
            k: v / total for k, v in sorted(by_bodies.items(), key=lambda kv: -kv[1])
        },
        "steps_with_contact": steps_with_contact / total,
        "rollouts_with_contact": rollouts_with_contact / control.shape[0],
        "contacts_not_in_candidates": unknown,
        "max_abs_state_diff_vs_rollout": diff,
    }


def serve(args):
    """Answers timing requests from stdin (see `--serve`), so that a caller can interleave
    MuJoCo's calls with its own and both see the same load on a shared machine."""
    control = np.random.default_rng(args.seed).normal(0.0, args.torque_std, size=(args.rollouts, args.steps, 7))
    gravcomp = args.gravity_compensation == "on"
    models = {}
    for name in args.robots:
        model, _ = build(name, args.obstacle, gravcomp)
        state0, _ = start_state(model)
        hover = hover_check(model, state0, HOVER_STEPS)
        if gravcomp and not hover <= HOVER_TOL:
            sys.exit("%s: with gravity compensation the arm leaves the ready pose by %.2e rad" % (name, hover))
        models[name] = (model, state0, np.empty((args.rollouts, args.steps, state0.size)))
    datas = {}
    print("ready", flush=True)
    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        if len(words) != 3 or words[0] not in models or words[2] not in ("on", "off") or not words[1].isdigit():
            sys.exit("bad request %r: expected 'ROBOT THREADS on|off' with ROBOT one of %s" % (line, list(models)))
        name, threads, contacts = words[0], int(words[1]), words[2]
        model, state0, out = models[name]
        set_contacts(model, contacts == "on")
        key = (name, threads)
        if key not in datas:
            datas[key] = [mujoco.MjData(model) for _ in range(threads)]
        warm = (name, threads, contacts)
        if warm not in datas:
            datas[warm] = True
            mujoco.rollout.rollout(model, datas[key], state0, control, state=out, persistent_pool=True)
        t0 = time.perf_counter()
        mujoco.rollout.rollout(model, datas[key], state0, control, state=out, persistent_pool=True)
        secs = time.perf_counter() - t0
        if not np.isfinite(out).all():
            sys.exit("non-finite state in a rollout")
        print("%.9f" % secs, flush=True)
    mujoco.rollout.shutdown_persistent_pool()


def main():
    ap = argparse.ArgumentParser(
        description="Time mujoco.rollout.rollout on the Panda and arm7 arms (reference for `cargo bench --bench arms`). "
        "Prints a table of median rollout-steps per second; see the module docstring for the models.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--robots", nargs="+", choices=list(ROBOTS), default=list(ROBOTS),
                    help="robots to time (arm7: capsules inscribed in its STL cylinders; arm7-mesh: the STL meshes)")
    ap.add_argument("-n", "--rollouts", type=int, default=1000, help="rollouts per call (N)")
    ap.add_argument("--steps", type=int, default=50, help="steps per rollout (dt 0.02 s)")
    ap.add_argument("--repeats", type=int, default=7, help="timed calls per configuration (median reported; >= 5)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="thread counts (one MjData per thread)")
    ap.add_argument("--torque-std", type=float, default=1.0, help="std of the Gaussian joint torques, N m")
    ap.add_argument("--seed", type=int, default=0, help="seed of the torque draws")
    ap.add_argument("--replay", type=int, default=20,
                    help="rollouts replayed with mj_step to count contacts and check the rollout (0: none)")
    ap.add_argument("--obstacle", type=float, nargs=3, metavar=("X", "Y", "Z"), default=list(OBSTACLE_POS),
                    help="centre of the obstacle sphere (radius %g m), m" % OBSTACLE_RADIUS)
    ap.add_argument("--gravity-compensation", choices=("on", "off"), default="on",
                    help="MuJoCo gravity compensation (body_gravcomp = 1) on every arm body, as the Rust "
                    "rollouts add the holding torque to the random torques; off: the arms fall")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers as JSON to FILE")
    ap.add_argument("--serve", action="store_true",
                    help="build the models, then time one call per request: each line read from stdin, "
                    "'ROBOT THREADS on|off', is answered on stdout with one line, the call's wall time in "
                    "seconds (the first call of a configuration is preceded by an untimed warm-up); "
                    "`cargo bench --bench arms` uses it to alternate MuJoCo's calls with its own")
    args = ap.parse_args()
    if args.serve:
        serve(args)
        return
    if args.repeats < 5:
        ap.error("--repeats must be at least 5")
    if min(args.threads) < 1:
        ap.error("--threads must be positive")

    report = {
        "what": "mujoco.rollout.rollout throughput: N rollouts x steps, random joint torques, median of repeats",
        "mujoco_version": mujoco.__version__,
        "numpy_version": np.__version__,
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "loadavg_start": list(os.getloadavg()),
        "N": args.rollouts,
        "rollouts": args.rollouts,
        "steps": args.steps,
        "repeats": args.repeats,
        "warmup": 1,
        "rollout_call": "mujoco.rollout.rollout(model, [MjData] * threads, initial_state, control, state=out, "
        "persistent_pool=True), default chunk_size",
        "timestep": TIMESTEP,
        "torque_std": args.torque_std,
        "gravity_compensation": args.gravity_compensation,
        "seed": args.seed,
        "start_q": READY,
        "obstacle": {"pos": list(args.obstacle), "radius": OBSTACLE_RADIUS},
        "hover_check": {"steps": HOVER_STEPS, "tolerance_rad": HOVER_TOL,
                        "what": "max |q - ready pose| over a zero-torque rollout, contacts on"},
        "robots": {},
        "median_rollout_steps_per_s": {},
    }
    t_start = time.perf_counter()
    # The same torques for every robot (all have 7 motors) and every configuration.
    control = np.random.default_rng(args.seed).normal(0.0, args.torque_std, size=(args.rollouts, args.steps, 7))
    gravcomp = args.gravity_compensation == "on"
    rows = []
    for name in args.robots:
        model, info = build(name, args.obstacle, gravcomp)
        state0, ncon0 = start_state(model)
        info["contacts_at_start"] = int(ncon0)
        info["hover_max_abs_dq_rad"] = hover_check(model, state0, HOVER_STEPS)
        print("  %-9s zero-torque rollout, %d steps: max |q - ready| %.2e rad" % (
            name, HOVER_STEPS, info["hover_max_abs_dq_rad"]), file=sys.stderr)
        if gravcomp and not info["hover_max_abs_dq_rad"] <= HOVER_TOL:
            sys.exit("%s: with gravity compensation the arm leaves the ready pose by %.2e rad (> %g) "
                     "in %d steps of zero torque" % (name, info["hover_max_abs_dq_rad"], HOVER_TOL, HOVER_STEPS))
        out = np.empty((args.rollouts, args.steps, state0.size))
        results = {}
        for threads in args.threads:
            for contacts in ("on", "off"):
                set_contacts(model, contacts == "on")
                times, cpu, bad = time_rollouts(model, threads, state0, control, out, args.repeats)
                med = statistics.median(times)
                res = {
                    "median_rollout_steps_per_s": args.rollouts * args.steps / med,
                    "median_s": med,
                    "times_s": times,
                    "median_cpu_s": statistics.median(cpu),
                    "repeats": len(times),
                    "badqacc_warnings": bad,
                }
                results.setdefault(str(threads), {})[contacts] = res
                rows.append((name, info, threads, contacts, res))
                print("  %-9s threads %d contacts %-3s  median %.3f s  %10.0f rollout-steps/s" % (
                    name, threads, contacts, med, res["median_rollout_steps_per_s"]), file=sys.stderr)
        info["results"] = results
        report["median_rollout_steps_per_s"][name] = {
            t: {c: r["median_rollout_steps_per_s"] for c, r in by_c.items()} for t, by_c in results.items()
        }
        if args.replay > 0:
            set_contacts(model, True)
            k = min(args.replay, args.rollouts)
            states, _ = mujoco.rollout.rollout(model, mujoco.MjData(model), state0, control[:k])
            info["replay"] = replay(model, state0, control[:k], states)
        report["robots"][name] = info
    mujoco.rollout.shutdown_persistent_pool()
    report["loadavg_end"] = list(os.getloadavg())
    report["wall_s"] = time.perf_counter() - t_start

    print("MuJoCo %s rollouts: N = %d x %d steps (dt %.2f s), torques N(0, %g N m), gravity compensation %s, "
          "median of %d timed calls after 1 warm-up" % (mujoco.__version__, args.rollouts, args.steps, TIMESTEP,
                                                       args.torque_std, args.gravity_compensation, args.repeats))
    print()
    head = ("robot", "nq", "nv", "ngeom", "threads", "contacts", "median s", "rollout-steps/s", "cpu/wall")
    print("%-9s %3s %3s %5s %7s %8s %9s %15s %8s" % head)
    for name, info, threads, contacts, res in rows:
        print("%-9s %3d %3d %5d %7d %8s %9.3f %15.0f %8.2f" % (
            name, info["nq"], info["nv"], info["ngeom"], threads, contacts, res["median_s"],
            res["median_rollout_steps_per_s"], res["median_cpu_s"] / res["median_s"]))
    print()
    for name, info in report["robots"].items():
        cp = info["candidate_pairs"]
        print("%s: %s; %d SRDF exclude pairs; candidate geom pairs: %d floor, %d obstacle, %d link-link; "
              "%d contacts at the start" % (name, info["geometry"], info["exclude_pairs"], cp["floor"],
                                            cp["obstacle"], cp["self"], info["contacts_at_start"]))
        print("  zero torques from the ready pose, %d steps, gravity compensation %s: max |q - ready| %.2e rad" % (
            HOVER_STEPS, args.gravity_compensation, info["hover_max_abs_dq_rad"]))
        if "replay" in info:
            r = info["replay"]
            mc = r["mean_contacts_per_step"]
            top = ", ".join("%s %.3f" % kv for kv in list(r["mean_contacts_per_step_by_bodies"].items())[:3])
            print("  replay of %d rollouts: contacts per step %.3f floor, %.3f obstacle, %.3f link-link (most: %s); "
                  "%.0f%% of steps and %.0f%% of rollouts touch; max |state - rollout| %.1e" % (
                      r["rollouts"], mc["floor"], mc["obstacle"], mc["self"], top or "none",
                      100 * r["steps_with_contact"], 100 * r["rollouts_with_contact"],
                      r["max_abs_state_diff_vs_rollout"]))
            if r["contacts_not_in_candidates"]:
                print("  warning: %d contacts outside the listed candidate pairs" % r["contacts_not_in_candidates"])
        bad = sum(c["badqacc_warnings"] for t in info["results"].values() for c in t.values())
        if bad:
            print("  warning: %d bad-acceleration resets during the timed rollouts" % bad)
    print("load average %.2f at the start, %.2f at the end (%d cores); %.0f s in all" % (
        report["loadavg_start"][0], report["loadavg_end"][0], os.cpu_count(), report["wall_s"]))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
