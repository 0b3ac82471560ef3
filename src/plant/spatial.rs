//! Spatial vectors and inertias in world axes about the world origin (angular part first),
//! for the joint-space dynamics.
//!
//! An inertia is kept as its ten numbers (mass, first moment, rotational inertia about the
//! origin), not as a 6 x 6 matrix: sums of a subtree's inertias and products with motions
//! are then a fraction of the dense cost, and they are most of a torque step.

use nalgebra::{Matrix3, Vector3, Vector6};

pub(super) type V6 = Vector6<f64>;

pub(super) fn angular(v: &V6) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

pub(super) fn linear(v: &V6) -> Vector3<f64> {
    Vector3::new(v[3], v[4], v[5])
}

pub(super) fn spatial(angular: Vector3<f64>, linear: Vector3<f64>) -> V6 {
    V6::new(
        angular.x, angular.y, angular.z, linear.x, linear.y, linear.z,
    )
}

/// `v x m`: the rate of change of motion vector `m` moving with velocity `v`.
pub(super) fn cross_motion(v: &V6, m: &V6) -> V6 {
    let (w, o) = (angular(v), linear(v));
    let (mw, mo) = (angular(m), linear(m));
    spatial(w.cross(&mw), w.cross(&mo) + o.cross(&mw))
}

/// `v x* f`: the rate of change of force vector `f` moving with velocity `v`.
pub(super) fn cross_force(v: &V6, f: &V6) -> V6 {
    let (w, o) = (angular(v), linear(v));
    let (n, f) = (angular(f), linear(f));
    spatial(w.cross(&n) + o.cross(&f), w.cross(&f))
}

/// `a b^T + b a^T`.
fn symmetric_outer(a: &Vector3<f64>, b: &Vector3<f64>) -> Matrix3<f64> {
    let o = a * b.transpose();
    o + o.transpose()
}

/// A rigid body's (or a set of bodies') spatial inertia `[[rotational, h^], [-h^, mass]]`:
/// mass, first moment `h = mass x centre of mass` and rotational inertia about the origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Inertia {
    mass: f64,
    moment: Vector3<f64>,
    rotational: Matrix3<f64>,
}

impl Inertia {
    pub(super) const ZERO: Self = Self {
        mass: 0.0,
        moment: Vector3::new(0.0, 0.0, 0.0),
        rotational: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A body of `mass` whose centre of mass is at `centre` with rotational inertia
    /// `about_centre` about it (world axes).
    pub(super) fn rigid(mass: f64, centre: &Vector3<f64>, about_centre: &Matrix3<f64>) -> Self {
        // Parallel axes: I_o = I_c + m (|c|^2 E - c c^T).
        let shift = Matrix3::identity() * centre.norm_squared() - centre * centre.transpose();
        Self {
            mass,
            moment: centre * mass,
            rotational: about_centre + shift * mass,
        }
    }

    /// `I v`: the momentum of motion `v`, or the force that acceleration `v` needs.
    pub(super) fn apply(&self, v: &V6) -> V6 {
        let (w, o) = (angular(v), linear(v));
        spatial(
            self.rotational * w + self.moment.cross(&o),
            o * self.mass + w.cross(&self.moment),
        )
    }

    /// The rate of change of this inertia moving with velocity `v`: `v x* I - I v x`.
    pub(super) fn rate(&self, v: &V6) -> InertiaRate {
        let (w, o) = (angular(v), linear(v));
        let p = self.rotational
            * nalgebra::Matrix3::new(
                0.0, -w.z, w.y, //
                w.z, 0.0, -w.x, //
                -w.y, w.x, 0.0,
            );
        let h = &self.moment;
        InertiaRate {
            rotational: -(p + p.transpose()) - symmetric_outer(&o, h)
                + Matrix3::identity() * (2.0 * h.dot(&o)),
            coupling: w.cross(h) + o * self.mass,
        }
    }
}

impl std::ops::AddAssign for Inertia {
    fn add_assign(&mut self, other: Self) {
        self.mass += other.mass;
        self.moment += other.moment;
        self.rotational += other.rotational;
    }
}

/// The rate of change of an inertia, `v x* I - I v x`, which is symmetric with a zero linear
/// block: `[[rotational, y^], [-y^, 0]]` (`rotational` symmetric, `y = w x h + mass o`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct InertiaRate {
    rotational: Matrix3<f64>,
    coupling: Vector3<f64>,
}

