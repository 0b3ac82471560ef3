//! A point mass (a small ball) in Rapier, driven on chosen axes.

use super::{Plant, PlantState, RolloutBatch};
use crate::error::{Error, Result};
use rapier3d::prelude::*;

/// Names of the world axes, by index; also the point mass's coordinate names.
pub const AXES: [&str; 3] = ["x", "y", "z"];

/// How control and noise enter the actuated axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlMode {
    /// First order, the paper's form: the actuated velocity is `drift + u + eps` each step.
    Velocity,
    /// Second order: the force `u + eps` acts on the actuated axes; positions carry no noise.
    Force,
}

/// A ball of `radius` and `mass`. Unactuated axes are noise-free: in velocity mode they move
/// with the constant `drift`; in force mode `drift` is the initial velocity.
#[derive(Clone, Debug)]
pub struct PointMass {
    mass: f64,
    control: ControlMode,
    actuated: Vec<usize>,
    drift: [f64; 3],
    channels: Vec<String>,
    probes: Vec<SharedShape>,
    /// Worlds returned by earlier calls (see [`super::pool`]).
    worlds: super::pool::WorldPool<PointMassBatch>,
}

impl PointMass {
    /// `actuated` holds axis indices (0 = x, 1 = y, 2 = z), each at most once.
    pub fn new(
        radius: f64,
        mass: f64,
        control: ControlMode,
        actuated: Vec<usize>,
        drift: [f64; 3],
    ) -> Result<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::input(format!("radius must be > 0, got {radius}")));
        }
        if !(mass.is_finite() && mass > 0.0) {
            return Err(Error::input(format!("mass must be > 0, got {mass}")));
        }
        if actuated.is_empty() {
            return Err(Error::input("at least one axis must be actuated"));
        }
        for (i, a) in actuated.iter().enumerate() {
            if *a > 2 || actuated[..i].contains(a) {
                return Err(Error::input(format!(
                    "actuated axis index {a} is invalid or repeated"
                )));
            }
        }
        if drift.iter().any(|d| !d.is_finite()) {
            return Err(Error::input("drift must be finite"));
        }
        let channels = actuated.iter().map(|&a| AXES[a].to_string()).collect();
        let probes = vec![SharedShape::ball(radius as f32)];
        Ok(Self {
            mass,
            control,
            actuated,
            drift,
            channels,
            probes,
            worlds: Default::default(),
        })
    }

    /// How control and noise enter the actuated axes.
    pub fn control_mode(&self) -> ControlMode {
        self.control
    }
    /// Indices of the actuated axes (0 = x, 1 = y, 2 = z), in channel order.
    pub fn actuated(&self) -> &[usize] {
        &self.actuated
    }
    /// Velocity of the unactuated axes in velocity mode; the initial velocity in force mode.
    pub fn drift(&self) -> [f64; 3] {
        self.drift
    }
    /// Mass of the ball (kg).
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// The state at `position`: at rest on the actuated axes, moving with the drift elsewhere
    /// (in force mode the drift is the whole initial velocity).
    pub fn state_at(&self, position: [f64; 3]) -> PlantState {
        PlantState {
            q: position.to_vec(),
            v: self.drift.to_vec(),
        }
    }
}

impl Plant for PointMass {
    type Batch = super::pool::Pooled<PointMassBatch>;

    fn channels(&self) -> &[String] {
        &self.channels
    }

    fn coordinate_index(&self, name: &str) -> Option<usize> {
        AXES.iter().position(|a| *a == name)
    }

    fn coordinate_names(&self) -> Vec<String> {
        AXES.iter().map(|a| a.to_string()).collect()
    }

    fn probes(&self) -> &[SharedShape] {
        &self.probes
    }

    fn probe_name(&self, _i: usize) -> String {
        "the point mass".into()
    }

    fn world_axis(&self, coordinate: usize) -> Option<usize> {
        (coordinate < 3).then_some(coordinate)
    }

    fn noise_free_motion(&self, state: &PlantState) -> [Option<f64>; 3] {
        [0, 1, 2].map(|axis| (!self.actuated.contains(&axis)).then(|| state.v[axis]))
    }

    fn first_order(&self) -> bool {
        self.control == ControlMode::Velocity
    }

    fn check_state(&self, state: &PlantState) -> Result<()> {
        if state.q.len() != 3 || state.v.len() != 3 {
            return Err(Error::input(
                "a point-mass state has 3 positions and 3 velocities",
            ));
        }
        let names = AXES.map(String::from);
        super::check_representable(state, &names, &names)
    }

