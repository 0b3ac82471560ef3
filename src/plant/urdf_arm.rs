//! A URDF arm as a Rapier multibody (reduced coordinates), many replicas to a world.
//!
//! The state is the positions and velocities of the joints that are degrees of freedom
//! (moving, not mimicking another), in URDF order. Actuated joints carry control and noise:
//! joint torques (forces on prismatic joints), the generalised forces of the joint-space step
//! (`plant::joint_space`; with [`ArmDynamics::Rapier`], equal and opposite torques on the two
//! links, which Rapier's multibody maps to exactly that generalised force); or, in velocity mode,
//! the joint velocity itself (`qd = u + eps`) on a kinematic joint; or, in acceleration mode,
//! the joint acceleration (`dv = u dt + dxi`, `dq = v dt`) on a kinematic joint whose velocity
//! is a noise-free state. Passive joints follow the
//! dynamics, mimic joints their leader: in torque mode in the leader's coordinate (the
//! joint-space dynamics) or through a Rapier DoF coupling (Rapier's pipeline), and in
//! velocity and acceleration mode as kinematic joints driven at `multiplier` times their leader's velocity
//! (Rapier's couplings cannot be solved in a multibody with kinematic joints). Locked joints,
//! and the joints mimicking them, are kinematic at zero velocity in either mode: they stay
//! where they start.
//!
//! Replicas carry no Rapier colliders: the links' collision shapes are the probes, queried
//! against the task's hazards (and against each other for self-collision) by parry.

use super::chain::{Chain, Coordinate, Crossing, StepMotion};
use super::contact::{self, ReplicaFilter};
use super::hull::HullSimplification;
use super::joint_space::Tree;
use super::object::{Material, Object, ObjectReplicas, Supports};
use super::self_contact::ProbeVolume;
use crate::error::{Error, Result};
use crate::plant::{Plant, PlantState, RolloutBatch, Transition};
use crate::urdf::visual::Visual;
use crate::urdf::{JointKind, RobotModel};
use parry3d::bounding_volume::BoundingSphere;
use parry3d::math::Pose;
use parry3d::shape::SharedShape;
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfRobot};
use std::path::Path;
use std::sync::Arc;

/// What the actuated joints' inputs are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmControl {
    /// Joint torques (N m; N on prismatic joints); second order.
    Torque,
    /// Joint velocities (rad/s or m/s); first order, `qd = u + eps`.
    Velocity,
    /// Joint accelerations (rad/s^2 or m/s^2); second order, `dv = u dt + dxi`, `dq = v dt`.
    /// The joints follow the commanded acceleration whatever the load: gravity and the arm's
    /// inertia are a lower-level (computed-torque) controller's business, as on a robot driven
    /// through an acceleration or trajectory interface.
    Acceleration,
}

impl ArmControl {
    /// Each with its scenario name (`plant.control`).
    pub const NAMED: [(&'static str, ArmControl); 3] = [
        ("torque", ArmControl::Torque),
        ("velocity", ArmControl::Velocity),
        ("acceleration", ArmControl::Acceleration),
    ];

    /// Its scenario name.
    pub fn name(self) -> &'static str {
        name_in(&Self::NAMED, self)
    }

    /// The actuated joints are kinematic: they follow a commanded velocity or acceleration.
    pub fn kinematic(self) -> bool {
        self != ArmControl::Torque
    }
}