impl InertiaRate {
    pub(super) const ZERO: Self = Self {
        rotational: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        coupling: Vector3::new(0.0, 0.0, 0.0),
    };

    /// `Y s`.
    pub(super) fn apply(&self, s: &V6) -> V6 {
        let (w, o) = (angular(s), linear(s));
        spatial(
            self.rotational * w + self.coupling.cross(&o),
            w.cross(&self.coupling),
        )
    }
}

impl std::ops::AddAssign for InertiaRate {
    fn add_assign(&mut self, other: Self) {
        self.rotational += other.rotational;
        self.coupling += other.coupling;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;
    use rand::{Rng, SeedableRng};

    fn skew(c: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -c.z, c.y, c.z, 0.0, -c.x, -c.y, c.x, 0.0)
    }

    /// The dense forms: the inertia `[[I_c - m c^ c^, m c^], [-m c^, m E]]` and the matrices
    /// of `v x` and `v x*`.
    fn dense(mass: f64, c: &Vector3<f64>, ic: &Matrix3<f64>) -> Matrix6<f64> {
        let cx = skew(c);
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(ic - mass * cx * cx));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(mass * cx));
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-mass * cx));
        out.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * mass));
        out
    }

    fn cross_motion_matrix(v: &V6) -> Matrix6<f64> {
        let (w, o) = (skew(&angular(v)), skew(&linear(v)));
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&o);
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
        out
    }

    /// The ten-number forms against the dense 6 x 6 algebra on random bodies and motions:
    /// `I v`, the sum of two inertias, and the rate `v x* I - I v x` applied to a motion
    /// (`v x*` is `-(v x)^T`).
    #[test]
    fn the_ten_number_inertia_is_the_dense_one() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let vector = |rng: &mut rand_chacha::ChaCha8Rng, scale: f64| {
            Vector3::from_fn(|_, _| rng.random_range(-scale..scale))
        };
        for _ in 0..1000 {
            let bodies: Vec<(f64, Vector3<f64>, Matrix3<f64>)> = (0..2)
                .map(|_| {
                    let a = Matrix3::from_fn(|_, _| rng.random_range(-0.3..0.3));
                    (
                        rng.random_range(0.01..5.0),
                        vector(&mut rng, 1.0),
                        a * a.transpose(),
                    )
                })
                .collect();
            let v = spatial(vector(&mut rng, 10.0), vector(&mut rng, 3.0));
            let s = spatial(vector(&mut rng, 1.0), vector(&mut rng, 1.0));
            let mut sum = Inertia::ZERO;
            let mut rate = InertiaRate::ZERO;
            let mut dense_sum = Matrix6::zeros();
            for (m, c, ic) in &bodies {
                let inertia = Inertia::rigid(*m, c, ic);
                let d = dense(*m, c, ic);
                assert!((inertia.apply(&v) - d * v).amax() < 1e-9 * (d * v).amax().max(1.0));
                sum += inertia;
                rate += inertia.rate(&v);
                dense_sum += d;
            }
            let x = cross_motion_matrix(&v);
            let dense_rate = -x.transpose() * dense_sum - dense_sum * x;
            let (want, got) = (dense_rate * s, rate.apply(&s));
            assert!(
                (got - want).amax() < 1e-9 * want.amax().max(1.0),
                "{got} vs {want}"
            );
            let (want, got) = (dense_sum * s, sum.apply(&s));
            assert!(
                (got - want).amax() < 1e-9 * want.amax().max(1.0),
                "{got} vs {want}"
            );
        }
    }
}
