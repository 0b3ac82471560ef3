//! Adaptive importance sampling: path integral cross entropy (Kappen & Ruiz 2016) inside
//! every control step.
//!
//! The proposal is a feedback law `u_q(x, t_k) = ubar_k + K_k (x - xbar_k)` with the plant's
//! own noise. Each draw of rollouts is weighed exactly (Girsanov: any adapted drift keeps the
//! weights unbiased), and the law is refitted to the weighted rollouts by weighted least
//! squares of the inputs `v_k` on the states `x_k`, step by step, pooled over neighbouring
//! steps with a triangular kernel (the fit's noise would otherwise be white in time and cost
//! weight variance in every step). The closer the law is to the optimal control, the nearer
//! the weights are to uniform (the optimal control is the zero-variance proposal).
//!
//! **Which draws are the estimate.** Whether a draw is the last of its step is decided before
//! it is drawn: it is the last when the draw before it (in this step, or the previous control
//! step's last draw) reached the target effective sample size, or when the budget is spent.
//! Every draw's proposal is a function of earlier draws only, so its `psi` is unbiased given
//! them. The estimate combines the draws of fitted laws with coefficients fixed before each
//! draw and summing to one (`combine`), which keeps it unbiased; the last draw draws from its
//! own streams, so that estimates at nearby states share their noise.
//!
//! **Modes.** Where the killing sets decide the weights (a start four standard deviations
//! from the openings), a mode search finds the problem's modes (paths through different
//! openings) and the proposal becomes a mixture with one law per mode, each refitted to the
//! rollouts it drew, its share the fraction of the weight they carry. The fit pools the draws
//! of one step: every draw is an importance sample of the same optimal path measure.
//!
//! **Exploration.** When no smooth sequence survives either, the next draw is the
//! uncontrolled diffusion with its noise covariance widened fourfold (up to 256-fold), weighed
//! with the exact Gaussian density ratio. Its weights are degenerate, but the few survivors
//! say where the openings are; the law fitted to them is sampled with the plant's own noise
//! again.

use super::StepOutcome;
use super::budget::{Meter, Work};
use super::combine::Combination;
use super::planner::Planned;
use super::{Component, NoiseShaping, Proposal, Sampler, SamplerKind, StepContext, aligned};
use crate::error::Result;
use crate::lqr::{self, Feedback};
use crate::plant::{Plant, PlantState};
use crate::rng::StreamKey;
use crate::rollout::Rollout;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

/// How hard the adaptive sampler works in one control step.
#[derive(Clone, Debug, PartialEq)]
pub struct AdaptiveSettings {
    /// A draw whose effective sample size reaches this fraction of the samples ends the
    /// adaptation: the next draw is the last.
    pub target_ess: f64,
    /// Draws per control step at most, the estimate included.
    pub iterations: usize,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        Self {
            target_ess: 0.2,
            iterations: 8,
        }
    }
}

/// An adaptation draw whose ESS is below this factor times the previous one's ends the
/// adaptation (once the ESS is reliable): more draws would not buy a better proposal.
const PLATEAU: f64 = 1.2;
/// Smallest number of sequences a mode search tries.
const SEARCH_MIN: usize = 256;
/// Largest widening of the noise covariance while exploring.
const MAX_EXPLORE: f64 = 256.0;
/// Widening factor per all-dead draw.
const EXPLORE_FACTOR: f64 = 4.0;
/// The streams of the estimate's draw, whichever draw of its step it is: estimates at nearby
/// states (a grid of `J`, or a finite difference of it) then share their noise when their
/// laws agree, as a fixed sampler's do. No adaptation draw uses them (a draw's index is below
/// the iteration budget), so the estimate stays independent of the draws its law was fitted to.
const ESTIMATE_STREAM: u64 = u32::MAX as u64;

/// The feedback law of a proposal, over `steps` steps.
#[derive(Clone, Debug)]
struct Policy {
    /// `ubar_k`, `steps x m`.
    drift: Vec<f64>,
    /// Gains in [`Feedback`]'s convention (`u = ubar_k - G_k (x - xbar_k)`), `steps x m x n`.
    gains: Vec<f64>,
    /// `xbar_k`, `steps x n`.
    reference: Vec<f64>,
    n: usize,
    noise_scale: f64,
    /// The input covariance per step, when not the plant's own.
    shaping: Option<NoiseShaping>,
    /// Its share of the rollouts in a mixture of laws.
    share: f64,
    /// The plant's models along the path its gains were expanded around (`None`: not
    /// expanded, or shifted off that path).
    models: Option<Arc<lqr::Models>>,
}

impl Policy {
    /// No drift and no feedback, with the noise widened by `noise_scale`.
    fn zero(noise_scale: f64, n: usize) -> Self {
        Self {
            drift: Vec::new(),
            gains: Vec::new(),
            reference: Vec::new(),
            n,
            noise_scale,
            shaping: None,
            share: 1.0,
            models: None,
        }
    }

    fn component(&self, steps: usize, m: usize) -> Component {
        Component {
            drift: aligned(&self.drift, steps, m),
            share: self.share,
            feedback: (!self.reference.is_empty()).then(|| Feedback {
                n: self.n,
                gains: self.gains.clone(),
                reference: self.reference.clone(),
            }),
            noise_scale: self.noise_scale,
            shaping: self.shaping.clone(),
        }
    }

    /// The law `steps` control steps later (of `m` channels; one: the receding horizon's
    /// next control step).
    fn shifted(mut self, m: usize, steps: usize) -> Self {
        let n = self.n;
        self.drift.drain(..(steps * m).min(self.drift.len()));
        self.gains.drain(..(steps * m * n).min(self.gains.len()));
        self.reference
            .drain(..(steps * n).min(self.reference.len()));
        self.shaping = self.shaping.map(|s| s.shifted(steps));
        if steps > 0 {
            self.models = None;
        }
        self
    }

