//! A point mass (a small ball) in Rapier, driven on chosen axes.

use super::contact::{self, ReplicaFilter};
use super::object::{Material, Motion, Object, ObjectReplicas, Solid, Supports};
use super::{Plant, PlantState, RolloutBatch};
use crate::error::{Error, Result};
use rapier3d::prelude::*;

/// Replicas per world of a plant with objects (see [`Plant::batch_size`]).
pub const CONTACT_BATCH: usize = 16;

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

/// A ball of `radius` and `mass` (or an upright cylinder, [`PointMass::with_solid`]).
/// Unactuated axes are noise-free: in velocity mode they move with the constant `drift`; in
/// force mode `drift` is the initial velocity.
///
/// With objects ([`PointMass::with_objects`]) it is a pusher: its solid and the objects'
/// collide in Rapier, and the objects' planar poses follow its position in the state.
#[derive(Clone, Debug)]
pub struct PointMass {
    mass: f64,
    control: ControlMode,
    actuated: Vec<usize>,
    drift: [f64; 3],
    channels: Vec<String>,
    probes: Vec<SharedShape>,
    solid: Solid,
    material: Material,
    damping: f64,
    /// Per channel, the magnitude its drive saturates at ([`Plant::input_limits`]).
    input_limits: Vec<Option<f64>>,
    objects: Vec<Object>,
    supports: Supports,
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
        let solid = Solid::Ball { radius };
        Ok(Self {
            mass,
            control,
            actuated,
            drift,
            channels,
            probes: vec![solid.shape()],
            solid,
            material: Material {
                friction: 0.5,
                restitution: 0.0,
            },
            damping: 0.0,
            input_limits: Vec::new(),
            objects: Vec::new(),
            supports: Supports::default(),
            worlds: Default::default(),
        })
    }

    /// The body's solid (the probe killing sets test, and what touches the objects).
    pub fn with_solid(mut self, solid: Solid) -> Result<Self> {
        solid.check("the point mass")?;
        self.probes = vec![solid.shape()];
        self.solid = solid;
        Ok(self)
    }

    /// Its surface, for contact with the objects.
    pub fn with_material(mut self, material: Material) -> Result<Self> {
        let ok = |x: f64| x.is_finite() && x >= 0.0;
        if !(ok(material.friction) && ok(material.restitution)) {
            return Err(Error::input(
                "the point mass's friction and restitution must be >= 0 and finite",
            ));
        }
        self.material = material;
        Ok(self)
    }

    /// The largest input magnitude of each actuated axis, in the control's units (a force in
    /// N, a velocity in m/s): its drive saturates there. Empty: unbounded.
    pub fn with_input_limits(mut self, limits: Vec<f64>) -> Result<Self> {
        if !limits.is_empty() && limits.len() != self.channels.len() {
            return Err(Error::input(format!(
                "{} input limits for {} actuated axes",
                limits.len(),
                self.channels.len()
            )));
        }
        if let Some(l) = limits.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
            return Err(Error::input(format!(
                "an input limit must be > 0 and finite, got {l}"
            )));
        }
        self.input_limits = limits.into_iter().map(Some).collect();
        Ok(self)
    }

    /// Linear damping (1/s): without input its velocity decays as `v' = -damping v`, the
    /// drag of a surface it slides on.
    pub fn with_damping(mut self, damping: f64) -> Result<Self> {
        if !(damping.is_finite() && damping >= 0.0) {
            return Err(Error::input(format!(
                "the point mass's damping must be >= 0 and finite, got {damping}"
            )));
        }
        self.damping = damping;
        Ok(self)
    }

    /// Free bodies it pushes, simulated with it (their names must differ from each other and
    /// from the axes).
    pub fn with_objects(mut self, objects: Vec<Object>) -> Result<Self> {
        let axes: Vec<String> = AXES.iter().map(|a| a.to_string()).collect();
        super::object::check_objects(&objects, &axes)?;
        self.objects = objects;
        Ok(self)
    }

    /// The static shapes its free objects rest on ([`Supports`]).
    pub fn with_supports(mut self, supports: Supports) -> Self {
        self.supports = supports;
        self.worlds = Default::default();
        self
    }

    /// The body's solid.
    pub fn solid(&self) -> &Solid {
        &self.solid
    }

    /// Whether anything in its worlds touches (it has objects).
    fn has_contact(&self) -> bool {
        !self.objects.is_empty()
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
    /// (in force mode the drift is the whole initial velocity); the objects at rest at the
    /// origin, yaw 0 (see [`PointMass::state_with`]).
    pub fn state_at(&self, position: [f64; 3]) -> PlantState {
        self.state_with(position, &vec![[0.0; 3]; self.objects.len()])
    }

    /// The state at `position` with the objects at rest at planar poses `[x, y, yaw]`.
    pub fn state_with(&self, position: [f64; 3], objects: &[[f64; 3]]) -> PlantState {
        let mut state = PlantState {
            q: position.to_vec(),
            v: self.drift.to_vec(),
        };
        super::object::append_at_rest(&mut state, &self.objects, objects);
        state
    }
}

