//! The noise model: `nu`, `lambda`, `R` and the noise condition `lambda I = R nu`.
//!
//! Control and noise share the actuated channels. With `R = lambda nu^-1` the cost-to-go is
//! `J = -lambda log psi` and `psi` is an expectation over the uncontrolled diffusion, which is
//! what makes sampling it possible at all.

#![allow(clippy::needless_range_loop)] // index loops over small matrices read as the maths does

use crate::error::{Error, Result};
use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::StandardNormal;

/// Relative tolerance for the noise condition and for symmetry of `nu`.
const CONDITION_TOLERANCE: f64 = 1e-9;

/// Noise covariance rate `nu` (per second), temperature `lambda` and control weight `R`.
#[derive(Clone, Debug)]
pub struct NoiseModel {
    nu: DMatrix<f64>,
    lambda: f64,
    r: DMatrix<f64>,
    /// Lower Cholesky factor of `nu`, row-major: `eps = L z / sqrt(dt)`.
    chol: Vec<f64>,
    /// `R` row-major, for the hot loop.
    r_flat: Vec<f64>,
    /// The true plant's noise covariance as a share of `nu` ([`NoiseModel::plant_share`]).
    plant_share: f64,
}

impl NoiseModel {
    /// `nu` must be symmetric positive definite and `lambda > 0`; `R = lambda nu^-1` follows.
    pub fn new(nu: DMatrix<f64>, lambda: f64) -> Result<Self> {
        if !(lambda.is_finite() && lambda > 0.0) {
            return Err(Error::input(format!(
                "lambda must be a positive number, got {lambda}"
            )));
        }
        let chol = check_spd(&nu, "nu")?;
        let inv = chol.inverse();
        let r = inv * lambda;
        check_finite_weight(&r)?;
        Ok(Self::assemble(nu, lambda, r, chol.l()))
    }

    /// Given `R` instead of `lambda`: accepted only when `R nu = lambda I` for one scalar lambda.
    pub fn from_control_weight(nu: DMatrix<f64>, r: DMatrix<f64>) -> Result<Self> {
        let chol = check_spd(&nu, "nu")?;
        if r.shape() != nu.shape() {
            return Err(Error::input(format!(
                "R is {}x{} but nu is {}x{}: both act on the actuated channels",
                r.nrows(),
                r.ncols(),
                nu.nrows(),
                nu.ncols()
            )));
        }
        let lambda = implied_lambda(&nu, &r).map_err(Error::Input)?;
        let r_exact = chol.inverse() * lambda;
        check_finite_weight(&r_exact)?;
        Ok(Self::assemble(nu, lambda, r_exact, chol.l()))
    }

    fn assemble(nu: DMatrix<f64>, lambda: f64, r: DMatrix<f64>, l: DMatrix<f64>) -> Self {
        let m = nu.nrows();
        let row_major = |a: &DMatrix<f64>| {
            (0..m)
                .flat_map(|i| (0..m).map(move |j| (i, j)))
                .map(|(i, j)| a[(i, j)])
                .collect::<Vec<_>>()
        };
        Self {
            chol: row_major(&l),
            r_flat: row_major(&r),
            nu,
            lambda,
            r,
            plant_share: 1.0,
        }
    }

    /// The true plant's noise covariance rate as a share of `nu`: 1 (the default) is the
    /// paper's plant, which is the diffusion the rollouts sample; 0 is a deterministic plant (a
    /// robot in simulation, as judo's and MuJoCo MPC's are), the noise then only in the
    /// rollouts. The rollouts keep `nu` whatever the share: it sets `R = lambda nu^-1`.
    pub fn with_plant_share(mut self, share: f64) -> Result<Self> {
        if !(share.is_finite() && (0.0..=1.0).contains(&share)) {
            return Err(Error::input(format!(
                "the plant's noise share must be in [0, 1], got {share}"
            )));
        }
        self.plant_share = share;
        Ok(self)
    }

