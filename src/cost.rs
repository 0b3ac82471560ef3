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

/// The clearance an arm's obstacle gets when the scenario gives none (m).
///
/// The rollouts die within it; the arm itself dies only on touching the obstacle as it is.
/// Without it the optimal control passes obstacles at a few millimetres, because a death costs
/// a rollout only `-lambda log(1 - p)` (docs/theory.md), and the true plant's own one-step
/// noise then carries a link into the obstacle: of 32 drawn episodes of four real arms past
/// balls and boxes, 7 died, each 3 to 12 mm from the obstacle one step before, where one
/// step's noise moves a wrist by 3.7 to 5.5 mm (one standard deviation, at the bundled arm
/// noises). 1 cm is two to three of those; with it none of the 32 died.
pub const ARM_CLEARANCE: f64 = 0.01;

/// An axis-aligned primitive in f64, for exact queries of ball probes. parry works in f32,
/// and a wall much thinner than its extent (a slit wall 2e-5 thick and 1000 long) is below
/// f32 resolution of its support points; the distance to these primitives is exact.
#[derive(Clone, Copy, Debug)]
enum Primitive {
    Cuboid {
        half: [f64; 3],
    },
    Ball {
        radius: f64,
    },
    Capsule {
        half_height: f64,
        radius: f64,
        axis: usize,
    },
}

impl Primitive {
    /// Distance from a point (relative to the centre) to the solid, 0 inside.
    fn distance(&self, p: [f64; 3]) -> f64 {
        match *self {
            Primitive::Cuboid { half } => {
                let d: f64 = (0..3)
                    .map(|i| (p[i].abs() - half[i]).max(0.0).powi(2))
                    .sum();
                d.sqrt()
            }
            Primitive::Ball { radius } => (norm(p) - radius).max(0.0),
            Primitive::Capsule {
                half_height,
                radius,
                axis,
            } => {
                let mut q = p;
                q[axis] -= p[axis].clamp(-half_height, half_height);
                (norm(q) - radius).max(0.0)
            }
        }
    }
}

fn norm(p: [f64; 3]) -> f64 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

/// A region of space: a parry shape at a fixed pose.
#[derive(Clone)]
pub struct Region {
    shape: SharedShape,
    pose: Pose,
    aabb: Aabb,
    exact: Option<(Primitive, [f64; 3])>,
    /// The distance by which `exact`'s primitive is grown (a region grown by a clearance).
    grown: f64,
}

impl Region {
    /// Any parry shape at any pose (queried with parry, in f32).
    pub fn new(shape: SharedShape, pose: Pose) -> Self {
        let aabb = shape.compute_aabb(&pose);
        // f32 bounds can round inwards; the exact tests decide, so loosen the pre-filter.
        let margin = 1e-6 + 1e-5 * aabb.half_extents().max_element();
        let aabb = aabb.loosened(margin);
        Self {
            shape,
            pose,
            aabb,
            exact: None,
            grown: 0.0,
        }
    }

    /// The region grown by `by` (m) in every direction: the set of points within `by` of it
    /// (a box's corners and edges rounded). `None` for a region of another shape than a box,
    /// ball or capsule, or for `by` not positive and finite.
    pub fn grown(&self, by: f64) -> Option<Region> {
        if !(by.is_finite() && by > 0.0) {
            return None;
        }
        let (primitive, center) = self.exact?;
        let total = self.grown + by;
        let g = total as f32;
        let shape = match primitive {
            Primitive::Cuboid { half } => {
                let [hx, hy, hz] = half.map(|h| h as f32);
                SharedShape::round_cuboid(hx, hy, hz, g)
            }
            Primitive::Ball { radius } => SharedShape::ball(radius as f32 + g),
            Primitive::Capsule {
                half_height,
                radius,
                axis,
            } => {
                let (hh, rr) = (half_height as f32, radius as f32 + g);
                match axis {
                    0 => SharedShape::capsule_x(hh, rr),
                    1 => SharedShape::capsule_y(hh, rr),
                    _ => SharedShape::capsule_z(hh, rr),
                }
            }
        };
        let mut r = Self::new(shape, self.pose);
        r.exact = Some((primitive, center));
        r.grown = total;
        Some(r)
    }

    /// An axis-aligned box.
    pub fn cuboid(center: [f64; 3], half_extents: [f64; 3]) -> Self {
        let [hx, hy, hz] = half_extents.map(|h| h as f32);
        let mut r = Self::new(SharedShape::cuboid(hx, hy, hz), pose_at(center));
        r.exact = Some((Primitive::Cuboid { half: half_extents }, center));
        r
    }

    /// A ball.
    pub fn ball(center: [f64; 3], radius: f64) -> Self {
        let mut r = Self::new(SharedShape::ball(radius as f32), pose_at(center));
        r.exact = Some((Primitive::Ball { radius }, center));
        r
    }

    /// A capsule along axis `axis` (0 = x, 1 = y, 2 = z).
    pub fn capsule(center: [f64; 3], half_height: f64, radius: f64, axis: usize) -> Self {
        let (hh, rr) = (half_height as f32, radius as f32);
        let shape = match axis {
            0 => SharedShape::capsule_x(hh, rr),
            1 => SharedShape::capsule_y(hh, rr),
            _ => SharedShape::capsule_z(hh, rr),
        };
        let mut r = Self::new(shape, pose_at(center));
        r.exact = Some((
            Primitive::Capsule {
                half_height,
                radius,
                axis: axis.min(2),
            },
            center,
        ));
        r
    }
    /// Centre and half extents when the region is an axis-aligned box.
    pub fn as_box(&self) -> Option<([f64; 3], [f64; 3])> {
        match self.exact {
            Some((Primitive::Cuboid { half }, center)) if self.grown == 0.0 => Some((center, half)),
            _ => None,
        }
    }

