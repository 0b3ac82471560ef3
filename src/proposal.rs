//! Proposals: the drifts (and noise) that sampled rollouts follow, as plain data.
//!
//! A rollout's input is `v_k = u_q(x_k, t_k) + eps_k` with `eps_k ~ N(0, nu/dt)`, or a
//! shaped or widened version of it. A proposal may be a mixture of several drifts; rollouts
//! are split across its components in proportion to their shares and weighted with the
//! density of the mixture they were drawn from (the balance heuristic, with the realised
//! fractions), which keeps `psi` unbiased. The samplers ([`crate::sampler`]) build them; the
//! rollouts ([`crate::rollout`]) draw from them.

use crate::error::{Error, Result};
use crate::lqr::Feedback;
use crate::plant::PlantState;

/// `plan` resized to `steps` steps of `m` channels (zeros past its end).
pub(crate) fn aligned(plan: &[f64], steps: usize, m: usize) -> Vec<f64> {
    let mut p = plan.to_vec();
    p.resize(steps * m, 0.0);
    p
}

/// One drift sequence (`steps x channels`, row-major) and its share of the samples.
#[derive(Clone, Debug)]
pub struct Component {
    /// Drift `ubar` per step and channel.
    pub drift: Vec<f64>,
    /// Fraction of the rollouts that follow this drift (normalised by [`Proposal::mixture`]).
    pub share: f64,
    /// Optional state feedback around a reference path: the drift becomes
    /// `ubar_k - K_k (x - x_k)`.
    pub feedback: Option<Feedback>,
    /// The noise of its rollouts is `N(0, c nu/dt)` with `c = noise_scale >= 1` (1: the
    /// plant's own). A wider proposal explores; the weights carry the exact Gaussian ratio.
    pub noise_scale: f64,
    /// Optional per-step shaping of the noise (a covariance other than `nu/dt`, e.g. the
    /// discrete-time optimal one of a linear-quadratic expansion); needs `noise_scale = 1`.
    pub shaping: Option<NoiseShaping>,
}

/// A per-step linear map of the plant's noise: rollouts draw `eps_k = T_k eps0_k`, covariance
/// `Sigma_k = T_k (nu/dt) T_k^T`, and are weighed with the exact Gaussian density ratio. Past
/// its last step the noise is the plant's own.
///
/// Shaped noise narrower than half the plant's in some direction would, alone, give weights
/// of infinite variance where the cost is bounded (see [`crate::pareto`]); a shaped
/// component's defensive part ([`DEFENSIVE_SHARE`]) bounds them instead.
#[derive(Clone, Debug)]
pub struct NoiseShaping {
    m: usize,
    /// `T_k`, `steps x m x m` row-major.
    transform: Vec<f64>,
    /// `Sigma_k^-1`, `steps x m x m` row-major.
    precision: Vec<f64>,
    /// `log |det T_k|`.
    log_det: Vec<f64>,
}

impl NoiseShaping {
    /// The shaping whose step-`k` covariance is `covariances[k]` (`m x m`, symmetric positive
    /// definite) for the plant noise `nu/dt`; `None` if one is not positive definite.
    pub fn from_covariances(
        nu: &nalgebra::DMatrix<f64>,
        dt: f64,
        covariances: &[nalgebra::DMatrix<f64>],
    ) -> Option<Self> {
        let m = nu.nrows();
        let base = (nu / dt).cholesky()?.l();
        let base_inv = base.clone().try_inverse()?;
        let mut transform = Vec::with_capacity(covariances.len() * m * m);
        let mut precision = Vec::with_capacity(covariances.len() * m * m);
        let mut log_det = Vec::with_capacity(covariances.len());
        for sigma in covariances {
            let chol = sigma.clone().cholesky()?;
            let t = chol.l() * &base_inv;
            let p = chol.inverse();
            for i in 0..m {
                for j in 0..m {
                    transform.push(t[(i, j)]);
                    precision.push(p[(i, j)]);
                }
            }
            log_det.push(t.determinant().abs().ln());
        }
        Some(Self {
            m,
            transform,
            precision,
            log_det,
        })
    }

    /// Maps the plant's noise of step `k` in place.
    #[inline]
    pub fn transform(&self, k: usize, eps: &mut [f64]) {
        let m = self.m;
        if (k + 1) * m * m > self.transform.len() {
            return;
        }
        let t = &self.transform[k * m * m..(k + 1) * m * m];
        let mut out = [0.0; crate::noise::MAX_CHANNELS];
        for i in 0..m {
            out[i] = (0..m).map(|j| t[i * m + j] * eps[j]).sum();
        }
        eps.copy_from_slice(&out[..m]);
    }

    /// `Sigma_k^-1` and `log |det T_k|` of step `k`; `None` past the last step.
    #[inline]
    pub fn at(&self, k: usize) -> Option<(&[f64], f64)> {
        let m = self.m;
        self.log_det
            .get(k)
            .map(|d| (&self.precision[k * m * m..(k + 1) * m * m], *d))
    }

