//! Joint-space dynamics of a tree of rigid links, stepped linearly implicitly in the
//! velocities.
//!
//! A torque-driven arm's step solves
//!
//! `(M + dt D + dt B) dv = dt (tau - b(q, v) - D v)`,
//!
//! `M(q)` the joint-space inertia (composite rigid bodies), `b` the bias forces (Coriolis,
//! centrifugal, gyroscopic and gravity: recursive Newton-Euler with no joint acceleration),
//! `D` the joints' viscous damping and `B = db/dv` the bias forces' velocity Jacobian
//! (Newton-Euler's tangent pass, one column per joint). An explicit step (`B` left out) is
//! unstable once `dt |omega|` nears 1: a light wrist driven by noisy torques spins up and the
//! gyroscopic terms blow up within a few steps. The linearised implicit step stays bounded,
//! as Rapier's pipeline (which makes the Coriolis terms semi-implicit) does. Damping is
//! implicit the same way: the step is `M (v' - v) / dt = tau - b - B (v' - v) - D v'`.
//!
//! Every spatial quantity is in world axes about the world origin (angular part first), so the
//! passes need no joint-to-joint transforms: the links' world poses, which the step places
//! anyway, are all the geometry they read. The cost is one Newton-Euler pass, one tangent pass
//! per joint over that joint's subtree, and a dense solve of the joints' system (7 x 7 for an
//! arm): a few microseconds, against Rapier's two `J^T M J` products per link and factorisation.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use parry3d::math::Pose;

/// A moving joint: a hinge or a slider between a link and its parent.
#[derive(Clone, Debug)]
pub struct Joint {
    /// The joint axis in the child link's frame.
    pub axis: Vector3<f64>,
    /// A point of the axis in the child link's frame.
    pub anchor: Vector3<f64>,
    /// A slider (else a hinge).
    pub prismatic: bool,
    /// Viscous damping, N m s/rad (N s/m on a slider).
    pub damping: f64,
    /// Index of the joint's coordinate in the generalised velocities and forces.
    pub coordinate: usize,
    /// A mimic joint: the coordinate of the joint it follows and the multiplier
    /// (`qd = multiplier qd_leader`). Its own coordinate's velocity must already follow so;
    /// the step keeps it so, solving in the leaders' coordinates alone.
    pub follows: Option<(usize, f64)>,
}

/// One rigid link of the tree.
#[derive(Clone, Debug)]
pub struct Link {
    /// The parent link (an earlier index); `None` for a root fixed to the world.
    pub parent: Option<usize>,
    /// `None`: rigidly attached to its parent (a fixed or a locked joint).
    pub joint: Option<Joint>,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the link's frame.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in the link's frame.
    pub inertia: Matrix3<f64>,
}

type V6 = Vector6<f64>;
type M6 = Matrix6<f64>;

/// The per-body quantities of one step, kept between calls to avoid allocating. A body is a
/// link with a moving joint together with the links rigidly attached below it: they share its
/// motion, and their inertias simply add (a fixed link's force, `I a + v x* I v`, is linear in
/// `I`), so the passes run over the joints alone.
#[derive(Clone, Debug, Default)]
struct Workspace {
    /// Motion subspace, velocity, the joint's share of it, Newton-Euler acceleration, rigid
    /// inertia and momentum, composite inertia, and force (the subtree's, once accumulated).
    motion: Vec<V6>,
    velocity: Vec<V6>,
    joint_velocity: Vec<V6>,
    acceleration: Vec<V6>,
    inertia: Vec<M6>,
    momentum: Vec<V6>,
    composite: Vec<M6>,
    force: Vec<V6>,
    /// Tangent pass.
    d_velocity: Vec<V6>,
    d_acceleration: Vec<V6>,
    d_force: Vec<V6>,
    /// The joints' system `M + dt D + dt B`, row-major; `M + dt D` alone, should the full
    /// system be singular; the right-hand side and the solution.
    system: Vec<f64>,
    plain: Vec<f64>,
    rhs: Vec<f64>,
    solution: Vec<f64>,
}