    /// The region's parry shape.
    pub fn shape(&self) -> &dyn Shape {
        &*self.shape
    }
    /// The region's shape as a shared (reference-counted) handle.
    pub fn shared_shape(&self) -> &SharedShape {
        &self.shape
    }
    /// The region's fixed world pose.
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Does `probe`, moving from `from` to `to` within one step, touch this region?
    pub fn swept_hit(&self, probe: &dyn Shape, from: &Pose, to: &Pose, probe_aabb: &Aabb) -> bool {
        if !self.aabb.intersects(probe_aabb) {
            return false;
        }
        if let (Some((primitive, center)), Some(ball)) = (&self.exact, probe.as_ball()) {
            // A ball's orientation does not matter: it sweeps the segment between its centres.
            let rel = |p: Vector| [0, 1, 2].map(|i| p[i] as f64 - center[i]);
            return segment_within(
                primitive,
                rel(from.translation),
                rel(to.translation),
                ball.radius as f64 + self.grown,
            );
        }
        let rotates = from.rotation.dot(to.rotation).abs() < 1.0 - 1e-7;
        if !rotates && at_rest(from, to) {
            // parry's linear cast reports no hit without motion, overlapping or not.
            return query::intersection_test(to, probe, &self.pose, &*self.shape)
                .map_or(true, |i| i.intersecting);
        }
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
                ShapeCastOptions {
                    max_time_of_impact: 1.0,
                    target_distance: 0.0,
                    stop_at_penetration: true,
                    compute_impact_geometry_on_penetration: false,
                },
            )
        };
        // A pair parry cannot cast (none among the supported shapes) counts as a hit: a
        // silent miss would keep a rollout alive inside an obstacle.
        hit.map(|h| h.is_some()).unwrap_or(true)
    }

    /// Distance between the probe's swept volume (from `from` to `to`) and this region, or
    /// `far` when the two are at least that far apart. Exact for a ball probe against the
    /// primitives; otherwise the distance at `to` (parry).
    pub fn swept_clearance(
        &self,
        probe: &dyn Shape,
        from: &Pose,
        to: &Pose,
        probe_aabb: &Aabb,
        far: f64,
    ) -> f64 {
        if !self.aabb.loosened(far as f32).intersects(probe_aabb) {
            return far;
        }
        if let (Some((primitive, center)), Some(ball)) = (&self.exact, probe.as_ball()) {
            let rel = |p: Vector| [0, 1, 2].map(|i| p[i] as f64 - center[i]);
            let r = ball.radius as f64 + self.grown;
            let d = segment_distance(primitive, rel(from.translation), rel(to.translation), r);
            return (d - r).clamp(0.0, far);
        }
        query::distance(to, probe, &self.pose, &*self.shape)
            .map_or(0.0, |d| (d.distance as f64).min(far))
    }

    /// Whether a probe with bounds `probe_aabb` now, moving at the given velocity along the
    /// axes where `noise_free` gives one, overlaps this region's bounds along all those axes
    /// throughout the time window `[-dt/2, dt/2]` (always, with no such axis).
    fn within_reach_throughout(
        &self,
        probe_aabb: &Aabb,
        noise_free: [Option<f64>; 3],
        dt: f64,
    ) -> bool {
        if noise_free.iter().all(Option::is_none) {
            // An arm's every query: no bounds to compute.
            return true;
        }
        // The tight bounds: the loosened pre-filter's margin would thicken a thin wall.
        let own = self.shape.compute_aabb(&self.pose);
        noise_free.iter().enumerate().all(|(i, v)| {
            let Some(v) = *v else { return true };
            // Overlap at time s while r_min - p_max <= v s <= r_max - p_min.
            let lo = (own.mins[i] - probe_aabb.maxs[i]) as f64;
            let hi = (own.maxs[i] - probe_aabb.mins[i]) as f64;
            let reach = 0.5 * dt * v.abs();
            lo <= -reach && reach <= hi
        })
    }

    /// Does `probe` at `at` overlap this region?
    pub fn contains(&self, probe: &dyn Shape, at: &Pose, probe_aabb: &Aabb) -> bool {
        if let (Some((primitive, center)), Some(ball)) = (&self.exact, probe.as_ball()) {
            let p = [0, 1, 2].map(|i| at.translation[i] as f64 - center[i]);
            return primitive.distance(p) <= ball.radius as f64 + self.grown;
        }
        self.aabb.intersects(probe_aabb)
            && query::intersection_test(at, probe, &self.pose, &*self.shape)
                .map_or(true, |i| i.intersecting)
    }
}

fn pose_at(c: [f64; 3]) -> Pose {
    Pose::from_translation(Vector::new(c[0] as f32, c[1] as f32, c[2] as f32))
}

/// Does the segment `a -> b` come within `radius` of the primitive?
fn segment_within(primitive: &Primitive, a: [f64; 3], b: [f64; 3], radius: f64) -> bool {
    segment_distance(primitive, a, b, radius) <= radius
}

/// Smallest distance from the segment `a -> b` to the primitive, or a value at most
/// `good_enough` as soon as one is found. The distance along a segment to a convex set is
/// convex in the segment parameter, so a golden-section search finds its minimum.
fn segment_distance(primitive: &Primitive, a: [f64; 3], b: [f64; 3], good_enough: f64) -> f64 {
    let at = |t: f64| primitive.distance([0, 1, 2].map(|i| a[i] + t * (b[i] - a[i])));
    let ends = at(0.0).min(at(1.0));
    if ends <= good_enough {
        return ends;
    }
    const INV_PHI: f64 = 0.618_033_988_749_895;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let (mut f1, mut f2) = (at(x1), at(x2));
    for _ in 0..80 {
        if f1.min(f2) <= good_enough || hi - lo < 1e-15 {
            break;
        }
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = at(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = at(x2);
        }
    }
    ends.min(f1).min(f2)
}

/// A step whose origin moves less than parry's linear cast can see (it treats a motion within
/// f32 epsilon of zero as none, and reports no hit even for shapes that overlap); 1 um.
fn at_rest(from: &Pose, to: &Pose) -> bool {
    (to.translation - from.translation).length() <= 1e-6
}