    /// The shaping `steps` steps later.
    pub fn shifted(&self, steps: usize) -> Self {
        let mm = steps * self.m * self.m;
        Self {
            m: self.m,
            transform: self.transform.get(mm..).unwrap_or_default().to_vec(),
            precision: self.precision.get(mm..).unwrap_or_default().to_vec(),
            log_det: self.log_det.get(steps..).unwrap_or_default().to_vec(),
        }
    }
}

/// The share of a shaped component's rollouts drawn with the plant's own noise around the
/// same drift (defensive importance sampling, Hesterberg 1995; at least one rollout of each
/// shaped component that gets any): the component's density is then at least this share of
/// the plain one, so its weights are at most `1/share` times those of plain noise around its
/// drift, whatever the shaping and the cost, and their variance is finite. Measured in
/// docs/theory.md (Honest error bars).
pub const DEFENSIVE_SHARE: f64 = 0.1;

impl Component {
    /// Its input at `step` in `state` (`out.len()` channels): the drift (zero past the end of
    /// its sequence), corrected by its feedback.
    #[inline]
    pub fn input_at(&self, step: usize, state: &PlantState, out: &mut [f64]) {
        let channels = out.len();
        let at = step * channels;
        if at + channels <= self.drift.len() {
            out.copy_from_slice(&self.drift[at..at + channels]);
        } else {
            out.fill(0.0);
        }
        if let Some(f) = &self.feedback {
            f.correct(step, state, out);
        }
    }

    /// An open-loop drift with the plant's own noise.
    pub fn open_loop(drift: Vec<f64>, share: f64) -> Self {
        Self {
            drift,
            share,
            feedback: None,
            noise_scale: 1.0,
            shaping: None,
        }
    }
}

/// A mixture of drifts. An empty mixture is the uncontrolled diffusion.
#[derive(Clone, Debug, Default)]
pub struct Proposal {
    components: Vec<Component>,
}

impl Proposal {
    /// The uncontrolled diffusion.
    pub fn naive() -> Self {
        Self::default()
    }

    /// A single drift sequence (`steps x channels`).
    pub fn nominal(drift: Vec<f64>) -> Self {
        if drift.iter().all(|u| *u == 0.0) {
            return Self::naive();
        }
        Self {
            components: vec![Component::open_loop(drift, 1.0)],
        }
    }

    /// A mixture; shares are normalised. Components with zero share are dropped.
    pub fn mixture(components: Vec<Component>) -> Result<Self> {
        let total: f64 = components.iter().map(|c| c.share).sum();
        if !(total.is_finite() && total > 0.0) || components.iter().any(|c| c.share < 0.0) {
            return Err(Error::input(
                "mixture shares must be non-negative with a positive sum",
            ));
        }
        if components
            .iter()
            .any(|c| !(c.noise_scale.is_finite() && c.noise_scale >= 1.0))
        {
            return Err(Error::input("a component's noise scale must be at least 1"));
        }
        if components
            .iter()
            .any(|c| c.shaping.is_some() && c.noise_scale != 1.0)
        {
            return Err(Error::input(
                "a component with shaped noise cannot also widen it",
            ));
        }
        let components = components
            .into_iter()
            .filter(|c| c.share > 0.0)
            .map(|c| Component {
                share: c.share / total,
                ..c
            })
            .collect();
        Ok(Self { components })
    }

    /// Whether any component feeds back on the state (then drifts are per rollout).
    pub fn has_feedback(&self) -> bool {
        self.components.iter().any(|c| c.feedback.is_some())
    }

    /// The mixture's components, with normalised shares.
    pub fn components(&self) -> &[Component] {
        &self.components
    }

    /// No components: the uncontrolled diffusion.
    pub fn is_naive(&self) -> bool {
        self.components.is_empty()
    }

    /// Which component rollout `index` of `samples` follows: contiguous blocks sized by share,
    /// so the allocation is deterministic (stratified) and the balance heuristic applies.
    pub fn component_of(&self, index: usize, samples: usize) -> Option<usize> {
        if self.components.is_empty() {
            return None;
        }
        let position = (index as f64 + 0.5) / samples as f64;
        let mut acc = 0.0;
        for (j, c) in self.components.iter().enumerate() {
            acc += c.share;
            if position < acc {
                return Some(j);
            }
        }
        Some(self.components.len() - 1)
    }

    /// How many of `samples` rollouts follow each component (see [`Proposal::component_of`]).
    pub fn counts(&self, samples: usize) -> Vec<usize> {
        let mut counts = vec![0; self.components.len()];
        for i in 0..samples {
            if let Some(j) = self.component_of(i, samples) {
                counts[j] += 1;
            }
        }
        counts
    }

    /// The drift of component `j` at `step` for a rollout in `state`.
    #[inline]
    pub fn drift_at(&self, j: usize, step: usize, state: &PlantState, out: &mut [f64]) {
        self.components[j].input_at(step, state, out);
    }

    /// The open-loop drift of component `j` at `step` (zero past the end of its sequence).
    #[inline]
    pub fn drift(&self, j: usize, step: usize, channels: usize, out: &mut [f64]) {
        let d = &self.components[j].drift;
        let at = step * channels;
        if at + channels <= d.len() {
            out[..channels].copy_from_slice(&d[at..at + channels]);
        } else {
            out[..channels].fill(0.0);
        }
    }
}