/// The scenario name of `value` in a table of names and values.
fn name_in<T: PartialEq>(table: &[(&'static str, T)], value: T) -> &'static str {
    table
        .iter()
        .find(|(_, v)| *v == value)
        .map_or("", |(name, _)| name)
}

/// What computes a torque-driven arm's motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ArmDynamics {
    /// The joint-space dynamics of `plant::joint_space` on the links' world poses: `M(q)`,
    /// the bias forces and their velocity Jacobian give each step's velocity change (linearly
    /// implicit Euler, damping implicit), and the joints then move as Rapier integrates
    /// multibody coordinates (`q += v dt`). A dynamic mimic joint moves with its leader's
    /// coordinate (the system is solved in the independent coordinates).
    #[default]
    JointSpace,
    /// Rapier's multibody pipeline step: its dense mass matrix and constraint solver, with
    /// Coriolis forces semi-implicit. Kept as the reference the joint-space step is tested
    /// against, and for comparing speed.
    Rapier,
}

impl ArmDynamics {
    /// Each with its scenario name (`plant.dynamics`, `plant.simulator`).
    pub const NAMED: [(&'static str, ArmDynamics); 2] = [
        ("joint_space", ArmDynamics::JointSpace),
        ("rapier", ArmDynamics::Rapier),
    ];

    /// Its scenario name.
    pub fn name(self) -> &'static str {
        name_in(&Self::NAMED, self)
    }
}

/// What happens at a joint limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LimitHandling {
    /// Leaving the range kills a rollout (a killing set in joint space).
    Kill,
    /// A running cost `rate` per second (per joint outside its range).
    Potential(f64),
    /// Limits are not part of the task.
    Ignore,
}

/// How an arm is driven and what counts as a collision.
#[derive(Clone, Debug)]
pub struct ArmOptions {
    /// Input of the actuated joints.
    pub control: ArmControl,
    /// Actuated joints by name; `None`: every degree of freedom that is not locked.
    pub actuated: Option<Vec<String>>,
    /// Joints held at their start position (kinematic, at zero velocity), with the joints that
    /// mimic them: a gripper that takes no part in the task.
    pub locked: Vec<String>,
    /// Gravity, m/s^2.
    pub gravity: [f64; 3],
    /// Torque control: the joints also receive the torques that hold the arm against gravity
    /// (`G(q)`, recomputed every step), as a robot's own torque interface adds them (the
    /// Franka's does): the controller's torques, noise included, act on top. The dynamics are
    /// then those of the arm without gravity; the torques the motors deliver are `u + G(q)`.
    pub gravity_compensation: bool,
    /// Contact between non-adjacent links kills (adjacent links, and links rigidly joined, never
    /// count).
    pub self_collision: bool,
    /// Link pairs whose contact is not checked (as an SRDF's `disable_collisions`).
    pub self_collision_ignore: Vec<(String, String)>,
    /// Joint limits: position ranges, and in acceleration control the URDF `<limit velocity>`
    /// speed limits too (the velocity is then a state; in velocity control it is the input,
    /// white noise included, and in torque control nothing bounds it).
    pub limits: LimitHandling,
    /// Links (any URDF link, frames on fixed joints included) whose poses the task reads.
    pub frames: Vec<String>,
    /// Constraint solver iterations of the Rapier world.
    pub solver_iterations: usize,
    /// What computes the motion under torque control (velocity and acceleration control
    /// follow their commands without dynamics, unless some joint is passive).
    pub dynamics: ArmDynamics,
    /// What computes a torque-driven arm's motion in an episode's true plant. Rapier's
    /// pipeline by default: the rollouts may step a model of the arm (the joint-space
    /// dynamics), the plant they control is the physics engine's, and the episode reports how
    /// far the two part in a step ([`super::Plant::simulator`]).
    pub simulator: ArmDynamics,
    /// Vertex budget of a mesh link's collision hull (`None`: hulls kept whole). A hull with
    /// more vertices is replaced by one of at most this many, grown to contain it (see
    /// [`super::hull`]): every kill query scans a hull's vertices.
    pub hull_vertices: Option<usize>,
}

/// The surface of an arm's links where they touch objects (Rapier averages it with the
/// object's): a rubber-tipped gripper's friction on wood or plastic.
pub const LINK_MATERIAL: Material = Material {
    friction: 0.5,
    restitution: 0.0,
};

/// The default hull budget: on the Panda's and the UR5's meshes (72 to 220 hull vertices) it
/// costs 2.6 to 6.5 mm, and makes the kill queries 3 to 7 times fewer vertices to scan.
pub const DEFAULT_HULL_VERTICES: usize = 32;

impl Default for ArmOptions {
    fn default() -> Self {
        Self {
            control: ArmControl::Torque,
            actuated: None,
            locked: Vec::new(),
            gravity: [0.0, 0.0, -9.81],
            gravity_compensation: false,
            self_collision: true,
            self_collision_ignore: Vec::new(),
            limits: LimitHandling::Kill,
            frames: Vec::new(),
            // Reduced coordinates without contacts or limit constraints need no solver
            // iterations beyond one; mimic couplings (constraints) get four.
            solver_iterations: 1,
            dynamics: ArmDynamics::JointSpace,
            simulator: ArmDynamics::Rapier,
            hull_vertices: Some(DEFAULT_HULL_VERTICES),
        }
    }
}

/// One state coordinate: a joint that is a degree of freedom.
#[derive(Clone, Debug)]
struct Dof {
    joint: usize,
    prismatic: bool,
    limits: Option<(f64, f64)>,
    /// `|v| <= speed_limit` (acceleration control only; see [`ArmOptions::limits`]).
    speed_limit: Option<f64>,
}

/// A URDF arm, ready to be replicated into rollout worlds.
#[derive(Clone)]
pub struct UrdfArm {
    model: Arc<RobotModel>,
    template: UrdfRobot,
    options: ArmOptions,
    dofs: Vec<Dof>,
    dof_names: Vec<String>,
    /// Indices into `dofs` of the actuated joints.
    actuated: Vec<usize>,
    /// Indices into `dofs` of the locked joints.
    locked: Vec<usize>,
    channels: Vec<String>,
    /// The actuated joints' drive limits ([`Plant::input_limits`]).
    input_limits: Vec<Option<f64>>,
    probes: Vec<SharedShape>,
    /// URDF link of each probe and the probe's pose in that link's frame.
    probe_links: Vec<(usize, Pose)>,
    /// Probe pairs tested for self-collision, each with the joints between their links.
    self_pairs: Vec<(usize, usize)>,
    /// By pair: the joints between the two links, the second probe's bounding sphere in its
    /// link's frame, and the links whose poses place the two ([`Chain::lineage`]).
    pair_paths: Vec<(Vec<Crossing>, BoundingSphere, Vec<usize>)>,
    /// The links' forward kinematics, for the self-collision sweep along the joints' arc.
    chain: Chain,
    /// Each probe with its bounding sphere and box in its own frame: a pair whose spheres or
    /// boxes (a separating-axis test, 15 axes) are apart cannot touch, and skips GJK, whose
    /// runs scan a mesh hull's vertices.
    probe_volumes: Vec<ProbeVolume>,
    /// The hulls cut down to the vertex budget: probe index and what it cost.
    simplified_hulls: Vec<(usize, HullSimplification)>,
    frames: Vec<usize>,
    /// Free bodies the arm pushes ([`UrdfArm::with_objects`]).
    objects: Vec<Object>,
    /// What its free objects rest on ([`UrdfArm::with_supports`]).
    supports: Supports,
    /// Worlds returned by earlier calls (see [`super::pool`]).
    worlds: super::pool::WorldPool<ArmBatch>,
}

fn loader_options() -> UrdfLoaderOptions {
    UrdfLoaderOptions {
        create_colliders_from_collision_shapes: true,
        create_colliders_from_visual_shapes: false,
        apply_imported_mass_props: true,
        enable_joint_collisions: false,
        make_roots_fixed: true,
        // Every URDF link keeps its own body, so that any link (a `tool0` frame too) can be
        // read back by name.
        squeeze_empty_fixed_links: false,
        // Convex hulls keep the swept kill queries cheap and exact for convex links.
        mesh_converter: Some(MeshConverter::ConvexHull),
        rigid_body_blueprint: RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .linear_damping(0.0)
            .angular_damping(0.0)
            .ccd_enabled(false),
        ..UrdfLoaderOptions::default()
    }
}

impl UrdfArm {
    /// Builds the arm from a loaded model.
    pub fn new(model: RobotModel, options: ArmOptions) -> Result<Self> {
        let bad = |why: String| Error::input(format!("{}: {why}", model.path.display()));
        let root = Path::new("/");
        let mut template = UrdfRobot::from_robot(&model.robot, loader_options(), root);

        let dofs: Vec<Dof> = model
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.is_dof())
            .map(|(i, j)| Dof {
                joint: i,
                prismatic: j.kind == JointKind::Prismatic,
                limits: j.limits,
                speed_limit: j
                    .velocity_limit
                    .filter(|_| options.control == ArmControl::Acceleration),
            })
            .collect();
        let dof_names: Vec<String> = dofs
            .iter()
            .map(|d| model.joints[d.joint].name.clone())
            .collect();
        let dof_index = |role: &str, n: &String| {
            dof_names.iter().position(|d| d == n).ok_or_else(|| {
                let why = match model.joint_index(n) {
                    Some(_) => "is fixed or mimics another joint".to_string(),
                    None => "is not a joint of the robot".to_string(),
                };
                bad(format!(
                    "{role} joint `{n}` {why}; the degrees of freedom are: {}",
                    dof_names.join(", ")
                ))
            })
        };
        let locked: Vec<usize> = options
            .locked
            .iter()
            .map(|n| dof_index("locked", n))
            .collect::<Result<_>>()?;
        let actuated: Vec<usize> = match &options.actuated {
            None => (0..dofs.len()).filter(|d| !locked.contains(d)).collect(),
            Some(names) => names
                .iter()
                .map(|n| dof_index("actuated", n))
                .collect::<Result<_>>()?,
        };
        if let Some(&d) = actuated.iter().find(|d| locked.contains(d)) {
            return Err(bad(format!(
                "joint `{}` is both actuated and locked",
                dof_names[d]
            )));
        }
        if options.gravity_compensation && options.control != ArmControl::Torque {
            return Err(bad(
                "gravity compensation applies to torque control only (velocity- and \
                 acceleration-controlled joints follow their commands whatever the load)"
                    .to_string(),
            ));
        }
        if options.control == ArmControl::Acceleration
            && let Some(d) = (0..dofs.len()).find(|d| !actuated.contains(d) && !locked.contains(d))
        {
            return Err(bad(format!(
                "joint `{}` is passive (neither actuated nor locked): in acceleration control \
                 every degree of freedom follows a commanded acceleration or is locked; \
                 passive joints need torque control",
                dof_names[d]
            )));
        }
        let channels = actuated.iter().map(|&i| dof_names[i].clone()).collect();
        let locked_joints: Vec<usize> = locked.iter().map(|&d| dofs[d].joint).collect();
        for j in &model.joints {
            let Some(m) = &j.mimic else { continue };
            if locked_joints.contains(&m.leader) {
                continue;
            }
            let leader = dofs.iter().position(|d| d.joint == m.leader);
            if options.control.kinematic() && !leader.is_some_and(|d| actuated.contains(&d)) {
                return Err(bad(format!(
                    "joint `{}` mimics `{}`, which is neither actuated nor locked: in velocity \
                     and acceleration control a mimic joint follows its leader's commanded \
                     motion, so the leader must be actuated, or locked (plant.locked), or use \
                     torque control",
                    j.name, model.joints[m.leader].name
                )));
            }
            if options.control == ArmControl::Torque && !locked.is_empty() {
                return Err(bad(format!(
                    "joint `{}` mimics `{}`: in torque control locked joints are kinematic, and \
                     Rapier cannot solve a mimic coupling in a multibody with kinematic joints; \
                     lock `{}` too, or use velocity control",
                    j.name, model.joints[m.leader].name, model.joints[m.leader].name
                )));
            }
        }

        let mut probes = Vec::new();
        let mut probe_links = Vec::new();
        // The collision shapes become probes; the replicas' bodies carry none (see ArmBatch).
        // A loaded collider is not attached to a body yet: its own position is its pose in the
        // link's frame (the URDF `<origin>`), and it has no pose relative to a parent.
        let mut simplified_hulls = Vec::new();
        for (link, l) in template.links.iter_mut().enumerate() {
            for c in l.colliders.drain(..) {
                let mut shape = c.collider.shared_shape().clone();
                if let (Some(budget), Some(hull)) =
                    (options.hull_vertices, shape.as_convex_polyhedron())
                    && let Some(s) = super::hull::simplify(hull, budget)
                {
                    simplified_hulls.push((probes.len(), s.cost));
                    shape = s.shape;
                }
                probes.push(shape);
                probe_links.push((link, *c.collider.position()));
            }
        }
        let mut ignored = Vec::new();
        for (a, b) in &options.self_collision_ignore {
            let find = |n: &str| {
                model.link_index(n).ok_or_else(|| {
                    bad(format!(
                        "self-collision pair: `{n}` is not a link of the robot"
                    ))
                })
            };
            ignored.push((find(a)?, find(b)?));
        }
        let self_pairs = if options.self_collision {
            self_collision_pairs(&model, &probe_links, &locked_joints)
                .into_iter()
                .filter(|&(a, b)| {
                    let (la, lb) = (probe_links[a].0, probe_links[b].0);
                    !ignored.contains(&(la, lb)) && !ignored.contains(&(lb, la))
                })
                .collect()
        } else {
            Vec::new()
        };
        let frames = options
            .frames
            .iter()
            .map(|f| {
                model
                    .link_index(f)
                    .ok_or_else(|| bad(format!("link `{f}` is not a link of the robot")))
            })
            .collect::<Result<_>>()?;
        let probe_volumes: Vec<ProbeVolume> = probes.iter().map(ProbeVolume::new).collect();
        let chain = Chain::new(&template, model.root, |j| {
            let joint = &model.joints[j];
            let dof = |joint: usize| dofs.iter().position(|d: &Dof| d.joint == joint);
            match &joint.mimic {
                _ if joint.kind == JointKind::Fixed => None,
                Some(m) => Some(Coordinate::Mimic {
                    leader: dof(m.leader)?,
                    multiplier: m.multiplier,
                    offset: m.offset,
                }),
                None => dof(j).map(Coordinate::Dof),
            }
        })
        .ok_or_else(|| {
            bad("the links and joints are not a tree of hinges and sliders".to_string())
        })?;
        let pair_paths = self_pairs
            .iter()
            .map(|&(a, b)| {
                let (la, (lb, local)) = (probe_links[a].0, probe_links[b]);
                let sphere = probe_volumes[b].sphere().transform_by(&local);
                (chain.path(la, lb, &sphere), sphere, chain.lineage(la, lb))
            })
            .collect();
        let input_limits = actuated
            .iter()
            .map(|&a| {
                let joint = &model.joints[dofs[a].joint];
                match options.control {
                    ArmControl::Torque => joint.effort_limit,
                    ArmControl::Velocity => joint.velocity_limit,
                    // An acceleration has no drive limit of its own; the speed it builds is
                    // bounded by the joints' speed limits (see [`ArmOptions::limits`]).
                    ArmControl::Acceleration => None,
                }
            })
            .collect();
        Ok(Self {
            model: Arc::new(model),
            template,
            options,
            dofs,
            dof_names,
            actuated,
            locked,
            channels,
            input_limits,
            probes,
            probe_volumes,
            probe_links,
            self_pairs,
            pair_paths,
            chain,
            simplified_hulls,
            frames,
            objects: Vec::new(),
            supports: Supports::default(),
            worlds: Default::default(),
        })
    }

    /// The static shapes its free objects rest on ([`Supports`]).
    pub fn with_supports(mut self, supports: Supports) -> Self {
        self.supports = supports;
        self.worlds = Default::default();
        self
    }

    /// Free bodies the arm pushes, simulated with it in every replica and in the true plant:
    /// its links' collision hulls touch them in Rapier's multibody pipeline, so that the arm
    /// feels each contact as the objects do. Their coordinates follow the joints' in the
    /// state, three or six per object (see [`super::object`]). Only a torque-driven arm stepped by
    /// Rapier's pipeline (`dynamics` and `simulator` both [`ArmDynamics::Rapier`]) can push:
    /// the kinematic and joint-space steps move the links where their coordinates say, and
    /// nothing there would push back.
    pub fn with_objects(mut self, objects: Vec<Object>) -> Result<Self> {
        let o = &self.options;
        if !objects.is_empty()
            && (o.control != ArmControl::Torque
                || o.dynamics != ArmDynamics::Rapier
                || o.simulator != ArmDynamics::Rapier)
        {
            return Err(Error::input(format!(
                "an arm pushes objects in torque control, stepped by Rapier's multibody \
                 pipeline in its rollouts and its true plant (control = \"torque\", \
                 dynamics = \"rapier\", simulator = \"rapier\"); this one has control = \
                 \"{}\", dynamics = \"{}\", simulator = \"{}\"",
                o.control.name(),
                o.dynamics.name(),
                o.simulator.name()
            )));
        }
        super::object::check_objects(&objects, &self.dof_names)?;
        self.objects = objects;
        // Worlds built before hold no objects.
        self.worlds = Default::default();
        Ok(self)
    }

    /// `joints` (a state of the joints alone) with the objects at rest at planar poses
    /// `[x, y, yaw]`.
    pub fn state_with(&self, joints: &PlantState, objects: &[[f64; 3]]) -> PlantState {
        let mut state = joints.clone();
        super::object::append_at_rest(&mut state, &self.objects, objects);
        state
    }

    /// The collision hulls cut down to the vertex budget, by link name.
    pub fn simplified_hulls(&self) -> Vec<(String, HullSimplification)> {
        self.simplified_hulls
            .iter()
            .map(|(p, h)| (self.model.links[self.probe_links[*p].0].clone(), *h))
            .collect()
    }

    /// The loaded URDF.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// How it is driven.
    pub fn options(&self) -> &ArmOptions {
        &self.options
    }

    /// Names of the state coordinates (the degrees of freedom), in order.
    pub fn dof_names(&self) -> &[String] {
        &self.dof_names
    }

    /// Link of each probe (index into the model's links).
    pub fn probe_links(&self) -> Vec<usize> {
        self.probe_links.iter().map(|(l, _)| *l).collect()
    }

    /// A state at rest with the given joint positions; unnamed joints at 0, or at the nearer
    /// limit when 0 is outside their limits (the Panda's fourth joint lies in [-3.07, -0.07]).
    pub fn state_at(&self, positions: &[(String, f64)]) -> Result<PlantState> {
        let mut q: Vec<f64> = self
            .dofs
            .iter()
            .map(|d| match d.limits {
                Some((lo, hi)) if lo <= hi => 0.0f64.clamp(lo, hi),
                _ => 0.0,
            })
            .collect();
        for (name, value) in positions {
            let i = self
                .dof_names
                .iter()
                .position(|d| d == name)
                .ok_or_else(|| {
                    Error::input(format!(
                        "`{name}` is not a degree of freedom of {}; they are: {}",
                        self.model.name,
                        self.dof_names.join(", ")
                    ))
                })?;
            q[i] = *value;
        }
        Ok(PlantState {
            v: vec![0.0; q.len()],
            q,
        })
    }

    /// World poses of every URDF link at `state`, read back from a Rapier world.
    pub fn link_poses(&self, state: &PlantState) -> Vec<Pose> {
        let mut batch = self.batch(1, 0.01);
        batch.restore(0, state);
        (0..self.model.links.len())
            .map(|l| *batch.world.bodies[batch.replicas[0].bodies[l]].position())
            .collect()
    }

    /// Joints outside their range at `state`, by name.
    pub fn outside_limits(&self, state: &PlantState) -> Vec<String> {
        self.dofs
            .iter()
            .zip(&state.q)
            .filter(|(d, q)| d.limits.is_some_and(|(lo, hi)| **q < lo || **q > hi))
            .map(|(d, _)| self.model.joints[d.joint].name.clone())
            .collect()
    }
}

