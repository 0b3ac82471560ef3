//! Free bodies a plant pushes: rigid objects that Rapier simulates with the plant in every
//! replica and in the true plant. No input and no noise acts on them (they are noise-free
//! coordinates of the state); they move by contact with the plant and with each other, and
//! slow down by their damping.
//!
//! A planar object ([`Motion::Planar`]) moves in the horizontal plane of its start height:
//! translation along x and y, rotation about z (its yaw), like the slide-and-hinge joints of a
//! tabletop pushing task. Its coordinates in `PlantState::q` are `NAME.x`, `NAME.y` and
//! `NAME.yaw`, with the matching velocities in `PlantState::v`.
//!
//! A free object ([`Motion::Free`]) has all six degrees of freedom and falls under gravity onto
//! the scene's supports (the `[[obstacle]]`s: its table, walls and floor; see [`Supports`]): it
//! tips, rolls and falls off edges. Its coordinates are `NAME.x`, `NAME.y`, `NAME.z` and its
//! rotation vector `NAME.rx`, `NAME.ry`, `NAME.rz` (axis times angle, rad, unwrapped along its
//! path), its velocities the linear and the angular velocity in the world frame.

use crate::error::{Error, Result};
use rapier3d::prelude::*;

/// The solid shape of an object (or of a pusher), upright: a cylinder's axis is vertical.
#[derive(Clone, Debug)]
pub enum Solid {
    /// An upright cylinder.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Half its height, m.
        half_height: f64,
    },
    /// A box, axis-aligned at yaw 0.
    Cuboid {
        /// Half extents along x, y and z, m.
        half: [f64; 3],
    },
    /// A ball.
    Ball {
        /// Radius, m.
        radius: f64,
    },
    /// The convex hull of a mesh's vertices, in the mesh file's frame (scaled): the body's
    /// pose is that frame's.
    Hull {
        /// The hull, a parry convex polyhedron.
        shape: SharedShape,
        /// The largest horizontal distance of its vertices from the frame's origin, m.
        plan_radius: f64,
    },
}

impl PartialEq for Solid {
    fn eq(&self, other: &Self) -> bool {
        // A hull is the one loaded: the same shape, not an equal one.
        match (self, other) {
            (
                Solid::Cylinder {
                    radius: a,
                    half_height: b,
                },
                Solid::Cylinder {
                    radius: c,
                    half_height: d,
                },
            ) => a == c && b == d,
            (Solid::Cuboid { half: a }, Solid::Cuboid { half: b }) => a == b,
            (Solid::Ball { radius: a }, Solid::Ball { radius: b }) => a == b,
            (Solid::Hull { shape: a, .. }, Solid::Hull { shape: b, .. }) => {
                std::sync::Arc::ptr_eq(&a.0, &b.0)
            }
            _ => false,
        }
    }
}

impl Solid {
    /// Checks that every dimension is positive and finite; `what` names the solid.
    pub fn check(&self, what: &str) -> Result<()> {
        let dims: Vec<f64> = match *self {
            Solid::Cylinder {
                radius,
                half_height,
            } => vec![radius, half_height],
            Solid::Cuboid { half } => half.to_vec(),
            Solid::Ball { radius } => vec![radius],
            Solid::Hull { plan_radius, .. } => vec![plan_radius],
        };
        if dims.iter().all(|d| d.is_finite() && *d > 0.0) {
            Ok(())
        } else {
            Err(Error::input(format!(
                "{what}'s dimensions must be > 0 and finite, got {dims:?}"
            )))
        }
    }

    /// The solid as a parry shape in its own frame (parry's cylinders stand along y: the
    /// upright rotation is [`Solid::upright`]).
    pub fn shape(&self) -> SharedShape {
        match *self {
            Solid::Cylinder {
                radius,
                half_height,
            } => SharedShape::cylinder(half_height as f32, radius as f32),
            Solid::Cuboid { half } => {
                SharedShape::cuboid(half[0] as f32, half[1] as f32, half[2] as f32)
            }
            Solid::Ball { radius } => SharedShape::ball(radius as f32),
            Solid::Hull { ref shape, .. } => shape.clone(),
        }
    }

