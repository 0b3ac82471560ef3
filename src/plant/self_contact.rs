//! Swept contact between two links of one arm across a step: conservative advancement along
//! the links' motion, with a penetration tolerance that makes every step of it certified.
//!
//! The contact of two links depends on their relative pose alone. Across a step `b` moves in
//! `a`'s frame along a path given by the caller (the joints' arc, [`super::chain`]), with a
//! bound `travel` on how far any point of `b` moves along it. A clearance `d` seen at time `t`
//! (a proved lower bound on the pair's distance; negative: a proved upper bound on how deep
//! they overlap) keeps the pair from overlapping by more than `DEPTH` over
//! `(t - (d + DEPTH) / travel, t + (d + DEPTH) / travel)`: each point of `b` moves less than
//! `d + DEPTH` there, and shifting `b` by `d + DEPTH` less the motion along the direction
//! that proved `d` still leaves it apart by less than that.
//!
//! The test: the clearance at the end certifies an interval before the end; from the start on,
//! each clearance advances the time by what it certifies, until that interval is reached. A
//! pose where no direction proves the pair within `DEPTH / 2` of touching is a hit; otherwise
//! each advance is at least `DEPTH / (2 travel)`, so no time of the step goes uncertified.
//! What is proved: a pair that overlaps by more than `DEPTH` (the depth by which one must be
//! moved to free it) at any time of the path is a hit. A hit is a pose where every direction
//! tried shows an overlap deeper than `DEPTH / 2`, so links that touch or overlap by less (a
//! link resting on another, as the planar arms' links on their base plate's top face) are
//! not hits as long as one direction tried shows it; between the two depths, either. A pair
//! that would need more than `MAX_CHECKS` clearances in one step (in contact all along a
//! long slide) is a hit too: nothing certified it.

