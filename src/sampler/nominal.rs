//! The paper's sampler and its warm-started variant: rollouts follow the uncontrolled
//! diffusion (`naive`) or the last step's weighted control sequence, shifted (`nominal`).

use super::StepOutcome;
use super::{Proposal, Sampler, SamplerKind, StepContext, aligned};
use crate::error::Result;
use crate::estimator;
use crate::plant::Plant;

/// `naive` or `nominal`: one open-loop drift (zero for `naive`), the warm start carried as the
/// weighted average of every rollout's inputs.
#[derive(Clone, Debug)]
pub struct Nominal {
    drifted: bool,
    plan: Vec<f64>,
}

impl Nominal {
    /// The uncontrolled diffusion; the warm start only supplies the control when every
    /// rollout dies.
    pub fn naive() -> Self {
        Self {
            drifted: false,
            plan: Vec::new(),
        }
    }
    /// Rollouts drift along the warm start.
    pub fn drifted() -> Self {
        Self {
            drifted: true,
            plan: Vec::new(),
        }
    }
}

/// The warm start after a step: the weighted average of the rollouts' inputs (averaged
/// forward over the window), shifted by one step. `used` is the plan the step followed; after
/// a fallback to the uncontrolled diffusion the old plan is dropped.
pub(crate) fn next_plan<P: Plant>(
    ctx: &StepContext<P>,
    outcome: &StepOutcome,
    used: &[f64],
) -> Vec<f64> {
    let m = ctx.problem.channels();
    let mut plan = aligned(used, ctx.steps, m);
    if outcome.fallback && !outcome.all_dead {
        plan.fill(0.0);
    }
    let updated = estimator::control_sequence(&outcome.rollouts, m, &plan, ctx.window);
    updated[m.min(updated.len())..].to_vec()
}

impl<P: Plant> Sampler<P> for Nominal {
    fn kind(&self) -> SamplerKind {
        if self.drifted {
            SamplerKind::Nominal
        } else {
            SamplerKind::Naive
        }
    }

    fn reset(&mut self) {
        self.plan.clear();
    }

    fn plan(&self) -> Vec<f64> {
        self.plan.clone()
    }

    fn set_plan(&mut self, plan: Vec<f64>) {
        self.plan = plan;
    }

    fn optimise(&self, ctx: &StepContext<P>) -> Result<StepOutcome> {
        let plan = aligned(&self.plan, ctx.steps, ctx.problem.channels());
        let proposal = if self.drifted {
            Proposal::nominal(plan.clone())
        } else {
            Proposal::naive()
        };
        Ok(ctx.draw_with_fallback(proposal, &plan))
    }

    fn advance(&mut self, ctx: &StepContext<P>, outcome: &StepOutcome) {
        self.plan = next_plan(ctx, outcome, &self.plan);
    }

    fn skip(&mut self, steps: usize, channels: usize) {
        super::skip_steps(&mut self.plan, steps, channels);
    }
}