    /// The convex hull of a mesh's `vertices` (m, in its file's frame), or why there is none
    /// (fewer than four vertices off one plane).
    pub fn hull(vertices: &[[f32; 3]]) -> std::result::Result<Solid, String> {
        let points: Vec<Vector> = vertices.iter().map(|v| Vector::from_array(*v)).collect();
        let flat = "its vertices are flat: their convex hull has no volume";
        let poly = parry3d::shape::ConvexPolyhedron::from_convex_hull(&points).ok_or(flat)?;
        // (parry makes a hull of points on one plane too: its volume, at unit density its
        // mass, says that it is flat.)
        let extent = poly.local_aabb().half_extents().max_element();
        let volume = poly.mass_properties(1.0).mass();
        if volume.is_nan() || volume <= 1e-9 * extent.powi(3) {
            return Err(flat.into());
        }
        let plan_radius = poly
            .points()
            .iter()
            .map(|p| (p.x as f64).hypot(p.y as f64))
            .fold(0.0, f64::max);
        Ok(Solid::Hull {
            shape: SharedShape::new(poly),
            plan_radius,
        })
    }

    /// The rotation from the shape's frame to the upright solid's (a cylinder's y axis to z).
    pub fn upright(&self) -> Rotation {
        match self {
            Solid::Cylinder { .. } => Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
            _ => Rotation::IDENTITY,
        }
    }

    /// Radius of the smallest vertical cylinder about its centre that holds the solid, m.
    pub fn plan_radius(&self) -> f64 {
        match *self {
            Solid::Cylinder { radius, .. } | Solid::Ball { radius } => radius,
            Solid::Cuboid { half } => half[0].hypot(half[1]),
            Solid::Hull { plan_radius, .. } => plan_radius,
        }
    }

    /// A collider of this solid with `mass` (kg), upright, in the collision `groups` of
    /// replica `replica`, in contact with nothing but the colliders of its own replica (see
    /// [`super::contact::ReplicaFilter`]).
    ///
    /// An upright cylinder touches as a vertical capsule of its radius whose segment is the
    /// cylinder's axis: against another such (or any side-on contact) wherever their heights
    /// overlap, the contact is the cylinders' own, horizontal through both axes, and parry
    /// computes it in closed form. (Between cylinders parry searches for the normal (GJK,
    /// EPA) and stops within about a degree of it, and the search costs a pushing task's
    /// rollouts most of their time.) The mass properties stay the cylinder's. A free cylinder
    /// ([`Motion::Free`]) is its own shape: it stands on its flat face, where the capsule's
    /// round end would tip it over.
    pub fn collider(
        &self,
        mass: f64,
        material: Material,
        replica: usize,
        groups: InteractionGroups,
        motion: Motion,
    ) -> Collider {
        let m = mass as Real;
        let builder = match *self {
            Solid::Cylinder { .. } if motion == Motion::Free => ColliderBuilder::new(self.shape())
                .position(Pose::from_parts(Vector::ZERO, self.upright()))
                .mass(m),
            Solid::Cylinder {
                radius,
                half_height,
            } => {
                let (r, h) = (radius as Real, half_height as Real);
                let across = m * (3.0 * r * r + 4.0 * h * h) / 12.0;
                let inertia = Vector::new(across, across, 0.5 * m * r * r);
                ColliderBuilder::capsule_z(h, r).mass_properties(MassProperties::new(
                    Vector::ZERO,
                    m,
                    inertia,
                ))
            }
            _ => ColliderBuilder::new(self.shape()).mass(m),
        };
        builder
            .friction(material.friction as Real)
            .restitution(material.restitution as Real)
            .collision_groups(groups)
            .active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS)
            .user_data(replica as u128)
            .build()
    }
}

/// A surface's contact coefficients (Rapier combines two surfaces' by their average).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Restitution coefficient (0: no bounce).
    pub restitution: f64,
}

/// How an object moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Motion {
    /// In the horizontal plane of its height: x, y and yaw.
    #[default]
    Planar,
    /// All six degrees of freedom, under gravity, on the scene's supports.
    Free,
}