    /// A law that only drifts along a given control sequence.
    fn open_loop(drift: Vec<f64>, n: usize, share: f64) -> Self {
        Self {
            drift,
            share,
            ..Self::zero(1.0, n)
        }
    }
}

/// The range of the clearance barrier that the proposals' linear-quadratic expansions carry
/// (the mode search's), so that their Newton steps go around the killing sets instead of into
/// them and their feedback pushes rollouts away from them ([`lqr::linear_law`]; the `laplace`
/// sampler's Gaussian components are built without it).
fn barrier<P: Plant>(ctx: &StepContext<P>) -> Option<f64> {
    Some(ctx.settings.laplace.barrier_range)
}

/// The law a step starts from when nothing is carried, and explores with: no drift for a
/// plant that rests without input; for one that needs holding (an arm under gravity) its
/// holding input at every step ([`crate::laplace::resting_sequence`]) with the LQR feedback
/// around the path that gives, so that the first draw does not fall into the limits.
fn rest_law<P: Plant>(ctx: &StepContext<P>, noise_scale: f64, n: usize) -> Policy {
    let (problem, state, steps) = (ctx.problem, ctx.state, ctx.steps);
    let Some(drift) = crate::laplace::holding_sequence(problem, state, steps) else {
        return Policy::zero(noise_scale, n);
    };
    let path = crate::laplace::noise_free_path(problem, state, steps, &drift);
    let feedback = (path.len() == steps + 1)
        .then(|| lqr::linear_feedback(problem, &path, &drift, barrier(ctx)));
    Policy {
        drift,
        noise_scale,
        ..feedback.map_or_else(
            || Policy::zero(noise_scale, n),
            |f| Policy {
                gains: f.gains,
                reference: f.reference,
                ..Policy::zero(noise_scale, f.n)
            },
        )
    }
}

/// The proposal of a mixture of laws (one per mode of the problem).
fn proposal(laws: &[Policy], steps: usize, m: usize) -> Proposal {
    if let [law] = laws
        && law.reference.is_empty()
        && law.noise_scale == 1.0
        && law.shaping.is_none()
    {
        return Proposal::nominal(aligned(&law.drift, steps, m));
    }
    Proposal::mixture(laws.iter().map(|l| l.component(steps, m)).collect())
        .expect("positive shares")
}

/// Smallest share a mode's law keeps in the mixture: its share is estimated from a few
/// rollouts, and a mode that gets none cannot show that it matters.
const MIN_SHARE: f64 = 0.05;
/// A mode whose rollouts carry less than this fraction of the weight is dropped.
const DROP_SHARE: f64 = 1e-3;

/// The mixture of laws fitted to weighted rollouts: each component's law is fitted to the
/// rollouts it drew ([`fit`]), and its share is the fraction of the weight they carry: the
/// estimate of the fraction of `psi` in its mode, the optimal share when the modes do not
/// overlap. A component whose own rollouts have fewer than [`RELIABLE_ESS`] effective samples
/// does not say how much its mode weighs (its law may still be far from the mode), so it keeps
/// at least the share it was drawn with: a few early rollouts cannot starve a mode. Shares are
/// at least [`MIN_SHARE`]; components whose rollouts all died, or carry almost no weight
/// though reliable, are dropped; `None` when none is left. Only reliable components refine a
/// blocked Newton step (`refine`, see [`fit`]): the barrier stage costs tens of milliseconds,
/// and a law its rollouts say little about gains nothing from it.
///
/// [`RELIABLE_ESS`]: crate::estimator::RELIABLE_ESS
fn fit_mixture<P: Plant>(
    ctx: &StepContext<P>,
    rollouts: &[Rollout],
    fit_ess: f64,
    refine: bool,
    drawn_from: Option<&Proposal>,
    models: &[Option<Arc<lqr::Models>>],
) -> Option<Vec<Policy>> {
    let parts = rollouts
        .iter()
        .map(|r| r.component.unwrap_or(0))
        .max()
        .map_or(0, |j| j + 1);
    let prior = |j: usize| drawn_from.and_then(|p| p.components().get(j));
    let model = |j: usize| models.get(j).cloned().flatten();
    if parts <= 1 {
        return fit(ctx, rollouts, fit_ess, refine, prior(0), model(0)).map(|law| vec![law]);
    }
    let weights = crate::estimator::normalized_weights(rollouts)?;
    let mut laws: Vec<Policy> = Vec::new();
    for j in 0..parts {
        let (own, w): (Vec<Rollout>, Vec<f64>) = rollouts
            .iter()
            .zip(&weights)
            .filter(|(r, _)| r.component.unwrap_or(0) == j)
            .map(|(r, w)| (r.clone(), *w))
            .unzip();
        let mass: f64 = w.iter().sum();
        let squares: f64 = w.iter().map(|x| x * x).sum();
        let reliable = mass > 0.0 && mass * mass / squares >= crate::estimator::RELIABLE_ESS;
        let drawn = own.len() as f64 / rollouts.len() as f64;
        let share = if reliable { mass } else { mass.max(drawn) };
        if mass > 0.0
            && (share >= DROP_SHARE || !reliable)
            && let Some(mut law) = fit(
                ctx,
                &own,
                (fit_ess * drawn).max(1.0),
                refine && reliable,
                prior(j),
                model(j),
            )
        {
            law.share = share.max(MIN_SHARE);
            laws.push(law);
        }
    }
    (!laws.is_empty()).then_some(laws)
}