    fn batch(&self, capacity: usize, dt: f64) -> Self::Batch {
        self.worlds
            .take(capacity, dt, || PointMassBatch::new(self, capacity, dt))
    }
}

/// Many independent point masses in one Rapier world.
pub struct PointMassBatch {
    world: PhysicsWorld,
    handles: Vec<RigidBodyHandle>,
    control: ControlMode,
    actuated: Vec<usize>,
    drift: Vector,
}

/// Integration settings shared by every point-mass world, rollouts and true plant alike.
pub fn integration_parameters(dt: f64) -> IntegrationParameters {
    IntegrationParameters {
        dt: dt as Real,
        // A free body has no constraints: one substep is exact symplectic Euler
        // (v += F/m dt, x += v dt); more substeps would only change the force-mode
        // discretisation.
        num_solver_iterations: 1,
        // CCD is not used (kills are swept parry queries); the default substep costs time.
        max_ccd_substeps: 0,
        // Rapier clamps speeds to 400 m/s by default; noise rates (nu/dt)^(1/2) can exceed
        // that, and a clamp would silently change the diffusion.
        normalized_max_linear_velocity: Real::MAX,
        ..IntegrationParameters::default()
    }
}

/// A replica's body: dynamic, with the given mass properties (no collider), rotations locked,
/// never asleep, undamped, without gravity or CCD.
pub fn replica_body(props: MassProperties) -> RigidBody {
    RigidBodyBuilder::dynamic()
        .additional_mass_properties(props)
        .lock_rotations()
        .linear_damping(0.0)
        .angular_damping(0.0)
        .can_sleep(false)
        .ccd_enabled(false)
        .gravity_scale(0.0)
        .build()
}

impl PointMassBatch {
    fn new(plant: &PointMass, capacity: usize, dt: f64) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters = integration_parameters(dt);
        let m = plant.mass as Real;
        let r = plant.probes[0].as_ball().map_or(0.0, |b| b.radius);
        let inertia = 0.4 * m * r * r;
        let props = MassProperties::new(Vector::ZERO, m, Vector::splat(inertia.max(1e-12)));
        let handles = (0..capacity)
            .map(|_| world.bodies.insert(replica_body(props)))
            .collect();
        let d = plant.drift;
        Self {
            world,
            handles,
            control: plant.control,
            actuated: plant.actuated.clone(),
            drift: Vector::new(d[0] as Real, d[1] as Real, d[2] as Real),
        }
    }
}

impl RolloutBatch for PointMassBatch {
    fn capacity(&self) -> usize {
        self.handles.len()
    }

    fn restore(&mut self, slot: usize, state: &PlantState) {
        let body = &mut self.world.bodies[self.handles[slot]];
        body.set_enabled(true);
        let q = &state.q;
        let v = &state.v;
        body.set_translation(Vector::new(q[0] as Real, q[1] as Real, q[2] as Real), true);
        body.set_linvel(Vector::new(v[0] as Real, v[1] as Real, v[2] as Real), true);
        body.reset_forces(true);
    }

    fn apply(&mut self, slot: usize, input: &[f64]) {
        let body = &mut self.world.bodies[self.handles[slot]];
        match self.control {
            ControlMode::Velocity => {
                let mut vel = self.drift;
                for (&axis, u) in self.actuated.iter().zip(input) {
                    vel[axis] += *u as Real;
                }
                body.set_linvel(vel, true);
            }
            ControlMode::Force => {
                let mut force = Vector::ZERO;
                for (&axis, u) in self.actuated.iter().zip(input) {
                    force[axis] = *u as Real;
                }
                body.reset_forces(false);
                body.add_force(force, true);
            }
        }
    }

    fn step(&mut self) {
        self.world.step();
    }

    fn retire(&mut self, slot: usize) {
        self.world.bodies[self.handles[slot]].set_enabled(false);
    }

    fn read(&self, slot: usize, out: &mut PlantState) {
        let body = &self.world.bodies[self.handles[slot]];
        let t = body.translation();
        let v = body.linvel();
        out.q.clear();
        out.q.extend([t.x as f64, t.y as f64, t.z as f64]);
        out.v.clear();
        out.v.extend([v.x as f64, v.y as f64, v.z as f64]);
    }

    fn probe_poses(&self, slot: usize, out: &mut [Pose]) {
        out[0] = Pose::from_translation(self.world.bodies[self.handles[slot]].translation());
    }
}