impl Plant for PointMass {
    type Batch = super::pool::Pooled<PointMassBatch>;

    fn channels(&self) -> &[String] {
        &self.channels
    }

    fn input_limits(&self) -> &[Option<f64>] {
        &self.input_limits
    }

    fn coordinate_index(&self, name: &str) -> Option<usize> {
        self.coordinate_names().iter().position(|a| *a == name)
    }

    fn coordinate_names(&self) -> Vec<String> {
        let axes = AXES.iter().map(|a| a.to_string());
        axes.chain(self.objects.iter().flat_map(|o| o.coordinate_names()))
            .collect()
    }

    fn probes(&self) -> &[SharedShape] {
        &self.probes
    }

    fn probe_name(&self, _i: usize) -> String {
        "the point mass".into()
    }

    fn objects(&self) -> &[Object] {
        &self.objects
    }

    fn world_axis(&self, coordinate: usize) -> Option<usize> {
        (coordinate < 3).then_some(coordinate)
    }

    fn link_count(&self) -> usize {
        // With objects the recording draws the scene's bodies: the point mass, then each
        // object (see `visuals`).
        if self.has_contact() {
            1 + self.objects.len()
        } else {
            0
        }
    }

    fn free_bodies(&self) -> Vec<usize> {
        (1..=self.objects.len()).collect()
    }

    fn visuals(&self) -> Result<Vec<crate::urdf::visual::Visual>> {
        if !self.has_contact() {
            return Ok(Vec::new());
        }
        let body = |link: usize, solid: &Solid, color: [u8; 4]| crate::urdf::visual::Visual {
            link,
            origin: Pose::from_parts(Vector::ZERO, solid.upright()),
            shape: solid.shape(),
            color,
        };
        let mut out = vec![body(0, &self.solid, [70, 130, 220, 255])];
        for (j, o) in self.objects.iter().enumerate() {
            out.push(body(1 + j, &o.solid, [235, 150, 40, 255]));
        }
        Ok(out)
    }

    fn noise_free_motion(&self, state: &PlantState) -> [Option<f64>; 3] {
        [0, 1, 2].map(|axis| (!self.actuated.contains(&axis)).then(|| state.v[axis]))
    }

    fn first_order(&self) -> bool {
        self.control == ControlMode::Velocity
    }

    fn check_state(&self, state: &PlantState) -> Result<()> {
        let n = 3 + super::object::offsets(&self.objects).1;
        if state.q.len() != n || state.v.len() != n {
            return Err(Error::input(format!(
                "this point-mass state has {n} positions and {n} velocities (3 of its own, 3 \
                 per planar object and 6 per free one), got {} and {}",
                state.q.len(),
                state.v.len()
            )));
        }
        let names = self.coordinate_names();
        super::check_representable(state, &names, &names)
    }

    fn batch(&self, capacity: usize, dt: f64) -> Self::Batch {
        self.worlds
            .take(capacity, dt, || PointMassBatch::new(self, capacity, dt))
    }