impl Motion {
    /// Its name in a scenario.
    pub fn name(self) -> &'static str {
        match self {
            Motion::Planar => "planar",
            Motion::Free => "free",
        }
    }

    /// The names of its coordinates, after the object's name and a dot.
    pub fn coordinates(self) -> &'static [&'static str] {
        match self {
            Motion::Planar => &PLANAR_COORDINATES,
            Motion::Free => &FREE_COORDINATES,
        }
    }
}

/// The gravity a free object falls with, m/s^2, along -z.
pub const GRAVITY: f64 = 9.81;

/// A free body of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    /// Its name; its coordinates are `NAME.` and those of its [`Motion`].
    pub name: String,
    /// Its solid.
    pub solid: Solid,
    /// Mass, kg.
    pub mass: f64,
    /// Its surface.
    pub material: Material,
    /// Linear damping (1/s): the velocity decays as `v' = -damping v` without contact, the
    /// drag of a surface it slides on.
    pub damping: f64,
    /// Angular damping (1/s), likewise for its yaw rate.
    pub angular_damping: f64,
    /// The height of its centre, m: where a planar object stays, and where a free one starts.
    pub height: f64,
    /// Planar or free.
    pub motion: Motion,
}

/// A planar object's coordinates in `PlantState::q` (and `v`): x, y, yaw.
pub const PLANAR_COORDINATES: [&str; 3] = ["x", "y", "yaw"];
/// A free object's: position and rotation vector.
pub const FREE_COORDINATES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

/// A collider's `user_data` is its replica's index, with this bit on a free object's (the
/// supports touch free objects only).
const FREE_BIT: u128 = 1 << 64;
/// The `user_data` of a support's collider (it touches the free objects of every replica).
const SUPPORT: u128 = u128::MAX;

/// Whether two colliders of a world with replicas may touch: a support and a free object, or
/// two colliders of one replica.
pub(super) fn may_touch(a: u128, b: u128) -> bool {
    match (a == SUPPORT, b == SUPPORT) {
        (true, true) => false,
        (true, false) => b & FREE_BIT != 0,
        (false, true) => a & FREE_BIT != 0,
        (false, false) => a & !FREE_BIT == b & !FREE_BIT,
    }
}