/// The rotation from `from` to `to` the short way (a quaternion and its negative are the
/// same rotation: consecutive poses may carry either sign).
fn rotation_between(from: &Pose, to: &Pose) -> parry3d::math::Rotation {
    let delta = to.rotation * from.rotation.inverse();
    if delta.w < 0.0 { -delta } else { delta }
}

/// The rigid motion that takes `from` to `to` in unit time, rotating about the probe origin
/// the short way.
pub(crate) fn rigid_motion(from: &Pose, to: &Pose) -> NonlinearRigidMotion {
    let (axis, angle) = rotation_between(from, to).to_axis_angle();
    NonlinearRigidMotion::new(
        *from,
        Vector::ZERO,
        to.translation - from.translation,
        axis * angle,
    )
}

/// A plant's probes with their bounding boxes in their own frames, computed once: a convex
/// hull's box at a pose costs a pass over its vertices, a transformed box a 3x3 product.
pub struct ProbeSet {
    shapes: Vec<SharedShape>,
    bounds: Vec<Aabb>,
}

impl ProbeSet {
    /// The probes of a plant.
    pub fn new(shapes: &[SharedShape]) -> Self {
        Self {
            shapes: shapes.to_vec(),
            bounds: shapes.iter().map(|s| s.compute_local_aabb()).collect(),
        }
    }

    /// Each probe with its own bounding box.
    pub fn iter(&self) -> impl Iterator<Item = (&SharedShape, &Aabb)> {
        self.shapes.iter().zip(&self.bounds)
    }
}

/// A box bounding `probe` at `pose`, from its own box `bounds`: the box of the transformed
/// box (looser than the probe's tightest for a rotated probe: the pre-filters pass more
/// pairs, and the exact tests decide). A ball's own box is exact and as cheap.
fn world_bounds(probe: &dyn Shape, bounds: &Aabb, pose: &Pose) -> Aabb {
    match probe.as_ball() {
        Some(_) => probe.compute_aabb(pose),
        None => bounds.transform_by(pose),
    }
}

/// The first of `regions` that `probe` (whose own bounding box is `bounds`) touches between
/// two poses.
fn first_hit(
    regions: &[Region],
    probe: &dyn Shape,
    bounds: &Aabb,
    from: &Pose,
    to: &Pose,
) -> Option<usize> {
    if regions.is_empty() {
        return None;
    }
    let swept = world_bounds(probe, bounds, from).merged(&world_bounds(probe, bounds, to));
    regions
        .iter()
        .position(|r| r.swept_hit(probe, from, to, &swept))
}

/// The first probe that touches one of `regions`, and that region: `(probe, region index)`.
fn first_probe_hit(
    regions: &[Region],
    probes: &ProbeSet,
    from: &[Pose],
    to: &[Pose],
) -> Option<(usize, usize)> {
    if regions.is_empty() {
        return None;
    }
    probes
        .iter()
        .zip(from.iter().zip(to))
        .enumerate()
        .find_map(|(i, ((shape, bounds), (a, b)))| {
            first_hit(regions, &**shape, bounds, a, b).map(|k| (i, k))
        })
}

/// Killing sets and finite potentials of a task.
#[derive(Clone, Default)]
pub struct Hazards {
    /// Regions with `V = infinity`: a rollout touching one dies. An obstacle with a
    /// clearance is here grown by it.
    pub killing: Vec<Region>,
    /// Regions with their rate `V` (cost per second while inside).
    pub potentials: Vec<(Region, f64)>,
    /// The obstacles as they are, where some of `killing` are grown by a clearance (same
    /// order): what the plant itself dies on, and what is drawn. `None`: `killing` itself.
    pub contact: Option<Vec<Region>>,
}

impl Hazards {
    /// Does the probe touch a killing set between two consecutive poses?
    pub fn kills(&self, probe: &dyn Shape, from: &Pose, to: &Pose) -> bool {
        first_hit(&self.killing, probe, &probe.compute_local_aabb(), from, to).is_some()
    }

    /// Does any of a plant's probes (`probes`, moving from poses `from` to `to`) touch a
    /// killing set? Equal `from` and `to` test the poses themselves.
    pub fn kills_any(&self, probes: &ProbeSet, from: &[Pose], to: &[Pose]) -> bool {
        self.first_kill(probes, from, to).is_some()
    }

    /// The first probe that touches a killing set, and that set: `(probe, killing index)`.
    ///
    /// Within an obstacle's clearance (the probe already inside the grown set where the step
    /// starts) the step kills only if the probe touches the obstacle itself or ends nearer
    /// to it than it started. Otherwise a plant that its own noise carried into the margin
    /// would find every rollout dead from its first step, and the control, blind, would be
    /// the warm start's: on drawn arm reaches such steps ran in a row until the arm touched
    /// the obstacle. With this rule the rollouts that leave the margin survive and the
    /// control takes the arm out. A start inside a clearance is therefore no death either.
    pub fn first_kill(
        &self,
        probes: &ProbeSet,
        from: &[Pose],
        to: &[Pose],
    ) -> Option<(usize, usize)> {
        let Some(bare) = &self.contact else {
            return first_probe_hit(&self.killing, probes, from, to);
        };
        for (i, ((shape, bounds), (a, b))) in probes.iter().zip(from.iter().zip(to)).enumerate() {
            let (at_a, at_b) = (
                world_bounds(&**shape, bounds, a),
                world_bounds(&**shape, bounds, b),
            );
            let swept = at_a.merged(&at_b);
            for (k, (grown, obstacle)) in self.killing.iter().zip(bare).enumerate() {
                if !grown.swept_hit(&**shape, a, b, &swept) {
                    continue;
                }
                let within_margin = grown.grown > 0.0 && grown.swept_hit(&**shape, a, a, &at_a);
                if !within_margin {
                    return Some((i, k));
                }
                if obstacle.swept_hit(&**shape, a, b, &swept) {
                    return Some((i, k));
                }
                let far = 2.0 * grown.grown;
                let before = obstacle.swept_clearance(&**shape, a, a, &at_a, far);
                let after = obstacle.swept_clearance(&**shape, b, b, &at_b, far);
                if after < before {
                    return Some((i, k));
                }
            }
        }
        None
    }