/// Why the plant forbids a state.
#[derive(Clone, Copy, Debug)]
enum Violation {
    /// Degree of freedom `d` left its range (and limits kill).
    Limit(usize),
    /// Degree of freedom `d` is faster than its speed limit (and limits kill).
    Speed(usize),
    /// Probes `a` and `b` (on non-adjacent links) intersect.
    Contact(usize, usize),
}

impl UrdfArm {
    fn violation(&self, step: &Transition) -> Option<Violation> {
        let state = step.after;
        if self.options.limits == LimitHandling::Kill
            && let Some(d) = self
                .dofs
                .iter()
                .zip(&state.q)
                .position(|(d, q)| d.limits.is_some_and(|(lo, hi)| *q < lo || *q > hi))
        {
            return Some(Violation::Limit(d));
        }
        if self.options.limits == LimitHandling::Kill
            && let Some(d) = self.dofs.iter().zip(&state.v).position(too_fast)
        {
            return Some(Violation::Speed(d));
        }
        if self.self_pairs.is_empty() {
            return None;
        }
        SWEEP_SCRATCH.with_borrow_mut(|scratch| {
            let SweepScratch {
                motion,
                start,
                links,
            } = scratch;
            self.chain.step_motion(step.before, step.after, motion);
            let mut placed = false;
            self.self_pairs
                .iter()
                .zip(&self.pair_paths)
                .find(|&(&(a, b), (path, sphere, lineage))| {
                    let coarse = self.chain.coarse_travel(path, motion);
                    if super::self_contact::spheres_apart(
                        &self.probe_volumes[a],
                        &self.probe_volumes[b],
                        (&step.to[a], &step.to[b]),
                        coarse,
                    ) {
                        return false;
                    }
                    if !placed {
                        start.resize(self.model.links.len(), Pose::IDENTITY);
                        self.chain.poses_at(step.before, step.before, 0.0, start);
                        placed = true;
                    }
                    let lb = self.probe_links[b].0;
                    let travel = self.chain.travel(path, lb, sphere, motion, start);
                    self.overlap(a, b, lineage, travel.min(coarse), step, links)
                })
                .map(|(&(a, b), _)| Violation::Contact(a, b))
        })
    }