/// A tree of links whose topology and mass properties are fixed; poses and velocities are
/// given per step.
#[derive(Clone, Debug)]
pub struct Tree {
    links: Vec<Link>,
    /// By link: the body it moves with (`None`: it never moves).
    host: Vec<Option<usize>>,
    /// By body (row of the system): its joint's link, the parent body, the joint's
    /// coordinate and damping.
    joints: Vec<usize>,
    parent: Vec<Option<usize>>,
    coordinate: Vec<usize>,
    damping: Vec<f64>,
    /// By body: the bodies of its subtree in order (itself first), and the bodies above it.
    subtree: Vec<Vec<usize>>,
    above: Vec<Vec<usize>>,
    work: Workspace,
    /// With mimic joints: the system reduced to the leaders' coordinates.
    reduced: Option<Reduction>,
}

/// The coordinates of a tree with mimic joints: each body's velocity is a multiple of one
/// independent coordinate's (`G`, with one non-zero per row), and the step solves
/// `G^T (M + dt B) G x = G^T rhs`.
#[derive(Clone, Debug)]
struct Reduction {
    /// By body: its independent coordinate (an index of the reduced system) and multiplier.
    of: Vec<usize>,
    multiplier: Vec<f64>,
    size: usize,
    system: Vec<f64>,
    plain: Vec<f64>,
    rhs: Vec<f64>,
    solution: Vec<f64>,
}

fn angular(v: &V6) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

fn linear(v: &V6) -> Vector3<f64> {
    Vector3::new(v[3], v[4], v[5])
}

fn spatial(angular: Vector3<f64>, linear: Vector3<f64>) -> V6 {
    V6::new(
        angular.x, angular.y, angular.z, linear.x, linear.y, linear.z,
    )
}

/// `v x m`: the rate of change of motion vector `m` moving with velocity `v`.
fn cross_motion(v: &V6, m: &V6) -> V6 {
    let (w, o) = (angular(v), linear(v));
    let (mw, mo) = (angular(m), linear(m));
    spatial(w.cross(&mw), w.cross(&mo) + o.cross(&mw))
}

/// `v x* f`: the rate of change of force vector `f` moving with velocity `v`.
fn cross_force(v: &V6, f: &V6) -> V6 {
    let (w, o) = (angular(v), linear(v));
    let (n, f) = (angular(f), linear(f));
    spatial(w.cross(&n) + o.cross(&f), w.cross(&f))
}

fn skew(c: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -c.z, c.y, c.z, 0.0, -c.x, -c.y, c.x, 0.0)
}

/// The spatial inertia about the world origin of a body of mass `m` whose centre of mass is
/// at `c` with rotational inertia `ic` about it (both in world axes).
fn rigid_inertia(m: f64, c: &Vector3<f64>, ic: &Matrix3<f64>) -> M6 {
    let cx = skew(c);
    let mut out = M6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(ic - m * cx * cx));
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(m * cx));
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-m * cx));
    out.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(Matrix3::identity() * m));
    out
}

fn rotation(pose: &Pose) -> Matrix3<f64> {
    let m = parry3d::math::Matrix::from_quat(pose.rotation);
    let col = |c: parry3d::math::Vector| Vector3::new(c.x as f64, c.y as f64, c.z as f64);
    Matrix3::from_columns(&[col(m.x_axis), col(m.y_axis), col(m.z_axis)])
}

fn translation(pose: &Pose) -> Vector3<f64> {
    let t = pose.translation;
    Vector3::new(t.x as f64, t.y as f64, t.z as f64)
}

/// Pivots below this fraction of the system's largest entry make it singular: beyond
/// `1e12` the condition leaves no digit of the solution in f64.
const SINGULAR_PIVOT: f64 = 1e-12;

