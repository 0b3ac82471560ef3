//! The paper's Laplace-guided sampler: a mixture with one component per Laplace mode, each
//! following its mode with the LQR feedback of its Gaussian fluctuations.

use super::StepOutcome;
use super::nominal::next_plan;
use super::{Proposal, Sampler, SamplerKind, StepContext, aligned};
use crate::error::Result;
use crate::laplace::{self, Laplace};
use crate::lqr;
use crate::plant::Plant;
use crate::problem::Problem;
use crate::proposal::{Component, NoiseShaping};

/// `laplace`: the mode search runs every step, warm-started from the last step's modes.
#[derive(Clone, Debug, Default)]
pub struct Guided {
    plan: Vec<f64>,
    /// The last step's modes' control sequences, shifted to the next step.
    modes: Vec<Vec<f64>>,
}

impl<P: Plant> Sampler<P> for Guided {
    fn kind(&self) -> SamplerKind {
        SamplerKind::Laplace
    }

    fn reset(&mut self) {
        self.plan.clear();
        self.modes.clear();
    }

    fn plan(&self) -> Vec<f64> {
        self.plan.clone()
    }

    fn set_plan(&mut self, plan: Vec<f64>) {
        self.plan = plan;
    }

    fn optimise(&self, ctx: &StepContext<P>) -> Result<StepOutcome> {
        let plan = aligned(&self.plan, ctx.steps, ctx.problem.channels());
        let l = laplace::laplace(
            ctx.problem,
            ctx.state,
            ctx.steps,
            &self.modes,
            &ctx.settings.laplace,
            ctx.key,
        );
        let proposal = if l.modes.is_empty() {
            Proposal::nominal(plan.clone())
        } else {
            Proposal::laplace(ctx.problem, &l)
        };
        let mut outcome = ctx.draw_with_fallback(proposal, &plan);
        outcome.laplace = Some(l);
        Ok(outcome)
    }

    fn advance(&mut self, ctx: &StepContext<P>, outcome: &StepOutcome) {
        let m = ctx.problem.channels();
        self.plan = next_plan(ctx, outcome, &self.plan);
        if let Some(l) = &outcome.laplace {
            self.modes = l
                .modes
                .iter()
                .map(|k| k.controls[m.min(k.controls.len())..].to_vec())
                .collect();
        }
    }

    fn skip(&mut self, steps: usize, channels: usize) {
        super::skip_steps(&mut self.plan, steps, channels);
        for mode in &mut self.modes {
            super::skip_steps(mode, steps, channels);
        }
    }
}

impl Proposal {
    /// One component per Laplace mode: the Gaussian of the mode's linear-quadratic expansion
    /// ([`lqr::linear_law`]), following the mode with the LQR feedback and drawing each step's
    /// noise with that law's covariance `lambda Q_uu^-1` (the plant's `nu/dt` narrowed where
    /// the costs ahead are sharp). With the plant's own `nu/dt` the weights of a 7-joint arm's
    /// 350 inputs collapsed (median ESS 11 of 200 on arm_reach, against 185 with it). Shares
    /// are proportional to the modes' Laplace weights `exp(-S/lambda)` but at least a
    /// twentieth of an equal share: the Laplace weights are off by the modes' fluctuation
    /// terms, and a mode that gets no samples cannot correct them. Any shares keep `psi`
    /// unbiased (balance heuristic; the exact Gaussian density ratio weighs the narrowed
    /// noise).
    pub fn laplace<P: Plant>(problem: &Problem<P>, laplace: &Laplace) -> Self {
        let modes = &laplace.modes;
        if modes.is_empty() {
            return Self::naive();
        }
        // A twentieth of an equal share at least: nothing refits these shares.
        let shares =
            crate::laplace::mode_shares(modes, problem.noise.lambda(), 0.05 / modes.len() as f64);
        let components = modes
            .iter()
            .zip(shares)
            .map(|(mode, share)| {
                let law = lqr::linear_law(problem, &mode.states, &mode.controls, None, None);
                Component {
                    drift: mode.controls.clone(),
                    share,
                    feedback: Some(law.feedback),
                    noise_scale: 1.0,
                    shaping: NoiseShaping::from_covariances(
                        problem.noise.nu(),
                        problem.dt,
                        &law.covariance,
                    ),
                }
            })
            .collect();
        Self::mixture(components).expect("positive shares")
    }
}