    /// Whether probes `a` and `b` overlap at some time of `step`, their links moving along
    /// the joints' arc ([`self_contact`](super::self_contact), [`super::chain`]) with `b`'s
    /// points moving at most `travel` in `a`'s frame; `links` is scratch for the links'
    /// poses.
    fn overlap(
        &self,
        a: usize,
        b: usize,
        lineage: &[usize],
        travel: f32,
        step: &Transition,
        links: &mut Vec<Pose>,
    ) -> bool {
        let (from, to) = (step.from, step.to);
        let ((la, local_a), (lb, local_b)) = (self.probe_links[a], self.probe_links[b]);
        super::self_contact::swept_overlap(
            &self.probe_volumes[a],
            &self.probe_volumes[b],
            (&to[a], &to[b]),
            travel,
            |t| {
                if t == 0.0 {
                    return from[a].inv_mul(&from[b]);
                }
                links.resize(self.model.links.len(), Pose::IDENTITY);
                self.chain
                    .place(lineage, step.before, step.after, t as f64, links);
                (links[la] * local_a).inv_mul(&(links[lb] * local_b))
            },
        )
    }
}

/// Per-thread buffers of the self-collision sweep: the joints' motion over the step, the
/// links' poses at its start and at the times it tests.
#[derive(Default)]
struct SweepScratch {
    motion: StepMotion,
    start: Vec<Pose>,
    links: Vec<Pose>,
}

thread_local! {
    static SWEEP_SCRATCH: std::cell::RefCell<SweepScratch> = Default::default();
}

/// A degree of freedom faster than its speed limit.
fn too_fast((d, v): (&Dof, &f64)) -> bool {
    d.speed_limit.is_some_and(|s| v.abs() > s)
}

/// Probe pairs on links that are neither the same rigid group (links joined by fixed or
/// locked joints, or by joints mimicking a locked one) nor adjacent groups (joined by one
/// moving joint).
fn self_collision_pairs(
    model: &RobotModel,
    probe_links: &[(usize, Pose)],
    locked_joints: &[usize],
) -> Vec<(usize, usize)> {
    let rigid = |i: usize| {
        let j = &model.joints[i];
        j.kind == JointKind::Fixed
            || locked_joints.contains(&i)
            || j.mimic
                .as_ref()
                .is_some_and(|m| locked_joints.contains(&m.leader))
    };
    let n = model.links.len();
    let mut group: Vec<usize> = (0..n).collect();
    fn find(group: &mut [usize], mut i: usize) -> usize {
        while group[i] != i {
            group[i] = group[group[i]];
            i = group[i];
        }
        i
    }
    for j in (0..model.joints.len()).filter(|&i| rigid(i)) {
        let j = &model.joints[j];
        let (a, b) = (find(&mut group, j.parent), find(&mut group, j.child));
        group[a] = b;
    }
    let groups: Vec<usize> = (0..n).map(|i| find(&mut group, i)).collect();
    let adjacent: Vec<(usize, usize)> = model
        .joints
        .iter()
        .enumerate()
        .filter(|&(i, _)| !rigid(i))
        .map(|(_, j)| (groups[j.parent], groups[j.child]))
        .collect();
    let mut pairs = Vec::new();
    for a in 0..probe_links.len() {
        for b in a + 1..probe_links.len() {
            let (ga, gb) = (groups[probe_links[a].0], groups[probe_links[b].0]);
            if ga == gb || adjacent.contains(&(ga, gb)) || adjacent.contains(&(gb, ga)) {
                continue;
            }
            pairs.push((a, b));
        }
    }
    pairs
}

impl Plant for UrdfArm {
    type Batch = super::pool::Pooled<ArmBatch>;

    fn channels(&self) -> &[String] {
        &self.channels
    }

    fn coordinate_index(&self, name: &str) -> Option<usize> {
        self.coordinate_names().iter().position(|d| d == name)
    }

    fn coordinate_names(&self) -> Vec<String> {
        let objects = self.objects.iter().flat_map(|o| o.coordinate_names());
        self.dof_names.iter().cloned().chain(objects).collect()
    }

    fn probes(&self) -> &[SharedShape] {
        &self.probes
    }

    fn probe_name(&self, i: usize) -> String {
        format!("link `{}`", self.model.links[self.probe_links[i].0])
    }

    /// The URDF's links, then the objects.
    fn link_count(&self) -> usize {
        self.model.links.len() + self.objects.len()
    }

    fn free_bodies(&self) -> Vec<usize> {
        let links = self.model.links.len();
        (links..links + self.objects.len()).collect()
    }

    fn visuals(&self) -> Result<Vec<Visual>> {
        let mut out = crate::urdf::visual::visuals(&self.model)?;
        let links = self.model.links.len();
        for (j, o) in self.objects.iter().enumerate() {
            out.push(Visual {
                link: links + j,
                origin: Pose::from_parts(Vector::ZERO, o.solid.upright()),
                shape: o.solid.shape(),
                color: [235, 150, 40, 255],
            });
        }
        Ok(out)
    }

    fn frame_count(&self) -> usize {
        self.frames.len()
    }

    fn frame_index(&self, link: &str) -> Option<usize> {
        self.options.frames.iter().position(|f| f == link)
    }

    fn objects(&self) -> &[Object] {
        &self.objects
    }

    fn check_state(&self, state: &PlantState) -> Result<()> {
        let n = self.dofs.len() + super::object::offsets(&self.objects).1;
        if state.q.len() != n || state.v.len() != n {
            return Err(Error::input(format!(
                "a state of {} has {n} positions and {n} velocities ({} joints, 3 per planar \
                 object and 6 per free one), got {} and {}",
                self.model.name,
                self.dofs.len(),
                state.q.len(),
                state.v.len()
            )));
        }
        let names = self.coordinate_names();
        super::check_representable(state, &names, &names)
    }

    fn forbidden(&self, step: &Transition) -> bool {
        self.violation(step).is_some()
    }

    fn forbidden_reason(&self, step: &Transition) -> Option<String> {
        let (model, state) = (&self.model, step.after);
        self.violation(step).map(|v| match v {
            Violation::Limit(d) => {
                let (lo, hi) = self.dofs[d].limits.unwrap_or_default();
                format!(
                    "joint `{}` = {:.4} left its limits [{lo}, {hi}]",
                    self.dof_names[d], state.q[d]
                )
            }
            Violation::Speed(d) => format!(
                "joint `{}` moved at {:.4}, beyond its speed limit {}",
                self.dof_names[d],
                state.v[d],
                self.dofs[d].speed_limit.unwrap_or_default()
            ),
            Violation::Contact(a, b) => format!(
                "links `{}` and `{}` touch",
                model.links[self.probe_links[a].0], model.links[self.probe_links[b].0]
            ),
        })
    }

    fn penalty_rate(&self, state: &PlantState) -> f64 {
        match self.options.limits {
            LimitHandling::Potential(rate) => {
                let outside = self
                    .dofs
                    .iter()
                    .zip(&state.q)
                    .filter(|(d, q)| d.limits.is_some_and(|(lo, hi)| **q < lo || **q > hi))
                    .count()
                    + self
                        .dofs
                        .iter()
                        .zip(&state.v)
                        .filter(|p| too_fast(*p))
                        .count();
                rate * outside as f64
            }
            _ => 0.0,
        }
    }

    fn charges_penalty(&self) -> bool {
        matches!(self.options.limits, LimitHandling::Potential(_))
    }

    fn first_order(&self) -> bool {
        self.options.control == ArmControl::Velocity
    }

    /// The URDF's `<limit velocity>` of every degree of freedom (whether or not the control
    /// mode enforces it: see [`ArmOptions::limits`]).
    fn speed_limits(&self) -> Vec<Option<f64>> {
        self.dofs
            .iter()
            .map(|d| self.model.joints[d.joint].velocity_limit)
            .collect()
    }

    /// The actuated joints' URDF `<limit effort>` in torque control, `<limit velocity>` in
    /// velocity control; none in acceleration control.
    fn input_limits(&self) -> &[Option<f64>] {
        &self.input_limits
    }

    fn batch(&self, capacity: usize, dt: f64) -> Self::Batch {
        self.worlds
            .take(capacity, dt, || ArmBatch::new(self, capacity, dt))
    }

    /// A torque-driven arm whose rollouts step other dynamics than
    /// [`ArmOptions::simulator`]: the same arm stepped by the simulator's.
    fn simulator(&self) -> Option<super::Simulator<Self>> {
        let o = &self.options;
        (o.control == ArmControl::Torque && o.dynamics != o.simulator).then(|| {
            let mut arm = self.clone();
            arm.options.dynamics = o.simulator;
            super::Simulator {
                plant: arm,
                name: o.simulator.name(),
            }
        })
    }

    /// An arm's step is forward kinematics (and dynamics) replica by replica, with little cost
    /// per world: 32 batches or more keep 16 cores busy at N = 100 to 200, and a batch keeps at
    /// least 4 replicas to amortise building its world.
    fn batch_size(&self, samples: usize) -> usize {
        samples
            .div_ceil(32)
            .clamp(4, super::BATCH)
            .min(samples.max(1))
    }
}

/// Where a degree of freedom lives in one replica's multibody.
#[derive(Clone, Copy, Debug)]
struct DofSlot {
    /// Index of the multibody link (the joint's child).
    link: usize,
    /// Index into the generalised coordinates.
    assembly: usize,
}

