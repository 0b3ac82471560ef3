//! The paper's Laplace-guided sampler: a mixture with one component per Laplace mode, each
//! following its mode with the LQR feedback of its Gaussian fluctuations.

use super::nominal::next_plan;
use super::{Proposal, Sampler, SamplerKind, StepContext, aligned};
use crate::controller::StepOutcome;
use crate::error::Result;
use crate::laplace;
use crate::plant::Plant;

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