    /// See [`NoiseModel::with_plant_share`].
    pub fn plant_share(&self) -> f64 {
        self.plant_share
    }

    /// Number of actuated channels.
    pub fn dim(&self) -> usize {
        self.nu.nrows()
    }
    /// Noise covariance rate `nu` (per second) on the actuated channels.
    pub fn nu(&self) -> &DMatrix<f64> {
        &self.nu
    }
    /// Temperature `lambda`; `J = -lambda log psi`.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }
    /// Control weight `R = lambda nu^-1`.
    pub fn control_weight(&self) -> &DMatrix<f64> {
        &self.r
    }

    /// Draws `eps ~ N(0, nu / dt)` into `out` (length `dim`): the noise *rate* of one step, so
    /// that `eps dt` is the increment `dxi` with covariance `nu dt`.
    pub fn sample(&self, rng: &mut impl Rng, dt: f64, out: &mut [f64]) {
        let m = self.dim();
        let scale = 1.0 / dt.sqrt();
        let mut z = [0.0f64; MAX_CHANNELS];
        let z = &mut z[..m];
        for zi in z.iter_mut() {
            *zi = rng.sample::<f64, _>(StandardNormal);
        }
        for i in 0..m {
            let mut acc = 0.0;
            for j in 0..=i {
                acc += self.chol[i * m + j] * z[j];
            }
            out[i] = acc * scale;
        }
    }

    /// Draws the true plant's noise rate: [`NoiseModel::sample`] scaled to the plant's share
    /// of `nu`. It takes the same draws from `rng` whatever the share, so that episodes at
    /// different shares see the same noise, scaled.
    pub fn sample_plant(&self, rng: &mut impl Rng, dt: f64, out: &mut [f64]) {
        self.sample(rng, dt, out);
        if self.plant_share != 1.0 {
            let scale = self.plant_share.sqrt();
            out.iter_mut().for_each(|e| *e *= scale);
        }
    }

    /// `a^T R b`.
    #[inline]
    pub fn r_product(&self, a: &[f64], b: &[f64]) -> f64 {
        let m = self.dim();
        let mut acc = 0.0;
        for i in 0..m {
            let mut row = 0.0;
            for j in 0..m {
                row += self.r_flat[i * m + j] * b[j];
            }
            acc += a[i] * row;
        }
        acc
    }

    /// Control cost rate `1/2 u^T R u` (per second).
    #[inline]
    pub fn control_cost_rate(&self, u: &[f64]) -> f64 {
        0.5 * self.r_product(u, u)
    }
}

/// Largest number of actuated channels (the sampler keeps its scratch on the stack).
pub const MAX_CHANNELS: usize = 16;

/// `R = lambda nu^-1` must be finite: a variance so small that its inverse overflows (1e-320)
/// would make every control cost infinite and every weight NaN.
fn check_finite_weight(r: &DMatrix<f64>) -> Result<()> {
    if r.iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    Err(Error::input(
        "nu is too small: R = lambda nu^-1 overflows (is not finite); give variances the \
         inverse of which is a number",
    ))
}

fn check_spd(a: &DMatrix<f64>, what: &str) -> Result<nalgebra::Cholesky<f64, nalgebra::Dyn>> {
    let m = a.nrows();
    if m == 0 || a.ncols() != m {
        return Err(Error::input(format!(
            "{what} must be a non-empty square matrix"
        )));
    }
    if m > MAX_CHANNELS {
        return Err(Error::input(format!(
            "{m} actuated channels; at most {MAX_CHANNELS} are supported"
        )));
    }
    if a.iter().any(|x| !x.is_finite()) {
        return Err(Error::input(format!("{what} has a non-finite entry")));
    }
    let scale = a.iter().fold(0.0f64, |s, x| s.max(x.abs()));
    for i in 0..m {
        for j in 0..i {
            if (a[(i, j)] - a[(j, i)]).abs() > CONDITION_TOLERANCE * scale.max(1e-300) {
                return Err(Error::input(format!(
                    "{what} must be symmetric: entry ({i},{j}) = {} but ({j},{i}) = {}",
                    a[(i, j)],
                    a[(j, i)]
                )));
            }
        }
    }
    a.clone().cholesky().ok_or_else(|| {
        Error::input(format!(
            "{what} must be positive definite (every variance > 0; a matrix needs a Cholesky factor)"
        ))
    })
}