/// Solves `a x = b` in place (`a` row-major `n x n`, `x` into `b`) by Gaussian elimination
/// with partial pivoting; `false` when a pivot is below [`SINGULAR_PIVOT`] of the largest
/// entry or the result is not finite.
fn solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if !scale.is_finite() {
        return false;
    }
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))
            .unwrap_or(col);
        if a[pivot * n + col].abs() <= SINGULAR_PIVOT * scale || !a[pivot * n + col].is_finite() {
            return false;
        }
        if pivot != col {
            for k in 0..n {
                a.swap(pivot * n + k, col * n + k);
            }
            b.swap(pivot, col);
        }
        let p = a[col * n + col];
        for row in col + 1..n {
            let f = a[row * n + col] / p;
            for k in col..n {
                a[row * n + k] -= f * a[col * n + k];
            }
            b[row] -= f * b[col];
        }
    }
    for col in (0..n).rev() {
        let tail: f64 = (col + 1..n).map(|k| a[col * n + k] * b[k]).sum();
        b[col] = (b[col] - tail) / a[col * n + col];
    }
    b.iter().all(|x| x.is_finite())
}

/// Solves the linearly implicit system (`implicit`, `n x n`) for `rhs` into `solution`;
/// where it is singular, the explicit one (`explicit`, the mass matrix and damping alone);
/// where that is singular too (a joint that moves no inertia), NaN: there is no
/// acceleration to give, and the replica diverges, counted so.
fn implicit_or_explicit(
    implicit: &mut [f64],
    explicit: &mut [f64],
    rhs: &[f64],
    solution: &mut [f64],
    n: usize,
) {
    solution.copy_from_slice(rhs);
    if solve(implicit, solution, n) {
        return;
    }
    solution.copy_from_slice(rhs);
    if !solve(explicit, solution, n) {
        solution.fill(f64::NAN);
    }
}

impl Tree {
    /// A tree of `links`, each after its parent.
    ///
    /// # Panics
    /// If a link's parent is not an earlier link, or a mimic joint follows a coordinate that
    /// no joint of the tree has (topology errors of the caller's).
    pub fn new(links: Vec<Link>) -> Self {
        let mut host: Vec<Option<usize>> = Vec::with_capacity(links.len());
        let mut joints = Vec::new();
        let mut parent = Vec::new();
        for (i, l) in links.iter().enumerate() {
            let above = l.parent.and_then(|p| {
                assert!(p < i, "link {i}'s parent {p} comes after it");
                host[p]
            });
            if l.joint.is_some() {
                host.push(Some(joints.len()));
                joints.push(i);
                parent.push(above);
            } else {
                host.push(above);
            }
        }
        let m = joints.len();
        let ancestors = |mut b: usize| {
            let mut up = Vec::new();
            while let Some(p) = parent[b] {
                up.push(p);
                b = p;
            }
            up
        };
        let above: Vec<Vec<usize>> = (0..m).map(ancestors).collect();
        let subtree = (0..m)
            .map(|b| {
                (b..m)
                    .filter(|&c| c == b || above[c].contains(&b))
                    .collect()
            })
            .collect();
        let joint = |&i: &usize| links[i].joint.as_ref().expect("a joint link");
        let coordinate: Vec<usize> = joints.iter().map(|i| joint(i).coordinate).collect();
        let damping = joints.iter().map(|i| joint(i).damping).collect();
        let zeros = || vec![V6::zeros(); m];
        let work = Workspace {
            motion: zeros(),
            velocity: zeros(),
            joint_velocity: zeros(),
            acceleration: zeros(),
            inertia: vec![M6::zeros(); m],
            momentum: zeros(),
            composite: vec![M6::zeros(); m],
            force: zeros(),
            d_velocity: zeros(),
            d_acceleration: zeros(),
            d_force: zeros(),
            system: vec![0.0; m * m],
            plain: vec![0.0; m * m],
            rhs: vec![0.0; m],
            solution: vec![0.0; m],
        };
        let follows: Vec<Option<(usize, f64)>> = joints.iter().map(|i| joint(i).follows).collect();
        let reduced = follows.iter().any(Option::is_some).then(|| {
            let leaders: Vec<usize> = (0..m).filter(|&b| follows[b].is_none()).collect();
            let index_of = |c: usize| {
                leaders
                    .iter()
                    .position(|&b| coordinate[b] == c)
                    .expect("a mimic joint follows a joint of the tree")
            };
            let (of, multiplier) = (0..m)
                .map(|b| match follows[b] {
                    None => (index_of(coordinate[b]), 1.0),
                    Some((c, a)) => (index_of(c), a),
                })
                .unzip();
            let size = leaders.len();
            Reduction {
                of,
                multiplier,
                size,
                system: vec![0.0; size * size],
                plain: vec![0.0; size * size],
                rhs: vec![0.0; size],
                solution: vec![0.0; size],
            }
        });
        Self {
            links,
            host,
            joints,
            parent,
            coordinate,
            damping,
            subtree,
            above,
            work,
            reduced,
        }
    }