    /// The first probe that touches an obstacle as it is (not grown by its clearance), and
    /// that obstacle: `(probe, obstacle index)`.
    pub fn first_contact(
        &self,
        probes: &ProbeSet,
        from: &[Pose],
        to: &[Pose],
    ) -> Option<(usize, usize)> {
        first_probe_hit(self.obstacles(), probes, from, to)
    }

    /// The obstacles as they are (see `contact`).
    pub fn obstacles(&self) -> &[Region] {
        self.contact.as_deref().unwrap_or(&self.killing)
    }

    /// Smallest clearance between the probes' swept volumes and the killing sets, capped at
    /// `far` (see [`Region::swept_clearance`]).
    pub fn clearance(&self, probes: &ProbeSet, from: &[Pose], to: &[Pose], far: f64) -> f64 {
        let mut best = far;
        if self.killing.is_empty() {
            return best;
        }
        for ((shape, bounds), (a, b)) in probes.iter().zip(from.iter().zip(to)) {
            let swept =
                world_bounds(&**shape, bounds, a).merged(&world_bounds(&**shape, bounds, b));
            for r in &self.killing {
                best = best.min(r.swept_clearance(&**shape, a, b, &swept, far));
            }
        }
        best
    }

    /// The clearance between the probes at `poses` and the killing sets the noise can reach
    /// throughout a step of `dt` centred on them, capped at `far`. The noise cannot move a
    /// probe along the axes where `noise_free` gives its velocity, so a set is within reach
    /// while the probe's bounds overlap the set's along every such axis. With no noise-free
    /// axis this is [`Hazards::clearance`] at rest.
    pub fn reachable_clearance(
        &self,
        probes: &ProbeSet,
        poses: &[Pose],
        noise_free: [Option<f64>; 3],
        dt: f64,
        far: f64,
    ) -> f64 {
        let mut best = far;
        for ((shape, bounds), at) in probes.iter().zip(poses) {
            let aabb = world_bounds(&**shape, bounds, at);
            for r in &self.killing {
                if r.within_reach_throughout(&aabb, noise_free, dt) {
                    best = best.min(r.swept_clearance(&**shape, at, at, &aabb, far));
                }
            }
        }
        best
    }

    /// Sum of the potential rates whose region the probe (with its own bounding box `bounds`)
    /// overlaps at `at`.
    pub fn potential_rate(&self, probe: &dyn Shape, bounds: &Aabb, at: &Pose) -> f64 {
        if self.potentials.is_empty() {
            return 0.0;
        }
        let aabb = world_bounds(probe, bounds, at);
        self.potentials
            .iter()
            .filter(|(r, _)| r.contains(probe, at, &aabb))
            .map(|(_, rate)| rate)
            .sum()
    }

    /// No killing sets and no potentials.
    pub fn is_empty(&self) -> bool {
        self.killing.is_empty() && self.potentials.is_empty()
    }
}

/// `weight/2 * |q[indices] - target|^2`: quadratic in chosen state coordinates (axes of a point
/// mass, joints of an arm).
#[derive(Clone, Debug, PartialEq)]
pub struct QuadraticCost {
    /// Indices into `PlantState::q` of the penalised coordinates.
    pub indices: Vec<usize>,
    /// Target value of each coordinate in `indices`.
    pub target: Vec<f64>,
    /// Weight of the squared distance to the target.
    pub weight: f64,
}

impl QuadraticCost {
    /// Adds its Hessian in `q` to the top-left block of `h` (states `x = (q, v)`).
    pub fn add_hessian(&self, h: &mut nalgebra::DMatrix<f64>) {
        for &i in &self.indices {
            h[(i, i)] += self.weight;
        }
    }

    /// Adds its gradient in `q` at `state` to the top of `g` (states `x = (q, v)`).
    pub fn add_gradient(&self, state: &PlantState, g: &mut nalgebra::DVector<f64>) {
        for (&i, t) in self.indices.iter().zip(&self.target) {
            g[i] += self.weight * (state.q[i] - t);
        }
    }

