//! Free bodies a plant pushes: rigid objects that Rapier simulates with the plant in every
//! replica and in the true plant. No input and no noise acts on them (they are noise-free
//! coordinates of the state); they move by contact with the plant and with each other, and
//! slow down by their damping.
//!
//! An object moves in the horizontal plane of its start height: translation along x and y,
//! rotation about z (its yaw), like the slide-and-hinge joints of a tabletop pushing task.
//! Its coordinates in `PlantState::q` are `NAME.x`, `NAME.y` and `NAME.yaw`, with the matching
//! velocities in `PlantState::v`.

use crate::error::{Error, Result};
use rapier3d::prelude::*;

/// The solid shape of an object (or of a pusher), upright: a cylinder's axis is vertical.
#[derive(Clone, Copy, Debug, PartialEq)]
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
        }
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
    /// rollouts most of their time.) The mass properties stay the cylinder's.
    pub fn collider(
        &self,
        mass: f64,
        material: Material,
        replica: usize,
        groups: InteractionGroups,
    ) -> Collider {
        let m = mass as Real;
        let builder = match *self {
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

/// A free body of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    /// Its name; its coordinates are `NAME.x`, `NAME.y`, `NAME.yaw`.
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
    /// The height of its centre, m (it stays there).
    pub height: f64,
}

/// Coordinates per object in `PlantState::q` (and `v`): x, y, yaw.
pub const OBJECT_COORDINATES: [&str; 3] = ["x", "y", "yaw"];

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

    /// The names of its coordinates, `NAME.x`, `NAME.y`, `NAME.yaw`.
    pub fn coordinate_names(&self) -> impl Iterator<Item = String> + '_ {
        OBJECT_COORDINATES
            .iter()
            .map(move |c| format!("{}.{c}", self.name))
    }

    /// A replica of it in `world`, for replica slot `replica`, in collision `groups`.
    pub fn insert(
        &self,
        world: &mut PhysicsWorld,
        replica: usize,
        groups: InteractionGroups,
    ) -> RigidBodyHandle {
        let body = RigidBodyBuilder::dynamic()
            .enabled_translations(true, true, false)
            .enabled_rotations(false, false, true)
            .linear_damping(self.damping as Real)
            .angular_damping(self.angular_damping as Real)
            .can_sleep(false)
            .ccd_enabled(false)
            .gravity_scale(0.0)
            .build();
        let handle = world.insert_body(body);
        let collider = self
            .solid
            .collider(self.mass, self.material, replica, groups);
        world.insert_collider(collider, Some(handle));
        handle
    }

    /// Puts a replica's body at planar pose `q = [x, y, yaw]` with velocity `v = [vx, vy, wz]`.
    pub fn restore(&self, body: &mut RigidBody, q: &[f64], v: &[f64]) {
        body.set_enabled(true);
        let at = Vector::new(q[0] as Real, q[1] as Real, self.height as Real);
        body.set_translation(at, true);
        body.set_rotation(Rotation::from_rotation_z(q[2] as Real), true);
        body.set_linvel(Vector::new(v[0] as Real, v[1] as Real, 0.0), true);
        body.set_angvel(Vector::new(0.0, 0.0, v[2] as Real), true);
        body.reset_forces(true);
        body.reset_torques(true);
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

    /// Appends a replica's planar pose (x, y and the given `yaw`) and velocity to `q` and `v`.
    pub fn read(body: &RigidBody, yaw: f64, q: &mut Vec<f64>, v: &mut Vec<f64>) {
        let t = body.translation();
        q.extend([t.x as f64, t.y as f64, yaw]);
        let lin = body.linvel();
        v.extend([lin.x as f64, lin.y as f64, body.angvel().z as f64]);
    }
}

/// Appends objects at rest at `poses` (planar `[x, y, yaw]` each) to a plant's own state:
/// how every plant that pushes objects lays out its full state.
pub fn append_at_rest(state: &mut super::PlantState, poses: &[[f64; 3]]) {
    for pose in poses {
        state.q.extend(pose);
        state.v.extend([0.0; 3]);
    }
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
/// coordinates follow the plant's own in `PlantState::q` and `v`, three per object.
pub struct ObjectReplicas {
    handles: Vec<RigidBodyHandle>,
    /// Each object's yaw, unwrapped along its path from where it was restored.
    yaws: Vec<f64>,
    specs: Vec<Object>,
}

impl ObjectReplicas {
    /// No objects.
    pub fn none() -> Self {
        Self {
            handles: Vec::new(),
            yaws: Vec::new(),
            specs: Vec::new(),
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
        }
        self.handles
            .extend(specs.iter().map(|o| o.insert(world, slot, groups)));
        self.yaws.resize(self.handles.len(), 0.0);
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
            let at = 3 * j;
            let body = &mut world.bodies[self.handles[i]];
            self.specs[j].restore(body, &q[at..at + 3], &v[at..at + 3]);
            self.yaws[i] = q[at + 2];
        }
    }

    /// Follows every object's yaw after a step.
    pub fn stepped(&mut self, world: &PhysicsWorld) {
        for (yaw, handle) in self.yaws.iter_mut().zip(&self.handles) {
            *yaw = Object::yaw_near(&world.bodies[*handle], *yaw);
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
        for i in self.range(slot) {
            Object::read(&world.bodies[self.handles[i]], self.yaws[i], q, v);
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