    /// Whether a mimic joint follows one of `links`' coordinates that no joint of the tree
    /// has (then [`Tree::new`] would panic).
    pub fn follows_outside(links: &[Link]) -> bool {
        let coordinates: Vec<usize> = links
            .iter()
            .filter_map(|l| l.joint.as_ref())
            .filter(|j| j.follows.is_none())
            .map(|j| j.coordinate)
            .collect();
        links
            .iter()
            .filter_map(|l| l.joint.as_ref()?.follows)
            .any(|(c, _)| !coordinates.contains(&c))
    }

    /// The change of the joint velocities over one step of `dt` from link poses `poses`
    /// (world frame, by link) and generalised velocities `qd`, under generalised forces `tau`
    /// (both by coordinate) and `gravity`. Written to `dv` by coordinate; coordinates of no
    /// moving joint of the tree are left alone. Should the linearised implicit system be
    /// singular, the step is explicit in the bias forces; should the mass matrix be singular
    /// too, `dv` is NaN (the caller's replica diverges).
    pub fn velocity_change(
        &mut self,
        poses: &[Pose],
        qd: &[f64],
        tau: &[f64],
        gravity: &Vector3<f64>,
        dt: f64,
        dv: &mut [f64],
    ) {
        self.newton_euler(poses, qd, gravity);
        let w = &mut self.work;
        let m = self.joints.len();
        // Composite rigid bodies: M[r][k] = S_r . Ic_k S_k for body k in body r's subtree.
        for k in 0..m {
            let f = w.composite[k] * w.motion[k];
            w.system[k * m + k] = w.motion[k].dot(&f) + dt * self.damping[k];
            for &r in &self.above[k] {
                let value = w.motion[r].dot(&f);
                w.system[r * m + k] = value;
                w.system[k * m + r] = value;
            }
            let c = self.coordinate[k];
            w.rhs[k] = dt * (tau[c] - w.motion[k].dot(&w.force[k]) - self.damping[k] * qd[c]);
        }
        w.plain.copy_from_slice(&w.system);
        for k in 0..m {
            self.add_bias_jacobian_column(k, dt);
        }
        let w = &mut self.work;
        if let Some(r) = &mut self.reduced {
            // G^T A G and G^T rhs, G one multiplier per row.
            let n = r.size;
            r.system.fill(0.0);
            r.plain.fill(0.0);
            r.rhs.fill(0.0);
            for k in 0..m {
                let (rk, ak) = (r.of[k], r.multiplier[k]);
                r.rhs[rk] += ak * w.rhs[k];
                for l in 0..m {
                    let (rl, al) = (r.of[l], r.multiplier[l]);
                    r.system[rk * n + rl] += ak * al * w.system[k * m + l];
                    r.plain[rk * n + rl] += ak * al * w.plain[k * m + l];
                }
            }
            implicit_or_explicit(&mut r.system, &mut r.plain, &r.rhs, &mut r.solution, n);
            for k in 0..m {
                dv[self.coordinate[k]] = r.multiplier[k] * r.solution[r.of[k]];
            }
            return;
        }
        implicit_or_explicit(&mut w.system, &mut w.plain, &w.rhs, &mut w.solution, m);
        for k in 0..m {
            dv[self.coordinate[k]] = w.solution[k];
        }
    }