    /// The cost at `state`.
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

/// `weight/2 * |p - target|^2` on the world position `p` of a task frame (a link of an arm,
/// e.g. its tool), plus `orientation.weight/2 * theta^2` on the angle `theta` between the
/// frame's rotation and a target rotation when one is set: the reach end cost.
#[derive(Clone, Debug, PartialEq)]
pub struct ReachCost {
    /// Index of the frame among the plant's task frames.
    pub frame: usize,
    /// The frame's name (a link of the robot).
    pub link: String,
    /// Target position, m.
    pub target: [f64; 3],
    /// Weight of the position term, per m^2.
    pub weight: f64,
    /// Optional target rotation of the frame.
    pub orientation: Option<OrientationGoal>,
}

/// A target rotation of a task frame and the weight of its squared angle.
#[derive(Clone, Debug, PartialEq)]
pub struct OrientationGoal {
    /// Unit quaternion `[x, y, z, w]` of the frame's target rotation in the world.
    pub target: [f64; 4],
    /// Weight of `theta^2`, per rad^2.
    pub weight: f64,
}

impl OrientationGoal {
    /// Angle in `[0, pi]` of the rotation taking the target to `rotation` (`[x, y, z, w]`).
    pub fn angle(&self, rotation: [f64; 4]) -> f64 {
        let [tx, ty, tz, tw] = self.target;
        let [x, y, z, w] = rotation;
        // The relative rotation conj(target) * rotation; its angle is 2 atan2(|v|, |w|),
        // which stays accurate near zero (unlike acos of the dot product).
        let rw = tw * w + tx * x + ty * y + tz * z;
        let rx = tw * x - tx * w - ty * z + tz * y;
        let ry = tw * y + tx * z - ty * w - tz * x;
        let rz = tw * z - tx * y + ty * x - tz * w;
        2.0 * (rx * rx + ry * ry + rz * rz).sqrt().atan2(rw.abs())
    }
}

impl OrientationGoal {
    /// The rotation vector (axis times angle, `|r| = angle`) of the rotation taking the target
    /// to `rotation` (`[x, y, z, w]`), in the target's frame: the residual whose square the
    /// orientation term charges.
    pub fn rotation_vector(&self, rotation: [f64; 4]) -> [f64; 3] {
        let [tx, ty, tz, tw] = self.target;
        let [x, y, z, w] = rotation;
        let mut rw = tw * w + tx * x + ty * y + tz * z;
        let mut v = [
            tw * x - tx * w - ty * z + tz * y,
            tw * y + tx * z - ty * w - tz * x,
            tw * z - tx * y + ty * x - tz * w,
        ];
        if rw < 0.0 {
            rw = -rw;
            v = v.map(|c| -c);
        }
        let s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if s < 1e-300 {
            return [0.0; 3];
        }
        let angle = 2.0 * s.atan2(rw);
        v.map(|c| c / s * angle)
    }
}

impl ReachCost {
    /// The residuals whose weighted squares make the cost: the position error (m) and, with
    /// an orientation goal, the rotation vector (rad), each with its weight.
    pub fn residuals(&self, frames: &[Pose]) -> Vec<(f64, f64)> {
        let pose = &frames[self.frame];
        let p = pose.translation;
        let mut out: Vec<(f64, f64)> = (0..3)
            .map(|i| (p[i] as f64 - self.target[i], self.weight))
            .collect();
        if let Some(o) = &self.orientation {
            let r = pose.rotation;
            let v = o.rotation_vector([r.x as f64, r.y as f64, r.z as f64, r.w as f64]);
            out.extend(v.map(|c| (c, o.weight)));
        }
        out
    }

    /// Distance from the frame to the target, m.
    pub fn distance(&self, frames: &[Pose]) -> f64 {
        let p = frames[self.frame].translation;
        let d = [
            p.x as f64 - self.target[0],
            p.y as f64 - self.target[1],
            p.z as f64 - self.target[2],
        ];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    }

    /// Angle from the frame's rotation to the target rotation, rad (`None` without one).
    pub fn angle(&self, frames: &[Pose]) -> Option<f64> {
        let r = frames[self.frame].rotation;
        let rotation = [r.x as f64, r.y as f64, r.z as f64, r.w as f64];
        self.orientation.as_ref().map(|o| o.angle(rotation))
    }

    /// The cost at the frames' poses.
    pub fn eval(&self, frames: &[Pose]) -> f64 {
        let rotation = match (&self.orientation, self.angle(frames)) {
            (Some(o), Some(theta)) => 0.5 * o.weight * theta * theta,
            _ => 0.0,
        };
        0.5 * self.weight * self.distance(frames).powi(2) + rotation
    }
}

/// `weight/2 * |p - s|^2`: a pusher's position `p` drawn to the spot `s` behind an object as
/// seen from the object's goal, `s = c - offset * (g - c) / |g - c|` for the object's planar
/// position `c` and goal `g`. From there a push moves the object towards its goal; without the
/// term a pusher's cost would not see the object until it touched it. A point mass's pusher is
/// its planar position; an arm's is a task frame (its tool), drawn to the spot at the object's
/// height as well.
#[derive(Clone, Debug, PartialEq)]
pub struct BehindCost {
    /// What pushes.
    pub pusher: Pusher,
    /// Indices of the object's x and y.
    pub object: [usize; 2],
    /// The object's goal `g` (x, y), m.
    pub goal: [f64; 2],
    /// The distance of the spot behind the object's centre, m.
    pub offset: f64,
    /// Weight of the squared distance to the spot, per m^2.
    pub weight: f64,
}

/// The pusher of a [`BehindCost`].
#[derive(Clone, Debug, PartialEq)]
pub enum Pusher {
    /// Coordinates of the state: indices into `PlantState::q` of the pusher's x and y.
    Coordinates([usize; 2]),
    /// A task frame's origin (index among the plant's task frames), drawn to the spot at
    /// `height` (m, the object's centre height).
    Frame {
        /// Index of the frame.
        frame: usize,
        /// The spot's height, m.
        height: f64,
    },
}

impl BehindCost {
    /// The planar residual `p - s` of a pusher at planar position `p`, with the unit
    /// direction `u` from the object to its goal and the distance `d` between them (`u = 0` at
    /// the goal, where the spot is the object's centre).
    fn residual_at(&self, state: &PlantState, p: [f64; 2]) -> ([f64; 2], [f64; 2], f64) {
        let q = &state.q;
        let c = [q[self.object[0]], q[self.object[1]]];
        let to_goal = [self.goal[0] - c[0], self.goal[1] - c[1]];
        let d = to_goal[0].hypot(to_goal[1]);
        let u = if d > 1e-9 {
            [to_goal[0] / d, to_goal[1] / d]
        } else {
            [0.0; 2]
        };
        let r = [0, 1].map(|i| p[i] - c[i] + self.offset * u[i]);
        (r, u, d)
    }

    /// The residual of a pusher on state coordinates (see [`BehindCost::residual_at`]).
    fn planar_residual(&self, state: &PlantState, pusher: [usize; 2]) -> ([f64; 2], [f64; 2], f64) {
        self.residual_at(state, pusher.map(|i| state.q[i]))
    }

    /// The residual `p - s` at `state`, whose task frames are at `frames` (three numbers for
    /// a frame, two for coordinates).
    pub fn residual(&self, state: &PlantState, frames: &[Pose]) -> Vec<f64> {
        match self.pusher {
            Pusher::Coordinates(p) => self.planar_residual(state, p).0.to_vec(),
            Pusher::Frame { frame, height } => {
                let p = frames[frame].translation;
                let (r, _, _) = self.residual_at(state, [p.x as f64, p.y as f64]);
                vec![r[0], r[1], p.z as f64 - height]
            }
        }
    }

