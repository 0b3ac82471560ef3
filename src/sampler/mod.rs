//! Proposals: the drifts that sampled rollouts follow.
//!
//! A rollout's input is `v_k = ubar_k + eps_k` with `eps_k ~ N(0, nu/dt)`. The naive sampler
//! uses `ubar = 0` (the uncontrolled diffusion of the paper's eq. 11); the nominal sampler uses
//! the warm-start control sequence. A proposal may be a mixture of several drifts; rollouts are
//! split across its components in proportion to their weights and weighted with the mixture
//! density (the balance heuristic), which keeps `psi` unbiased.

use crate::error::{Error, Result};
use crate::laplace::Laplace;
use crate::lqr::{self, Feedback};
use crate::plant::{Plant, PlantState};
use crate::problem::Problem;

/// Which proposal a controller uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SamplerKind {
    /// Uncontrolled diffusion: `ubar = 0`.
    Naive,
    /// Drift along the warm-start (or given) control sequence.
    Nominal,
    /// A mixture with one drift per Laplace mode (the deterministic action minimisers).
    Laplace,
}

impl SamplerKind {
    /// Parses a sampler name as written in scenarios and on the command line.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "naive" => Ok(Self::Naive),
            "nominal" => Ok(Self::Nominal),
            "laplace" => Ok(Self::Laplace),
            other => Err(Error::input(format!(
                "unknown sampler \"{other}\": expected \"naive\", \"nominal\" or \"laplace\""
            ))),
        }
    }
    /// The name [`SamplerKind::parse`] accepts.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Naive => "naive",
            Self::Nominal => "nominal",
            Self::Laplace => "laplace",
        }
    }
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
            components: vec![Component {
                drift,
                share: 1.0,
                feedback: None,
            }],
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

    /// One component per Laplace mode, each following its mode with the LQR feedback of the
    /// mode's Gaussian fluctuations ([`lqr::linear_feedback`]). Shares are proportional to
    /// the modes' Laplace weights `exp(-S/lambda)` but at least a twentieth of an equal share:
    /// the Laplace weights are off by the modes' fluctuation terms, and a mode that gets no
    /// samples cannot correct them. Any shares keep `psi` unbiased (balance heuristic).
    pub fn laplace<P: Plant>(problem: &Problem<P>, laplace: &Laplace) -> Self {
        let modes = &laplace.modes;
        if modes.is_empty() {
            return Self::naive();
        }
        let lambda = problem.noise.lambda();
        let best = modes.iter().map(|m| m.action).fold(f64::INFINITY, f64::min);
        let weights: Vec<f64> = modes
            .iter()
            .map(|m| (-(m.action - best) / lambda).exp())
            .collect();
        let total: f64 = weights.iter().sum();
        let floor = 0.05 / modes.len() as f64;
        let components = modes
            .iter()
            .zip(&weights)
            .map(|(mode, w)| Component {
                drift: mode.controls.clone(),
                share: (w / total).max(floor),
                feedback: Some(lqr::linear_feedback(problem, &mode.states, &mode.controls)),
            })
            .collect();
        Self::mixture(components).expect("positive shares")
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

    /// The drift of component `j` at `step` for a rollout in `state`.
    #[inline]
    pub fn drift_at(&self, j: usize, step: usize, state: &PlantState, out: &mut [f64]) {
        self.drift(j, step, out.len(), out);
        if let Some(f) = &self.components[j].feedback {
            f.correct(step, state, out);
        }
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