    fn batch_size(&self, samples: usize) -> usize {
        // Contacts cost per replica, so a world's fixed cost is soon amortised, and smaller
        // worlds spread a step's few tens of rollouts over the cores (8 and 16 gave the same
        // control-step time on 2 cores). A world's 32 collision groups keep up to 32
        // replicas apart in the broad phase.
        let most = if self.has_contact() {
            CONTACT_BATCH
        } else {
            super::BATCH
        };
        most.min(samples.max(1))
    }
}

/// Many independent point masses (each with its own objects) in one Rapier world.
pub struct PointMassBatch {
    world: PhysicsWorld,
    handles: Vec<RigidBodyHandle>,
    objects: ObjectReplicas,
    upright: Rotation,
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
/// never asleep, with linear `damping` (1/s), without gravity or CCD.
pub fn replica_body(props: MassProperties, damping: f64) -> RigidBody {
    RigidBodyBuilder::dynamic()
        .additional_mass_properties(props)
        .lock_rotations()
        .linear_damping(damping as Real)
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
        if plant.has_contact() {
            world.integration_parameters =
                contact::contact_parameters(world.integration_parameters);
            world.narrow_phase = contact::narrow_phase();
            if plant.objects.iter().any(Object::is_free) {
                world.integration_parameters =
                    contact::resting_parameters(world.integration_parameters);
            }
        }
        let m = plant.mass as Real;
        let r = plant.solid.plan_radius() as Real;
        let inertia = 0.4 * m * r * r;
        let props = MassProperties::new(Vector::ZERO, m, Vector::splat(inertia.max(1e-12)));
        let mut handles = Vec::with_capacity(capacity);
        let mut objects = ObjectReplicas::none();
        for slot in 0..capacity {
            let body = world.insert_body(replica_body(props, plant.damping));
            if plant.has_contact() {
                // Its mass is the body's own: the collider only touches.
                let groups = contact::replica_groups(slot);
                let mut collider =
                    plant
                        .solid
                        .collider(1.0, plant.material, slot, groups, Motion::Planar);
                collider.set_density(0.0);
                world.insert_collider(collider, Some(body));
            }
            handles.push(body);
            objects.insert(
                &plant.objects,
                &mut world,
                slot,
                contact::replica_groups(slot),
            );
        }
        if plant.has_contact() {
            plant.supports.insert(&mut world);
        }
        let d = plant.drift;
        Self {
            world,
            handles,
            objects,
            upright: plant.solid.upright(),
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
        self.objects
            .restore(&mut self.world, slot, &q[3..], &v[3..]);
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
        if self.objects.is_empty() {
            self.world.step();
        } else {
            self.world.step_with_events(&ReplicaFilter, &());
            self.objects.stepped(&self.world);
        }
    }

    fn retire(&mut self, slot: usize) {
        self.world.bodies[self.handles[slot]].set_enabled(false);
        self.objects.retire(&mut self.world, slot);
    }

    fn read(&self, slot: usize, out: &mut PlantState) {
        let body = &self.world.bodies[self.handles[slot]];
        let t = body.translation();
        let v = body.linvel();
        out.q.clear();
        out.q.extend([t.x as f64, t.y as f64, t.z as f64]);
        out.v.clear();
        out.v.extend([v.x as f64, v.y as f64, v.z as f64]);
        self.objects.read(&self.world, slot, &mut out.q, &mut out.v);
    }

    fn probe_poses(&self, slot: usize, out: &mut [Pose]) {
        let at = self.world.bodies[self.handles[slot]].translation();
        out[0] = Pose::from_parts(at, self.upright);
    }

    fn body_points(&self, slot: usize, out: &mut Vec<[f32; 3]>) {
        self.objects.points(&self.world, slot, out);
    }

    fn link_poses(&self, slot: usize, out: &mut [Pose]) {
        let bodies = std::iter::once(&self.handles[slot]).chain(self.objects.bodies(slot));
        for (o, b) in out.iter_mut().zip(bodies) {
            *o = *self.world.bodies[*b].position();
        }
    }
}