    /// Whether it reads task frames (then its expansion is by differences of the frames'
    /// poses, not [`BehindCost::add_gradient`]).
    pub fn reads_frames(&self) -> bool {
        matches!(self.pusher, Pusher::Frame { .. })
    }

    /// The Jacobian of the planar residual in the object's coordinates:
    /// `-I + offset (I - u u^T) / d` (and `I` in the pusher's).
    fn jacobian(&self, u: [f64; 2], d: f64) -> [[f64; 2]; 2] {
        let k = if d > 1e-9 { self.offset / d } else { 0.0 };
        let mut j = [[0.0; 2]; 2];
        for (a, row) in j.iter_mut().enumerate() {
            for (b, x) in row.iter_mut().enumerate() {
                let eye = if a == b { 1.0 } else { 0.0 };
                *x = -eye - k * (eye - u[a] * u[b]);
            }
        }
        j
    }

    /// The cost at `state`, whose task frames are at `frames`.
    pub fn eval(&self, state: &PlantState, frames: &[Pose]) -> f64 {
        let r = self.residual(state, frames);
        0.5 * self.weight * r.iter().map(|x| x * x).sum::<f64>()
    }

    /// Adds its gradient in `q` at `state` to the top of `g` (a pusher on coordinates).
    pub fn add_gradient(&self, state: &PlantState, g: &mut nalgebra::DVector<f64>) {
        let Pusher::Coordinates(pusher) = self.pusher else {
            return;
        };
        let (r, u, d) = self.planar_residual(state, pusher);
        let j = self.jacobian(u, d);
        for a in 0..2 {
            g[pusher[a]] += self.weight * r[a];
            g[self.object[a]] += self.weight * (j[0][a] * r[0] + j[1][a] * r[1]);
        }
    }

    /// Adds its Gauss-Newton Hessian (`weight J^T J`, positive semi-definite) in `q` at
    /// `state` to the top-left block of `h` (a pusher on coordinates).
    pub fn add_hessian(&self, state: &PlantState, h: &mut nalgebra::DMatrix<f64>) {
        let Pusher::Coordinates(pusher) = self.pusher else {
            return;
        };
        let (_, u, d) = self.planar_residual(state, pusher);
        let j = self.jacobian(u, d);
        let w = self.weight;
        for a in 0..2 {
            for b in 0..2 {
                let pp = if a == b { 1.0 } else { 0.0 };
                h[(pusher[a], pusher[b])] += w * pp;
                h[(pusher[a], self.object[b])] += w * j[a][b];
                h[(self.object[b], pusher[a])] += w * j[a][b];
                let oo = j[0][a] * j[0][b] + j[1][a] * j[1][b];
                h[(self.object[a], self.object[b])] += w * oo;
            }
        }
    }
}

/// A running cost rate `V(x)` on the state.
#[derive(Clone, Debug, PartialEq)]
pub enum RunningCost {
    /// Quadratic in chosen coordinates.
    Quadratic(QuadraticCost),
    /// A pusher drawn behind an object.
    Behind(BehindCost),
}

impl RunningCost {
    /// The rate at `state`, whose task frames are at `frames`, per second.
    pub fn eval(&self, state: &PlantState, frames: &[Pose]) -> f64 {
        match self {
            RunningCost::Quadratic(c) => c.eval(state),
            RunningCost::Behind(c) => c.eval(state, frames),
        }
    }

    /// Whether it reads task frames: its expansion is then by differences of the frames'
    /// poses ([`RunningCost::residuals`]) rather than its own gradient and Hessian.
    pub fn reads_frames(&self) -> bool {
        matches!(self, RunningCost::Behind(c) if c.reads_frames())
    }

    /// Its residuals with their weights (the rate is `sum w r^2 / 2`), for a cost that reads
    /// frames; empty otherwise.
    pub fn residuals(&self, state: &PlantState, frames: &[Pose]) -> Vec<(f64, f64)> {
        match self {
            RunningCost::Behind(c) if c.reads_frames() => c
                .residual(state, frames)
                .into_iter()
                .map(|r| (r, c.weight))
                .collect(),
            _ => Vec::new(),
        }
    }

    /// Adds its gradient in `q` at `state` to the top of `g` (nothing for a cost that reads
    /// frames).
    pub fn add_gradient(&self, state: &PlantState, g: &mut nalgebra::DVector<f64>) {
        match self {
            RunningCost::Quadratic(c) => c.add_gradient(state, g),
            RunningCost::Behind(c) => c.add_gradient(state, g),
        }
    }

    /// Adds its Hessian (Gauss-Newton where it is not quadratic) in `q` at `state` (nothing
    /// for a cost that reads frames).
    pub fn add_hessian(&self, state: &PlantState, h: &mut nalgebra::DMatrix<f64>) {
        match self {
            RunningCost::Quadratic(c) => c.add_hessian(h),
            RunningCost::Behind(c) => c.add_hessian(state, h),
        }
    }
}

/// An object's goal, for reports: the object's coordinates a cost draws to a target.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectGoal {
    /// The object's name.
    pub object: String,
    /// Indices into `PlantState::q` of its x and y.
    pub indices: [usize; 2],
    /// The target (x, y), m.
    pub target: [f64; 2],
}

impl ObjectGoal {
    /// The object's planar distance to its target at `state`, m.
    pub fn distance(&self, state: &PlantState) -> f64 {
        let dx = state.q[self.indices[0]] - self.target[0];
        let dy = state.q[self.indices[1]] - self.target[1];
        dx.hypot(dy)
    }
}

