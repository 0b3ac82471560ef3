//! Mesh links' collision hulls cut down to a vertex budget.
//!
//! Every kill query against a hull (GJK for self-collision, the swept obstacle cast) scans all
//! its vertices for each support point, and the hulls of real meshes hold 100 to 220 of them:
//! they were most of an arm rollout's time. A hull is replaced by the hull of a subset of its
//! vertices, grown by a ball as large as the farthest vertex left out is from that subset's
//! hull. Distance to a convex set is convex, so every point of the original hull is that close
//! to the subset's hull: the grown shape contains the original (a kill is never missed for
//! it), and sticks out of it by at most that distance (the hull's `error`, reported).

use parry3d::math::Vector;
use parry3d::query::PointQuery;
use parry3d::shape::{ConvexPolyhedron, SharedShape, Triangle};

/// The fewest vertices a budget may leave: a tetrahedron's.
pub const MIN_VERTICES: usize = 4;

/// A hull cut down to a budget.
#[derive(Clone)]
pub struct Simplified {
    /// The subset's hull grown by `cost.error`: it contains the original hull.
    pub shape: SharedShape,
    /// What the cut cost.
    pub cost: HullSimplification,
}

/// What cutting a link's collision hull down to the vertex budget cost.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct HullSimplification {
    /// Vertices of the mesh's hull.
    pub original_vertices: usize,
    /// Vertices kept.
    pub vertices: usize,
    /// How far the collision shape reaches beyond the mesh's hull at most, m (the Hausdorff
    /// distance between the two; the shape contains the hull).
    pub error: f64,
}

/// `hull` with at most `budget` vertices (at least [`MIN_VERTICES`]), or `None` when it has no
/// more than that already or is flat.
///
/// The vertices are chosen greedily: a large tetrahedron first, then, one at a time, the
/// vertex farthest from the hull of those chosen so far. Each choice shrinks the error where
/// it is largest, as a quickhull pass does with its farthest points.
pub fn simplify(hull: &ConvexPolyhedron, budget: usize) -> Option<Simplified> {
    let points = hull.points();
    let budget = budget.max(MIN_VERTICES);
    if points.len() <= budget {
        return None;
    }
    let mut chosen = initial_tetrahedron(points)?;
    let (inner, mut error) = loop {
        let inner = ConvexPolyhedron::from_convex_hull(&subset(points, &chosen))?;
        let (far, error) = farthest(points, &inner);
        if chosen.len() == budget || error <= 0.0 {
            break (inner, error);
        }
        chosen.push(far);
    };
    // f32 rounding of the projections must not leave a vertex outside.
    let extent = inner.local_aabb().half_extents().max_element();
    error += 1e-6 + 1e-5 * extent;
    let cost = HullSimplification {
        original_vertices: points.len(),
        vertices: inner.points().len(),
        error: error as f64,
    };
    Some(Simplified {
        shape: SharedShape::new(parry3d::shape::RoundShape {
            inner_shape: inner,
            border_radius: error,
        }),
        cost,
    })
}

fn subset(points: &[Vector], chosen: &[usize]) -> Vec<Vector> {
    chosen.iter().map(|&i| points[i]).collect()
}

/// The vertex farthest from `inner`, and its distance (0 inside).
fn farthest(points: &[Vector], inner: &ConvexPolyhedron) -> (usize, f32) {
    let boundary = Boundary::new(inner);
    points
        .iter()
        .map(|p| boundary.distance(*p))
        .enumerate()
        .fold(
            (0, 0.0),
            |best, (i, d)| if d > best.1 { (i, d) } else { best },
        )
}

/// A hull's boundary as triangles with outward normals, for exact point distances: parry's
/// GJK projection onto a hull reported 13 mm for a point that was one of its vertices.
struct Boundary {
    triangles: Vec<(Triangle, Vector)>,
}

impl Boundary {
    fn new(hull: &ConvexPolyhedron) -> Self {
        let (vertices, indices) = hull.to_trimesh();
        // The vertices' mean is inside a hull that is not flat.
        let inside = vertices.iter().copied().sum::<Vector>() / vertices.len() as f32;
        let triangles = indices
            .iter()
            .map(|&[a, b, c]| {
                let t = Triangle::new(
                    vertices[a as usize],
                    vertices[b as usize],
                    vertices[c as usize],
                );
                let n = (t.b - t.a).cross(t.c - t.a);
                let outward = if n.dot(t.a - inside) < 0.0 { -n } else { n };
                (t, outward)
            })
            .collect();
        Self { triangles }
    }

