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
//! (analytically, from quantities Newton-Euler accumulates anyway). An explicit step (`B` left out) is
//! unstable once `dt |omega|` nears 1: a light wrist driven by noisy torques spins up and the
//! gyroscopic terms blow up within a few steps. The linearised implicit step stays bounded,
//! as Rapier's pipeline (which makes the Coriolis terms semi-implicit) does. Damping is
//! implicit the same way: the step is `M (v' - v) / dt = tau - b - B (v' - v) - D v'`.
//!
//! Every spatial quantity is in world axes about the world origin (angular part first), so the
//! passes need no joint-to-joint transforms: the links' world poses, which the step places
//! anyway, are all the geometry they read. The cost is one Newton-Euler pass, a few dot
//! products per pair of joints on one path (the mass matrix and `B`), and a dense solve of the
//! joints' system (7 x 7 for an arm): a few microseconds, against Rapier's two `J^T M J`
//! products per link and factorisation.
//!
//! `B` without a tangent pass per joint: along a unit velocity of joint `k` every body `b` of
//! its subtree gains velocity `S_k` and acceleration `2 v_k x S_k - v_b x S_k`, so the
//! change of the force of the subtree of a body `r` below `k` is
//! `Ic_r (2 v_k x S_k) + Yc_r S_k + S_k x* Hc_r`, with `Ic`, `Hc` and `Yc` the composite
//! inertia, momentum and inertia rate (`Y = v x* I - I v x`, symmetric) of `r`'s subtree.
//! Its row is `S_r` dotted with that: `(Ic_r S_r).(2 v_k x S_k) + (Yc_r S_r - S_r x* Hc_r).S_k`
//! (as `S_r . (S_k x* f) = -S_k . (S_r x* f)`), two dot products once both brackets are known
//! per body.
//! Rows above `k` see the whole subtree's change. (The derivation is the one of the analytical
//! derivatives of recursive Newton-Euler; the unit tests check `B` against central
//! differences of the bias, which are exact for a bias quadratic in the velocities.)

use super::spatial::{Inertia, InertiaRate, V6, cross_force, cross_motion, spatial};
use nalgebra::{Matrix3, Vector3};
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

/// The per-body quantities of one step, kept between calls to avoid allocating. A body is a
/// link with a moving joint together with the links rigidly attached below it: they share its
/// motion, and their inertias simply add (a fixed link's force, `I a + v x* I v`, is linear in
/// `I`), so the passes run over the joints alone.
#[derive(Clone, Debug, Default)]
struct Workspace {
    /// Motion subspace, velocity and Newton-Euler acceleration; rigid inertia, then the
    /// subtree's (composite) inertia, momentum, inertia rate `v x* I - I v x` and force.
    motion: Vec<V6>,
    velocity: Vec<V6>,
    acceleration: Vec<V6>,
    inertia: Vec<Inertia>,
    composite: Vec<Inertia>,
    momentum: Vec<V6>,
    inertia_rate: Vec<InertiaRate>,
    force: Vec<V6>,
    /// `Ic_r S_r` and `Yc_r S_r - S_r x* Hc_r` by body, and their sums by unit, each member's
    /// weighted by its multiplier.
    composite_motion: Vec<V6>,
    rate_motion: Vec<V6>,
    unit_composite: Vec<V6>,
    unit_rate: Vec<V6>,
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
    /// By body: the bodies above it.
    above: Vec<Vec<usize>>,
    /// By body: its independent coordinate (a row of the system) and multiplier. Without
    /// mimic joints each body is its own row with multiplier 1; a mimic joint's body moves
    /// with a multiple of its leader's (`G`, one non-zero per row), and the system is the
    /// one reduced to the leaders, `G^T (M + dt D + dt B) G x = G^T rhs`, written directly.
    row: Vec<usize>,
    multiplier: Vec<f64>,
    /// Rows of the system.
    size: usize,
    /// Bodies grouped by row and parent (a mimic joint's follower beside its leader, as the
    /// Panda's fingers): they share the bodies above them, and siblings do not couple, so
    /// their contributions to the rows above are summed before the dot products.
    units: Vec<Unit>,
    /// By body: the sources of the rows strictly below it or at it (see [`Source`]).
    below: Vec<Vec<Source>>,
    work: Workspace,
}

/// Bodies of one row with one parent.
#[derive(Clone, Debug)]
struct Unit {
    members: Vec<usize>,
    /// A member whose ancestors these are (the same for each).
    first: usize,
}