    /// Recursive Newton-Euler with no joint acceleration: each body's velocity, its rigid and
    /// composite inertia, and the force its subtree needs (the bias forces, once projected on
    /// the joints). A fixed base accelerating at `-g` stands for gravity.
    fn newton_euler(&mut self, poses: &[Pose], qd: &[f64], gravity: &Vector3<f64>) {
        let w = &mut self.work;
        w.inertia.fill(M6::zeros());
        for (i, link) in self.links.iter().enumerate() {
            let Some(b) = self.host[i] else { continue };
            let r = rotation(&poses[i]);
            let p = translation(&poses[i]);
            w.inertia[b] += rigid_inertia(
                link.mass,
                &(r * link.com + p),
                &(r * link.inertia * r.transpose()),
            );
            if let Some(j) = &link.joint {
                let axis = r * j.axis;
                w.motion[b] = if j.prismatic {
                    spatial(Vector3::zeros(), axis)
                } else {
                    spatial(axis, (r * j.anchor + p).cross(&axis))
                };
            }
        }
        let base = spatial(Vector3::zeros(), -gravity);
        for b in 0..self.joints.len() {
            let parent = self.parent[b];
            let parent_velocity = parent.map_or_else(V6::zeros, |p| w.velocity[p]);
            let parent_acceleration = parent.map_or(base, |p| w.acceleration[p]);
            let joint_velocity = w.motion[b] * qd[self.coordinate[b]];
            let velocity = parent_velocity + joint_velocity;
            let acceleration = parent_acceleration + cross_motion(&velocity, &joint_velocity);
            let inertia = &w.inertia[b];
            let momentum = inertia * velocity;
            w.force[b] = inertia * acceleration + cross_force(&velocity, &momentum);
            w.velocity[b] = velocity;
            w.joint_velocity[b] = joint_velocity;
            w.acceleration[b] = acceleration;
            w.momentum[b] = momentum;
            w.composite[b] = *inertia;
        }
        for b in (0..self.joints.len()).rev() {
            if let Some(p) = self.parent[b] {
                let (f, c) = (w.force[b], w.composite[b]);
                w.force[p] += f;
                w.composite[p] += c;
            }
        }
    }