/// `adaptive`: carries the laws fitted to the last step's estimate, shifted, and whether that
/// estimate reached the target (then the next step's first draw is its estimate).
#[derive(Debug, Default)]
pub struct Adaptive {
    /// One law per mode (empty: none carried).
    carried: Vec<Policy>,
    good: bool,
    /// The effective sample size of the draw the carried laws were fitted to.
    carried_ess: f64,
    /// Under a wall clock: the mode search running on the planner thread.
    planned: Option<Planned<Vec<Policy>>>,
    /// Under a wall clock: the step needed a mode search it had no time for.
    wants_search: AtomicBool,
    /// The plant's models along the paths of the laws the last estimate was drawn from, for
    /// its carry.
    step_models: Mutex<Vec<Option<Arc<lqr::Models>>>>,
}

/// Half-width (steps) of the kernel that pools the fit over neighbouring steps: a sixteenth
/// of the rollout, the time scale on which the optimal control of a smooth problem changes.
fn half_width(steps: usize) -> usize {
    (steps / 16).max(1)
}

/// Tempered weights `w^beta` (normalised) with the largest `beta <= 1` whose effective sample
/// size is at least `floor`: the fit moves the law towards the weighted rollouts by as much as
/// `floor` samples can say reliably (the cross-entropy method's elite fraction, as a
/// temperature). The estimate never uses them; only the exact weights are importance weights.
fn tempered(log_w: &[f64], floor: f64) -> Vec<f64> {
    let max = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let weights = |beta: f64| -> Vec<f64> {
        let w: Vec<f64> = log_w.iter().map(|l| (beta * (l - max)).exp()).collect();
        let total: f64 = w.iter().sum();
        w.into_iter().map(|x| x / total).collect()
    };
    let ess = |w: &[f64]| 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    let full = weights(1.0);
    if ess(&full) >= floor {
        return full;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if ess(&weights(mid)) >= floor {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    weights(lo)
}

/// The law fitted to weighted rollouts that kept their states and inputs, or `None` when
/// every rollout died: the drift is the (tempered) weighted mean input of each step, pooled
/// over neighbouring steps; the gains are the LQR feedback of the smooth costs around the
/// weighted mean path ([`lqr::linear_feedback`]), corrected by the weighted least squares of
/// the inputs' residuals on the states (what the smooth expansion misses: obstacles). The
/// correction is a ridge regression towards the LQR gains. `first_order`: regress on `q` only
/// (a velocity-driven plant's `v` is its last input, not a state). `prior`: the component
/// the rollouts were drawn from, whose gains and noise the fit keeps instead of expanding the
/// costs again (no Newton step then): a step with a deadline carries its law that way, in a
/// tenth of the time (the expansion's finite-difference models and two Riccati passes took
/// 10 of an arm's 12 ms).
/// `models`: the plant's models along a nearby path, which the expansion uses instead of
/// making its own (the carry's, from the step's fit: see [`Adaptive::carry`]).
fn fit<P: Plant>(
    ctx: &StepContext<P>,
    rollouts: &[Rollout],
    fit_ess: f64,
    refine: bool,
    prior: Option<&Component>,
    models: Option<Arc<lqr::Models>>,
) -> Option<Policy> {
    let (problem, state, steps) = (ctx.problem, ctx.state, ctx.steps);
    let m = problem.channels();
    let n = state.q.len() + state.v.len();
    let f = if problem.plant.first_order() {
        state.q.len()
    } else {
        n
    };
    let live: Vec<&Rollout> = rollouts
        .iter()
        .filter(|r| {
            r.log_weight > f64::NEG_INFINITY
                && r.states.len() > steps * n
                && r.inputs.len() >= steps * m
        })
        .collect();
    if live.is_empty() {
        return None;
    }
    let log_w: Vec<f64> = live.iter().map(|r| r.log_weight).collect();
    let weights = tempered(&log_w, fit_ess);
    let ess = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();

    // Weighted mean path (states 0..=steps) and per-step mean inputs.
    let mut mean_v = vec![0.0; steps * m];
    let mut mean_x = vec![0.0; (steps + 1) * n];
    for (r, w) in live.iter().zip(&weights) {
        for (a, v) in mean_v.iter_mut().zip(&r.inputs[..steps * m]) {
            *a += w * v;
        }
        for (a, x) in mean_x.iter_mut().zip(&r.states[..(steps + 1) * n]) {
            *a += w * x;
        }
    }
    let h = half_width(steps);
    let pool = |k: usize| (k.saturating_sub(h), (k + h).min(steps - 1));
    let kappa = |j: usize, k: usize| (h + 1 - j.abs_diff(k)) as f64;
    let mut drift = vec![0.0; steps * m];
    for k in 0..steps {
        let (lo, hi) = pool(k);
        let norm: f64 = (lo..=hi).map(|j| kappa(j, k)).sum();
        for j in lo..=hi {
            for c in 0..m {
                drift[k * m + c] += kappa(j, k) / norm * mean_v[j * m + c];
            }
        }
    }

    // The LQR prior around the mean path.
    let nq = state.q.len();
    let path: Vec<PlantState> = mean_x
        .chunks_exact(n)
        .map(|x| PlantState {
            q: x[..nq].to_vec(),
            v: x[nq..].to_vec(),
        })
        .collect();
    let kept = prior.and_then(|c| {
        c.feedback
            .as_ref()
            .filter(|f| f.gains.len() == steps * m * n)
            .map(|f| (f.gains.clone(), c.shaping.clone()))
    });
    let (mut gains, shaping, blocked, models) = match kept {
        Some((gains, shaping)) => (gains, shaping, false, None),
        None => {
            let law = lqr::linear_law(problem, &path, &drift, barrier(ctx), models);
            let (step, blocked) = newton_step(
                ctx,
                &drift,
                &law.feedback.gains,
                &mean_x[..steps * n],
                &law.feedforward,
            );
            for (d, k) in drift.iter_mut().zip(&law.feedforward) {
                *d += step * k;
            }
            let shaping =
                NoiseShaping::from_covariances(problem.noise.nu(), problem.dt, &law.covariance);
            (law.feedback.gains, shaping, blocked, Some(law.models))
        }
    };
    // A Newton step that a killing set blocks entirely: the Laplace search's barrier stage
    // moves the mean path as far as the killing sets let it, where its gradient is cheap
    // ([`cheap_gradient`]) and only while adapting, not for every warm start. Elsewhere the
    // proposal barrier of the expansion ([`barrier`]) already steers the step around them.
    let mut refined_path = None;
    if blocked && refine && cheap_gradient(ctx) {
        let settings = &ctx.settings.laplace;
        if let Some(mode) = crate::laplace::refine_warm(problem, state, steps, &drift, settings) {
            drift = mode.controls;
            refined_path = Some(
                mode.states[..steps]
                    .iter()
                    .flat_map(|x| x.q.iter().chain(&x.v).copied())
                    .collect::<Vec<f64>>(),
            );
        }
    }

    // Per-step weighted covariances of the regressors and of the residuals of the inputs
    // from the prior law.
    // (Column-major slices: `(i, j)` of an `f x f` matrix is `i + j f`, of `m x f` `c + i m`.
    // The products keep the order `(w dx_i) dx_j`, so that the sums are the same numbers
    // however the loops are laid out.)
    let mut cxx = vec![DMatrix::<f64>::zeros(f, f); steps];
    let mut crx = vec![DMatrix::<f64>::zeros(m, f); steps];
    let mut crr = vec![vec![0.0; m]; steps];
    let mut dx = vec![0.0; n];
    let mut wdx = vec![0.0; f];
    let mut res = vec![0.0; m];
    let mut wres = vec![0.0; m];
    for k in 0..steps {
        let mx = &mean_x[k * n..(k + 1) * n];
        let g = &gains[k * m * n..(k + 1) * m * n];
        let (xx, rx) = (cxx[k].as_mut_slice(), crx[k].as_mut_slice());
        for (r, &w) in live.iter().zip(&weights) {
            for ((d, s), x) in dx.iter_mut().zip(&r.states[k * n..(k + 1) * n]).zip(mx) {
                *d = s - x;
            }
            for c in 0..m {
                let correction: f64 = g[c * n..(c + 1) * n]
                    .iter()
                    .zip(&dx)
                    .map(|(g, d)| g * d)
                    .sum();
                res[c] = r.inputs[k * m + c] - mean_v[k * m + c] + correction;
                crr[k][c] += w * res[c] * res[c];
                wres[c] = w * res[c];
            }
            for (a, d) in wdx.iter_mut().zip(&dx[..f]) {
                *a = w * d;
            }
            for j in 0..f {
                let dj = dx[j];
                for (x, a) in xx[j + j * f..(j + 1) * f].iter_mut().zip(&wdx[j..]) {
                    *x += a * dj;
                }
                for (x, a) in rx[j * m..(j + 1) * m].iter_mut().zip(&wres) {
                    *x += a * dj;
                }
            }
        }
        for i in 0..f {
            for j in 0..i {
                xx[j + i * f] = xx[i + j * f];
            }
        }
    }
    let mut sxx = DMatrix::<f64>::zeros(f, f);
    let mut srx = DMatrix::<f64>::zeros(m, f);
    let mut srr = vec![0.0; m];
    for k in 0..steps {
        let (lo, hi) = pool(k);
        sxx.fill(0.0);
        srx.fill(0.0);
        srr.fill(0.0);
        for j in lo..=hi {
            let kj = kappa(j, k);
            for (s, c) in sxx.as_mut_slice().iter_mut().zip(cxx[j].as_slice()) {
                *s += c * kj;
            }
            for (s, c) in srx.as_mut_slice().iter_mut().zip(crx[j].as_slice()) {
                *s += c * kj;
            }
            for c in 0..m {
                srr[c] += crr[j][c] * kj;
            }
        }
        let pooled = (ess * (hi - lo + 1) as f64).max(1.0);
        if let Some(gain) = regress(&sxx, &srx, &srr, pooled) {
            for c in 0..m {
                for i in 0..f {
                    // Feedback's convention is u = ubar - G (x - xbar).
                    gains[(k * m + c) * n + i] -= gain[(c, i)];
                }
            }
        }
    }
    mean_x.truncate(steps * n);
    if let Some(path) = refined_path {
        mean_x = path;
    }
    Some(Policy {
        drift,
        gains,
        reference: mean_x,
        n,
        noise_scale: 1.0,
        shaping,
        share: 1.0,
        models,
    })
}

/// How far to take the Gauss-Newton step `k` of the smooth costs from the weighted mean law:
/// the fraction among 1, 1/2, 1/4 and 0 whose noise-free rollout has the lowest action and
/// survives. The step ignores the killing sets, and a path pushed into one dies, so the
/// weighted mean's own answer (0) is always among the candidates. Also says whether a
/// killing set blocked every non-zero fraction.
fn newton_step<P: Plant>(
    ctx: &StepContext<P>,
    drift: &[f64],
    gains: &[f64],
    reference: &[f64],
    feedforward: &[f64],
) -> (f64, bool) {
    const FRACTIONS: [f64; 4] = [1.0, 0.5, 0.25, 0.0];
    if feedforward.iter().all(|k| *k == 0.0) {
        return (0.0, false);
    }
    let n = ctx.state.q.len() + ctx.state.v.len();
    let components = FRACTIONS
        .iter()
        .map(|a| Component {
            drift: drift
                .iter()
                .zip(feedforward)
                .map(|(d, k)| d + a * k)
                .collect(),
            share: 1.0,
            feedback: Some(Feedback {
                n,
                gains: gains.to_vec(),
                reference: reference.to_vec(),
            }),
            noise_scale: 1.0,
            shaping: None,
        })
        .collect::<Vec<_>>();
    let actions =
        crate::laplace::noise_free_actions(ctx.problem, ctx.state, ctx.steps, &components);
    let blocked = actions[..FRACTIONS.len() - 1]
        .iter()
        .all(|s| !s.is_finite());
    let best = actions
        .iter()
        .zip(FRACTIONS)
        .filter(|(s, _)| s.is_finite())
        .min_by(|x, y| x.0.total_cmp(y.0))
        .map_or(0.0, |(_, a)| a);
    (best, blocked)
}

/// The gains of the residuals `r` on the regressors that vary, `K = C_rx (C_xx + ridge)^-1`,
/// with a ridge of `(p + 1)/samples` times their variances (`p` regressors, `samples`
/// effective samples pooled), each channel's row shrunk by the positive-part James-Stein
/// factor `1 - 2 p / (samples R^2)`: with no signal the regression still explains a fraction
/// `p / samples` of the residuals' variance, and a gain fitted to that noise would cost weight
/// variance in every step it acts. A correction is kept only where the data carry one.
fn regress(
    cxx: &DMatrix<f64>,
    crx: &DMatrix<f64>,
    crr: &[f64],
    samples: f64,
) -> Option<DMatrix<f64>> {
    let f = cxx.nrows();
    let largest = (0..f).map(|i| cxx[(i, i)]).fold(0.0f64, f64::max);
    if largest <= 0.0 {
        return None;
    }
    let used: Vec<usize> = (0..f).filter(|&i| cxx[(i, i)] > 1e-12 * largest).collect();
    let p = used.len();
    let ridge = (p as f64 + 1.0) / samples;
    let a = DMatrix::from_fn(p, p, |i, j| {
        let v = cxx[(used[i], used[j])];
        if i == j { v * (1.0 + ridge) } else { v }
    });
    let chol = a.cholesky()?;
    let m = crx.nrows();
    let mut gain = DMatrix::<f64>::zeros(m, f);
    for c in 0..m {
        let b = DVector::from_fn(p, |i, _| crx[(c, used[i])]);
        let k = chol.solve(&b);
        let explained = k.dot(&b);
        if !(crr[c] > 0.0 && explained > 0.0) {
            continue;
        }
        let r2 = explained / crr[c];
        let shrink = (1.0 - 2.0 * p as f64 / (samples * r2)).max(0.0);
        for (i, &u) in used.iter().enumerate() {
            gain[(c, u)] = shrink * k[i];
        }
    }
    Some(gain)
}

/// Whether a finite-difference gradient of the action (one noise-free rollout per step and
/// channel) costs no more than a draw of the samples: the point mass's few channels, not an
/// arm's (`steps x 7` rollouts per gradient, against 200 in a draw).
fn cheap_gradient<P: Plant>(ctx: &StepContext<P>) -> bool {
    ctx.steps * ctx.problem.channels() <= ctx.settings.samples
}

/// A mode search: smooth random sequences rolled out noise-free and grouped into regions of
/// path space (the Laplace search's first stage, on at least [`SEARCH_MIN`] sequences). Where
/// the gradient is cheap ([`cheap_gradient`]) the best of each region is refined by all three
/// of the Laplace search's barrier stages, so that it threads an opening instead of grazing
/// it: on the Fig. 2 grid at N = 100, between the openings (y from 0.5 to 3.5), they took the
/// largest error of seeds 1-3 from 0.164, 0.109 and 0.055 to 0.070, 0.061 and 0.037. Where it
/// is not (an arm), the best of each region is taken as it is, and the fits that follow move
/// it, their expansions carrying the proposal barrier: one barrier stage of L-BFGS per region
/// took 3.5 to 6 s of the UR5's first step past a ball (ur5_past_ball), the unrefined regions
/// 45 to 85 ms, with the same episodes reaching, and on ten drawn reaches past one to three
/// obstacles 30 of 30 episodes reached with them against 29 with the refinement.
/// One law per distinct mode: its control sequence with the
/// LQR feedback of the smooth costs around its path, with the Laplace weights `exp(-S/lambda)`
/// as shares, at least [`MIN_SHARE`] (the fits that follow correct them from the weights).
/// Empty if no sequence survives.
fn search_modes<P: Plant>(ctx: &StepContext<P>, draw: usize) -> Vec<Policy> {
    let started = std::time::Instant::now();
    let key = StreamKey {
        index: (draw as u64) << 32,
        ..ctx.key
    };
    let settings = &ctx.settings.laplace;
    let (problem, state, steps) = (ctx.problem, ctx.state, ctx.steps);
    let (found, merge) = crate::laplace::distinct_random_sequences(
        problem,
        state,
        steps,
        ctx.settings.samples.max(SEARCH_MIN),
        settings,
        key,
    );
    let full = cheap_gradient(ctx);
    let mut modes: Vec<crate::laplace::Mode> = Vec::new();
    // Under a deadline (the pre-start plan's) the refinements share half the time left
    // equally, best region first; the draws and fits after the search take the rest.
    let refine_by = ctx.budget.deadline.map(|d| {
        let now = std::time::Instant::now();
        now + d.saturating_duration_since(now) / 2
    });
    let regions = found.len();
    for (i, sequence) in found.into_iter().enumerate() {
        let stop = refine_by.map(|t| {
            let now = std::time::Instant::now();
            now + t.saturating_duration_since(now) / (regions - i) as u32
        });
        let refined = if full {
            crate::laplace::refine_fully(problem, state, steps, sequence, settings, stop)
        } else {
            crate::laplace::unrefined(problem, state, steps, sequence)
        };
        if let Some(mode) = refined
            && !modes
                .iter()
                .any(|k| crate::laplace::same_mode(problem, state, k, &mode, merge))
        {
            modes.push(mode);
        }
    }
    let shares = crate::laplace::mode_shares(&modes, problem.noise.lambda(), MIN_SHARE);
    let laws = modes
        .into_iter()
        .zip(shares)
        .map(|(mode, share)| {
            let feedback =
                lqr::linear_feedback(problem, &mode.states, &mode.controls, barrier(ctx));
            Policy {
                share,
                drift: mode.controls,
                gains: feedback.gains,
                reference: feedback.reference,
                ..Policy::zero(1.0, feedback.n)
            }
        })
        .collect();
    ctx.meter.time(Work::Search, started);
    laws
}

impl Adaptive {
    fn target<P: Plant>(ctx: &StepContext<P>) -> f64 {
        ctx.settings.adaptive.target_ess * ctx.settings.samples as f64
    }
}

impl<P: Plant> Sampler<P> for Adaptive {
    fn kind(&self) -> SamplerKind {
        SamplerKind::Adaptive
    }

    fn reset(&mut self) {
        self.carried.clear();
        self.good = false;
        self.carried_ess = 0.0;
        self.step_models.get_mut().expect("not poisoned").clear();
        // A search of the last episode is of no use to the next; it is waited for here, between
        // episodes, so that it does not take a core from the next episode's steps.
        if let Some(search) = self.planned.take() {
            search.result();
        }
        self.wants_search.store(false, Ordering::Relaxed);
    }

    /// The drift of the law with the largest share.
    fn plan(&self) -> Vec<f64> {
        self.carried
            .iter()
            .max_by(|a, b| a.share.total_cmp(&b.share))
            .map(|p| p.drift.clone())
            .unwrap_or_default()
    }

    fn set_plan(&mut self, plan: Vec<f64>) {
        // The state dimension is not known here; an open-loop law has no feedback rows.
        self.carried = vec![Policy::open_loop(plan, 0, 1.0)];
        self.good = false;
        self.carried_ess = 0.0;
    }

    fn optimise(&self, ctx: &StepContext<P>) -> Result<StepOutcome> {
        let m = ctx.problem.channels();
        let n = ctx.state.q.len() + ctx.state.v.len();
        let target = Self::target(ctx);
        let iterations = ctx.settings.adaptive.iterations.max(1);
        // A cold start among killing sets searches for the modes first: a single law fitted
        // to rollouts that pass on both sides of an obstacle averages the two, and follows
        // whichever side its next draws favour, never to see the other again.
        let budget = &ctx.budget;
        let samples = ctx.settings.samples;
        // The wall ms a mode search is expected to take (its noise-free sequences cost about
        // as much as rollouts), and whether one fits with a draw after it.
        let search_ms = budget
            .draw_ms(samples.max(SEARCH_MIN), ctx.steps)
            .max(budget.pace.search_ms);
        let room_to_search = |after_ms: f64| budget.left_ms() >= search_ms + after_ms;
        let mut searched = self.carried.is_empty()
            && !ctx.problem.costs.hazards.killing.is_empty()
            && (budget.cold_search || room_to_search(budget.draw_ms(samples, ctx.steps)));
        let mut laws = if self.carried.is_empty() {
            let found = if searched {
                search_modes(ctx, 0)
            } else {
                Vec::new()
            };
            if found.is_empty() {
                vec![rest_law(ctx, 1.0, n)]
            } else {
                found
            }
        } else {
            self.carried.clone()
        };
        let mut decided_last = self.good && !self.carried.is_empty();
        let mut explore = 1.0;
        // The rollouts of this step's draws from the current set of laws (see `fit_mixture`).
        let mut pool: Vec<Rollout> = Vec::new();
        let mut u0 = vec![0.0; m];
        // The estimate combines the draws whose laws were fitted to an earlier draw
        // (`combine`); `lineage` counts the sets of laws, whose components are numbered anew.
        let mut combination = Combination::new();
        // The effective sample size of the draw the current laws were fitted to (`None`: the
        // laws are a guess): the coefficient of their draw, and the bar a plateau is judged by.
        let mut predicted = (!self.carried.is_empty()).then_some(self.carried_ess);
        let mut lineage = 0;
        // The longest draw-and-fit of this step so far (ms): under a deadline a draw is the
        // last when another after it would not fit.
        let mut iteration_ms = budget.draw_ms(samples, ctx.steps) + budget.pace.fit_ms;
        for draw in 0..iterations {
            let started = std::time::Instant::now();
            let left = budget.left_ms();
            let last = decided_last || draw + 1 == iterations || left < 2.0 * iteration_ms;
            // A last draw takes what time is left; an earlier one the full number, if it fits.
            let size =
                budget.samples_within(samples, ctx.steps, if last { left } else { 0.5 * left });
            let proposal = proposal(&laws, ctx.steps, m);
            u0.fill(0.0);
            if !proposal.is_naive() {
                let main = (0..laws.len())
                    .max_by(|&a, &b| laws[a].share.total_cmp(&laws[b].share))
                    .unwrap_or(0);
                proposal.drift_at(main, 0, ctx.state, &mut u0);
            }
            let key = StreamKey {
                index: if last { ESTIMATE_STREAM } else { draw as u64 } << 32,
                ..ctx.key
            };
            let coefficient = combination.coefficient(last, predicted, target);
            let weigh = |rollouts: &[Rollout]| {
                crate::estimator::estimate(rollouts, ctx.problem.noise.lambda(), &u0, ctx.window)
            };
            // The outcome of the pooled `estimate`, with `own` the rollouts of the last laws.
            let outcome = |estimate: crate::estimator::Estimate,
                           own: Vec<Rollout>,
                           proposal: Proposal,
                           draws: usize,
                           last_draw_ess: f64,
                           last_draw_size: usize,
                           abandoned: bool| StepOutcome {
                all_dead: !estimate.cost_to_go.is_finite(),
                estimate,
                rollouts: own,
                rollout_steps: ctx.steps,
                fallback: false,
                laplace: None,
                proposal,
                draws,
                last_draw_ess,
                last_draw_size,
                abandoned,
                saturated: false,
            };
            let Some((rollouts, estimate)) = ctx.draw_of(size, &proposal, key, true, &u0) else {
                // The deadline came during the draw: the estimate is the draws' before it
                // (their coefficients were fixed before each was drawn; the abandoned one's
                // share is spread over them in proportion), else there is none.
                return Ok(match combination.pooled_so_far(lineage) {
                    Some((pooled, own, last_draw_size)) => {
                        let last_draw_ess = weigh(&own[own.len() - last_draw_size..]).ess;
                        let estimate = weigh(&pooled);
                        outcome(
                            estimate,
                            own,
                            proposal,
                            draw,
                            last_draw_ess,
                            last_draw_size,
                            true,
                        )
                    }
                    None => ctx.abandoned(proposal, &u0),
                });
            };
            combination.keep(&rollouts, coefficient, lineage);
            if last {
                *self.step_models.lock().expect("not poisoned") =
                    laws.iter().map(|l| l.models.clone()).collect();
                let (pooled, own) = combination.pooled(lineage);
                let last_draw_ess = estimate.ess;
                let estimate = pooled.map_or(estimate, |all| weigh(&all));
                return Ok(outcome(
                    estimate,
                    own,
                    proposal,
                    draw + 1,
                    last_draw_ess,
                    size,
                    false,
                ));
            }
            // Where the killing sets decide the weights (most rollouts died, and the few
            // left say little), the smooth costs' Newton step cannot see what matters: search
            // for a mode instead, among smooth sequences.
            let own_noise = laws.iter().all(|l| l.noise_scale == 1.0);
            let full_draw = budget.draw_ms(samples, ctx.steps);
            let killed_out = estimate.alive_fraction < 0.5
                && estimate.ess < crate::estimator::RELIABLE_ESS
                && own_noise
                && !searched;
            let killed_out = killed_out && (room_to_search(full_draw) || self.ask_planner());
            // Every draw's rollouts are importance samples of the same optimal path measure,
            // so the fit pools this step's reliable draws (ESS at least `RELIABLE_ESS`) of the
            // current laws with the draw just made: pooling steadies the fit at small N. An
            // unreliable draw is not kept: its one or two heavy rollouts would outweigh every
            // later draw's and pin the law to them. New laws (a mode search, a mode dropped,
            // widened noise) start a new pool: the components' indices change.
            let fitting = std::time::Instant::now();
            let fitted = if killed_out {
                None
            } else if own_noise {
                let reliable = estimate.ess >= crate::estimator::RELIABLE_ESS;
                let start = pool.len();
                pool.extend(rollouts.iter().cloned());
                let fitted = fit_mixture(ctx, &pool, target, true, None, &[]);
                if !reliable {
                    pool.truncate(start);
                }
                fitted
            } else {
                pool.clear();
                fit_mixture(ctx, &rollouts, target, true, None, &[])
            };
            if !killed_out {
                ctx.meter.time(Work::Fit, fitting);
            }
            if fitted.as_ref().is_none_or(|next| next.len() != laws.len()) {
                pool.clear();
            }
            match fitted {
                // Every rollout died and no search fits before the deadline: the last draw
                // starts again from the rest law.
                None if !room_to_search(full_draw) => {
                    self.ask_planner();
                    decided_last = true;
                    predicted = None;
                    lineage += 1;
                    laws = vec![rest_law(ctx, 1.0, n)];
                }
                None => {
                    decided_last = false;
                    predicted = None;
                    lineage += 1;
                    searched = true;
                    laws = search_modes(ctx, draw);
                    // Where no sequence survives either, the next draw widens the
                    // uncontrolled diffusion's noise.
                    if laws.is_empty() {
                        explore = (explore * EXPLORE_FACTOR).min(MAX_EXPLORE);
                        laws = vec![rest_law(ctx, explore, n)];
                    }
                }
                Some(next) => {
                    // Enough, or no longer improving: the proposal has converged as far as
                    // this many samples can take it.
                    // (Judged per draw of the full samples: a draw sized to a deadline has
                    // fewer.)
                    let ess = estimate.ess * samples as f64 / size as f64;
                    let plateau = predicted.is_some_and(|p| ess < PLATEAU * p)
                        && estimate.ess >= crate::estimator::RELIABLE_ESS;
                    decided_last = own_noise && (ess >= target || plateau);
                    predicted = own_noise.then_some(ess);
                    if next.len() != laws.len() {
                        lineage += 1;
                    }
                    explore = 1.0;
                    laws = next;
                }
            }
            iteration_ms = iteration_ms.max(started.elapsed().as_secs_f64() * 1e3);
        }
        unreachable!("the last draw returns")
    }

    fn advance(&mut self, ctx: &StepContext<P>, outcome: &StepOutcome) {
        self.carry(ctx, outcome, true);
        self.plan_beside(ctx);
    }

    /// The pre-start plan: the first step's adaptation (its mode search included) at the
    /// start state, carried to the first step unshifted, on streams of its own.
    fn prepare(&mut self, ctx: &StepContext<P>) -> Result<()> {
        let outcome = self.optimise(ctx)?;
        self.carry(ctx, &outcome, false);
        Ok(())
    }

    fn skip(&mut self, steps: usize, channels: usize) {
        self.carried = std::mem::take(&mut self.carried)
            .into_iter()
            .map(|p| p.shifted(channels, steps))
            .collect();
    }
}

impl Adaptive {
    /// Under a wall clock: records that the step needed a mode search it had no time for
    /// (the planner starts one after the step, unless one is running). The step goes on
    /// without it: always `false`, for the conditions it is asked in.
    fn ask_planner(&self) -> bool {
        if self.planned.is_none() {
            self.wants_search.store(true, Ordering::Relaxed);
        }
        false
    }

    /// After a step under a wall clock: a finished search joins the carried laws (shifted to
    /// the next step, each half of the mixture's weight, refitted from the weights of the
    /// next draw), and a search the step asked for starts on the planner thread from its
    /// state. Without a planner (no wall clock) nothing happens: the search ran in the step.
    fn plan_beside<P: Plant>(&mut self, ctx: &StepContext<P>) {
        let Some(problem) = ctx.shared else {
            return;
        };
        let m = ctx.problem.channels();
        if self.planned.as_ref().is_some_and(|p| p.done()) {
            let planned = self.planned.take().expect("a finished search");
            let from = planned.from_time;
            let lag = ((ctx.time - from) / ctx.problem.dt).round().max(0.0) as usize + 1;
            let modes: Vec<Policy> = planned
                .result()
                .unwrap_or_default()
                .into_iter()
                .map(|law| law.shifted(m, lag))
                .filter(|law| !law.drift.is_empty())
                .collect();
            if !modes.is_empty() {
                for law in &mut self.carried {
                    law.share *= 0.5;
                }
                self.carried.extend(modes.into_iter().map(|mut law| {
                    law.share *= 0.5;
                    law
                }));
                self.good = false;
                self.carried_ess = 0.0;
            }
        }
        if self.wants_search.swap(false, Ordering::Relaxed) && self.planned.is_none() {
            let problem = std::sync::Arc::clone(problem);
            let settings = ctx.settings.clone();
            let (state, time, steps, key, window) =
                (ctx.state.clone(), ctx.time, ctx.steps, ctx.key, ctx.window);
            self.planned = Some(Planned::start(time, move || {
                let meter = Meter::default();
                let ctx = StepContext {
                    problem: &problem,
                    settings: &settings,
                    state: &state,
                    time,
                    steps,
                    key,
                    window,
                    whole_sequence: true,
                    budget: super::budget::Budget::unlimited(),
                    meter: &meter,
                    shared: None,
                };
                search_modes(&ctx, 0)
            }));
        }
    }

    /// Carries the laws fitted to a step's estimate to the next step (`shift`: one step
    /// later; else at the same time, for the pre-start plan).
    fn carry<P: Plant>(&mut self, ctx: &StepContext<P>, outcome: &StepOutcome, shift: bool) {
        let m = ctx.problem.channels();
        if outcome.abandoned && outcome.rollouts.is_empty() {
            // Nothing was drawn: the laws carried so far go on.
            <Self as Sampler<P>>::skip(self, shift as usize, m);
            return;
        }
        // Under a deadline the carry keeps the gains and noise of the law the estimate was
        // drawn from (the draws the time allows are worth more than a new expansion).
        let drawn_from = ctx.budget.limited().then_some(&outcome.proposal);
        // The plant's models along the paths of the laws the estimate was drawn from: the carry
        // re-expands the costs around the estimate's weighted mean paths, which the step's fit
        // predicted, but keeps the dynamics' models (a finite difference of every coordinate at
        // every step, the fit's costliest part).
        let models = std::mem::take(self.step_models.get_mut().expect("not poisoned"));
        let fitted = fit_mixture(
            ctx,
            &outcome.rollouts,
            Self::target(ctx),
            false,
            drawn_from,
            &models,
        );
        // The last draw's own effective sample size (its rollouts come last): whether the
        // carried law, drawn once, is expected to reach the target.
        let last = &outcome.rollouts[outcome
            .rollouts
            .len()
            .saturating_sub(outcome.last_draw_size)..];
        let drawn = last.len().max(1) as f64;
        let ess = crate::estimator::normalized_weights(last)
            .map_or(0.0, |w| 1.0 / w.iter().map(|x| x * x).sum::<f64>())
            * ctx.settings.samples as f64
            / drawn;
        let own_noise = outcome
            .proposal
            .components()
            .iter()
            .all(|c| c.noise_scale == 1.0);
        self.good = fitted.is_some() && own_noise && ess >= Self::target(ctx);
        self.carried_ess = if fitted.is_some() && own_noise {
            ess
        } else {
            0.0
        };
        self.carried = fitted
            .unwrap_or_default()
            .into_iter()
            .map(|p| p.shifted(m, shift as usize))
            .collect();
    }
}