/// A mimic joint in one replica: `q = multiplier * q_leader + offset`.
#[derive(Clone, Copy, Debug)]
struct MimicSlot {
    joint: usize,
    follower: DofSlot,
    prismatic: bool,
    leader: DofSlot,
    /// Index of the leader among the state's degrees of freedom.
    leader_dof: usize,
    leader_prismatic: bool,
    multiplier: f64,
    offset: f64,
}

struct Replica {
    bodies: Vec<RigidBodyHandle>,
    multibody: Option<rapier3d::dynamics::MultibodyIndex>,
    dofs: Vec<DofSlot>,
    mimics: Vec<MimicSlot>,
    /// Retired (its rollout died): a kinematic step skips it.
    retired: bool,
}

/// Replicas of an arm in one Rapier world.
pub struct ArmBatch {
    world: PhysicsWorld,
    replicas: Vec<Replica>,
    /// Per degree of freedom: parent and child URDF links and the joint axis in the child's
    /// frame (the joint's frame on the child side).
    axes: Vec<(usize, usize, Vector, Vector)>,
    actuated: Vec<usize>,
    /// Per degree of freedom: locked (its velocity stays 0 whatever a state says).
    locked: Vec<bool>,
    prismatic: Vec<bool>,
    control: ArmControl,
    /// With gravity compensation: the force `-m g` that each link (by URDF link index)
    /// receives at its centre of mass (their joint-space image is `-G(q)`, exactly, at every
    /// state).
    compensation: Option<Vec<Vector>>,
    /// How a step moves the replicas.
    stepping: Stepping,
    dt: Real,
    probe_links: Vec<(usize, Pose)>,
    frames: Vec<usize>,
    /// Restore's buffers, one entry per multibody coordinate: the displacement to zero, the
    /// target coordinates and the velocities.
    disp: Vec<Real>,
    target: Vec<Real>,
    velocities: Vec<Real>,
    /// The kinematic step's link poses, by multibody link.
    poses: Vec<Pose>,
    /// The objects the arm pushes, every replica's.
    objects: ObjectReplicas,
    /// With objects, the world as built, to which every run goes back
    /// ([`contact::Pristine`]).
    pristine: Option<Box<contact::Pristine>>,
}

/// How an arm batch advances its replicas.
enum Stepping {
    /// Every moving joint follows its commanded velocity (velocity control without passive
    /// joints, acceleration control): a step is `q += v dt` and forward kinematics, the same
    /// integration Rapier's pipeline applies to kinematic multibody joints, without the
    /// dynamics (mass matrix, solver) that cannot change the motion of such a chain.
    Kinematic,
    /// Torque control: the joint-space step changes `v`, then the kinematic step moves `q`.
    JointSpace(Box<JointSpace>),
    /// Rapier's pipeline step (see [`ArmDynamics::Rapier`]).
    Pipeline,
}

impl Stepping {
    /// The links' poses follow the coordinates alone ([`place_links`]); Rapier's bodies carry
    /// no velocities or forces that a step reads.
    fn placed(&self) -> bool {
        !matches!(self, Stepping::Pipeline)
    }
}

/// The joint-space dynamics of one batch.
struct JointSpace {
    /// By multibody link; joints by multibody coordinate.
    tree: Tree,
    /// Gravity the links feel: none with gravity compensation (whose forces cancel it
    /// exactly, link by link).
    gravity: nalgebra::Vector3<f64>,
    /// Each replica's generalised forces, `coordinates` per replica.
    forces: Vec<f64>,
    coordinates: usize,
    /// A step's buffers: one replica's velocities and their change, and its link poses by
    /// multibody link.
    velocities: Vec<f64>,
    changes: Vec<f64>,
    poses: Vec<Pose>,
}

impl JointSpace {
    /// The tree of replica `r`'s multibody (`joint_frames`: each joint's axis and anchor in
    /// its child's frame), or `None` where a mimic joint follows a joint outside the tree.
    fn new(
        arm: &UrdfArm,
        world: &mut PhysicsWorld,
        r: &Replica,
        kinematic: &[bool],
        joint_frames: &[Option<(Vector, Vector)>],
        gravity: nalgebra::Vector3<f64>,
        capacity: usize,
    ) -> Option<Self> {
        let model = &arm.model;
        let multibody = r.multibody?;
        let handles: Vec<RigidBodyHandle> = world.multibody_joints[multibody]
            .links()
            .map(|l| l.rigid_body_handle())
            .collect();
        let mut links = Vec::with_capacity(handles.len());
        for (id, handle) in handles.iter().enumerate() {
            let urdf_link = r.bodies.iter().position(|b| b == handle)?;
            let body = &mut world.bodies[*handle];
            body.recompute_mass_properties_from_colliders(&world.colliders);
            let mprops = &body.mass_properties().local_mprops;
            let inertia = mprops.reconstruct_inertia_matrix();
            let com = mprops.local_com;
            let joint = model
                .joints
                .iter()
                .position(|j| j.child == urdf_link)
                .filter(|&j| model.joints[j].kind != JointKind::Fixed && !kinematic[j]);
            let joint = match joint {
                None => None,
                // A dynamic mimic joint moves with its leader's coordinate.
                Some(j) if model.joints[j].mimic.is_some() => {
                    let m = r.mimics.iter().find(|m| m.joint == j)?;
                    let (axis, anchor) = joint_frames[j]?;
                    Some(super::joint_space::Joint {
                        axis: to_f64(axis),
                        anchor: to_f64(anchor),
                        prismatic: m.prismatic,
                        damping: model.joints[j].damping,
                        coordinate: m.follower.assembly,
                        follows: Some((m.leader.assembly, m.multiplier)),
                    })
                }
                Some(j) => {
                    let d = arm.dofs.iter().position(|d| d.joint == j)?;
                    let (axis, anchor) = joint_frames[j]?;
                    Some(super::joint_space::Joint {
                        axis: to_f64(axis),
                        anchor: to_f64(anchor),
                        prismatic: arm.dofs[d].prismatic,
                        damping: model.joints[j].damping,
                        coordinate: r.dofs[d].assembly,
                        follows: None,
                    })
                }
            };
            links.push(super::joint_space::Link {
                parent: world.multibody_joints[multibody]
                    .link(id)
                    .and_then(|l| l.parent_id()),
                joint,
                mass: body.mass() as f64,
                com: to_f64(com),
                inertia: nalgebra::Matrix3::from_fn(|i, j| inertia.col(j)[i] as f64),
            });
        }
        if Tree::follows_outside(&links) {
            return None;
        }
        let coordinates = world.multibody_joints[multibody].ndofs();
        Some(Self {
            tree: Tree::new(links),
            gravity,
            forces: vec![0.0; capacity * coordinates],
            coordinates,
            velocities: vec![0.0; coordinates],
            changes: vec![0.0; coordinates],
            poses: Vec::with_capacity(handles.len()),
        })
    }
}

impl JointSpace {
    fn forces_mut(&mut self, slot: usize) -> &mut [f64] {
        let c = self.coordinates;
        &mut self.forces[slot * c..(slot + 1) * c]
    }

    /// `v += qdd dt` for replica `slot`, its multibody `mb` (placed at the step's start).
    /// One step's velocity change for replica `slot`, its multibody `mb` (placed at the
    /// step's start).
    fn accelerate(&mut self, slot: usize, mb: &mut Multibody, bodies: &RigidBodySet, dt: Real) {
        self.poses.clear();
        self.poses.extend(
            mb.links()
                .map(|l| *bodies[l.rigid_body_handle()].position()),
        );
        self.velocities.clear();
        self.velocities
            .extend(mb.generalized_velocity().iter().map(|&v| v as f64));
        self.changes.fill(0.0);
        let c = self.coordinates;
        self.tree.velocity_change(
            &self.poses,
            &self.velocities,
            &self.forces[slot * c..(slot + 1) * c],
            &self.gravity,
            dt as f64,
            &mut self.changes,
        );
        let mut v = mb.generalized_velocity_mut();
        for (v, change) in v.iter_mut().zip(&self.changes) {
            *v = (*v as f64 + change) as Real;
        }
    }
}

fn to_f64(v: Vector) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// Forward kinematics of a kinematic chain: the link poses from the joint coordinates, written
/// to the links' bodies. Rapier's `forward_kinematics` also computes every link's body jacobian
/// and mass shifts, which a chain that only follows its commands never reads (they were half
/// of a kinematic step). The same products in the same order as Rapier's, so the poses are
/// Rapier's to the bit.
fn place_links(mb: &Multibody, bodies: &mut RigidBodySet, poses: &mut Vec<Pose>) {
    poses.clear();
    for link in mb.links() {
        let local = link.joint.body_to_parent();
        let pose = link.parent_id().map_or(local, |p| poses[p] * local);
        poses.push(pose);
        bodies[link.rigid_body_handle()].set_position(pose, false);
    }
}