    /// Adds `dt` times column `k` of `B = db/dv` to the system: Newton-Euler's tangent pass
    /// along a unit velocity of joint `k`, which moves only that joint's subtree.
    fn add_bias_jacobian_column(&mut self, k: usize, dt: f64) {
        let w = &mut self.work;
        let m = self.joints.len();
        for &b in &self.subtree[k] {
            let (d_velocity, d_acceleration) = if b == k {
                let s = w.motion[b];
                (s, cross_motion(&w.velocity[b], &s))
            } else {
                let p = self.parent[b].expect("a body below the subtree's top has a parent");
                let d_velocity = w.d_velocity[p];
                (
                    d_velocity,
                    w.d_acceleration[p] + cross_motion(&d_velocity, &w.joint_velocity[b]),
                )
            };
            let inertia = &w.inertia[b];
            w.d_force[b] = inertia * d_acceleration
                + cross_force(&d_velocity, &w.momentum[b])
                + cross_force(&w.velocity[b], &(inertia * d_velocity));
            w.d_velocity[b] = d_velocity;
            w.d_acceleration[b] = d_acceleration;
        }
        for &b in self.subtree[k].iter().skip(1).rev() {
            let p = self.parent[b].expect("a body below the subtree's top has a parent");
            let f = w.d_force[b];
            w.d_force[p] += f;
        }
        // Rows in the subtree see their own subtree's force; rows above see all of it.
        for &r in &self.subtree[k] {
            w.system[r * m + k] += dt * w.motion[r].dot(&w.d_force[r]);
        }
        let total = w.d_force[k];
        for &r in &self.above[k] {
            w.system[r * m + k] += dt * w.motion[r].dot(&total);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    /// The fixed base of the test trees.
    fn base() -> Link {
        Link {
            parent: None,
            joint: None,
            mass: 1.0,
            com: Vector3::zeros(),
            inertia: Matrix3::identity(),
        }
    }

    /// A point mass `mass` at distance `length` along x from a hinge about z at the origin of
    /// the link's frame.
    fn point_link(parent: usize, coordinate: usize, mass: f64, length: f64) -> Link {
        Link {
            parent: Some(parent),
            joint: Some(Joint {
                axis: Vector3::z(),
                anchor: Vector3::zeros(),
                prismatic: false,
                damping: 0.0,
                coordinate,
                follows: None,
            }),
            mass,
            com: Vector3::new(length, 0.0, 0.0),
            inertia: Matrix3::zeros(),
        }
    }

    /// A planar two-link arm about z with point masses `m1`, `m2` at the ends of links `l1`,
    /// `l2`, at joint angles `q`: link poses for the tree (each link's frame at its joint, x
    /// along the link).
    fn two_link(m: [f64; 2], l: [f64; 2], q: [f64; 2]) -> (Tree, Vec<Pose>) {
        let tree = Tree::new(vec![
            base(),
            point_link(0, 0, m[0], l[0]),
            point_link(1, 1, m[1], l[1]),
        ]);
        let rot = |a: f64| parry3d::math::Rotation::from_rotation_z(a as f32);
        let elbow =
            parry3d::math::Vector::new((l[0] * q[0].cos()) as f32, (l[0] * q[0].sin()) as f32, 0.0);
        let poses = vec![
            Pose::IDENTITY,
            Pose::from_parts(parry3d::math::Vector::ZERO, rot(q[0])),
            Pose::from_parts(elbow, rot(q[0] + q[1])),
        ];
        (tree, poses)
    }

    /// The textbook planar two-link arm: `M(q)`, the bias `b(q, v)` (Coriolis and
    /// centrifugal, no gravity) and `B = db/dv`.
    fn two_link_closed_form(
        m: [f64; 2],
        l: [f64; 2],
        q: [f64; 2],
        v: [f64; 2],
    ) -> (Matrix2<f64>, Vector2<f64>, Matrix2<f64>) {
        let (c2, s2) = (q[1].cos(), q[1].sin());
        let h = m[1] * l[0] * l[1];
        let m11 = m[0] * l[0] * l[0] + m[1] * (l[0] * l[0] + l[1] * l[1]) + 2.0 * h * c2;
        let m12 = m[1] * l[1] * l[1] + h * c2;
        let m22 = m[1] * l[1] * l[1];
        let mass = Matrix2::new(m11, m12, m12, m22);
        let bias = Vector2::new(
            -h * s2 * (2.0 * v[0] * v[1] + v[1] * v[1]),
            h * s2 * v[0] * v[0],
        );
        let jacobian = Matrix2::new(
            -h * s2 * 2.0 * v[1],
            -h * s2 * (2.0 * v[0] + 2.0 * v[1]),
            h * s2 * 2.0 * v[0],
            0.0,
        );
        (mass, bias, jacobian)
    }

    /// The step solves `(M + dt B) dv = dt (tau - b)` with the closed forms' `M`, `b` and `B`
    /// (poses in f32: about 1e-7 relative).
    #[test]
    fn the_step_is_the_two_link_arms_linearised_implicit_euler() {
        let (m, l) = ([1.3, 0.7], [0.6, 0.45]);
        for (q, v, dt) in [
            ([0.3, 1.1], [0.0, 0.0], 1e-3),
            ([-0.7, 2.0], [2.5, -4.0], 1e-3),
            ([1.9, -0.4], [15.0, 30.0], 0.02),
        ] {
            let (mut tree, poses) = two_link(m, l, q);
            let tau = [0.8, -0.3];
            let mut dv = [0.0; 2];
            tree.velocity_change(&poses, &v, &tau, &Vector3::zeros(), dt, &mut dv);
            let (mass, bias, jacobian) = two_link_closed_form(m, l, q, v);
            let want = (mass + jacobian * dt)
                .lu()
                .solve(&((Vector2::from(tau) - bias) * dt))
                .unwrap();
            for i in 0..2 {
                assert!(
                    (dv[i] - want[i]).abs() < 1e-5 * want.amax(),
                    "q {q:?} v {v:?}: {dv:?} vs {want}"
                );
            }
        }
    }

    /// A mimic joint: the two-link arm's elbow following its shoulder (`qd2 = a qd1`). The
    /// step solves the reduced system `G^T (M + dt B) G x = G^T dt (tau - b)`, `G = (1, a)`,
    /// from the closed forms, and the elbow's velocity change is `a x`.
    #[test]
    fn a_mimic_joint_moves_with_its_leaders_coordinate() {
        let (m, l, a) = ([1.3, 0.7], [0.6, 0.45], -0.6);
        for (q, v1, dt) in [([0.3, 1.1], 0.0, 1e-3), ([-0.7, 2.0], 2.5, 0.02)] {
            let (_, poses) = two_link(m, l, q);
            let mut elbow = point_link(1, 1, m[1], l[1]);
            if let Some(j) = &mut elbow.joint {
                j.follows = Some((0, a));
            }
            let mut tree = Tree::new(vec![base(), point_link(0, 0, m[0], l[0]), elbow]);
            let v = [v1, a * v1];
            let tau = [0.8, 0.0];
            let mut dv = [0.0; 2];
            tree.velocity_change(&poses, &v, &tau, &Vector3::zeros(), dt, &mut dv);
            let (mass, bias, jacobian) = two_link_closed_form(m, l, q, v);
            let g = Vector2::new(1.0, a);
            let lhs = g.dot(&((mass + jacobian * dt) * g));
            let rhs = g.dot(&((Vector2::from(tau) - bias) * dt));
            let want = rhs / lhs;
            assert!(
                (dv[0] - want).abs() < 1e-5 * want.abs().max(1e-3),
                "{dv:?} vs {want}"
            );
            assert!((dv[1] - a * dv[0]).abs() < 1e-12, "{dv:?}");
        }
    }

    /// A joint that moves no inertia (the second link's point mass on its own hinge's axis)
    /// makes the mass matrix singular: the step has no acceleration to give, and says so
    /// with NaN instead of a finite guess. With the mass off the axis the step is finite.
    #[test]
    fn a_singular_mass_matrix_gives_no_velocity_change() {
        for (length, singular) in [(0.0, true), (0.3, false)] {
            let (mut tree, poses) = two_link([1.0, 0.5], [0.6, length], [0.4, 0.2]);
            let mut dv = [0.0; 2];
            tree.velocity_change(
                &poses,
                &[0.1, 0.2],
                &[0.5, 0.1],
                &Vector3::zeros(),
                0.01,
                &mut dv,
            );
            assert_eq!(
                dv.iter().any(|x| x.is_nan()),
                singular,
                "length {length}: {dv:?}"
            );
            assert!(singular || dv.iter().all(|x| x.is_finite()), "{dv:?}");
        }
    }

    /// A point mass `m` at distance `l` from a hinge about z, at rest under gravity along -y
    /// with a torque on top: `qdd = -g cos(q) / l + tau / (m l^2)`.
    #[test]
    fn a_point_pendulum_accelerates_as_theory() {
        let (m, l, g) = (2.0, 0.5, 9.81);
        let mut tree = Tree::new(vec![base(), point_link(0, 0, m, l)]);
        for q in [0.0f64, 0.4, -1.2] {
            let pose = Pose::from_rotation(parry3d::math::Rotation::from_rotation_z(q as f32));
            let (tau, dt) = (0.3, 1e-3);
            let mut dv = [0.0];
            tree.velocity_change(
                &[Pose::IDENTITY, pose],
                &[0.0],
                &[tau],
                &Vector3::new(0.0, -g, 0.0),
                dt,
                &mut dv,
            );
            let want = -g * q.cos() / l + tau / (m * l * l);
            assert!(
                (dv[0] / dt - want).abs() < 1e-5 * want.abs().max(1.0),
                "{q}: {dv:?} vs {want}"
            );
        }
    }
}
