//! The task's costs: the end cost `phi`, running costs `V`, and the killing sets.
//!
//! Killing sets are `V = infinity` inside. They are tested with parry3d between consecutive
//! states by a shape cast (a swept test), so a wall thinner than one step's travel still kills
//! and box corners are exact. Finite potentials add `rate * dt` for every step the body ends
//! inside them.

use crate::plant::PlantState;
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::query::{self, NonlinearRigidMotion, ShapeCastOptions};
use parry3d::shape::{Shape, SharedShape};

/// A region of space: a parry shape at a fixed pose.
#[derive(Clone)]
pub struct Region {
    shape: SharedShape,
    pose: Pose,
    aabb: Aabb,
}

impl Region {
    pub fn new(shape: SharedShape, pose: Pose) -> Self {
        let aabb = shape.compute_aabb(&pose);
        Self { shape, pose, aabb }
    }
    pub fn shape(&self) -> &dyn Shape {
        &*self.shape
    }
    pub fn shared_shape(&self) -> &SharedShape {
        &self.shape
    }
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Does `probe`, moving from `from` to `to` within one step, touch this region?
    pub fn swept_hit(&self, probe: &dyn Shape, from: &Pose, to: &Pose, probe_aabb: &Aabb) -> bool {
        if !self.aabb.intersects(probe_aabb) {
            return false;
        }
        let options = ShapeCastOptions {
            max_time_of_impact: 1.0,
            target_distance: 0.0,
            stop_at_penetration: true,
            compute_impact_geometry_on_penetration: false,
        };
        let rotates = from.rotation.dot(to.rotation).abs() < 1.0 - 1e-7;
        let hit = if rotates {
            let motion = rigid_motion(from, to);
            let fixed = NonlinearRigidMotion::constant_position(self.pose);
            query::cast_shapes_nonlinear(&motion, probe, &fixed, &*self.shape, 0.0, 1.0, true)
        } else {
            query::cast_shapes(
                from,
                to.translation - from.translation,
                probe,
                &self.pose,
                Vector::ZERO,
                &*self.shape,
                options,
            )
        };
        // A pair parry cannot cast (none among the supported shapes) counts as a hit: a
        // silent miss would keep a rollout alive inside an obstacle.
        hit.map(|h| h.is_some()).unwrap_or(true)
    }

    /// Does `probe` at `at` overlap this region?
    pub fn contains(&self, probe: &dyn Shape, at: &Pose, probe_aabb: &Aabb) -> bool {
        self.aabb.intersects(probe_aabb)
            && query::intersection_test(at, probe, &self.pose, &*self.shape)
                .map_or(true, |i| i.intersecting)
    }
}

/// The rigid motion that takes `from` to `to` in unit time, rotating about the probe origin.
fn rigid_motion(from: &Pose, to: &Pose) -> NonlinearRigidMotion {
    let delta = to.rotation * from.rotation.inverse();
    let (axis, angle) = delta.to_axis_angle();
    NonlinearRigidMotion::new(
        *from,
        Vector::ZERO,
        to.translation - from.translation,
        axis * angle,
    )
}

/// Killing sets and finite potentials of a task.
#[derive(Clone, Default)]
pub struct Hazards {
    pub killing: Vec<Region>,
    /// Regions with their rate `V` (cost per second while inside).
    pub potentials: Vec<(Region, f64)>,
}

impl Hazards {
    /// Does the probe touch a killing set between two consecutive poses?
    pub fn kills(&self, probe: &dyn Shape, from: &Pose, to: &Pose) -> bool {
        if self.killing.is_empty() {
            return false;
        }
        let swept = probe.compute_aabb(from).merged(&probe.compute_aabb(to));
        self.killing
            .iter()
            .any(|r| r.swept_hit(probe, from, to, &swept))
    }

    /// Sum of the potential rates whose region the probe overlaps at `at`.
    pub fn potential_rate(&self, probe: &dyn Shape, at: &Pose) -> f64 {
        if self.potentials.is_empty() {
            return 0.0;
        }
        let aabb = probe.compute_aabb(at);
        self.potentials
            .iter()
            .filter(|(r, _)| r.contains(probe, at, &aabb))
            .map(|(_, rate)| rate)
            .sum()
    }

    pub fn is_empty(&self) -> bool {
        self.killing.is_empty() && self.potentials.is_empty()
    }
}

/// `weight/2 * |q[indices] - target|^2`: quadratic in chosen state coordinates (axes of a point
/// mass, joints of an arm).
#[derive(Clone, Debug, PartialEq)]
pub struct QuadraticCost {
    pub indices: Vec<usize>,
    pub target: Vec<f64>,
    pub weight: f64,
}

impl QuadraticCost {
    pub fn eval(&self, state: &PlantState) -> f64 {
        let sq: f64 = self
            .indices
            .iter()
            .zip(&self.target)
            .map(|(&i, t)| (state.q[i] - t).powi(2))
            .sum();
        0.5 * self.weight * sq
    }
}

/// What the task charges: `phi` at the end of a rollout and `V` per second along it.
#[derive(Clone, Default)]
pub struct Costs {
    pub terminal: Option<QuadraticCost>,
    pub running: Vec<QuadraticCost>,
    pub hazards: Hazards,
}

impl Costs {
    pub fn terminal(&self, state: &PlantState) -> f64 {
        self.terminal.as_ref().map_or(0.0, |c| c.eval(state))
    }
    /// State-dependent running rate (without potentials, which need the geometry).
    pub fn running_rate(&self, state: &PlantState) -> f64 {
        self.running.iter().map(|c| c.eval(state)).sum()
    }
}