/// What the task charges: `phi` at the end of a rollout and `V` per second along it.
#[derive(Clone, Default)]
pub struct Costs {
    /// End cost `phi` on state coordinates; `None` charges nothing.
    pub terminal: Option<QuadraticCost>,
    /// End cost on a task frame's position (adds to `terminal`).
    pub reach: Option<ReachCost>,
    /// State-dependent running costs, summed into the rate `V` (per second).
    pub running: Vec<RunningCost>,
    /// Killing sets and finite potentials.
    pub hazards: Hazards,
    /// The object a cost moves to a target (the first `object` cost), for reports.
    pub object_goal: Option<ObjectGoal>,
}

impl Costs {
    /// End cost `phi` at `state`, whose task frames are at `frames` (0 without one).
    pub fn terminal(&self, state: &PlantState, frames: &[Pose]) -> f64 {
        self.terminal.as_ref().map_or(0.0, |c| c.eval(state))
            + self.reach.as_ref().map_or(0.0, |c| c.eval(frames))
    }
    /// State-dependent running rate (without potentials, which need the geometry), the task
    /// frames at `frames` (empty when no running cost reads them).
    pub fn running_rate(&self, state: &PlantState, frames: &[Pose]) -> f64 {
        self.running.iter().map(|c| c.eval(state, frames)).sum()
    }

    /// Whether a running cost reads task frames.
    pub fn running_reads_frames(&self) -> bool {
        self.running.iter().any(RunningCost::reads_frames)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
        [q.i, q.j, q.k, q.w]
    }

    /// A probe turning by 0.01 rad about z, its end pose written with the negated quaternion
    /// (the same rotation): the swept motion turns 0.01 rad, not the long way round (2 pi -
    /// 0.01), so it stays clear of a ball 0.4 m off its long axis that a full turn of its 1 m
    /// length would sweep through.
    #[test]
    fn a_swept_probe_turns_the_short_way() {
        let from = Pose::IDENTITY;
        let turned = parry3d::math::Rotation::from_rotation_z(0.01);
        let to = Pose::from_parts(Vector::ZERO, -turned);
        let half = rigid_motion(&from, &to).position_at_time(0.5);
        let angle = (half.rotation * from.rotation.inverse()).to_axis_angle().1;
        let short = angle.min(std::f32::consts::TAU - angle);
        assert!((short - 0.005).abs() < 1e-4, "half-way turn {angle}");
        let probe = parry3d::shape::Cuboid::new(Vector::new(0.5, 0.05, 0.05));
        let ball = Region::ball([0.0, 0.4, 0.0], 0.05);
        // The box of a full turn, so that the bounding-box pre-filter leaves it to the cast.
        let turn = Aabb::new(Vector::new(-0.5, -0.5, -0.05), Vector::new(0.5, 0.5, 0.05));
        assert!(!ball.swept_hit(&probe, &from, &to, &turn));
        // A turn that passes the ball does hit it.
        let long = Pose::from_rotation(parry3d::math::Rotation::from_rotation_z(2.0));
        assert!(ball.swept_hit(&probe, &from, &long, &turn));
    }

    /// A probe that does not move and overlaps a region is a hit (parry's linear cast reports
    /// none without motion): a start inside an obstacle, or a link that never moves.
    #[test]
    fn a_probe_at_rest_inside_a_region_is_a_hit() {
        let tetra = [
            Vector::ZERO,
            Vector::new(1.0, 0.0, 0.0),
            Vector::new(0.0, 1.0, 0.0),
            Vector::new(0.0, 0.0, 1.0),
        ];
        let probes = [
            SharedShape::convex_hull(&tetra).unwrap(),
            SharedShape::cuboid(0.5, 0.05, 0.05),
            SharedShape::round_convex_hull(&tetra, 0.01).unwrap(),
        ];
        let everywhere = Aabb::new(Vector::splat(-10.0), Vector::splat(10.0));
        for probe in &probes {
            let at = Pose::from_translation(Vector::new(0.01, 0.02, 0.0));
            let inside = [
                Region::ball([0.2, 0.03, 0.03], 0.02),
                Region::cuboid([0.2, 0.03, 0.03], [0.02, 0.02, 0.02]),
            ];
            for region in &inside {
                assert!(region.swept_hit(&**probe, &at, &at, &everywhere));
            }
            let apart = Region::ball([3.0, 3.0, 3.0], 0.02);
            assert!(!apart.swept_hit(&**probe, &at, &at, &everywhere));
            // Turning in place about its origin, through the region.
            let turned = Pose::from_parts(
                at.translation,
                parry3d::math::Rotation::from_rotation_z(1.0),
            );
            assert!(inside[0].swept_hit(&**probe, &turned, &at, &everywhere));
        }
    }