impl ArmBatch {
    fn new(arm: &UrdfArm, capacity: usize, dt: f64) -> Self {
        let model = &arm.model;
        let velocity = arm.options.control.kinematic();
        let kinematic: Vec<bool> = {
            let mut k = vec![false; model.joints.len()];
            for &l in &arm.locked {
                k[arm.dofs[l].joint] = true;
            }
            if velocity {
                for &a in &arm.actuated {
                    k[arm.dofs[a].joint] = true;
                }
            }
            // Their leaders are kinematic (checked in UrdfArm::new).
            for (i, j) in model.joints.iter().enumerate() {
                k[i] |= j.mimic.as_ref().is_some_and(|m| k[m.leader]);
            }
            k
        };
        // Mimics of kinematic leaders are kinematic themselves and carry no coupling.
        let couplings = model
            .joints
            .iter()
            .enumerate()
            .any(|(i, j)| j.mimic.is_some() && !kinematic[i]);
        let mut world = PhysicsWorld::new();
        let g = arm.options.gravity;
        let world_gravity = Vector::new(g[0] as Real, g[1] as Real, g[2] as Real);
        world.gravity = world_gravity;
        world.integration_parameters = IntegrationParameters {
            dt: dt as Real,
            // A Rapier solver iteration is a substep, with its own mass matrix: only a mimic
            // coupling (a constraint) needs more than one.
            num_solver_iterations: if couplings {
                arm.options.solver_iterations.max(4)
            } else {
                arm.options.solver_iterations.max(1)
            },
            max_ccd_substeps: 0,
            normalized_max_linear_velocity: Real::MAX,
            ..IntegrationParameters::default()
        };
        if !arm.objects.is_empty() {
            // A substep of the multibody pipeline rebuilds each replica's mass matrix, so the
            // arm keeps its own count (one): Rapier's default four for contacts doubled
            // panda_push's control step (1244 against 624 ms) and pushed no better.
            let substeps = world.integration_parameters.num_solver_iterations;
            world.integration_parameters =
                contact::contact_parameters(world.integration_parameters);
            world.integration_parameters.num_solver_iterations = substeps;
            world.narrow_phase = contact::narrow_phase();
            if arm.objects.iter().any(Object::is_free) {
                world.integration_parameters =
                    contact::resting_parameters(world.integration_parameters);
            }
        }
        let mut objects = ObjectReplicas::none();
        let mut axes = Vec::new();
        let mut joint_frames = Vec::new();
        let mut replicas = Vec::with_capacity(capacity);
        for _ in 0..capacity {
            let robot = arm.template.clone();
            let bodies: Vec<RigidBodyHandle> = robot
                .links
                .into_iter()
                .map(|l| world.bodies.insert(l.body))
                .collect();
            let mut child_frames = vec![None; model.joints.len()];
            for j in robot.joints {
                let urdf = j.urdf_joint_index;
                let mut data = j.joint;
                // Limits are task terms (kill or potential), not constraints.
                data.limit_axes = JointAxesMask::empty();
                child_frames[urdf] = Some(data.local_frame2);
                let (b1, b2) = (bodies[j.link1], bodies[j.link2]);
                if kinematic[urdf] {
                    world.multibody_joints.insert_kinematic(b1, b2, data, true);
                } else {
                    world.multibody_joints.insert(b1, b2, data, true);
                }
            }
            // A robot without joints is one fixed body and no multibody.
            let multibody = model.joints.first().and_then(|j| {
                let link = world.multibody_joints.rigid_body_link(bodies[j.child])?;
                Some(link.multibody)
            });
            // A fixed root starts as a free 6-dof root and collapses at the first forward
            // kinematics: resolve it now, so that the coordinate indices below are final.
            if let Some(mb) = multibody.and_then(|m| world.multibody_joints.get_multibody_mut(m)) {
                mb.forward_kinematics(&world.bodies, true);
            }
            let slot_of = |world: &PhysicsWorld, joint: usize| {
                let child = bodies[model.joints[joint].child];
                let link = world
                    .multibody_joints
                    .rigid_body_link(child)
                    .expect("every moving link is in the multibody");
                let mb = &world.multibody_joints[link.multibody];
                DofSlot {
                    link: link.id,
                    assembly: mb.link(link.id).expect("link").assembly_id(),
                }
            };
            let dofs: Vec<DofSlot> = arm.dofs.iter().map(|d| slot_of(&world, d.joint)).collect();
            let mut mimics = Vec::new();
            for (i, j) in model.joints.iter().enumerate() {
                if let Some(m) = &j.mimic {
                    mimics.push(MimicSlot {
                        joint: i,
                        follower: slot_of(&world, i),
                        prismatic: j.kind == JointKind::Prismatic,
                        leader: slot_of(&world, m.leader),
                        leader_dof: arm
                            .dofs
                            .iter()
                            .position(|d| d.joint == m.leader)
                            .expect("a mimic leader is a degree of freedom"),
                        leader_prismatic: model.joints[m.leader].kind == JointKind::Prismatic,
                        multiplier: m.multiplier,
                        offset: m.offset,
                    });
                }
            }
            if let Some(mb) = multibody.and_then(|m| world.multibody_joints.get_multibody_mut(m)) {
                // Rapier's default 0.1 per angular dof becomes the URDF's damping (0 when absent).
                let damping = mb.damping_mut();
                damping.fill(0.0);
                for (d, s) in arm.dofs.iter().zip(&dofs) {
                    damping[s.assembly] = model.joints[d.joint].damping as Real;
                }
                for m in mimics.iter().filter(|m| !kinematic[m.joint]) {
                    mb.damping_mut()[m.follower.assembly] = model.joints[m.joint].damping as Real;
                    // Spatial axis of the coordinate: LinX for sliders, AngX for hinges.
                    let axis = |p: bool| if p { 0 } else { 3 };
                    mb.add_dof_coupling(rapier3d::dynamics::MultibodyDofCoupling {
                        link1: m.leader.link,
                        dof1: 0,
                        axis1: axis(m.leader_prismatic),
                        link2: m.follower.link,
                        dof2: 0,
                        axis2: axis(m.prismatic),
                        coeff: m.multiplier as Real,
                        offset: m.offset as Real,
                    });
                }
            }
            if joint_frames.is_empty() {
                joint_frames = child_frames
                    .iter()
                    .map(|f| f.map(|f: Pose| (f.rotation * Vector::X, f.translation)))
                    .collect();
            }
            if axes.is_empty() {
                axes = arm
                    .dofs
                    .iter()
                    .map(|d| {
                        let j = &model.joints[d.joint];
                        let frame = child_frames[d.joint].expect("joint frame");
                        (
                            j.parent,
                            j.child,
                            frame.rotation * Vector::X,
                            frame.translation,
                        )
                    })
                    .collect();
            }
            if !arm.objects.is_empty() {
                let slot = replicas.len();
                for (shape, (link, local)) in arm.probes.iter().zip(&arm.probe_links) {
                    let collider = ColliderBuilder::new(shape.clone())
                        .position(*local)
                        // The link's mass is the URDF's: the collider only touches.
                        .density(0.0)
                        .friction(LINK_MATERIAL.friction as Real)
                        .restitution(LINK_MATERIAL.restitution as Real)
                        .collision_groups(contact::arm_groups(slot, true))
                        .active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS)
                        .user_data(slot as u128)
                        .build();
                    world.insert_collider(collider, Some(bodies[*link]));
                }
                objects.insert(
                    &arm.objects,
                    &mut world,
                    slot,
                    contact::arm_groups(slot, false),
                );
            }
            replicas.push(Replica {
                bodies,
                multibody,
                dofs,
                mimics,
                retired: false,
            });
        }
        if !arm.objects.is_empty() {
            arm.supports.insert(&mut world);
        }
        // A body's mass is computed from its mass properties at the first pipeline step: read
        // it now, for the compensation forces.
        let compensation = arm.options.gravity_compensation.then(|| {
            let bodies = replicas.first().map_or(&[][..], |r| &r.bodies[..]);
            bodies
                .iter()
                .map(|&b| {
                    let body = &mut world.bodies[b];
                    body.recompute_mass_properties_from_colliders(&world.colliders);
                    -world_gravity * body.mass()
                })
                .collect()
        });
        let follows_commands = model
            .joints
            .iter()
            .enumerate()
            .all(|(i, j)| j.kind == JointKind::Fixed || kinematic[i]);
        let joint_space = (!follows_commands
            && arm.options.control == ArmControl::Torque
            && arm.options.dynamics == ArmDynamics::JointSpace)
            .then(|| {
                let felt = if compensation.is_some() {
                    nalgebra::Vector3::zeros()
                } else {
                    nalgebra::Vector3::new(g[0], g[1], g[2])
                };
                let r = replicas.first()?;
                JointSpace::new(
                    arm,
                    &mut world,
                    r,
                    &kinematic,
                    &joint_frames,
                    felt,
                    capacity,
                )
            })
            .flatten();
        let stepping = match joint_space {
            _ if follows_commands => Stepping::Kinematic,
            Some(a) => Stepping::JointSpace(Box::new(a)),
            None => Stepping::Pipeline,
        };
        let ndofs = replicas
            .first()
            .and_then(|r| r.multibody)
            .map_or(0, |m| world.multibody_joints[m].ndofs());
        let pristine = (!objects.is_empty()).then(|| Box::new(contact::Pristine::of(&world)));
        Self {
            world,
            pristine,
            replicas,
            axes,
            actuated: arm.actuated.clone(),
            locked: (0..arm.dofs.len())
                .map(|d| arm.locked.contains(&d))
                .collect(),
            prismatic: arm.dofs.iter().map(|d| d.prismatic).collect(),
            control: arm.options.control,
            compensation,
            stepping,
            dt: dt as Real,
            probe_links: arm.probe_links.clone(),
            frames: arm.frames.clone(),
            disp: vec![0.0; ndofs],
            target: vec![0.0; ndofs],
            velocities: vec![0.0; ndofs],
            poses: Vec::new(),
            objects,
        }
    }

    fn coordinate(&self, r: &Replica, s: DofSlot, prismatic: bool) -> Real {
        let mb = &self.world.multibody_joints[r.multibody.expect("a robot with joints")];
        let c = mb.link(s.link).expect("link").joint.coords();
        if prismatic { c[0] } else { c[3] }
    }
}

