//! The one loop that steps replicas of the plant: sampled rollouts, the Laplace search's
//! noise-free rollouts and the LQR linearisation all go through it.
//!
//! It restores each replica (at step 0 or, for a rollout that resumes a known path, at a later
//! step; a waiting replica is retired and costs nothing), asks the caller's [`Driver`] for
//! every live replica's input, steps the world, reads the states and probe poses back, kills
//! the replicas that touched a killing set (or that the plant forbids) and those whose state
//! stopped being finite, and retires the dead. What each caller accumulates (costs, weights,
//! paths, barriers) is the driver's.

use crate::plant::{Plant, PlantState, RolloutBatch, Transition};
use crate::problem::Problem;
use parry3d::math::Pose;

/// Where a replica starts: `state` at step `step` (0 for a rollout from the start).
#[derive(Clone, Copy)]
pub struct Start<'a> {
    /// The step at which it starts.
    pub step: usize,
    /// Its state then.
    pub state: &'a PlantState,
}

/// How a replica came out of a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    /// Alive.
    Alive,
    /// It touched a killing set, or the plant forbids its state.
    Killed,
    /// Its input, state or the driver's bookkeeping stopped being finite (or its input left
    /// the f32 range the plant computes in).
    Diverged,
}

/// One replica as a driver sees it: its slot in the world, the step, its state and its
/// probes' poses (before the step's input; after the step once it is stepped).
pub struct At<'a, B> {
    /// Slot of the replica in `world`.
    pub slot: usize,
    /// Step index.
    pub step: usize,
    /// The world it lives in (for trace points, link and frame poses).
    pub world: &'a B,
    /// Its state.
    pub state: &'a PlantState,
    /// World poses of its probes.
    pub poses: &'a [Pose],
}

/// What a caller does with its replicas.
pub trait Driver<P: Plant> {
    /// The problem whose plant and killing sets the replicas live in.
    fn problem(&self) -> &Problem<P>;

    /// A replica starts (at its start step); `dead` if it starts inside a killing set (it is
    /// then retired at once).
    fn started(&mut self, _at: &At<P::Batch>, _dead: bool) {}

    /// Writes a replica's input for the step; `false` if the replica cannot go on (it
    /// diverged, or the caller stops it).
    fn input(&mut self, at: &At<P::Batch>, input: &mut [f64]) -> bool;

    /// Replica `slot`'s input for step `step` is being applied (it was finite and
    /// representable).
    fn applied(&mut self, _slot: usize, _step: usize, _input: &[f64]) {}

    /// Whether replica `slot`'s own bookkeeping is finite (checked after every step).
    fn healthy(&self, _slot: usize) -> bool {
        true
    }

    /// A replica came out of `step` (`at` is after it; when it diverged, `at.poses` and
    /// `step.to` are its poses before it: there are no finite poses to report).
    fn stepped(&mut self, _at: &At<P::Batch>, _step: &Transition, _fate: Fate) {}

    /// Whether a replica dies in `step`: by default where the problem's rollouts die
    /// ([`Problem::dies`]).
    fn dies(&self, step: &Transition) -> bool {
        self.problem().dies(step)
    }

    /// Whether to stop the whole batch before its next step (a draw abandoned at its
    /// deadline); its replicas' results are then incomplete, and the caller discards them.
    fn halted(&mut self) -> bool {
        false
    }
}

/// Where the replicas ended: final states, and which are alive.
pub struct Ended {
    /// Each replica's last state (its start if it never started).
    pub states: Vec<PlantState>,
    /// Alive after the last step.
    pub alive: Vec<bool>,
}

/// Whether every value is finite and within the f32 range the Rapier plant computes in.
pub(crate) fn representable(values: &[f64]) -> bool {
    values.iter().all(|x| x.abs() <= f32::MAX as f64)
}

/// Whether every coordinate of a state is finite.
pub(crate) fn finite(state: &PlantState) -> bool {
    state.q.iter().chain(&state.v).all(|x| x.is_finite())
}