    /// The angle is that of the rotation between target and frame, whatever the target, and
    /// the same for `q` and `-q`.
    #[test]
    fn orientation_angle_is_the_relative_rotation_angle() {
        let target = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.7)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -1.1);
        let goal = OrientationGoal {
            target: xyzw(&target),
            weight: 1.0,
        };
        let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8));
        for beta in [0.0, 1e-4, 0.3, 2.0, 3.1] {
            let q = target * UnitQuaternion::from_axis_angle(&axis, beta);
            assert!((goal.angle(xyzw(&q)) - beta).abs() < 1e-12, "beta {beta}");
            let [x, y, z, w] = xyzw(&q);
            assert!((goal.angle([-x, -y, -z, -w]) - beta).abs() < 1e-12);
            // The residual the LQR expansion uses: the rotation vector, of norm the angle,
            // along the rotation's axis (in the target's frame).
            let r = goal.rotation_vector(xyzw(&q));
            let norm = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            assert!((norm - beta).abs() < 1e-9, "beta {beta}: |r| = {norm}");
            if beta > 0.0 {
                for i in 0..3 {
                    assert!((r[i] / beta - axis[i]).abs() < 1e-9, "beta {beta}: {r:?}");
                }
            }
        }
    }

    /// A clearance of 1 cm about a ball of radius 0.1 at the origin, for a ball probe of radius
    /// 0.01 and a cuboid probe (a hull-like probe, queried with parry): entering the margin
    /// kills; within it, a step that moves away or along it (and out) lives, one that ends
    /// nearer or touches the ball kills; at rest within it a start is no death.
    #[test]
    fn within_a_clearance_only_steps_nearer_the_obstacle_kill() {
        let bare = Region::ball([0.0; 3], 0.1);
        let hazards = Hazards {
            killing: vec![bare.grown(0.01).expect("a ball grows")],
            potentials: Vec::new(),
            contact: Some(vec![bare]),
        };
        for probe in [
            SharedShape::ball(0.01),
            SharedShape::cuboid(0.01, 0.01, 0.01),
        ] {
            let probes = ProbeSet::new(&[probe]);
            // The probe's centre at distance r from the obstacle's centre, on the x axis.
            let at = |r: f64| [pose_at([r, 0.0, 0.0])];
            let kills = |a: f64, b: f64| hazards.kills_any(&probes, &at(a), &at(b));
            assert!(!kills(0.2, 0.19), "far outside");
            assert!(kills(0.2, 0.117), "entering the margin");
            assert!(!kills(0.117, 0.117), "at rest within it");
            assert!(!kills(0.115, 0.119), "leaving");
            assert!(kills(0.117, 0.114), "nearer within it");
            assert!(kills(0.117, 0.105), "touching the obstacle");
            // Along the margin and a little out: 0.05 rad about the ball, 0.5 mm farther.
            let (r, turn) = (0.1175, 0.05f64);
            let side = [pose_at([r * turn.cos(), r * turn.sin(), 0.0])];
            assert!(!hazards.kills_any(&probes, &at(0.117), &side), "along it");
        }
    }

    /// The noise's reach: a thin wall (2e-5 thick) crossed along a noise-free axis at 1 m/s is
    /// out of reach at every state of a 0.02 s grid, even the one on the wall; a wall 0.1 m
    /// thick is within reach at the states a whole step inside it, and not at those whose
    /// step leaves it; along a noisy axis (no velocity given) clearance is plain distance.
    #[test]
    fn reachable_clearance_counts_sets_the_noise_can_reach_all_step() {
        let probes = ProbeSet::new(&[SharedShape::ball(1e-5)]);
        let at = |x: f64, y: f64| [pose_at([x, y, 0.0])];
        let (dt, far) = (0.02, 0.1);
        let drift = [Some(1.0), None, None];
        let thin = Hazards {
            killing: vec![Region::cuboid([1.0, 5.0, 0.0], [1e-5, 5.0, 1.0])],
            ..Hazards::default()
        };
        for x in [0.96, 0.98, 1.0, 1.02] {
            // y = -0.05: 5 cm from the wall's edge along the noisy axis.
            assert_eq!(
                thin.reachable_clearance(&probes, &at(x, -0.05), drift, dt, far),
                far
            );
        }
        // Without noise-free axes the wall is 5 cm away at the crossing.
        let d = thin.reachable_clearance(&probes, &at(1.0, -0.05), [None; 3], dt, far);
        assert!((d - 0.05).abs() < 1e-4, "{d}");
        let thick = Hazards {
            killing: vec![Region::cuboid([1.0, 5.0, 0.0], [0.05, 5.0, 1.0])],
            ..Hazards::default()
        };
        // Inside for the whole step [x - 0.01, x + 0.01] only for x in [0.96, 1.04].
        for (x, reach) in [
            (0.94, false),
            (0.955, false),
            (0.965, true),
            (1.0, true),
            (1.04, true),
            (1.045, false),
        ] {
            let d = thick.reachable_clearance(&probes, &at(x, -0.05), drift, dt, far);
            assert_eq!(d < far, reach, "x {x}: {d}");
            if reach {
                assert!((d - 0.05).abs() < 1e-4, "x {x}: {d}");
            }
        }
        // At rest along the noise-free axis: reach is overlap now.
        let d =
            thick.reachable_clearance(&probes, &at(0.9, -0.05), [Some(0.0), None, None], dt, far);
        assert_eq!(d, far);
    }

    #[test]
    fn the_behind_cost_s_gradient_is_its_derivative() {
        let cost = BehindCost {
            pusher: Pusher::Coordinates([0, 1]),
            object: [3, 4],
            goal: [0.3, -0.2],
            offset: 0.25,
            weight: 0.7,
        };
        for (i, q) in [
            [1.0, 0.5, 0.0, 2.0, -1.0, 0.3],
            [-0.4, 0.2, 0.0, 0.8, 0.9, -2.0],
            [0.0, 0.0, 0.0, 0.31, -0.19, 0.0],
        ]
        .iter()
        .enumerate()
        {
            let state = PlantState {
                q: q.to_vec(),
                v: vec![0.0; 6],
            };
            let mut g = nalgebra::DVector::zeros(12);
            cost.add_gradient(&state, &mut g);
            for k in 0..6 {
                let h = 1e-6;
                let mut up = state.clone();
                up.q[k] += h;
                let mut down = state.clone();
                down.q[k] -= h;
                let numeric = (cost.eval(&up, &[]) - cost.eval(&down, &[])) / (2.0 * h);
                assert!(
                    (g[k] - numeric).abs() < 1e-6,
                    "case {i}, q{k}: {} vs {numeric}",
                    g[k]
                );
            }
            let mut hess = nalgebra::DMatrix::zeros(12, 12);
            cost.add_hessian(&state, &mut hess);
            assert!((&hess - hess.transpose()).amax() < 1e-12);
            let smallest = hess.symmetric_eigenvalues().min();
            assert!(smallest > -1e-12, "case {i}: eigenvalue {smallest}");
        }
        // At the spot the cost and its gradient vanish.
        let at_spot = PlantState {
            q: vec![2.0 - 0.25 * -0.8, 0.0 - 0.25 * 0.6, 0.0, 2.0, 0.0, 0.0]
                .into_iter()
                .collect(),
            v: vec![0.0; 6],
        };
        let cost = BehindCost {
            goal: [2.0 - 0.8, 0.6],
            ..cost
        };
        assert!(cost.eval(&at_spot, &[]) < 1e-24);
    }
}
