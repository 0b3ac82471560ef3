//! Swept contact between two links of one arm across a step: conservative advancement along
//! their relative rigid motion.
//!
//! The contact of two links depends on their relative pose alone. Across a step, `b` moves in
//! `a`'s frame along the rigid motion between its relative poses at the two ends (its origin
//! on a straight line, turning the short way about it), so links that move together, as the
//! whole arm swinging about its base, barely move at all. No point of `b` moves by more than
//! `t x travel` by time `t` of the step, nor by more than `(1 - t) x travel` before its end,
//! with `travel` the relative origin's travel plus `pi |sin(turn / 2)|` times `b`'s farthest
//! point's reach (the turn's angle is at most `pi |sin(angle / 2)|`). So a clearance `d` seen
//! at time `t` keeps the pair apart over `(t - d / travel, t + d / travel)`: the pair is tested
//! at the two ends, and from the start on it advances by what each clearance certifies free,
//! until it reaches the end's certified interval.
//!
//! Near contact the clearances shrink and the advance with them; it never drops below half the
//! thinner probe's thickness (its bounding box's smallest side) of travel. A link crossing
//! another overlaps it over a longer travel than that, so none passes through another unseen
//! within a step; only a corner clipped by less than that spacing, where the pair is already
//! within a hair of touching, can be. A step short enough for one spacing is the test at its
//! end alone (a state alone too). Touching is not overlapping: links may rest against each
//! other, as the planar arms' links on their base plate's top face; a hit is always parry's
//! intersection test at a pose of the motion, never a clearance.

use parry3d::bounding_volume::{BoundingSphere, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::query::details::intersection_test_cuboid_cuboid;
use parry3d::shape::{Cuboid, Shape, SharedShape};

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

    fn shape(&self) -> &dyn Shape {
        &*self.shape
    }
}

/// parry's intersection test of `b` at `pose` in `a`'s frame (see [`clearance`] for what it
/// gets wrong).
fn intersecting(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose) -> bool {
    parry3d::query::intersection_test(&Pose::IDENTITY, a.shape(), pose, b.shape())
        .is_ok_and(|hit| hit.intersecting)
}