/// The lambda with `R nu = lambda I`, or a message that states the condition and, where it can,
/// the `R` that would satisfy it.
fn implied_lambda(nu: &DMatrix<f64>, r: &DMatrix<f64>) -> std::result::Result<f64, String> {
    let m = nu.nrows();
    let product = r * nu;
    let lambda = product.trace() / m as f64;
    let scale = product.iter().fold(0.0f64, |s, x| s.max(x.abs()));
    let off = (&product - DMatrix::<f64>::identity(m, m) * lambda)
        .iter()
        .fold(0.0f64, |s, x| s.max(x.abs()));
    if lambda > 0.0 && off <= CONDITION_TOLERANCE * scale {
        return Ok(lambda);
    }
    let shown = format_matrix(&product);
    if lambda > 0.0 {
        let suggestion = nu
            .clone()
            .try_inverse()
            .map(|inv| format_matrix(&(inv * lambda)));
        Err(format!(
            "the noise condition R nu = lambda I does not hold: R nu = {shown}, which is not a \
             multiple of the identity, so no scalar lambda satisfies it. Give `lambda` instead of \
             `R`, or an R proportional to nu^-1{}",
            suggestion
                .map(|s| format!(" (for lambda = {lambda}: R = {s})"))
                .unwrap_or_default()
        ))
    } else {
        Err(format!(
            "the noise condition R nu = lambda I needs lambda > 0, but R nu = {shown}"
        ))
    }
}

pub(crate) fn format_matrix(a: &DMatrix<f64>) -> String {
    let rows: Vec<String> = (0..a.nrows())
        .map(|i| {
            let cols: Vec<String> = (0..a.ncols()).map(|j| format!("{}", a[(i, j)])).collect();
            format!("[{}]", cols.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condition_holds_for_proportional_r() {
        let nu = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]);
        let r = DMatrix::from_row_slice(2, 2, &[0.05, 0.0, 0.0, 0.2]);
        let n = NoiseModel::from_control_weight(nu, r).unwrap();
        assert!((n.lambda() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn condition_violation_names_the_condition() {
        let nu = DMatrix::identity(2, 2);
        let r = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]);
        let err = NoiseModel::from_control_weight(nu, r)
            .unwrap_err()
            .to_string();
        assert!(err.contains("R nu = lambda I"), "{err}");
    }

    #[test]
    fn samples_have_covariance_nu_over_dt() {
        use rand::SeedableRng;
        let nu = DMatrix::from_row_slice(2, 2, &[1.0, 0.6, 0.6, 2.0]);
        let n = NoiseModel::new(nu.clone(), 1.0).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let dt = 0.01;
        let count = 200_000;
        let mut c = [0.0f64; 4];
        let mut e = [0.0; 2];
        for _ in 0..count {
            n.sample(&mut rng, dt, &mut e);
            c[0] += e[0] * e[0] * dt;
            c[1] += e[0] * e[1] * dt;
            c[3] += e[1] * e[1] * dt;
        }
        // Each sample covariance entry has relative standard error about sqrt(2/count) = 0.003;
        // 0.02 is more than 5 of them.
        assert!((c[0] / count as f64 - 1.0).abs() < 0.02);
        assert!((c[1] / count as f64 - 0.6).abs() < 0.02);
        assert!((c[3] / count as f64 - 2.0).abs() < 0.04);
    }
}
