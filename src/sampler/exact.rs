//! The exact optimal control of a slit problem, from the closed form's gradient
//! (`u = nu d/dy log psi`, [`crate::exact::SlitProblem`]): the yardstick the sampled controls
//! are compared with on the same plant noise (`run --compare exact`). No rollouts.

use super::StepOutcome;
use super::{Proposal, Sampler, SamplerKind, StepContext};
use crate::error::Result;
use crate::estimator::Estimate;
use crate::exact::SlitProblem;
use crate::plant::Plant;

/// Applies the closed form's control; reports the closed form's `J`.
#[derive(Clone, Debug)]
pub struct ExactSlit {
    slit: SlitProblem,
}

impl ExactSlit {
    /// The controller of a slit problem with a closed form.
    pub fn new(slit: SlitProblem) -> Self {
        Self { slit }
    }
}

impl<P: Plant> Sampler<P> for ExactSlit {
    fn kind(&self) -> SamplerKind {
        SamplerKind::Exact
    }
    fn reset(&mut self) {}
    fn plan(&self) -> Vec<f64> {
        Vec::new()
    }
    fn set_plan(&mut self, _plan: Vec<f64>) {}

    fn optimise(&self, ctx: &StepContext<P>) -> Result<StepOutcome> {
        let q = &ctx.state.q;
        let (y, f) = (q[self.slit.axis], q[self.slit.forward]);
        let j = self.slit.cost_to_go(y, f, ctx.time);
        let alive = j.is_finite();
        let u = if alive {
            self.slit.control(y, f, ctx.time)
        } else {
            0.0
        };
        let estimate = Estimate::without_rollouts(j, self.slit.lambda, vec![u]);
        Ok(StepOutcome {
            last_draw_ess: estimate.ess,
            last_draw_size: 0,
            abandoned: false,
            estimate,
            rollouts: Vec::new(),
            rollout_steps: ctx.steps,
            all_dead: !alive,
            fallback: false,
            laplace: None,
            proposal: Proposal::naive(),
            draws: 0,
            saturated: false,
        })
    }

    fn advance(&mut self, _ctx: &StepContext<P>, _outcome: &StepOutcome) {}

    fn skip(&mut self, _steps: usize, _channels: usize) {}
}