impl RolloutBatch for ArmBatch {
    fn capacity(&self) -> usize {
        self.replicas.len()
    }

    fn begin(&mut self) {
        if let Some(p) = &self.pristine {
            p.reset(&mut self.world);
            for r in &mut self.replicas {
                r.retired = false;
            }
        }
    }

    fn restore(&mut self, slot: usize, state: &PlantState) {
        let r = &mut self.replicas[slot];
        if std::mem::replace(&mut r.retired, false) && !self.stepping.placed() {
            for &b in &r.bodies {
                self.world.bodies[b].set_enabled(true);
            }
        }
        let r = &self.replicas[slot];
        let joints = r.dofs.len();
        self.objects.restore(
            &mut self.world,
            slot,
            &state.q[joints..],
            &state.v[joints..],
        );
        let Some(multibody) = r.multibody else {
            return;
        };
        // Coordinates are set in two displacements, to 0 (x + -x is exactly 0) and then to
        // the target (0 + t is exactly t), so that a restored replica does not depend on
        // what the world simulated before: results are the same whatever the thread count.
        self.disp.fill(0.0);
        self.target.fill(0.0);
        self.velocities.fill(0.0);
        let velocity = |i: usize| if self.locked[i] { 0.0 } else { state.v[i] };
        for (i, s) in r.dofs.iter().enumerate() {
            self.disp[s.assembly] = -self.coordinate(r, *s, self.prismatic[i]);
            self.target[s.assembly] = state.q[i] as Real;
            self.velocities[s.assembly] = velocity(i) as Real;
        }
        for m in &r.mimics {
            self.disp[m.follower.assembly] = -self.coordinate(r, m.follower, m.prismatic);
            self.target[m.follower.assembly] =
                (m.multiplier * state.q[m.leader_dof] + m.offset) as Real;
            self.velocities[m.follower.assembly] = (m.multiplier * velocity(m.leader_dof)) as Real;
        }
        let world = &mut self.world;
        let mb = world
            .multibody_joints
            .get_multibody_mut(multibody)
            .expect("multibody");
        mb.apply_displacements(&self.disp);
        mb.apply_displacements(&self.target);
        mb.generalized_velocity_mut()
            .copy_from_slice(&self.velocities);
        if self.stepping.placed() {
            place_links(mb, &mut world.bodies, &mut self.poses);
        } else {
            mb.forward_kinematics(&world.bodies, false);
            mb.update_rigid_bodies(&mut world.bodies, true);
        }
        for &b in &r.bodies {
            world.bodies[b].reset_forces(false);
            world.bodies[b].reset_torques(false);
        }
        if let Stepping::JointSpace(a) = &mut self.stepping {
            a.forces_mut(slot).fill(0.0);
        }
    }

    fn apply(&mut self, slot: usize, input: &[f64]) {
        let r = &self.replicas[slot];
        match self.control {
            ArmControl::Velocity | ArmControl::Acceleration => {
                let Some(mb) = r
                    .multibody
                    .and_then(|m| self.world.multibody_joints.get_multibody_mut(m))
                else {
                    return;
                };
                // Acceleration: semi-implicit Euler, as Rapier integrates: the velocity takes
                // the step's acceleration first, and the step moves the joints by the new
                // velocity.
                let accelerate = self.control == ArmControl::Acceleration;
                let mut v = mb.generalized_velocity_mut();
                for (&a, u) in self.actuated.iter().zip(input) {
                    let vi = &mut v[r.dofs[a].assembly];
                    *vi = if accelerate {
                        *vi + *u as Real * self.dt
                    } else {
                        *u as Real
                    };
                }
                for m in &r.mimics {
                    v[m.follower.assembly] = m.multiplier as Real * v[m.leader.assembly];
                }
            }
            ArmControl::Torque if matches!(self.stepping, Stepping::JointSpace(_)) => {
                let Stepping::JointSpace(a) = &mut self.stepping else {
                    unreachable!("matched above")
                };
                let forces = a.forces_mut(slot);
                forces.fill(0.0);
                for (&d, u) in self.actuated.iter().zip(input) {
                    forces[r.dofs[d].assembly] = *u;
                }
            }
            ArmControl::Torque => {
                for &b in &r.bodies {
                    let body = &mut self.world.bodies[b];
                    body.reset_forces(false);
                    body.reset_torques(false);
                }
                if let Some(hold) = &self.compensation {
                    for (&b, force) in r.bodies.iter().zip(hold) {
                        self.world.bodies[b].add_force(*force, false);
                    }
                }
                for (&a, u) in self.actuated.iter().zip(input) {
                    let (parent, child, axis, anchor) = self.axes[a];
                    let (pb, cb) = (r.bodies[parent], r.bodies[child]);
                    let pose = *self.world.bodies[cb].position();
                    let axis = pose.rotation * axis;
                    let tau = *u as Real;
                    if self.prismatic[a] {
                        let at = pose * anchor;
                        self.world.bodies[cb].add_force_at_point(axis * tau, at, true);
                        self.world.bodies[pb].add_force_at_point(-axis * tau, at, true);
                    } else {
                        self.world.bodies[cb].add_torque(axis * tau, true);
                        self.world.bodies[pb].add_torque(-axis * tau, true);
                    }
                }
            }
        }
    }

    fn step(&mut self) {
        if !self.stepping.placed() {
            if self.objects.is_empty() {
                self.world.step();
            } else {
                self.world.step_with_events(&ReplicaFilter, &());
                self.objects.stepped(&self.world);
            }
            return;
        }
        let world = &mut self.world;
        for (slot, r) in self.replicas.iter().enumerate().filter(|(_, r)| !r.retired) {
            let Some(mb) = r
                .multibody
                .and_then(|m| world.multibody_joints.get_multibody_mut(m))
            else {
                continue;
            };
            if let Stepping::JointSpace(a) = &mut self.stepping {
                a.accelerate(slot, mb, &world.bodies, self.dt);
            }
            // `apply_displacements(v dt)` is Rapier's own `integrate(dt)` (it integrates
            // with a step of 1), coordinate by coordinate.
            self.disp.clear();
            self.disp
                .extend(mb.generalized_velocity().iter().map(|v| v * self.dt));
            mb.apply_displacements(&self.disp);
            place_links(mb, &mut world.bodies, &mut self.poses);
        }
    }

    fn retire(&mut self, slot: usize) {
        // A kinematic step skips it; a dynamic world leaves its links out of the islands it
        // solves (disabled bodies), so that a dead rollout costs nothing either.
        let r = &mut self.replicas[slot];
        if r.retired {
            return;
        }
        r.retired = true;
        if !self.stepping.placed() {
            for &b in &r.bodies {
                self.world.bodies[b].set_enabled(false);
            }
        }
        self.objects.retire(&mut self.world, slot);
    }

    fn read(&self, slot: usize, out: &mut PlantState) {
        let r = &self.replicas[slot];
        out.q.clear();
        out.v.clear();
        let Some(multibody) = r.multibody else {
            return;
        };
        let v = self.world.multibody_joints[multibody].generalized_velocity();
        for (i, s) in r.dofs.iter().enumerate() {
            out.q.push(self.coordinate(r, *s, self.prismatic[i]) as f64);
            out.v.push(v[s.assembly] as f64);
        }
        self.objects.read(&self.world, slot, &mut out.q, &mut out.v);
    }