impl Object {
    /// Checks the object's numbers (positive mass and dimensions, non-negative coefficients).
    pub fn check(&self) -> Result<()> {
        let what = format!("object `{}`", self.name);
        self.solid.check(&what)?;
        let positive = self.mass.is_finite() && self.mass > 0.0;
        if !positive {
            return Err(Error::input(format!(
                "{what}'s mass must be > 0, got {}",
                self.mass
            )));
        }
        for (key, value) in [
            ("friction", self.material.friction),
            ("restitution", self.material.restitution),
            ("damping", self.damping),
            ("angular_damping", self.angular_damping),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::input(format!(
                    "{what}'s {key} must be >= 0 and finite, got {value}"
                )));
            }
        }
        if !self.height.is_finite() {
            return Err(Error::input(format!("{what}'s height must be finite")));
        }
        Ok(())
    }

    /// The names of its coordinates, `NAME.x`, `NAME.y`, ... (see [`Motion::coordinates`]).
    pub fn coordinate_names(&self) -> impl Iterator<Item = String> + '_ {
        self.motion
            .coordinates()
            .iter()
            .map(move |c| format!("{}.{c}", self.name))
    }

    /// Whether it is free ([`Motion::Free`]).
    pub fn is_free(&self) -> bool {
        self.motion == Motion::Free
    }

    /// How many coordinates it has in `PlantState::q` (and in `v`).
    pub fn coordinate_count(&self) -> usize {
        self.motion.coordinates().len()
    }

    /// Its coordinates at rest at planar pose `[x, y, yaw]` (a free object's centre at its
    /// `height`).
    pub fn at_rest(&self, pose: [f64; 3]) -> (Vec<f64>, Vec<f64>) {
        let [x, y, yaw] = pose;
        match self.motion {
            Motion::Planar => (vec![x, y, yaw], vec![0.0; 3]),
            Motion::Free => (vec![x, y, self.height, 0.0, 0.0, yaw], vec![0.0; 6]),
        }
    }

    /// A replica of it in `world`, for replica slot `replica`, in collision `groups`.
    pub fn insert(
        &self,
        world: &mut PhysicsWorld,
        replica: usize,
        groups: InteractionGroups,
    ) -> RigidBodyHandle {
        let planar = self.motion == Motion::Planar;
        let body = RigidBodyBuilder::dynamic()
            .enabled_translations(true, true, !planar)
            .enabled_rotations(!planar, !planar, true)
            .linear_damping(self.damping as Real)
            .angular_damping(self.angular_damping as Real)
            .can_sleep(false)
            .ccd_enabled(false)
            .gravity_scale(0.0)
            .build();
        let handle = world.insert_body(body);
        let mut collider =
            self.solid
                .collider(self.mass, self.material, replica, groups, self.motion);
        if !planar {
            collider.user_data |= FREE_BIT;
        }
        world.insert_collider(collider, Some(handle));
        handle
    }

    /// Puts a replica's body where its coordinates `q` and velocities `v` say (see
    /// [`Motion`]).
    pub fn restore(&self, body: &mut RigidBody, q: &[f64], v: &[f64]) {
        body.set_enabled(true);
        let vector = |x: &[f64]| Vector::new(x[0] as Real, x[1] as Real, x[2] as Real);
        body.reset_forces(true);
        body.reset_torques(true);
        match self.motion {
            Motion::Planar => {
                let at = Vector::new(q[0] as Real, q[1] as Real, self.height as Real);
                body.set_translation(at, true);
                body.set_rotation(Rotation::from_rotation_z(q[2] as Real), true);
                body.set_linvel(Vector::new(v[0] as Real, v[1] as Real, 0.0), true);
                body.set_angvel(Vector::new(0.0, 0.0, v[2] as Real), true);
            }
            Motion::Free => {
                body.set_translation(vector(&q[..3]), true);
                body.set_rotation(Rotation::from_scaled_axis(vector(&q[3..6])), true);
                body.set_linvel(vector(&v[..3]), true);
                body.set_angvel(vector(&v[3..6]), true);
                // Gravity as a force of its own: the plant's world may have none (a point
                // mass's) or pull on the plant through its own model (an arm's).
                let weight = -(self.mass * GRAVITY) as Real;
                body.add_force(Vector::new(0.0, 0.0, weight), true);
            }
        }
    }

    /// The yaw of a replica's body nearest to `near` (rad): its rotation's angle about z,
    /// unwrapped, so that the yaw of a turning object is continuous along a path (a jump of
    /// 2 pi in a state coordinate would wreck the feedback fits and linearisations).
    pub fn yaw_near(body: &RigidBody, near: f64) -> f64 {
        let r = body.rotation();
        // The body turns about z only: its rotation is (0, 0, sin(yaw/2), cos(yaw/2)).
        let yaw = 2.0 * (r.z as f64).atan2(r.w as f64);
        near + wrap_angle(yaw - near)
    }

    /// A free body's rotation vector nearest to `near` among those of its rotation (the
    /// vectors `a (theta + 2 pi k)` along its axis `a`): continuous along a path, as
    /// [`Object::yaw_near`] is.
    pub fn rotation_near(body: &RigidBody, near: [f64; 3]) -> [f64; 3] {
        let r = body.rotation();
        let (x, y, z, w) = (r.x as f64, r.y as f64, r.z as f64, r.w as f64);
        let sin = (x * x + y * y + z * z).sqrt();
        if sin < 1e-12 {
            // The identity: the nearest multiple of 2 pi along the direction of `near`.
            let norm = (near[0] * near[0] + near[1] * near[1] + near[2] * near[2]).sqrt();
            if norm < 1e-12 {
                return [0.0; 3];
            }
            let tau = std::f64::consts::TAU;
            let turns = (norm / tau).round() * tau / norm;
            return near.map(|c| c * turns);
        }
        let axis = [x / sin, y / sin, z / sin];
        let theta = 2.0 * sin.atan2(w);
        let along = axis[0] * near[0] + axis[1] * near[1] + axis[2] * near[2];
        let angle = along + wrap_angle(theta - along);
        axis.map(|a| a * angle)
    }

    /// Appends a replica's coordinates and velocities to `q` and `v`: its position (a planar
    /// one's x and y) and `turn` (its unwrapped yaw, or rotation vector).
    pub fn read(&self, body: &RigidBody, turn: [f64; 3], q: &mut Vec<f64>, v: &mut Vec<f64>) {
        let t = body.translation();
        let lin = body.linvel();
        let ang = body.angvel();
        match self.motion {
            Motion::Planar => {
                q.extend([t.x as f64, t.y as f64, turn[2]]);
                v.extend([lin.x as f64, lin.y as f64, ang.z as f64]);
            }
            Motion::Free => {
                q.extend([t.x as f64, t.y as f64, t.z as f64]);
                q.extend(turn);
                v.extend([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z].map(|c| c as f64));
            }
        }
    }

    /// Its turn after a step, continuous from the last (`turn`): a planar object's yaw in the
    /// last entry, a free one's rotation vector.
    fn turned(&self, body: &RigidBody, turn: [f64; 3]) -> [f64; 3] {
        match self.motion {
            Motion::Planar => [0.0, 0.0, Object::yaw_near(body, turn[2])],
            Motion::Free => Object::rotation_near(body, turn),
        }
    }

    /// Its turn as its coordinates `q` (its own alone) give it.
    fn turn_of(&self, q: &[f64]) -> [f64; 3] {
        match self.motion {
            Motion::Planar => [0.0, 0.0, q[2]],
            Motion::Free => [q[3], q[4], q[5]],
        }
    }
}

