//! The simulated plant: what a rollout steps, and what the controller drives.
//!
//! A [`Plant`] describes a robot; a [`RolloutBatch`] is one Rapier world that holds many
//! replicas of it side by side. The replicas never interact (they carry no colliders in the
//! Rapier world; collision is a parry query against the task's hazards), so one world can
//! simulate a whole batch of rollouts for the price of one pipeline step, and each replica's
//! trajectory is the same as if it ran alone. The true plant of a closed-loop episode is a batch
//! of one.

mod chain;
pub mod contact;
pub mod hull;
mod joint_space;
pub mod object;
pub mod point_mass;
pub mod pool;
mod self_contact;
mod spatial;
pub mod urdf_arm;

pub use hull::HullSimplification;
pub use object::{Material, Motion, Object, Solid, Supports};
pub use point_mass::{ControlMode, PointMass};
pub use urdf_arm::{
    ArmControl, ArmDynamics, ArmOptions, DEFAULT_HULL_VERTICES, LimitHandling, UrdfArm,
};

use crate::error::Result;
use crate::urdf::visual::Visual;
use parry3d::math::Pose;
use parry3d::shape::SharedShape;

/// Generalised positions `q` and velocities `v` (SI units). For a point mass `q` is the
/// position and `v` the velocity of the body in the world frame.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlantState {
    /// Generalised positions.
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    pub q: Vec<f64>,
    /// Generalised velocities.
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    pub v: Vec<f64>,
}

/// Checks that every coordinate of a state is finite and within the `f32` range Rapier
/// computes in (a larger value would become infinite there, silently). `positions` and
/// `velocities` name the coordinates, for the message.
pub fn check_representable(
    state: &PlantState,
    positions: &[String],
    velocities: &[String],
) -> Result<()> {
    let named = state
        .q
        .iter()
        .zip(positions)
        .map(|(x, name)| (x, format!("position `{name}`")))
        .chain(
            state
                .v
                .iter()
                .zip(velocities)
                .map(|(x, name)| (x, format!("velocity `{name}`"))),
        );
    for (x, name) in named {
        if !x.is_finite() {
            return Err(crate::error::Error::input(format!(
                "the state must be finite: {name} is {x}"
            )));
        }
        if x.abs() > f32::MAX as f64 {
            return Err(crate::error::Error::input(format!(
                "the state's {name} = {x:e} is beyond the f32 range (|x| <= {:e}) that the \
                 Rapier plant computes in",
                f32::MAX
            )));
        }
    }
    Ok(())
}

/// Clips each input to its channel's limit (`None`, or a missing entry: unbounded), as a
/// saturating drive delivers it; whether any input was clipped.
pub fn saturate(input: &mut [f64], limits: &[Option<f64>]) -> bool {
    let mut clipped = false;
    for (x, limit) in input.iter_mut().zip(limits) {
        if let Some(l) = *limit
            && x.abs() > l
        {
            *x = x.clamp(-l, l);
            clipped = true;
        }
    }
    clipped
}

/// One step of a replica: its state and probe poses at the step's start and at its end. A
/// state alone ([`Transition::still`]) is a step that goes nowhere.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// The state at the step's start.
    pub before: &'a PlantState,
    /// The probes' world poses at the start.
    pub from: &'a [Pose],
    /// The state at the step's end.
    pub after: &'a PlantState,
    /// The probes' world poses at the end.
    pub to: &'a [Pose],
}

impl<'a> Transition<'a> {
    /// A state with its probes' poses, standing still.
    pub fn still(state: &'a PlantState, poses: &'a [Pose]) -> Self {
        Self {
            before: state,
            from: poses,
            after: state,
            to: poses,
        }
    }
}

/// Replicas per Rapier world at most (and for plants whose world step has a fixed cost). Large
/// enough to amortise the fixed cost of a pipeline step, small enough to balance work across
/// threads.
pub const BATCH: usize = 64;

