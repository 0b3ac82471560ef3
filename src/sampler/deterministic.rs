//! The deterministic control (the `lambda -> 0` limit), for comparisons with the
//! path-integral control on the same plant noise: the first control of the lowest-action
//! Laplace mode, re-optimised from the last step's mode every step; no rollouts.

use super::StepOutcome;
use super::{Proposal, Sampler, SamplerKind, StepContext};
use crate::error::Result;
use crate::estimator::Estimate;
use crate::laplace::{self, Laplace};
use crate::plant::Plant;

/// `deterministic`: carries the best mode, shifted.
#[derive(Clone, Debug, Default)]
pub struct Deterministic {
    mode: Option<Vec<f64>>,
}

impl<P: Plant> Sampler<P> for Deterministic {
    fn kind(&self) -> SamplerKind {
        SamplerKind::Deterministic
    }

    fn reset(&mut self) {
        self.mode = None;
    }

    fn plan(&self) -> Vec<f64> {
        self.mode.clone().unwrap_or_default()
    }

    fn set_plan(&mut self, plan: Vec<f64>) {
        self.mode = Some(plan);
    }

    /// The best mode, warm-started from the last one when it still survives, else searched
    /// afresh. Its action is reported as `J` (the `lambda -> 0` limit).
    fn optimise(&self, ctx: &StepContext<P>) -> Result<StepOutcome> {
        let (problem, state, steps) = (ctx.problem, ctx.state, ctx.steps);
        let m = problem.channels();
        let settings = &ctx.settings.laplace;
        let warm = self
            .mode
            .as_ref()
            .and_then(|w| laplace::refine_warm(problem, state, steps, w, settings));
        let l = match warm {
            Some(mode) => Laplace {
                cost_to_go: mode.action,
                modes: vec![mode],
            },
            None => {
                let mut l = laplace::laplace(problem, state, steps, &[], settings, ctx.key);
                l.modes.truncate(1);
                l
            }
        };
        let lambda = problem.noise.lambda();
        let (control, action) = match l.modes.first() {
            Some(mode) => (mode.controls[..m].to_vec(), mode.action),
            None => (vec![0.0; m], f64::INFINITY),
        };
        let alive = action.is_finite();
        let estimate = Estimate::without_rollouts(action, lambda, control);
        Ok(StepOutcome {
            last_draw_ess: estimate.ess,
            last_draw_size: 0,
            abandoned: false,
            estimate,
            rollouts: Vec::new(),
            rollout_steps: steps,
            all_dead: !alive,
            fallback: false,
            laplace: Some(l),
            proposal: Proposal::naive(),
            draws: 0,
            saturated: false,
        })
    }

    fn advance(&mut self, ctx: &StepContext<P>, outcome: &StepOutcome) {
        let m = ctx.problem.channels();
        self.mode = outcome
            .laplace
            .as_ref()
            .and_then(|l| l.modes.first())
            .map(|k| k.controls[m.min(k.controls.len())..].to_vec());
    }

    fn skip(&mut self, steps: usize, channels: usize) {
        if let Some(mode) = &mut self.mode {
            super::skip_steps(mode, steps, channels);
        }
    }
}