/// The static colliders free objects rest on and bounce off: the scene's `[[obstacle]]`s
/// (killing sets of the plant, solid for the objects). One set serves every replica of a
/// world. An object on a support has its own friction and restitution (the support's
/// coefficients are combined by their minimum, and are larger than any object's).
#[derive(Clone, Default)]
pub struct Supports {
    shapes: std::sync::Arc<Vec<(SharedShape, Pose)>>,
}

impl std::fmt::Debug for Supports {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Supports({} shapes)", self.shapes.len())
    }
}

impl Supports {
    /// Supports of these shapes at these poses.
    pub fn new(shapes: Vec<(SharedShape, Pose)>) -> Self {
        Self {
            shapes: std::sync::Arc::new(shapes),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Adds them to `world` (once per world).
    pub fn insert(&self, world: &mut PhysicsWorld) {
        for (shape, pose) in self.shapes.iter() {
            let collider = ColliderBuilder::new(shape.clone())
                .position(*pose)
                .friction(1e6)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .restitution(1.0)
                .restitution_combine_rule(CoefficientCombineRule::Min)
                .collision_groups(InteractionGroups::all())
                .active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS)
                .user_data(SUPPORT)
                .build();
            world.insert_collider(collider, None);
        }
    }
}

/// Appends `objects` at rest at `poses` (planar `[x, y, yaw]` each) to a plant's own state:
/// how every plant that pushes objects lays out its full state.
pub fn append_at_rest(state: &mut super::PlantState, objects: &[Object], poses: &[[f64; 3]]) {
    for (object, pose) in objects.iter().zip(poses) {
        let (q, v) = object.at_rest(*pose);
        state.q.extend(q);
        state.v.extend(v);
    }
}

/// Where each object's coordinates start among the objects' (in `PlantState::q` after the
/// plant's own), and how many they are in all.
pub fn offsets(objects: &[Object]) -> (Vec<usize>, usize) {
    let mut at = 0;
    let starts = objects
        .iter()
        .map(|o| {
            let start = at;
            at += o.coordinate_count();
            start
        })
        .collect();
    (starts, at)
}

/// Checks a plant's objects: each one's numbers, and names that are distinct, non-empty,
/// without a dot and not one of the plant's own coordinates (`taken`).
pub fn check_objects(objects: &[Object], taken: &[String]) -> Result<()> {
    for (i, o) in objects.iter().enumerate() {
        o.check()?;
        let clash = objects[..i].iter().any(|p| p.name == o.name) || taken.contains(&o.name);
        if clash || o.name.is_empty() || o.name.contains('.') {
            return Err(Error::input(format!(
                "object names must be distinct, non-empty, without a dot and not a coordinate \
                 of the plant; `{}` is not",
                o.name
            )));
        }
    }
    Ok(())
}

/// The objects of every replica of a world: replica `slot`'s are
/// `handles[slot * k..(slot + 1) * k]`, `k` per replica, in the order of their specs. Their
/// coordinates follow the plant's own in `PlantState::q` and `v`, each object's as many as its
/// [`Motion`] has.
pub struct ObjectReplicas {
    handles: Vec<RigidBodyHandle>,
    /// Each object's turn (a planar one's yaw, a free one's rotation vector), unwrapped along
    /// its path from where it was restored.
    turns: Vec<[f64; 3]>,
    specs: Vec<Object>,
    /// Where each object's coordinates start among the objects'.
    offsets: Vec<usize>,
}

impl ObjectReplicas {
    /// No objects.
    pub fn none() -> Self {
        Self {
            handles: Vec::new(),
            turns: Vec::new(),
            specs: Vec::new(),
            offsets: Vec::new(),
        }
    }