/// Where one row of a column of `B` below its joint comes from: a whole unit (all its
/// members in the column's subtree) or one body (the column's own, in a unit of siblings).
#[derive(Clone, Copy, Debug)]
enum Source {
    Unit(usize),
    Body(usize),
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
    // The sizes of arms, spelled out so that the compiler unrolls the elimination for them.
    match n {
        6 => eliminate(a, b, 6),
        7 => eliminate(a, b, 7),
        8 => eliminate(a, b, 8),
        _ => eliminate(a, b, n),
    }
}

#[inline(always)]
fn eliminate(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    let (a, b) = (&mut a[..n * n], &mut b[..n]);
    let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if !scale.is_finite() {
        return false;
    }
    for col in 0..n {
        let mut pivot = col;
        for row in col + 1..n {
            if a[row * n + col].abs() > a[pivot * n + col].abs() {
                pivot = row;
            }
        }
        if a[pivot * n + col].abs() <= SINGULAR_PIVOT * scale || !a[pivot * n + col].is_finite() {
            return false;
        }
        if pivot != col {
            let (upper, lower) = a.split_at_mut(pivot * n);
            upper[col * n..(col + 1) * n].swap_with_slice(&mut lower[..n]);
            b.swap(pivot, col);
        }
        let (done, below) = a.split_at_mut((col + 1) * n);
        let top = &done[col * n + col..];
        let inverse = 1.0 / top[0];
        for (i, row) in below.chunks_exact_mut(n).enumerate() {
            let f = row[col] * inverse;
            if f != 0.0 {
                for (x, t) in row[col..].iter_mut().zip(top) {
                    *x -= f * t;
                }
                b[col + 1 + i] -= f * b[col];
            }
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
        let subtree: Vec<Vec<usize>> = (0..m)
            .map(|b| {
                (b..m)
                    .filter(|&c| c == b || above[c].contains(&b))
                    .collect()
            })
            .collect();
        let joint = |&i: &usize| links[i].joint.as_ref().expect("a joint link");
        let coordinate: Vec<usize> = joints.iter().map(|i| joint(i).coordinate).collect();
        let damping = joints.iter().map(|i| joint(i).damping).collect();
        let follows: Vec<Option<(usize, f64)>> = joints.iter().map(|i| joint(i).follows).collect();
        let leaders: Vec<usize> = (0..m).filter(|&b| follows[b].is_none()).collect();
        let index_of = |c: usize| {
            leaders
                .iter()
                .position(|&b| coordinate[b] == c)
                .expect("a mimic joint follows a joint of the tree")
        };
        let (row, multiplier): (Vec<usize>, Vec<f64>) = (0..m)
            .map(|b| match follows[b] {
                None => (index_of(coordinate[b]), 1.0),
                Some((c, a)) => (index_of(c), a),
            })
            .unzip();
        let size = leaders.len();
        let mut units: Vec<Unit> = Vec::new();
        let mut unit_of = vec![0; m];
        for b in 0..m {
            let same = units
                .iter()
                .position(|u| row[u.first] == row[b] && parent[u.first] == parent[b]);
            unit_of[b] = match same {
                Some(u) => {
                    units[u].members.push(b);
                    u
                }
                None => {
                    units.push(Unit {
                        members: vec![b],
                        first: b,
                    });
                    units.len() - 1
                }
            };
        }
        let below = (0..m)
            .map(|k| {
                let mut sources = Vec::new();
                if units[unit_of[k]].members.len() > 1 {
                    sources.push(Source::Body(k));
                }
                for (u, unit) in units.iter().enumerate() {
                    if unit.members.iter().all(|b| subtree[k].contains(b)) {
                        sources.push(Source::Unit(u));
                    }
                }
                sources
            })
            .collect();
        let zeros = || vec![V6::zeros(); m];
        let work = Workspace {
            motion: zeros(),
            velocity: zeros(),
            acceleration: zeros(),
            inertia: vec![Inertia::ZERO; m],
            composite: vec![Inertia::ZERO; m],
            momentum: zeros(),
            inertia_rate: vec![InertiaRate::ZERO; m],
            force: zeros(),
            composite_motion: zeros(),
            rate_motion: zeros(),
            unit_composite: vec![V6::zeros(); units.len()],
            unit_rate: vec![V6::zeros(); units.len()],
            system: vec![0.0; size * size],
            plain: vec![0.0; size * size],
            rhs: vec![0.0; size],
            solution: vec![0.0; size],
        };
        Self {
            links,
            host,
            joints,
            parent,
            coordinate,
            damping,
            above,
            row,
            multiplier,
            size,
            units,
            below,
            work,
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
        self.assemble(poses, qd, tau, gravity, dt);
        let w = &mut self.work;
        implicit_or_explicit(
            &mut w.system,
            &mut w.plain,
            &w.rhs,
            &mut w.solution,
            self.size,
        );
        for k in 0..self.joints.len() {
            dv[self.coordinate[k]] = self.multiplier[k] * w.solution[self.row[k]];
        }
    }

    /// The step's system in the independent coordinates: `system` (`M + dt D + dt B`),
    /// `plain` (`M + dt D`) and `rhs` (`dt (tau - b - D v)`).
    fn assemble(
        &mut self,
        poses: &[Pose],
        qd: &[f64],
        tau: &[f64],
        gravity: &Vector3<f64>,
        dt: f64,
    ) {
        self.newton_euler(poses, qd, gravity);
        let w = &mut self.work;
        let n = self.size;
        w.system.fill(0.0);
        w.rhs.fill(0.0);
        // Composite rigid bodies: M[r][k] = S_r . Ic_k S_k for body k in body r's subtree;
        // siblings do not couple.
        for (u, unit) in self.units.iter().enumerate() {
            let ru = self.row[unit.first];
            for &k in &unit.members {
                let ak = self.multiplier[k];
                w.system[ru * n + ru] +=
                    ak * ak * (w.motion[k].dot(&w.composite_motion[k]) + dt * self.damping[k]);
                let c = self.coordinate[k];
                w.rhs[ru] +=
                    ak * dt * (tau[c] - w.motion[k].dot(&w.force[k]) - self.damping[k] * qd[c]);
            }
            for &r in &self.above[unit.first] {
                let value = self.multiplier[r] * w.motion[r].dot(&w.unit_composite[u]);
                let rr = self.row[r];
                w.system[rr * n + ru] += value;
                w.system[ru * n + rr] += value;
            }
        }
        w.plain.copy_from_slice(&w.system);
        self.add_bias_jacobian(dt);
    }

    /// Recursive Newton-Euler with no joint acceleration: each body's velocity, and its
    /// subtree's inertia, momentum, inertia rate and the force it needs (the bias forces,
    /// once projected on the joints), the first two applied to the joint's motion, and
    /// those summed by unit. A fixed base accelerating at `-g` stands for gravity.
    fn newton_euler(&mut self, poses: &[Pose], qd: &[f64], gravity: &Vector3<f64>) {
        let w = &mut self.work;
        w.inertia.fill(Inertia::ZERO);
        for (i, link) in self.links.iter().enumerate() {
            let Some(b) = self.host[i] else { continue };
            let r = rotation(&poses[i]);
            let p = translation(&poses[i]);
            w.inertia[b] += Inertia::rigid(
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
            let momentum = inertia.apply(&velocity);
            w.force[b] = inertia.apply(&acceleration) + cross_force(&velocity, &momentum);
            w.inertia_rate[b] = inertia.rate(&velocity);
            w.velocity[b] = velocity;
            w.acceleration[b] = acceleration;
            w.momentum[b] = momentum;
            w.composite[b] = *inertia;
        }
        for b in (0..self.joints.len()).rev() {
            if let Some(p) = self.parent[b] {
                let (f, c, h, y) = (w.force[b], w.composite[b], w.momentum[b], w.inertia_rate[b]);
                w.force[p] += f;
                w.composite[p] += c;
                w.momentum[p] += h;
                w.inertia_rate[p] += y;
            }
            w.composite_motion[b] = w.composite[b].apply(&w.motion[b]);
            w.rate_motion[b] =
                w.inertia_rate[b].apply(&w.motion[b]) - cross_force(&w.motion[b], &w.momentum[b]);
        }
        for (u, unit) in self.units.iter().enumerate() {
            let (mut composite, mut rate) = (V6::zeros(), V6::zeros());
            for &b in &unit.members {
                composite += w.composite_motion[b] * self.multiplier[b];
                rate += w.rate_motion[b] * self.multiplier[b];
            }
            w.unit_composite[u] = composite;
            w.unit_rate[u] = rate;
        }
    }

    /// Adds `dt B = dt db/dv` to the system, column by column (see the module's note): the
    /// rows of joint `k`'s subtree from the per-body products, the rows above it from the
    /// change of its whole subtree's force.
    fn add_bias_jacobian(&mut self, dt: f64) {
        let w = &mut self.work;
        let n = self.size;
        for k in 0..self.joints.len() {
            let s = w.motion[k];
            let twice = 2.0 * cross_motion(&w.velocity[k], &s);
            let (rk, ak) = (self.row[k], dt * self.multiplier[k]);
            for source in &self.below[k] {
                let (row, composite, rate) = match *source {
                    Source::Unit(u) => {
                        let first = self.units[u].first;
                        (self.row[first], w.unit_composite[u], w.unit_rate[u])
                    }
                    Source::Body(b) => (
                        self.row[b],
                        w.composite_motion[b] * self.multiplier[b],
                        w.rate_motion[b] * self.multiplier[b],
                    ),
                };
                w.system[row * n + rk] += ak * (composite.dot(&twice) + rate.dot(&s));
            }
        }
        for unit in &self.units {
            let above = &self.above[unit.first];
            if above.is_empty() {
                continue;
            }
            let mut total = V6::zeros();
            for &k in &unit.members {
                let s = w.motion[k];
                let twice = 2.0 * cross_motion(&w.velocity[k], &s);
                total += (w.composite[k].apply(&twice)
                    + w.rate_motion[k]
                    + 2.0 * cross_force(&s, &w.momentum[k]))
                    * (dt * self.multiplier[k]);
            }
            let ru = self.row[unit.first];
            for &r in above {
                w.system[self.row[r] * n + ru] += self.multiplier[r] * w.motion[r].dot(&total);
            }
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

    /// The bias `b_r = S_r . F_r` of the tree at `poses` and `qd` (no gravity).
    fn bias(tree: &mut Tree, poses: &[Pose], qd: &[f64]) -> Vec<f64> {
        tree.newton_euler(poses, qd, &Vector3::zeros());
        let w = &tree.work;
        (0..tree.joints.len())
            .map(|b| w.motion[b].dot(&w.force[b]))
            .collect()
    }

    /// A random tree of up to 12 links (up to 9 moving bodies) with branches (as the Panda's
    /// two fingers on its hand), hinges and sliders, fixed links between them and random
    /// inertias, with random poses: the tree's links, poses and coordinate count.
    fn random_tree(rng: &mut rand_chacha::ChaCha8Rng) -> (Vec<Link>, Vec<Pose>, usize) {
        use rand::Rng;
        let unit = |rng: &mut rand_chacha::ChaCha8Rng| {
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize()
        };
        let count: usize = rng.random_range(2..=12);
        let mut links = vec![base()];
        let mut coordinate = 0;
        for i in 1..count {
            let joint = rng.random_bool(0.8).then(|| {
                coordinate += 1;
                Joint {
                    axis: unit(rng),
                    anchor: unit(rng) * rng.random_range(0.0..0.2),
                    prismatic: rng.random_bool(0.3),
                    damping: rng.random_range(0.0..0.5),
                    coordinate: coordinate - 1,
                    follows: None,
                }
            });
            let a = Matrix3::from_fn(|_, _| rng.random_range(-0.05..0.05));
            links.push(Link {
                parent: Some(rng.random_range(i.saturating_sub(3)..i)),
                joint,
                mass: rng.random_range(0.05..3.0),
                com: unit(rng) * rng.random_range(0.0..0.3),
                inertia: a * a.transpose() + Matrix3::identity() * 1e-3,
            });
        }
        let poses = (0..count)
            .map(|_| {
                let axis = parry3d::math::Vector::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .normalize();
                Pose::from_parts(
                    axis * rng.random_range(0.0..0.8f32),
                    parry3d::math::Rotation::from_axis_angle(axis, rng.random_range(-3.0..3.0f32)),
                )
            })
            .collect();
        (links, poses, coordinate)
    }

    /// `B = db/dv` against central differences of the bias, which are exact up to rounding
    /// for a bias quadratic in the velocities: 200 random trees ([`random_tree`]) at
    /// velocities up to 10 rad/s.
    #[test]
    fn the_bias_jacobian_is_the_bias_forces_derivative() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(27);
        let mut checked = 0;
        for _ in 0..200 {
            let (links, poses, coordinates) = random_tree(&mut rng);
            if coordinates == 0 {
                continue;
            }
            let qd: Vec<f64> = (0..coordinates)
                .map(|_| rng.random_range(-10.0..10.0))
                .collect();
            let mut tree = Tree::new(links);
            let m = tree.joints.len();
            tree.newton_euler(&poses, &qd, &Vector3::zeros());
            tree.work.system.fill(0.0);
            tree.add_bias_jacobian(1.0);
            let jacobian = tree.work.system.clone();
            let h = 1e-3;
            for k in 0..m {
                let c = tree.coordinate[k];
                let (mut up, mut down) = (qd.clone(), qd.clone());
                up[c] += h;
                down[c] -= h;
                let (bu, bd) = (bias(&mut tree, &poses, &up), bias(&mut tree, &poses, &down));
                for r in 0..m {
                    let want = (bu[r] - bd[r]) / (2.0 * h);
                    let scale = bu.iter().chain(&bd).fold(1.0f64, |s, x| s.max(x.abs()));
                    let error = (jacobian[r * m + k] - want).abs() / scale;
                    assert!(
                        error < 1e-9,
                        "row {r} column {k}: {} vs {want} (bias scale {scale})",
                        jacobian[r * m + k]
                    );
                }
            }
            checked += 1;
        }
        assert!(checked > 150, "{checked} trees checked");
    }

    /// Mimic joints assembled directly in the leaders' coordinates: on 200 random trees
    /// ([`random_tree`]) where some joints follow an earlier joint's coordinate
    /// (random multipliers, also unrelated joints), the step's velocity change `dv = G x` solves
    /// `G^T (A G x - rhs) = 0` for the full system `A`, `rhs` of the same tree with every
    /// joint independent.
    #[test]
    fn mimic_joints_solve_the_reduced_full_system() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(28);
        let (mut checked, mut siblings) = (0, 0);
        for _ in 0..200 {
            let (links, poses, coordinates) = random_tree(&mut rng);
            let mut mimic = links.clone();
            // A joint follows the latest earlier independent joint (a sibling, an ancestor
            // or neither).
            let moving: Vec<usize> = (0..links.len())
                .filter(|&i| links[i].joint.is_some())
                .collect();
            let mut leader_of = vec![None; coordinates];
            for &i in moving.iter().skip(1) {
                if !rng.random_bool(0.4) {
                    continue;
                }
                let candidates: Vec<usize> = moving
                    .iter()
                    .copied()
                    .filter(|&j| {
                        j < i && mimic[j].joint.as_ref().is_some_and(|j| j.follows.is_none())
                    })
                    .collect();
                let Some(&leader) = candidates.last() else {
                    continue;
                };
                let (c, l) = (
                    links[i].joint.as_ref().unwrap().coordinate,
                    links[leader].joint.as_ref().unwrap().coordinate,
                );
                let a = rng.random_range(-2.0..2.0);
                mimic[i].joint.as_mut().unwrap().follows = Some((l, a));
                leader_of[c] = Some((l, a));
                siblings += usize::from(links[i].parent == links[leader].parent);
            }
            if leader_of.iter().all(Option::is_none) {
                continue;
            }
            let mut qd: Vec<f64> = (0..coordinates)
                .map(|_| rng.random_range(-10.0..10.0))
                .collect();
            for c in 0..coordinates {
                if let Some((l, a)) = leader_of[c] {
                    qd[c] = a * qd[l];
                }
            }
            let tau: Vec<f64> = (0..coordinates)
                .map(|_| rng.random_range(-5.0..5.0))
                .collect();
            let (gravity, dt) = (Vector3::new(0.0, 0.0, -9.81), 0.01);
            let mut reduced = Tree::new(mimic);
            let mut dv = vec![0.0; coordinates];
            reduced.velocity_change(&poses, &qd, &tau, &gravity, dt, &mut dv);
            let mut full = Tree::new(links);
            full.assemble(&poses, &qd, &tau, &gravity, dt);
            let m = full.joints.len();
            let (a, rhs) = (&full.work.system, &full.work.rhs);
            // G^T (A dv - rhs), by leader coordinate; dv by body (coordinate order).
            let by_body: Vec<f64> = (0..m).map(|b| dv[full.coordinate[b]]).collect();
            let mut residual = vec![0.0; coordinates];
            let mut scale = 1.0f64;
            for r in 0..m {
                let row: f64 = (0..m).map(|k| a[r * m + k] * by_body[k]).sum::<f64>() - rhs[r];
                scale = scale.max(rhs[r].abs());
                let c = full.coordinate[r];
                let (l, g) = leader_of[c].unwrap_or((c, 1.0));
                residual[l] += g * row;
            }
            for (c, x) in residual.iter().enumerate() {
                assert!(
                    x.abs() < 1e-9 * scale,
                    "coordinate {c}: residual {x} (scale {scale})"
                );
            }
            checked += 1;
        }
        assert!(
            checked > 100 && siblings > 20,
            "{checked} trees, {siblings} sibling mimics"
        );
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