use parry3d::bounding_volume::{BoundingSphere, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::shape::{Cuboid, Shape, SharedShape};

/// The overlap (m, a penetration depth) that the sweep is certain to find.
pub(crate) const DEPTH: f32 = 1e-3;

/// The most clearances one pair's sweep computes in a step before calling it a hit.
const MAX_CHECKS: usize = 4096;

/// A link's collision probe with the bounding volumes that screen its queries.
#[derive(Clone)]
pub(crate) struct ProbeVolume {
    shape: SharedShape,
    sphere: BoundingSphere,
    /// The probe's bounding box, in the probe's frame: half extents and centre.
    cuboid: Cuboid,
    box_pose: Pose,
}

impl ProbeVolume {
    pub(crate) fn new(shape: &SharedShape) -> Self {
        let aabb = shape.compute_local_aabb();
        // f32 rounding of the transformed vertices must not leave the box.
        let margin = 1e-6 + 1e-5 * aabb.half_extents().max_element();
        let aabb = aabb.loosened(margin);
        Self {
            shape: shape.clone(),
            sphere: shape.compute_local_bounding_sphere(),
            cuboid: Cuboid::new(aabb.half_extents()),
            box_pose: Pose::from_translation(aabb.center()),
        }
    }

    /// The probe's bounding sphere in its own frame.
    pub(crate) fn sphere(&self) -> &BoundingSphere {
        &self.sphere
    }

    fn shape(&self) -> &dyn Shape {
        &*self.shape
    }
}

/// Whether probes `a` and `b`, at world poses `to` at a step's end, are too far apart for
/// any overlap in the step, with no point of `b` moving more than `travel` in `a`'s frame:
/// their bounding spheres stay apart.
pub(crate) fn spheres_apart(
    a: &ProbeVolume,
    b: &ProbeVolume,
    to: (&Pose, &Pose),
    travel: f32,
) -> bool {
    let gap = (*to.0 * a.sphere.center).distance(*to.1 * b.sphere.center);
    gap > a.sphere.radius + b.sphere.radius + travel
}

/// Whether probes `a` and `b` overlap by more than [`DEPTH`] at some time of a step (module
/// documentation): `to` are their world poses at the end, `at(t)` is `b`'s pose in `a`'s
/// frame at time `t` of the step (0 to 1), and no point of `b` moves by more than `travel`
/// in `a`'s frame over the step.
pub(crate) fn swept_overlap(
    a: &ProbeVolume,
    b: &ProbeVolume,
    to: (&Pose, &Pose),
    travel: f32,
    mut at: impl FnMut(f32) -> Pose,
) -> bool {
    if spheres_apart(a, b, to, travel) {
        return false;
    }
    // Times as fractions of the step: everything after `done` is certified by the end's
    // clearance; `t` advances from the start by what each clearance certifies.
    let certified = |clearance: f32| (clearance + DEPTH) / travel;
    let Some(at_end) = clearance(a, b, &to.0.inv_mul(to.1), travel - DEPTH) else {
        return true;
    };
    let done = 1.0 - certified(at_end);
    if done.is_nan() || done <= 0.0 {
        return false;
    }
    let mut t = 0.0;
    for _ in 0..MAX_CHECKS {
        let Some(here) = clearance(a, b, &at(t), travel * (done - t) - DEPTH) else {
            return true;
        };
        t += certified(here);
        if t >= done {
            return false;
        }
    }
    true
}

/// A lower bound on the signed distance of `b` at pose `pose` in `a`'s frame from `a`
/// (negative: they overlap by at most its magnitude), at least `-DEPTH / 2`; `None` when no
/// direction tried proves as much. The search stops once the pair is proved `enough` apart.
///
/// Every value is proved by a direction `n` and the support points of the two probes along
/// it ([`separation_along`]): the spheres' centre line, GJK's last direction or closest
/// points; where GJK claims an overlap, the normal of parry's contact query (its
/// penetration normal, or its closest points' direction for a pair it finds apart) and the
/// boxes' centre line, and a short climb from the better of the two ([`climb`]).
/// Neither GJK's distance nor parry's intersection test is a bound: on random probe pairs
/// parry returned twice the distance the pair kept (18 mm for at most 15), and its
/// intersection test claimed overlaps of pairs that a direction separates by 0.6 to 5 mm
/// (about 1 in 3000 of its hits).
fn clearance(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose, enough: f32) -> Option<f32> {
    let gap =
        (*pose * b.sphere.center).distance(a.sphere.center) - a.sphere.radius - b.sphere.radius;
    if gap > 0.0 && gap >= enough {
        return Some(gap);
    }
    let boxes = box_gap(
        &a.box_pose.inv_mul(&(*pose * b.box_pose)),
        &a.cuboid,
        &b.cuboid,
        enough.max(gap),
    );
    if boxes > 0.0 && boxes.max(gap) >= enough {
        return Some(boxes.max(gap));
    }
    let mut best = gap;
    if let Some(apart) = gjk_separation(a, b, pose, enough) {
        if apart > 0.0 {
            return Some(apart.max(gap));
        }
        best = best.max(apart);
    }
    if best < 0.0 {
        let normal = parry3d::query::contact(&Pose::IDENTITY, a.shape(), pose, b.shape(), 1.0)
            .ok()
            .flatten()
            .map(|c| c.normal1);
        let centres = (*pose * b.box_pose.translation - a.box_pose.translation).try_normalize();
        let mut from = None;
        for n in [normal, centres].into_iter().flatten() {
            if let Some(apart) = separation_along(a, b, pose, n)
                && apart > best
            {
                (best, from) = (apart, Some(n));
            }
        }
        if best < -DEPTH / 2.0
            && let Some(n) = from
        {
            best = best.max(climb(a, b, pose, n));
        }
    }
    (best >= -DEPTH / 2.0).then_some(best)
}

/// The best separation found by a short deterministic climb from direction `n`: moves of
/// the direction along two tangents, halved from 0.3 rad down to 1 mrad. The queries' own
/// directions miss a separating one about once in a thousand hits (GJK claims an overlap of
/// a pair that is apart, and the penetration query's normal is poor for rounded shapes).
fn climb(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose, mut n: Vector) -> f32 {
    let mut best = separation_along(a, b, pose, n).unwrap_or(f32::NEG_INFINITY);
    let mut step = 0.3;
    while step > 1e-3 {
        let (u, v) = n.any_orthonormal_pair();
        let better = [u, -u, v, -v]
            .into_iter()
            .map(|d| (n + step * d).normalize())
            .filter_map(|m| Some((separation_along(a, b, pose, m)?, m)))
            .max_by(|x, y| x.0.total_cmp(&y.0))
            .filter(|&(apart, _)| apart > best);
        match better {
            Some((apart, m)) => (best, n) = (apart, m),
            None => step *= 0.5,
        }
    }
    best
}

/// The largest gap between two boxes (half extents `a` and `b`, `b` at `pose` in `a`'s
/// frame) along the 15 axes of the separating-axis test, each gap `|c.n| - r_a(n) - r_b(n)`
/// for a unit axis `n` and the centres' offset `c`: a lower bound on the boxes' distance,
/// positive when they are apart, so on that of any probes inside them. The search stops once
/// a gap of `enough` is found.
fn box_gap(pose: &Pose, a: &Cuboid, b: &Cuboid, enough: f32) -> f32 {
    let (ha, hb) = (a.half_extents, b.half_extents);
    let axes_b = [
        pose.rotation * Vector::X,
        pose.rotation * Vector::Y,
        pose.rotation * Vector::Z,
    ];
    let offset = pose.translation;
    let gap_along = |n: Vector| -> f32 {
        let length = n.length();
        if length < 1e-6 {
            return f32::NEG_INFINITY;
        }
        let n = n / length;
        let ra = ha.x * n.x.abs() + ha.y * n.y.abs() + ha.z * n.z.abs();
        let rb = hb.x * axes_b[0].dot(n).abs()
            + hb.y * axes_b[1].dot(n).abs()
            + hb.z * axes_b[2].dot(n).abs();
        offset.dot(n).abs() - ra - rb
    };
    // The faces' axes first: they separate most pairs that are apart.
    let mut best = f32::NEG_INFINITY;
    for n in [Vector::X, Vector::Y, Vector::Z].into_iter().chain(axes_b) {
        best = best.max(gap_along(n));
        if best >= enough {
            return best;
        }
    }
    for e in [Vector::X, Vector::Y, Vector::Z] {
        for f in axes_b {
            best = best.max(gap_along(e.cross(f)));
        }
    }
    best
}

/// A separation of the probes, `b` at `pose` in `a`'s frame, along the directions of GJK run
/// until it finds them `enough` apart (`None` where it claims an overlap): the gap between
/// `a`'s farthest point and `b`'s nearest along GJK's last direction (when it stopped at
/// `enough`) or along its closest points, from their support points, so that a positive
/// value proves them apart by at least that much whatever GJK's own verdict. Every URDF
/// collision shape (box, cylinder, sphere, a mesh's hull, rounded or not) is a support map.
fn gjk_separation(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose, enough: f32) -> Option<f32> {
    use parry3d::query::gjk::GJKResult;
    let (sa, sb) = (a.shape.as_support_map()?, b.shape.as_support_map()?);
    let result = parry3d::query::details::closest_points_support_map_support_map_with_params(
        pose,
        sa,
        sb,
        enough.max(0.0),
        &mut parry3d::query::gjk::VoronoiSimplex::new(),
        None,
    );
    let along = |n: Vector| separation_along(a, b, pose, n);
    match result {
        GJKResult::NoIntersection(dir) => along(dir)?.max(along(-dir)?).into(),
        GJKResult::ClosestPoints(on_a, on_b, _) => along((on_b - on_a).try_normalize()?),
        _ => None,
    }
}

/// `min_b n.x - max_a n.x` for a unit direction `n` in `a`'s frame, `b` at `pose`: a positive
/// value proves the pair apart by at least that much, a negative one that shifting `b` by its
/// magnitude along `n` frees it.
fn separation_along(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose, n: Vector) -> Option<f32> {
    let (sa, sb) = (a.shape.as_support_map()?, b.shape.as_support_map()?);
    let nearest_of_b = *pose * sb.local_support_point(pose.rotation.inverse() * -n);
    Some(nearest_of_b.dot(n) - sa.local_support_point(n).dot(n))
}
#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::math::Rotation;
    use parry3d::shape::ConvexPolyhedron;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn unit(rng: &mut StdRng) -> Vector {
        loop {
            let u = Vector::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if (0.01..=1.0).contains(&u.length_squared()) {
                break u;
            }
        }
    }

    /// A random probe: a box, cylinder, ball or capsule (half sizes of 1 to 10 cm) half the
    /// time, else a mesh hull: the hull of 8 to 40 points in an ellipsoid with axes of 1 to
    /// 15 cm about a point up to 5 cm from the frame's origin, rounded by up to 1 cm one time
    /// in three (as the hulls cut to a budget are).
    fn probe(rng: &mut StdRng) -> ProbeVolume {
        let size = |rng: &mut StdRng| rng.random_range(0.01..0.1);
        let shape = match rng.random_range(0..8) {
            0 => SharedShape::cuboid(size(rng), size(rng), size(rng)),
            1 => SharedShape::cylinder(size(rng), size(rng)),
            2 => SharedShape::ball(size(rng)),
            3 => SharedShape::capsule_z(size(rng), size(rng)),
            _ => {
                let axes = Vector::new(
                    rng.random_range(0.01..0.15),
                    rng.random_range(0.01..0.15),
                    rng.random_range(0.01..0.15),
                );
                let offset = 0.05 * unit(rng);
                let points: Vec<Vector> = (0..rng.random_range(8..40))
                    .map(|_| offset + unit(rng) * axes)
                    .collect();
                let hull = ConvexPolyhedron::from_convex_hull(&points).expect("a solid hull");
                if rng.random_bool(1.0 / 3.0) {
                    SharedShape::new(parry3d::shape::RoundShape {
                        inner_shape: hull,
                        border_radius: rng.random_range(0.0..0.01),
                    })
                } else {
                    SharedShape::new(hull)
                }
            }
        };
        ProbeVolume::new(&shape)
    }

    fn pose(rng: &mut StdRng, spread: f32) -> Pose {
        let turn = unit(rng).normalize() * rng.random_range(0.0..std::f32::consts::PI);
        Pose::from_parts(spread * unit(rng), Rotation::from_scaled_axis(turn))
    }

    /// The largest separation `min_b n.x - max_a n.x` over directions `n` found by hill
    /// climbs from the best `starts` of `tries` random directions, on the probes' support
    /// points alone (independent of parry's queries). For convex sets the largest separation
    /// is the distance when they are apart, and minus the depth of their overlap (the least
    /// shift that frees them) when they overlap; a climb finds at most that, and may stop at
    /// a local maximum, reporting an overlap deeper than it is.
    fn climbed_separation(
        rng: &mut StdRng,
        a: &ProbeVolume,
        b: &ProbeVolume,
        pose: &Pose,
        tries: usize,
        starts: usize,
    ) -> f32 {
        let (sa, sb) = (
            a.shape.as_support_map().unwrap(),
            b.shape.as_support_map().unwrap(),
        );
        let along = |n: Vector| {
            let n = n.normalize();
            let nearest_of_b = *pose * sb.local_support_point(pose.rotation.inverse() * -n);
            nearest_of_b.dot(n) - sa.local_support_point(n).dot(n)
        };
        let mut candidates: Vec<(f32, Vector)> = (0..tries)
            .map(|_| unit(rng))
            .chain([pose.translation])
            .filter_map(|n| n.try_normalize())
            .map(|n| (along(n), n))
            .collect();
        candidates.sort_by(|x, y| y.0.total_cmp(&x.0));
        let mut best = f32::NEG_INFINITY;
        for &(_, start) in candidates.iter().take(starts) {
            let (mut n, mut here) = (start, along(start));
            let mut step = 0.5;
            while step > 1e-5 {
                let m = (n + step * unit(rng)).normalize();
                let there = along(m);
                if there > here {
                    (n, here) = (m, there);
                } else {
                    step *= 0.95;
                }
            }
            best = best.max(here);
        }
        best
    }

    /// The signed distance by the climbs: exact enough that a disagreement with the sweep
    /// is worth a closer look ([`confirmed_signed_distance`]).
    fn signed_distance(rng: &mut StdRng, a: &ProbeVolume, b: &ProbeVolume, pose: &Pose) -> f32 {
        let gap =
            (*pose * b.sphere.center).distance(a.sphere.center) - a.sphere.radius - b.sphere.radius;
        if gap > 0.05 {
            return gap;
        }
        climbed_separation(rng, a, b, pose, 200, 3).max(gap)
    }

    /// The signed distance by many more climbs, for the cases the quick one disputes.
    fn confirmed_signed_distance(
        rng: &mut StdRng,
        a: &ProbeVolume,
        b: &ProbeVolume,
        pose: &Pose,
    ) -> f32 {
        climbed_separation(rng, a, b, pose, 20_000, 40)
    }

    /// The least distance between points of the probes: over pairs of support points along
    /// 2000 random directions and their opposites (an upper bound on their distance).
    fn nearest_points(rng: &mut StdRng, a: &ProbeVolume, b: &ProbeVolume, pose: &Pose) -> f32 {
        let (sa, sb) = (
            a.shape.as_support_map().unwrap(),
            b.shape.as_support_map().unwrap(),
        );
        (0..2000)
            .map(|_| {
                let n = unit(rng).normalize();
                let of_b = *pose * sb.local_support_point(pose.rotation.inverse() * -n);
                of_b.distance(sa.local_support_point(n))
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// A ball or a z capsule (radius and half length of a tenth of `largest` to `largest`;
    /// a ball is a capsule of no length): its signed distance to another has a closed form.
    fn rounded_segment(rng: &mut StdRng, largest: f32) -> (ProbeVolume, f32, f32) {
        let radius = rng.random_range(0.1 * largest..largest);
        let half = if rng.random_bool(0.3) {
            0.0
        } else {
            rng.random_range(0.1 * largest..largest)
        };
        let shape = if half == 0.0 {
            SharedShape::ball(radius)
        } else {
            SharedShape::capsule_z(half, radius)
        };
        (ProbeVolume::new(&shape), half, radius)
    }

    /// The exact signed distance of two rounded segments (`(half length, radius)`), `b`'s at
    /// `pose` in `a`'s frame: the segments' distance less the radii (Ericson, Real-Time
    /// Collision Detection 5.1.9), in f64.
    fn rounded_segments_distance(a: (f32, f32), b: (f32, f32), pose: &Pose) -> f64 {
        let v = |x: Vector| nalgebra::Vector3::new(x.x as f64, x.y as f64, x.z as f64);
        let (p1, q1) = (v(Vector::Z * -a.0), v(Vector::Z * a.0));
        let (p2, q2) = (v(*pose * (Vector::Z * -b.0)), v(*pose * (Vector::Z * b.0)));
        let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
        let (aa, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
        let eps = 1e-12;
        let (s, t) = if aa <= eps && e <= eps {
            (0.0, 0.0)
        } else if aa <= eps {
            (0.0, (f / e).clamp(0.0, 1.0))
        } else {
            let c = d1.dot(&r);
            if e <= eps {
                ((-c / aa).clamp(0.0, 1.0), 0.0)
            } else {
                let bb = d1.dot(&d2);
                let denom = aa * e - bb * bb;
                let s = if denom > eps {
                    ((bb * f - c * e) / denom).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let t = (bb * s + f) / e;
                if t < 0.0 {
                    ((-c / aa).clamp(0.0, 1.0), 0.0)
                } else if t > 1.0 {
                    (((bb - c) / aa).clamp(0.0, 1.0), 1.0)
                } else {
                    (s, t)
                }
            }
        };
        (p1 + d1 * s - (p2 + d2 * t)).norm() - a.1 as f64 - b.1 as f64
    }

    /// `b` carried by a chain of one to three hinges: hinge `i` sits at offset `o_i` in the
    /// frame before it, turns about `u_i` by an angle linear in time; `b` sits at `base` in
    /// the last frame. Its travel bound is the joints' arc bound of [`super::super::chain`]:
    /// each hinge's turn times the path's offsets from its axis to `b`'s farthest point.
    struct Arc {
        hinges: Vec<(Vector, Vector, f32, f32)>,
        base: Pose,
    }

    impl Arc {
        fn random(rng: &mut StdRng, turn: f32) -> Self {
            let hinges = (0..rng.random_range(1..=3))
                .map(|_| {
                    let start = rng.random_range(-3.0..3.0);
                    (
                        0.15 * unit(rng),
                        unit(rng).normalize(),
                        start,
                        start + rng.random_range(-turn..turn),
                    )
                })
                .collect();
            Self {
                hinges,
                base: pose(rng, 0.15),
            }
        }

        /// One hinge `reach` from `b`'s centre, turning by `turn` so that half-way through
        /// the step `b`'s centre passes `miss` (a random offset of that length) from `a`'s
        /// frame origin: a fast pass through a probe there.
        fn through(rng: &mut StdRng, turn: f32, reach: f32, miss: f32) -> Self {
            let axis = unit(rng).normalize();
            let arm = axis.any_orthonormal_pair().0 * reach;
            let half_way: f32 = rng.random_range(-3.0..3.0);
            let swing = Rotation::from_axis_angle(axis, half_way);
            let offset = miss * unit(rng).normalize() - swing * arm;
            let base = Pose::from_parts(arm, pose(rng, 0.0).rotation);
            Self {
                hinges: vec![(offset, axis, half_way - turn / 2.0, half_way + turn / 2.0)],
                base,
            }
        }

        fn at(&self, t: f32) -> Pose {
            let mut frame = Pose::IDENTITY;
            for &(offset, axis, q0, q1) in &self.hinges {
                let angle = q0 + t * (q1 - q0);
                frame = frame
                    * Pose::from_translation(offset)
                    * Pose::from_rotation(Rotation::from_axis_angle(axis, angle));
            }
            frame * self.base
        }

        fn travel(&self, b: &ProbeVolume) -> f32 {
            let reach_b = (self.base * b.sphere.center).length() + b.sphere.radius;
            (0..self.hinges.len())
                .map(|i| {
                    let offsets: f32 = self.hinges[i + 1..].iter().map(|h| h.0.length()).sum();
                    let (_, _, q0, q1) = self.hinges[i];
                    (q1 - q0).abs() * (offsets + reach_b)
                })
                .sum()
        }
    }

    fn sweep(a: &ProbeVolume, b: &ProbeVolume, arc: &Arc) -> bool {
        let end = arc.at(1.0);
        swept_overlap(a, b, (&Pose::IDENTITY, &end), arc.travel(b), |t| arc.at(t))
    }

    /// On random probe pairs a positive clearance is at most the distance between points
    /// of the two probes, a negative one at least `-DEPTH / 2`; and a hit (`None`) is an
    /// overlap deeper than `DEPTH / 2`, as the climbs confirm (1 in 1000 of the hits may
    /// be shallower: the directions tried missed a better one).
    #[test]
    fn the_clearance_bounds_the_distance_and_hits_are_overlaps() {
        let mut rng = StdRng::seed_from_u64(10);
        let (mut apart, mut shallow, mut hits, mut missed) = (0, 0, 0, 0);
        for case in 0..20_000 {
            let (a, b) = (probe(&mut rng), probe(&mut rng));
            let at = pose(&mut rng, 0.2);
            // A search that may stop once the pair is proved `enough` apart.
            let enough = if rng.random_bool(0.5) {
                f32::MAX
            } else {
                rng.random_range(-0.001..0.05)
            };
            match clearance(&a, &b, &at, enough) {
                Some(d) if d > 0.0 => {
                    apart += 1;
                    let nearest = nearest_points(&mut rng, &a, &b, &at);
                    assert!(
                        d <= nearest + 1e-6,
                        "case {case}: clearance {d}, points {nearest} apart"
                    );
                }
                Some(d) => {
                    shallow += 1;
                    assert!(d >= -DEPTH / 2.0, "case {case}: {d}");
                }
                None => {
                    hits += 1;
                    if signed_distance(&mut rng, &a, &b, &at) > -DEPTH / 2.0 {
                        let confirmed = confirmed_signed_distance(&mut rng, &a, &b, &at);
                        missed += (confirmed > -DEPTH / 2.0) as usize;
                    }
                }
            }
        }
        assert!(
            apart > 5000 && hits > 2000 && shallow > 10,
            "{apart} {hits} {shallow}"
        );
        assert!(
            missed * 1000 < hits,
            "{missed} of {hits} hits are not overlaps"
        );
    }

    /// The claim the advance stands on: a clearance `d` seen at time `t` keeps the pair
    /// from overlapping by more than `DEPTH` over `|s - t| < (d + DEPTH) / travel`. Checked
    /// exactly on balls and capsules (closed-form signed distance) at 21 times over that
    /// interval of random arcs, with the clearance at `t` near contact as often as not.
    #[test]
    fn a_clearance_certifies_the_interval_it_claims() {
        let mut rng = StdRng::seed_from_u64(11);
        let (mut certified, mut near, mut tested) = (0, 0, 0);
        for case in 0..20_000 {
            let ((a, ha, ra), (b, hb, rb)) = (
                rounded_segment(&mut rng, 0.1),
                rounded_segment(&mut rng, 0.1),
            );
            let arc = Arc::random(&mut rng, 1.5);
            let travel = arc.travel(&b);
            let t: f32 = rng.random_range(0.0..1.0);
            let Some(d) = clearance(&a, &b, &arc.at(t), f32::MAX) else {
                continue;
            };
            certified += 1;
            near += (d < 0.002) as usize;
            let reach = (d + DEPTH) / travel;
            for k in 0..=20 {
                let s = t - reach + 2.0 * reach * k as f32 / 20.0;
                if !(0.0..=1.0).contains(&s) {
                    continue;
                }
                tested += 1;
                let exact = rounded_segments_distance((ha, ra), (hb, rb), &arc.at(s));
                assert!(
                    exact > -DEPTH as f64 - 1e-6,
                    "case {case}: clearance {d} at {t}, travel {travel}: {exact} at {s}"
                );
            }
        }
        assert!(
            certified > 5000 && near > 100 && tested > 50_000,
            "{certified} {near} {tested}"
        );
    }

    /// Every sweep in which an overlap deeper than `DEPTH` occurs at one of 201 times is a
    /// hit, however briefly it lasts. On balls and capsules (exact signed distance); and on
    /// every probe kind, where a miss that the quick climbs suggest must survive the
    /// thorough ones. A hit where no overlap is seen at any of those times is rare. Random
    /// arcs that start apart, turning up to 0.3, 1.5 or 6 rad per hinge, and probes of 2 cm
    /// at most passing through each other at 3 m/s (overlaps seen at 2 of the 201 times or
    /// fewer among them).
    #[test]
    fn a_sweep_finds_every_overlap_deeper_than_the_tolerance() {
        let mut rng = StdRng::seed_from_u64(12);
        let times = |k: usize| k as f32 / 200.0;
        let (mut deep, mut brief, mut hits, mut unexplained) = (0, 0, 0, 0);
        let mut sweeps = 0;
        while sweeps < 3000 {
            // Slow, fast, and small probes passing through each other at 3 m/s (overlaps of
            // a hundredth of the step).
            let fast_pass = sweeps % 4 == 3;
            let size = if fast_pass { 0.02 } else { 0.1 };
            let ((a, ha, ra), (b, hb, rb)) = (
                rounded_segment(&mut rng, size),
                rounded_segment(&mut rng, size),
            );
            let arc = if fast_pass {
                let miss = rng.random_range(0.0..1.2) * (ra + hb + rb + ha);
                Arc::through(&mut rng, 6.0, 0.5, miss)
            } else {
                Arc::random(&mut rng, [0.3, 1.5, 6.0][sweeps % 4])
            };
            let exact = |t: f32| rounded_segments_distance((ha, ra), (hb, rb), &arc.at(t));
            if exact(0.0) < 0.0 {
                continue;
            }
            sweeps += 1;
            let depths: Vec<f64> = (0..=200).map(|k| exact(times(k))).collect();
            let deepest = depths.iter().copied().fold(f64::INFINITY, f64::min);
            let verdict = sweep(&a, &b, &arc);
            hits += verdict as usize;
            if deepest < -DEPTH as f64 - 1e-6 {
                deep += 1;
                brief += (depths.iter().filter(|&&d| d < 0.0).count() <= 2) as usize;
                assert!(verdict, "sweep {sweeps}: an overlap {deepest} deep missed");
            }
            unexplained += (verdict && deepest > 0.0) as usize;
        }
        assert!(deep > 300 && brief >= 10, "{deep} deep, {brief} brief");
        eprintln!("{deep} deep overlaps, {brief} of them over 2 of 201 times or fewer, all hits");
        assert!(
            unexplained * 100 < hits,
            "{unexplained} of {hits} hits without an overlap seen"
        );

        let (mut deep, mut sweeps) = (0, 0);
        while sweeps < 1000 {
            let (a, b) = (probe(&mut rng), probe(&mut rng));
            let arc = Arc::random(&mut rng, 1.5);
            if signed_distance(&mut rng, &a, &b, &arc.at(0.0)) < 0.0 {
                continue;
            }
            sweeps += 1;
            if sweep(&a, &b, &arc) {
                continue;
            }
            // Not a hit: no time may overlap by more than DEPTH.
            for k in 0..=200 {
                let at = arc.at(times(k));
                if signed_distance(&mut rng, &a, &b, &at) < -DEPTH - 1e-5 {
                    let confirmed = confirmed_signed_distance(&mut rng, &a, &b, &at);
                    assert!(
                        confirmed >= -DEPTH - 1e-5,
                        "sweep {sweeps}: an overlap {confirmed} deep at {} missed",
                        times(k)
                    );
                    deep += 1;
                }
            }
        }
        eprintln!("{deep} disputed times, none confirmed");
    }

    /// Two URDF boxes (10 cm cubes): the second slides along the first's top face 0.1 mm
    /// above it, and resting on it, without a hit; sunk by 1 cm at the end it is one; passing
    /// from one side of the first to the other within a step (apart at both ends) it is one.
    #[test]
    fn boxes_sliding_past_resting_on_and_through_each_other() {
        let cube = || ProbeVolume::new(&SharedShape::cuboid(0.05, 0.05, 0.05));
        let (a, b) = (cube(), cube());
        let at = |x: f32, y: f32, z: f32| Pose::from_translation(Vector::new(x, y, z));
        let swept = |from: Pose, to: Pose| {
            let shift = to.translation - from.translation;
            swept_overlap(&a, &b, (&Pose::IDENTITY, &to), shift.length(), |t| {
                Pose::from_translation(from.translation + t * shift)
            })
        };
        assert!(!swept(at(0.0, 0.0, 0.1001), at(0.3, 0.05, 0.1001)));
        assert!(!swept(at(0.0, 0.0, 0.1), at(0.3, 0.05, 0.1)));
        assert!(swept(at(0.0, 0.0, 0.1001), at(0.3, 0.05, 0.09)));
        assert!(swept(at(-0.15, 0.0, 0.0), at(0.15, 0.0, 0.0)));
        assert!(!swept(at(-0.15, 0.0, 0.11), at(0.15, 0.0, 0.11)));
    }
}