    fn probe_poses(&self, slot: usize, out: &mut [Pose]) {
        let r = &self.replicas[slot];
        for (o, (link, local)) in out.iter_mut().zip(&self.probe_links) {
            *o = *self.world.bodies[r.bodies[*link]].position() * *local;
        }
    }

    fn frame_poses(&self, slot: usize, out: &mut [Pose]) {
        let r = &self.replicas[slot];
        for (o, link) in out.iter_mut().zip(&self.frames) {
            *o = *self.world.bodies[r.bodies[*link]].position();
        }
    }

    fn link_poses(&self, slot: usize, out: &mut [Pose]) {
        let r = &self.replicas[slot];
        let bodies = r.bodies.iter().chain(self.objects.bodies(slot));
        for (o, b) in out.iter_mut().zip(bodies) {
            *o = *self.world.bodies[*b].position();
        }
    }

    fn body_points(&self, slot: usize, out: &mut Vec<[f32; 3]>) {
        self.objects.points(&self.world, slot, out);
    }

    fn trace_point(&self, slot: usize, probe_poses: &[Pose]) -> [f32; 3] {
        let r = &self.replicas[slot];
        match self.frames.first() {
            Some(&link) => self.world.bodies[r.bodies[link]].translation().to_array(),
            None => probe_poses.first().map_or_else(
                || self.world.bodies[r.bodies[0]].translation().to_array(),
                |p| p.translation.to_array(),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::urdf::PackagePaths;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// A chain with a slider between two hinges and a hinge after it, each link a box, so
    /// that self-collision pairs span a slider: a shoulder about z, an elbow about y, a
    /// slider along the forearm, a wrist about x.
    const SLIDER_ARM: &str = r#"<?xml version="1.0"?>
<robot name="slider_arm">
  <link name="base"><collision><origin xyz="0 0 0.05"/><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <link name="upper"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial><collision><origin xyz="0 0 0.15" rpy="0.1 0 0"/><geometry><box size="0.06 0.06 0.3"/></geometry></collision></link>
  <link name="fore"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial><collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.05 0.05"/></geometry></collision></link>
  <link name="slide"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial><collision><origin xyz="0.05 0 0"/><geometry><cylinder radius="0.02" length="0.1"/></geometry></collision></link>
  <link name="hand"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial><collision><origin xyz="0.04 0.03 0"/><geometry><box size="0.08 0.1 0.02"/></geometry></collision></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="20"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0.02 0 0.3" rpy="0 0.2 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="20"/></joint>
  <joint name="slider" type="prismatic"><parent link="fore"/><child link="slide"/><origin xyz="0.2 0 0"/><axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="50" velocity="5"/></joint>
  <joint name="wrist" type="revolute"><parent link="slide"/><child link="hand"/><origin xyz="0.08 0 0"/><axis xyz="0.6 0.8 0"/><limit lower="-3" upper="3" effort="50" velocity="20"/></joint>
</robot>
"#;

    fn repo(path: &str) -> std::path::PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
    }

    /// The Panda with its mimic fingers free (a slider and its mimic), the UR5, arm7,
    /// planar_3link and a chain with a slider between hinges.
    fn arms() -> Vec<UrdfArm> {
        let dir = std::env::temp_dir().join(format!("pathint-chain-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let slider = dir.join("slider_arm.urdf");
        std::fs::write(&slider, SLIDER_ARM).unwrap();
        let robots = [
            repo("robots/example-robot-data/robots/panda_description/urdf/panda.urdf"),
            repo("robots/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"),
            repo("robots/arm7_description/urdf/arm7.urdf"),
            repo("robots/planar_3link/planar_3link.urdf"),
            slider,
        ];
        robots
            .iter()
            .map(|path| {
                let model = RobotModel::load(path, &PackagePaths::default()).unwrap();
                UrdfArm::new(model, ArmOptions::default()).unwrap()
            })
            .collect()
    }

    /// A state with every degree of freedom within its limits (within 3 rad without).
    fn random_state(arm: &UrdfArm, rng: &mut StdRng) -> PlantState {
        let q = arm
            .dofs
            .iter()
            .map(|d| {
                let (lo, hi) = d.limits.unwrap_or((-3.0, 3.0));
                rng.random_range(lo.max(-3.0)..=hi.min(3.0))
            })
            .collect::<Vec<f64>>();
        PlantState {
            v: vec![0.0; q.len()],
            q,
        }
    }

    /// The chain's forward kinematics put every link where Rapier's multibody does (to
    /// 2e-6 m and 2e-6 rad, f32 rounding over a chain of products), at 200 random states of
    /// each arm.
    #[test]
    fn the_chain_places_every_link_where_rapier_does() {
        let mut rng = StdRng::seed_from_u64(30);
        for arm in arms() {
            let mut ours = vec![Pose::IDENTITY; arm.model.links.len()];
            for _ in 0..200 {
                let state = random_state(&arm, &mut rng);
                arm.chain.poses_at(&state, &state, 0.5, &mut ours);
                for (l, (a, b)) in ours.iter().zip(arm.link_poses(&state)).enumerate() {
                    let moved = (a.translation - b.translation).length();
                    // The axes' displacement: an angle's acos loses half of f32's digits.
                    let turned = [Vector::X, Vector::Y, Vector::Z]
                        .iter()
                        .map(|&e| (a.rotation * e - b.rotation * e).length())
                        .fold(0.0, f32::max);
                    assert!(
                        moved < 2e-6 && turned < 2e-6,
                        "{}: link {l} off by {moved} m, {turned} rad",
                        arm.model.name
                    );
                }
            }
        }
    }

    /// The claim the swept self-collision stands on: along the joints' arc, no point of a
    /// pair's second probe moves in the first's frame by more than `travel` times the time
    /// elapsed. Checked on the probes' support points along 30 directions at 41 times of 100
    /// random steps of each arm (joints moving by up to 1 rad, sliders by up to 0.3 m), for
    /// every self-collision pair; the bound is also not loose by more than a factor 20 on
    /// the worst pair.
    #[test]
    fn the_travel_bounds_every_probe_points_motion_along_the_arc() {
        let mut rng = StdRng::seed_from_u64(31);
        for arm in arms() {
            assert!(!arm.self_pairs.is_empty(), "{}", arm.model.name);
            let mut links = vec![Pose::IDENTITY; arm.model.links.len()];
            let mut tightest = 0.0f32;
            for _ in 0..100 {
                let before = random_state(&arm, &mut rng);
                let mut after = before.clone();
                for (q, d) in after.q.iter_mut().zip(&arm.dofs) {
                    *q += if d.prismatic {
                        rng.random_range(-0.3..0.3)
                    } else {
                        rng.random_range(-1.0..1.0)
                    };
                }
                let mut start = vec![Pose::IDENTITY; arm.model.links.len()];
                arm.chain.poses_at(&before, &before, 0.0, &mut start);
                let mut motion = StepMotion::default();
                arm.chain.step_motion(&before, &after, &mut motion);
                for (&(a, b), (path, sphere, _)) in arm.self_pairs.iter().zip(&arm.pair_paths) {
                    let lb = arm.probe_links[b].0;
                    let travel = arm.chain.travel(path, lb, sphere, &motion, &start);
                    let travel = travel.min(arm.chain.coarse_travel(path, &motion));
                    let ((la, local_a), (lb, local_b)) = (arm.probe_links[a], arm.probe_links[b]);
                    let support = arm.probes[b].as_support_map().unwrap();
                    let points: Vec<Vector> = (0..30)
                        .map(|_| {
                            let n = Vector::new(
                                rng.random_range(-1.0..1.0),
                                rng.random_range(-1.0..1.0),
                                rng.random_range(-1.0..1.0),
                            );
                            support.local_support_point(n)
                        })
                        .collect();
                    let mut at = |t: f64| {
                        arm.chain.poses_at(&before, &after, t, &mut links);
                        (links[la] * local_a).inv_mul(&(links[lb] * local_b))
                    };
                    let start = at(0.0);
                    for k in 1..=40 {
                        let t = k as f64 / 40.0;
                        let pose = at(t);
                        for p in &points {
                            let moved =
                                (pose.transform_point(*p) - start.transform_point(*p)).length();
                            assert!(
                                moved <= travel * t as f32 + 1e-5,
                                "{}: pair {a}-{b} point moved {moved} by {t}, travel {travel}",
                                arm.model.name
                            );
                            if k == 40 && travel > 1e-3 {
                                tightest = tightest.max(moved / travel);
                            }
                        }
                    }
                }
            }
            assert!(
                tightest > 0.05,
                "{}: the travel bound is at least 20 times what any point moves ({tightest})",
                arm.model.name
            );
        }
    }
}