/// A proved separation of the probes, `b` at `pose` in `a`'s frame, from GJK run until it
/// finds them `enough` apart (`None` where it claims an overlap or finds nothing better): the
/// gap between `a`'s farthest point and `b`'s nearest along GJK's last direction (when it
/// stopped at `enough`) or along its closest points, computed from their support points, so
/// that a positive value proves them apart by at least that much whatever GJK's own
/// verdict. Every URDF collision shape (box, cylinder, sphere, a mesh's hull, rounded or not)
/// is a support map.
fn gjk_separation(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose, enough: f32) -> Option<f32> {
    use parry3d::query::gjk::GJKResult;
    let (sa, sb) = (a.shape.as_support_map()?, b.shape.as_support_map()?);
    let result = parry3d::query::details::closest_points_support_map_support_map_with_params(
        pose,
        sa,
        sb,
        enough,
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

/// Whether probes `a` and `b` overlap at some time of the step that takes them from poses
/// `from` to poses `to` (module documentation).
pub(crate) fn swept_overlap(
    a: &ProbeVolume,
    b: &ProbeVolume,
    from: (&Pose, &Pose),
    to: (&Pose, &Pose),
) -> bool {
    let (sa, sb) = (&a.sphere, &b.sphere);
    let RelativeMotion {
        start,
        end,
        travel,
        spacings,
    } = RelativeMotion::new(a, b, from, to);
    // Within one spacing, only the end is tested: the screens need not grow.
    let swept = spacings > 1.0;
    let reach = if swept { travel } else { 0.0 };
    // Screens in the world: the end's spheres and boxes, grown by the travel.
    let gap = (*to.0 * sa.center).distance(*to.1 * sb.center);
    if gap > sa.radius + sb.radius + reach {
        return false;
    }
    let boxes = (*to.0 * a.box_pose).inv_mul(&(*to.1 * b.box_pose));
    let grown = Cuboid::new(b.cuboid.half_extents + Vector::splat(reach));
    if !intersection_test_cuboid_cuboid(&boxes, &a.cuboid, &grown) {
        return false;
    }
    if !swept {
        return overlapping(a, b, &end);
    }
    // Times as fractions of the step: everything after `done` is certified free by the end's
    // clearance; `t` advances from the start by what each clearance certifies, and by at
    // least one spacing.
    let Some(at_end) = clearance(a, b, &end, travel) else {
        return true;
    };
    let done = 1.0 - at_end / travel;
    if done <= 0.0 {
        return false;
    }
    let least = 1.0 / spacings;
    let motion = crate::cost::rigid_motion(&start, &end);
    let mut t = 0.0;
    let mut pose = start;
    loop {
        let Some(here) = clearance(a, b, &pose, travel * (done - t)) else {
            return true;
        };
        t += (here / travel).max(least);
        if t >= done {
            return false;
        }
        pose = motion.position_at_time(t);
    }
}

/// `b`'s motion in `a`'s frame across a step.
struct RelativeMotion {
    start: Pose,
    end: Pose,
    /// A bound on how far any point of `b` moves in the step (module documentation).
    travel: f32,
    /// The step's relative travel in half the thinner probe's thickness (at least 1, at most
    /// 64): the advance is never shorter than one over it.
    spacings: f32,
}

impl RelativeMotion {
    fn new(a: &ProbeVolume, b: &ProbeVolume, from: (&Pose, &Pose), to: (&Pose, &Pose)) -> Self {
        let (start, end) = (from.0.inv_mul(from.1), to.0.inv_mul(to.1));
        let travel = (end.translation - start.translation).length()
            + std::f32::consts::PI
                * crate::cost::half_turn_sine(&start, &end)
                * (b.sphere.center.length() + b.sphere.radius);
        let thickness = 2.0
            * a.cuboid
                .half_extents
                .min_element()
                .min(b.cuboid.half_extents.min_element());
        let spacings = (2.0 * travel / thickness.max(1e-4)).ceil().clamp(1.0, 64.0);
        Self {
            start,
            end,
            travel,
            spacings,
        }
    }
}

/// Whether `b` at pose `pose` in `a`'s frame overlaps `a` (touching is not overlapping).
fn overlapping(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose) -> bool {
    intersecting(a, b, pose) && clearance(a, b, pose, 0.0).is_none()
}

/// A distance that `b` at pose `pose` in `a`'s frame keeps from `a`, at most the true one
/// (0 when touching, or apart by an unknown distance); `None` when they overlap. The search
/// stops once the pair is proved `enough` apart.
///
/// The bound is the spheres' gap, else a separation proved on GJK's directions
/// ([`gjk_separation`]). GJK's own distance is not a bound: on random
/// probe pairs parry returned twice the distance that the pair kept (18 mm for at most 15),
/// and its intersection test claimed overlaps of pairs that a direction separates by
/// 0.6 to 5 mm (about 1 in 3000 of its hits; 1 in 1600 where one hull is rounded). Such a
/// claim is overruled by a proved separation; one that no separation overrules stands.
fn clearance(a: &ProbeVolume, b: &ProbeVolume, pose: &Pose, enough: f32) -> Option<f32> {
    let gap =
        (*pose * b.sphere.center).distance(a.sphere.center) - a.sphere.radius - b.sphere.radius;
    if gap > 0.0 && gap >= enough {
        return Some(gap);
    }
    if !intersection_test_cuboid_cuboid(
        &a.box_pose.inv_mul(&(*pose * b.box_pose)),
        &a.cuboid,
        &b.cuboid,
    ) {
        return Some(gap.max(0.0));
    }
    match gjk_separation(a, b, pose, enough) {
        Some(apart) if apart > 0.0 => Some(apart.max(gap)),
        _ if !intersecting(a, b, pose) => Some(0.0),
        // GJK's hit is overruled when the line between the boxes' centres separates the pair.
        _ => (*pose * b.box_pose.translation - a.box_pose.translation)
            .try_normalize()
            .and_then(|n| separation_along(a, b, pose, n))
            .filter(|&apart| apart > 0.0),
    }
}

/// `min_b n.x - max_a n.x` for a unit direction `n` in `a`'s frame, `b` at `pose`: a positive
/// value proves the pair apart by at least that much.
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

    /// The largest separation `min_b n.x - max_a n.x` found over directions `n` (a hill climb
    /// from the best of 200 random ones), independent of GJK: a positive value proves `a` and
    /// `b` apart.
    fn best_separation(rng: &mut StdRng, a: &ProbeVolume, b: &ProbeVolume, pose: &Pose) -> f32 {
        let (sa, sb) = (
            a.shape.as_support_map().unwrap(),
            b.shape.as_support_map().unwrap(),
        );
        let along = |n: Vector| {
            let n = n.normalize();
            let nearest_of_b = *pose * sb.local_support_point(pose.rotation.inverse() * -n);
            nearest_of_b.dot(n) - sa.local_support_point(n).dot(n)
        };
        let mut best = pose.translation;
        for _ in 0..200 {
            let n = unit(rng);
            if along(n) > along(best) {
                best = n;
            }
        }
        let mut step = 0.5;
        while step > 1e-6 {
            let n = best.normalize() + step * unit(rng);
            if along(n) > along(best) {
                best = n;
            } else {
                step *= 0.97;
            }
        }
        along(best)
    }

    /// `a` fixed at the origin and `b` moving, from `b`'s poses at the two ends.
    fn motion(a: &ProbeVolume, b: &ProbeVolume, start: Pose, end: Pose) -> RelativeMotion {
        RelativeMotion::new(a, b, (&Pose::IDENTITY, &start), (&Pose::IDENTITY, &end))
    }

    /// The clearance (searched in full, or until some distance is proved) is at most the
    /// distance between points of the two probes (support points along 2000 random directions
    /// and their opposites), and an overlap claimed is one that no direction found overrules
    /// (but for parry's rare false hits, counted).
    #[test]
    fn the_clearance_is_a_lower_bound_and_overlaps_are_not_overruled() {
        let mut rng = StdRng::seed_from_u64(10);
        let (mut apart, mut overlaps, mut false_hits) = (0, 0, 0);
        for case in 0..20_000 {
            let (a, b) = (probe(&mut rng), probe(&mut rng));
            let at = pose(&mut rng, 0.2);
            let best = best_separation(&mut rng, &a, &b, &at);
            // A search that may stop once the pair is proved `enough` apart.
            let enough = if rng.random_bool(0.5) {
                f32::MAX
            } else {
                rng.random_range(0.0..0.05)
            };
            match clearance(&a, &b, &at, enough) {
                Some(d) => {
                    apart += (d > 0.0) as usize;
                    let (sa, sb) = (
                        a.shape.as_support_map().unwrap(),
                        b.shape.as_support_map().unwrap(),
                    );
                    let nearest = (0..2000)
                        .map(|_| {
                            let n = unit(&mut rng).normalize();
                            let of_b = at * sb.local_support_point(at.rotation.inverse() * -n);
                            of_b.distance(sa.local_support_point(n))
                        })
                        .fold(f32::INFINITY, f32::min);
                    assert!(
                        d <= nearest + 1e-6,
                        "case {case}: clearance {d}, points {nearest} apart"
                    );
                }
                None => {
                    overlaps += 1;
                    if best > 0.0 {
                        false_hits += 1;
                    }
                }
            }
        }
        assert!(apart > 5000 && overlaps > 2000, "{apart} {overlaps}");
        assert!(
            false_hits * 1000 < overlaps,
            "{false_hits} false hits in {overlaps}"
        );
    }

    /// The claim the advance stands on: a clearance `d` seen at time `t` keeps the pair apart
    /// over `(t - d / travel, t + d / travel)`. Checked on random probes and motions at 41
    /// times spread over that interval.
    #[test]
    fn a_clearance_keeps_the_pair_apart_over_the_interval_it_certifies() {
        let mut rng = StdRng::seed_from_u64(11);
        let (mut certified, mut tested, mut false_hits) = (0, 0, 0);
        for case in 0..3000 {
            let (a, b) = (probe(&mut rng), probe(&mut rng));
            let (start, end) = (pose(&mut rng, 0.25), pose(&mut rng, 0.25));
            let m = motion(&a, &b, start, end);
            let rigid = crate::cost::rigid_motion(&m.start, &m.end);
            let t: f32 = rng.random_range(0.0..1.0);
            let Some(d) = clearance(&a, &b, &rigid.position_at_time(t), f32::MAX) else {
                continue;
            };
            if d <= 0.0 {
                continue;
            }
            certified += 1;
            let reach = d / m.travel;
            for k in 0..=40 {
                let s = t - reach + 2.0 * reach * k as f32 / 40.0;
                if !(0.0..=1.0).contains(&s) {
                    continue;
                }
                tested += 1;
                let at = rigid.position_at_time(s);
                if overlapping(&a, &b, &at) {
                    // Only parry's false hits, which a direction overrules, are allowed.
                    let apart = best_separation(&mut rng, &a, &b, &at);
                    assert!(
                        apart > 0.0,
                        "case {case}: clearance {d} at {t}, travel {}, overlap at {s}",
                        m.travel
                    );
                    false_hits += 1;
                }
            }
        }
        assert!(certified > 500 && tested > 10_000, "{certified} {tested}");
        assert!(
            false_hits * 1000 < tested,
            "{false_hits} false hits in {tested}"
        );
    }

    /// Whatever overlap lasts longer than twice the least advance is found, and an overlap
    /// at the end always, checked against the overlap test at 401 times of the step.
    #[test]
    fn a_swept_pair_finds_every_overlap_that_lasts_longer_than_two_spacings() {
        let mut rng = StdRng::seed_from_u64(12);
        let (mut hits, mut long_overlaps) = (0, 0);
        for case in 0..3000 {
            let (a, b) = (probe(&mut rng), probe(&mut rng));
            let start = pose(&mut rng, 0.25);
            // A step that starts apart (a state that passed) and moves up to 30 cm.
            if overlapping(&a, &b, &start) {
                continue;
            }
            let turn = unit(&mut rng).normalize() * rng.random_range(0.0..2.0);
            let end = Pose::from_parts(
                start.translation + 0.3 * unit(&mut rng),
                Rotation::from_scaled_axis(turn) * start.rotation,
            );
            let m = motion(&a, &b, start, end);
            let rigid = crate::cost::rigid_motion(&m.start, &m.end);
            let samples: Vec<bool> = (0..=400)
                .map(|k| overlapping(&a, &b, &rigid.position_at_time(k as f32 / 400.0)))
                .collect();
            let (mut run, mut longest) = (0, 0);
            for &s in &samples {
                run = if s { run + 1 } else { 0 };
                longest = longest.max(run);
            }
            let verdict = swept_overlap(&a, &b, (&Pose::IDENTITY, &start), (&Pose::IDENTITY, &end));
            hits += verdict as usize;
            if longest as f32 / 400.0 > 2.0 / m.spacings {
                long_overlaps += 1;
                assert!(
                    verdict,
                    "case {case}: an overlap over {longest} of 400 samples missed"
                );
            }
            assert!(
                verdict || !samples[400],
                "case {case}: an overlap at the end missed"
            );
        }
        assert!(
            long_overlaps > 250 && hits >= long_overlaps,
            "{hits} {long_overlaps}"
        );
    }

    /// Two URDF boxes (10 cm cubes): the second slides along the first's top face 0.1 mm
    /// above it without overlapping; sunk by 1 cm at the end it overlaps; passing from one
    /// side of the first to the other within a step (apart at both ends) it overlaps.
    #[test]
    fn boxes_sliding_past_and_through_each_other() {
        let cube = || ProbeVolume::new(&SharedShape::cuboid(0.05, 0.05, 0.05));
        let (a, b) = (cube(), cube());
        let at = |x: f32, y: f32, z: f32| Pose::from_translation(Vector::new(x, y, z));
        let swept = |from: Pose, to: Pose| {
            swept_overlap(&a, &b, (&Pose::IDENTITY, &from), (&Pose::IDENTITY, &to))
        };
        assert!(!swept(at(0.0, 0.0, 0.1001), at(0.3, 0.05, 0.1001)));
        assert!(swept(at(0.0, 0.0, 0.1001), at(0.3, 0.05, 0.09)));
        assert!(swept(at(-0.15, 0.0, 0.0), at(0.15, 0.0, 0.0)));
        assert!(!swept(at(-0.15, 0.0, 0.11), at(0.15, 0.0, 0.11)));
    }
}