    /// Distance from `p` to the hull: 0 behind every face, else the distance to the nearest
    /// face (an outside point's nearest point of a convex set is on its boundary).
    fn distance(&self, p: Vector) -> f32 {
        if self.triangles.iter().all(|(t, n)| n.dot(p - t.a) <= 0.0) {
            return 0.0;
        }
        self.triangles
            .iter()
            .map(|(t, _)| t.distance_to_local_point(p, true))
            .fold(f32::INFINITY, f32::min)
    }
}

/// Four vertices spanning a large volume: the farthest from the centroid, the farthest from
/// it, the farthest from their line, the farthest from their plane. `None` for a flat hull.
fn initial_tetrahedron(points: &[Vector]) -> Option<Vec<usize>> {
    let centroid = points.iter().copied().sum::<Vector>() / points.len() as f32;
    let argmax = |score: &dyn Fn(Vector) -> f32| {
        (0..points.len())
            .max_by(|&a, &b| score(points[a]).total_cmp(&score(points[b])))
            .unwrap_or(0)
    };
    let a = argmax(&|p| p.distance_squared(centroid));
    let b = argmax(&|p| p.distance_squared(points[a]));
    let ab = points[b] - points[a];
    let c = argmax(&|p| ab.cross(p - points[a]).length_squared());
    let normal = ab.cross(points[c] - points[a]);
    let d = argmax(&|p| normal.dot(p - points[a]).abs());
    let size = ab.length();
    let height = normal.dot(points[d] - points[a]).abs() / normal.length().max(f32::MIN_POSITIVE);
    // A flat hull, or one with a NaN vertex.
    if height.is_nan() || height <= 1e-4 * size {
        return None;
    }
    Some(vec![a, b, c, d])
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::shape::SupportMap;
    use rand::{Rng, SeedableRng};

    /// Support function `max_p d.p` of a shape.
    fn support(shape: &dyn SupportMap, d: Vector) -> f32 {
        shape.local_support_point(d).dot(d)
    }

    /// A convex set contains another where its support function is at least the other's in
    /// every direction, and their Hausdorff distance is the largest difference: both are
    /// checked on directions drawn at random, independently of the distances the
    /// simplification computed.
    #[test]
    fn the_simplified_hull_contains_the_original_and_reaches_no_farther_than_its_error() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for case in 0..20 {
            // A random point cloud inside an ellipsoid with axes from 2 cm to 30 cm.
            let axes = Vector::new(
                rng.random_range(0.02..0.3),
                rng.random_range(0.02..0.3),
                rng.random_range(0.02..0.3),
            );
            let cloud: Vec<Vector> = (0..400)
                .map(|_| {
                    loop {
                        let u = Vector::new(
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                        );
                        if u.length() <= 1.0 {
                            break u * axes;
                        }
                    }
                })
                .collect();
            let original = ConvexPolyhedron::from_convex_hull(&cloud).unwrap();
            let budget = rng.random_range(4..40);
            let simplified = simplify(&original, budget).unwrap();
            assert!(simplified.cost.vertices <= budget, "case {case}");
            let round = simplified.shape.as_round_convex_polyhedron().unwrap();
            let mut reach: f32 = 0.0;
            for _ in 0..20_000 {
                let d = Vector::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .normalize();
                let (outer, inner) = (support(round, d), support(&original, d));
                assert!(
                    outer >= inner,
                    "case {case}: the original sticks out along {d}"
                );
                reach = reach.max(outer - inner);
            }
            assert!(
                reach <= simplified.cost.error as f32 * (1.0 + 1e-4),
                "case {case}: {reach} beyond the original, error {}",
                simplified.cost.error as f32
            );
            // Along a direction in a kept vertex's normal cone both hulls reach that vertex,
            // and the grown one the radius beyond it: the error is no larger than needed.
            assert!(
                reach >= simplified.cost.error as f32 * 0.999,
                "case {case}: {reach}"
            );
        }
    }

    #[test]
    fn a_hull_within_its_budget_or_flat_is_left_alone() {
        let cube: Vec<Vector> = (0..8)
            .map(|i| Vector::new((i & 1) as f32, (i >> 1 & 1) as f32, (i >> 2 & 1) as f32))
            .collect();
        let hull = ConvexPolyhedron::from_convex_hull(&cube).unwrap();
        assert!(simplify(&hull, 8).is_none());
        // Seven of the cube's corners: the one left out is 1/sqrt(3) beyond the face the
        // other three around it span.
        let seven = simplify(&hull, 7).unwrap();
        assert_eq!(seven.cost.vertices, 7);
        assert!(
            (seven.cost.error - 1.0 / 3f64.sqrt()).abs() < 1e-4,
            "{}",
            seven.cost.error
        );
        let flat: Vec<Vector> = (0..40)
            .map(|i| {
                let a = i as f32 * 0.157;
                Vector::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let disc = ConvexPolyhedron::from_convex_hull(&flat);
        assert!(disc.is_none_or(|d| simplify(&d, 8).is_none()));
    }
}