/// A robot model that can be replicated into rollout worlds.
pub trait Plant: Send + Sync + 'static {
    /// The Rapier world of a batch of replicas.
    type Batch: RolloutBatch;

    /// Names of the actuated channels (axes or joints), in the order of controls and noise.
    fn channels(&self) -> &[String];

    /// Index into `PlantState::q` of a named coordinate (an axis or a joint), for costs.
    fn coordinate_index(&self, name: &str) -> Option<usize>;

    /// Names of the coordinates of `PlantState::q`, in order.
    fn coordinate_names(&self) -> Vec<String>;

    /// The collision probes: shapes whose poses the batch reports, tested against hazards.
    fn probes(&self) -> &[SharedShape];

    /// Checks that a state has the right dimensions and finite values.
    fn check_state(&self, state: &PlantState) -> Result<()>;

    /// Number of task frames (links whose poses costs read, e.g. a reach target's tool).
    fn frame_count(&self) -> usize {
        0
    }

    /// Steps the plant itself forbids (a joint past a killing limit at the step's end, links
    /// of an arm overlapping each other on the way): a rollout taking one dies.
    fn forbidden(&self, _step: &Transition) -> bool {
        false
    }

    /// Why [`Plant::forbidden`] holds, in words (for reports); `None` when it does not.
    fn forbidden_reason(&self, _step: &Transition) -> Option<String> {
        None
    }

    /// What probe `i` is, for messages (an arm names the link it belongs to).
    fn probe_name(&self, i: usize) -> String {
        format!("probe {i}")
    }

    /// Number of links whose world poses [`RolloutBatch::link_poses`] gives (for drawing).
    fn link_count(&self) -> usize {
        0
    }

    /// What a recording draws of each link (a URDF's `<visual>` elements), loaded on request;
    /// none for a plant drawn by its probes alone.
    fn visuals(&self) -> Result<Vec<Visual>> {
        Ok(Vec::new())
    }

    /// The links (see [`Plant::link_count`]) that are free bodies the plant pushes, not
    /// parts of it.
    fn free_bodies(&self) -> Vec<usize> {
        Vec::new()
    }

    /// The free bodies it pushes (see [`object`]), whose coordinates follow the plant's own
    /// in a state.
    fn objects(&self) -> &[Object] {
        &[]
    }

    /// Index among the task frames ([`Plant::frame_count`]) of the link named `link`, if the
    /// task reads it.
    fn frame_index(&self, _link: &str) -> Option<usize> {
        None
    }

    /// Running cost rate the plant itself charges (soft joint limits).
    fn penalty_rate(&self, _state: &PlantState) -> f64 {
        0.0
    }

    /// Whether [`Plant::penalty_rate`] can be non-zero (then a running cost acts everywhere).
    fn charges_penalty(&self) -> bool {
        false
    }

    /// The world axis (0 = x, 1 = y, 2 = z) that coordinate `i` of `PlantState::q` is, if it
    /// is one (a point mass's axes); `None` for joints.
    fn world_axis(&self, _coordinate: usize) -> Option<usize> {
        None
    }

    /// For each world axis along which the noise moves no probe, the probes' velocity along it
    /// at `state` (a point mass's unactuated axes, which its drift carries along whatever the
    /// noise does); `None` for the axes the noise acts on, and for every axis of an arm, whose
    /// joints are all noisy. A killing set that a probe meets along those axes only for an
    /// instant (a thin wall crossed by a noise-free motion) is within the noise's reach only
    /// for that instant.
    fn noise_free_motion(&self, _state: &PlantState) -> [Option<f64>; 3] {
        [None; 3]
    }

    /// A first-order plant: the input is a velocity (`dq = (b + u) dt + dxi`), so its state
    /// is `q` alone and `v` follows the input. A second-order plant (forces, torques) carries
    /// `v` as a state. Feedback proposals regress on `q` only for a first-order plant, and the
    /// control window's exactness argument holds only for one.
    fn first_order(&self) -> bool;

    /// Speed limits per coordinate of `PlantState::v` (`None`: unlimited), for reports; empty
    /// when the plant has none.
    fn speed_limits(&self) -> Vec<Option<f64>> {
        Vec::new()
    }

    /// Bounds on the magnitude of each channel's input, where the robot's drives saturate: an
    /// arm's URDF `<limit effort>` in torque control and `<limit velocity>` in velocity
    /// control, a point mass's `max_force` or `max_speed`. Empty when no channel has one.
    /// Every input the plant receives (each rollout's control plus noise, and the true
    /// plant's) is clipped there ([`saturate`]): the rollouts simulate the saturated plant,
    /// so that the weights, which see the commanded inputs, stay exact for it.
    fn input_limits(&self) -> &[Option<f64>] {
        &[]
    }

    /// A Rapier world with room for `capacity` replicas, stepping by `dt` seconds.
    fn batch(&self, capacity: usize, dt: f64) -> Self::Batch;

    /// The plant an episode's true system is, where the rollouts step a model of it (a
    /// torque-driven arm's joint-space dynamics against Rapier's multibody pipeline); `None`
    /// where the rollouts simulate the true plant itself. The episode then reports how far
    /// the model's step parts from the simulator's ([`crate::episode::ModelMismatch`]).
    fn simulator(&self) -> Option<Simulator<Self>>
    where
        Self: Sized,
    {
        None
    }

    /// Replicas per world for a request of `samples` rollouts. A plant whose world step has a
    /// fixed cost (a point mass: one pipeline step for the whole batch) wants large batches; a
    /// plant whose step costs per replica (an arm) wants batches small enough that every core
    /// gets several. Results do not depend on it: every rollout draws from its own stream and
    /// starts from an exactly restored replica.
    fn batch_size(&self, samples: usize) -> usize {
        BATCH.min(samples.max(1))
    }

    /// World poses of the probes at `state`, read back from a Rapier world of one replica.
    fn probe_poses_at(&self, state: &PlantState) -> Vec<Pose> {
        let mut batch = self.batch(1, 1.0);
        batch.restore(0, state);
        let mut poses = vec![Pose::IDENTITY; self.probes().len()];
        batch.probe_poses(0, &mut poses);
        poses
    }
}