/// Steps replicas `0..starts.len()` of `world` from `starts` for `steps` steps (fewer if
/// every replica dies). With `kills` off no kill query runs (a linearisation's perturbed
/// states may sit inside a killing set): only divergence ends a replica.
pub fn run<P: Plant, D: Driver<P>>(
    world: &mut P::Batch,
    starts: &[Start],
    steps: usize,
    kills: bool,
    driver: &mut D,
) -> Ended {
    let n = starts.len();
    let probes = driver.problem().plant.probes().len();
    let mut states: Vec<PlantState> = starts.iter().map(|s| s.state.clone()).collect();
    // Each replica's state before the step being taken (the self-collision sweep moves the
    // links along the joints' arc between the two).
    let mut before = states.clone();
    let mut poses = vec![vec![Pose::IDENTITY; probes]; n];
    let mut next = vec![Pose::IDENTITY; probes];
    let mut alive = vec![true; n];
    let mut waiting = vec![false; n];
    let mut input = vec![0.0; driver.problem().channels()];
    // The drives' limits: the driver sees the commanded input, the world the delivered one.
    let limits = driver.problem().plant.input_limits().to_vec();
    world.begin();
    let start = |world: &mut P::Batch, s: usize, poses: &mut [Pose], driver: &mut D| {
        world.restore(s, starts[s].state);
        world.probe_poses(s, poses);
        let dead = kills && driver.dies(&Transition::still(starts[s].state, poses));
        if dead {
            world.retire(s);
        }
        let at = At {
            slot: s,
            step: starts[s].step,
            world: &*world,
            state: starts[s].state,
            poses,
        };
        driver.started(&at, dead);
        !dead
    };
    for s in 0..n {
        if starts[s].step == 0 {
            alive[s] = start(world, s, &mut poses[s], driver);
        } else {
            waiting[s] = true;
            world.retire(s);
        }
    }
    for s in n..world.capacity() {
        world.retire(s);
    }
    for k in 0..steps {
        if driver.halted() {
            break;
        }
        let (mut active, mut pending) = (false, false);
        for s in 0..n {
            if waiting[s] && starts[s].step == k {
                waiting[s] = false;
                alive[s] = start(world, s, &mut poses[s], driver);
            }
            if waiting[s] {
                pending = true;
                continue;
            }
            if !alive[s] {
                continue;
            }
            let at = At {
                slot: s,
                step: k,
                world: &*world,
                state: &states[s],
                poses: &poses[s],
            };
            if !driver.input(&at, &mut input) || !representable(&input) {
                // Rapier works in f32: an input beyond its range would be silently lost.
                driver.stepped(
                    &at,
                    &Transition::still(&states[s], &poses[s]),
                    Fate::Diverged,
                );
                alive[s] = false;
                world.retire(s);
                continue;
            }
            active = true;
            driver.applied(s, k, &input);
            crate::plant::saturate(&mut input, &limits);
            world.apply(s, &input);
        }
        if !active {
            if pending {
                // Nothing to simulate until the next resume (a dynamic world would step its
                // waiting replicas for nothing).
                continue;
            }
            break;
        }
        world.step();
        for s in 0..n {
            if waiting[s] || !alive[s] {
                continue;
            }
            std::mem::swap(&mut before[s], &mut states[s]);
            world.read(s, &mut states[s]);
            // A diverging plant dies before its non-finite poses reach the kill queries (an
            // AABB test with NaN bounds says "no contact").
            let diverged = !finite(&states[s]) || !driver.healthy(s);
            if !diverged {
                world.probe_poses(s, &mut next);
            }
            let step = Transition {
                before: &before[s],
                from: &poses[s],
                after: &states[s],
                to: if diverged { &poses[s] } else { &next },
            };
            let fate = if diverged {
                Fate::Diverged
            } else if kills && driver.dies(&step) {
                Fate::Killed
            } else {
                Fate::Alive
            };
            let at = At {
                slot: s,
                step: k,
                world: &*world,
                state: step.after,
                poses: step.to,
            };
            driver.stepped(&at, &step, fate);
            if fate != Fate::Diverged {
                poses[s].copy_from_slice(&next);
            }
            if fate != Fate::Alive {
                alive[s] = false;
                world.retire(s);
            }
        }
    }
    Ended { states, alive }
}