    /// Adds replica `slot`'s objects to `world` (call once per slot, in slot order), in the
    /// collision `groups`.
    pub fn insert(
        &mut self,
        specs: &[Object],
        world: &mut PhysicsWorld,
        slot: usize,
        groups: InteractionGroups,
    ) {
        if self.specs.is_empty() {
            self.specs = specs.to_vec();
            self.offsets = offsets(specs).0;
        }
        self.handles
            .extend(specs.iter().map(|o| o.insert(world, slot, groups)));
        self.turns.resize(self.handles.len(), [0.0; 3]);
    }

    /// Whether the world has any.
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    fn range(&self, slot: usize) -> std::ops::Range<usize> {
        let k = self.specs.len();
        slot * k..(slot + 1) * k
    }

    /// Puts replica `slot`'s objects where `q` and `v` (their coordinates alone) say.
    pub fn restore(&mut self, world: &mut PhysicsWorld, slot: usize, q: &[f64], v: &[f64]) {
        for (j, i) in self.range(slot).enumerate() {
            let spec = &self.specs[j];
            let own = self.offsets[j]..self.offsets[j] + spec.coordinate_count();
            let body = &mut world.bodies[self.handles[i]];
            spec.restore(body, &q[own.clone()], &v[own.clone()]);
            self.turns[i] = spec.turn_of(&q[own]);
        }
    }

    /// Follows every object's turn after a step.
    pub fn stepped(&mut self, world: &PhysicsWorld) {
        let k = self.specs.len();
        for (i, (turn, handle)) in self.turns.iter_mut().zip(&self.handles).enumerate() {
            *turn = self.specs[i % k].turned(&world.bodies[*handle], *turn);
        }
    }

    /// Takes replica `slot`'s objects out of the world's steps.
    pub fn retire(&self, world: &mut PhysicsWorld, slot: usize) {
        for i in self.range(slot) {
            world.bodies[self.handles[i]].set_enabled(false);
        }
    }

    /// Appends replica `slot`'s object coordinates to `q` and `v`.
    pub fn read(&self, world: &PhysicsWorld, slot: usize, q: &mut Vec<f64>, v: &mut Vec<f64>) {
        for (j, i) in self.range(slot).enumerate() {
            self.specs[j].read(&world.bodies[self.handles[i]], self.turns[i], q, v);
        }
    }

    /// Replica `slot`'s object bodies.
    pub fn bodies(&self, slot: usize) -> &[RigidBodyHandle] {
        &self.handles[self.range(slot)]
    }

    /// Appends the centres of replica `slot`'s objects to `out`.
    pub fn points(&self, world: &PhysicsWorld, slot: usize, out: &mut Vec<[f32; 3]>) {
        for b in self.bodies(slot) {
            out.push(world.bodies[*b].translation().to_array());
        }
    }
}

/// The angle in `(-pi, pi]`.
fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = a - tau * (a / tau).round();
    if w <= -std::f64::consts::PI {
        w + tau
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_wrap_into_the_half_open_circle() {
        let pi = std::f64::consts::PI;
        assert!((wrap_angle(3.0 * pi) - pi).abs() < 1e-12);
        assert!((wrap_angle(-pi) - pi).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-2.0 * pi - 0.25) + 0.25).abs() < 1e-12);
    }
}