/// The true plant of an episode where the rollouts step a model of it
/// ([`Plant::simulator`]).
pub struct Simulator<P> {
    /// The plant as the simulator steps it.
    pub plant: P,
    /// What steps it, for reports (`"rapier"`: Rapier's multibody pipeline).
    pub name: &'static str,
}

/// One Rapier world holding replicas of a plant in slots `0..capacity`.
pub trait RolloutBatch: Send {
    /// Number of replica slots.
    fn capacity(&self) -> usize;
    /// A new run of rollouts starts (every slot is restored or retired before the next
    /// step): a world whose restores cannot undo everything it simulated before forgets it
    /// here.
    fn begin(&mut self) {}
    /// Puts replica `slot` in `state` and makes it active.
    fn restore(&mut self, slot: usize, state: &PlantState);
    /// Sets the input of replica `slot` for the next step: control plus noise, per channel
    /// (a velocity or a force/torque, depending on the plant's control mode).
    fn apply(&mut self, slot: usize, input: &[f64]);
    /// Advances every active replica by one time step.
    fn step(&mut self);
    /// Stops simulating replica `slot` (it died); it costs nothing until restored.
    fn retire(&mut self, slot: usize);
    /// Writes the current state of replica `slot` into `out`.
    fn read(&self, slot: usize, out: &mut PlantState);
    /// World poses of the plant's probes for replica `slot`, in the order of [`Plant::probes`].
    fn probe_poses(&self, slot: usize, out: &mut [Pose]);
    /// World poses of the task frames for replica `slot` (see [`Plant::frame_count`]).
    fn frame_poses(&self, _slot: usize, _out: &mut [Pose]) {}
    /// World poses of the links of replica `slot` (see [`Plant::link_count`]).
    fn link_poses(&self, _slot: usize, _out: &mut [Pose]) {}
    /// The point whose path a recording draws for replica `slot` (given its probe poses):
    /// the first task frame if the plant has one (an arm's tool), else the first probe.
    fn trace_point(&self, _slot: usize, probe_poses: &[Pose]) -> [f32; 3] {
        probe_poses
            .first()
            .map_or([0.0; 3], |p| p.translation.to_array())
    }
    /// Appends the positions of replica `slot`'s free bodies (see [`Plant::free_bodies`]), in
    /// their order, for a recording's rollouts; nothing for a plant that pushes none.
    fn body_points(&self, _slot: usize, _out: &mut Vec<[f32; 3]>) {}
}

/// One step of `dt` from `state`, read from the plant's own batch: the velocity change with no
/// input (the drift) and the change per unit input on each channel (the columns of `B`; one step of
/// semi-implicit Euler is linear in the input). `None` for a first-order plant, whose input is its
/// velocity.
fn input_response<P: Plant>(
    plant: &P,
    state: &PlantState,
    dt: f64,
) -> Option<(Vec<f64>, nalgebra::DMatrix<f64>)> {
    if plant.first_order() || state.v.is_empty() {
        return None;
    }
    let m = plant.channels().len();
    let mut batch = plant.batch(1, dt);
    let mut after = PlantState {
        q: Vec::new(),
        v: Vec::new(),
    };
    let mut change = |input: &[f64]| -> Vec<f64> {
        batch.restore(0, state);
        batch.apply(0, input);
        batch.step();
        batch.read(0, &mut after);
        after.v.iter().zip(&state.v).map(|(a, b)| a - b).collect()
    };
    let drift = change(&vec![0.0; m]);
    let mut response = nalgebra::DMatrix::<f64>::zeros(state.v.len(), m);
    let mut unit = vec![0.0; m];
    for c in 0..m {
        unit.fill(0.0);
        unit[c] = 1.0;
        let moved = change(&unit);
        for (i, (a, d)) in moved.iter().zip(&drift).enumerate() {
            response[(i, c)] = a - d;
        }
    }
    Some((drift, response))
}

/// The input that keeps a second-order plant's velocities unchanged over one step of `dt` from
/// `state`: for an arm under gravity, the gravity (and Coriolis) compensation a holding controller
/// applies. Read from the plant's step, not from a model of it (`input_response`): the
/// least-squares solution of `B u = -a0`, `a0` the drift's velocity change. `None` for a
/// first-order plant, and where no input is needed (the drift changes no velocity, as for a free
/// point mass).
pub fn holding_input<P: Plant>(plant: &P, state: &PlantState, dt: f64) -> Option<Vec<f64>> {
    let (drift, response) = input_response(plant, state, dt)?;
    let scale = drift.iter().fold(0.0f64, |a, d| a.max(d.abs()));
    // Below f32 rounding of the velocities nothing needs holding.
    let resolution = 1e-6 * (1.0 + state.v.iter().fold(0.0f64, |a, v| a.max(v.abs())));
    if !scale.is_finite() || scale <= resolution {
        return None;
    }
    let target = -nalgebra::DVector::from_column_slice(&drift);
    let input = response.svd(true, true).solve(&target, 1e-9).ok()?;
    input
        .iter()
        .all(|u| u.is_finite())
        .then(|| input.iter().copied().collect())
}

/// The input noise covariance `nu` whose effect on the accelerations at `state` is
/// `variance` on every coordinate: with `A = B / dt` the acceleration per unit input
/// (`input_response`; `M^-1` for a torque-driven arm, `1/m` for a force-driven mass), the
/// accelerations' covariance `A nu A^T` is `variance I` for `nu = variance (A^T A)^-1`. For an
/// arm that is `variance M^2`: torque noise scaled to each joint's inertia and its couplings,
/// so that light wrist joints are not swamped by the noise the shoulder needs. `None` for a
/// first-order plant, or when some input moves nothing (`A` of lower rank than the channels).
pub fn acceleration_noise<P: Plant>(
    plant: &P,
    state: &PlantState,
    dt: f64,
    variance: f64,
) -> Option<nalgebra::DMatrix<f64>> {
    let (_, response) = input_response(plant, state, dt)?;
    let a = response / dt;
    let singular = a.singular_values();
    let largest = singular.max();
    if !(largest.is_finite() && singular.min() > 1e-6 * largest) {
        return None;
    }
    let gram = a.transpose() * &a;
    let inverse = gram.cholesky()?.inverse();
    // Symmetric to rounding, and exactly so for the noise model's Cholesky factor.
    let nu = (&inverse + inverse.transpose()) * (0.5 * variance);
    nu.iter().all(|x| x.is_finite()).then_some(nu)
}
