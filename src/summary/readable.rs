//! The text the command line prints for its reports: each report's `Display` is what
//! `estimate` and `run` print without `--json`. A baseline that draws no rollouts (the
//! deterministic and the exact control) prints only what means something for it.

use super::{EstimateReport, RunReport, RunSummary};
use crate::episode::EpisodeReport;
use crate::report::Readable;
use std::fmt::{self, Display, Formatter};

impl Display for EstimateReport<'_> {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        let e = self.estimate;
        writeln!(f, "scenario        {}", self.scenario)?;
        writeln!(
            f,
            "state           q = {:?} at t = {}",
            self.state, self.time
        )?;
        writeln!(
            f,
            "sampler         {} ({} rollouts of {} steps, seed {})",
            self.sampler, e.samples, self.rollout_steps, self.seed
        )?;
        writeln!(f, "log_psi         {}", Readable(e.log_psi, 6))?;
        writeln!(
            f,
            "cost_to_go      {} (std error {})",
            Readable(e.cost_to_go, 6),
            Readable(e.std_error, 6)
        )?;
        writeln!(
            f,
            "cost_to_go_bias {} (-lambda log of a noisy psi comes out high by about this; J less it: {})",
            Readable(e.cost_to_go_bias, 3),
            Readable(e.cost_to_go_corrected, 6)
        )?;
        for (i, name) in self.channels.iter().enumerate() {
            writeln!(
                f,
                "control {:<7} {} (std error {})",
                name,
                Readable(e.control[i], 6),
                Readable(e.control_std_error[i], 6)
            )?;
        }
        let low_ess = e.ess < crate::estimator::RELIABLE_ESS;
        writeln!(
            f,
            "ess             {:.2}{}",
            e.ess,
            if low_ess {
                " (unreliable: below 10 the standard errors above mean little)"
            } else {
                ""
            }
        )?;
        writeln!(
            f,
            "pareto_k        {}{}",
            Readable(e.pareto_k, 3),
            if e.pareto_k > crate::pareto::reliable_k(e.samples) {
                " (unreliable: a weight tail this heavy has no finite variance, and the std errors and ess mislead)"
            } else {
                ""
            }
        )?;
        writeln!(f, "alive_fraction  {:.6}", e.alive_fraction)?;
        if self.draws > 1 {
            writeln!(
                f,
                "draws           {} (the estimate combines the draws of fitted laws, see docs/theory.md)",
                self.draws
            )?;
        }
        if e.diverged > 0 {
            writeln!(
                f,
                "diverged        {} rollouts (state or cost stopped being finite; counted as dead)",
                e.diverged
            )?;
        }
        if let (Some(j), Some(modes)) = (self.laplace_cost_to_go, &self.modes) {
            writeln!(
                f,
                "laplace J       {j:.6} ({} modes, actions {:?})",
                modes.count, modes.actions
            )?;
        }
        if self.fallback {
            writeln!(
                f,
                "every rollout of the {} proposal died: rollouts were drawn again from the uncontrolled \
                 diffusion (psi is then biased up by the chance that every proposal rollout dies)",
                self.sampler
            )?;
        }
        if e.log_psi == f64::NEG_INFINITY {
            writeln!(
                f,
                "every rollout died: J is infinite for this sample; try more samples or another sampler"
            )?;
        }
        Ok(())
    }
}

impl Display for RunReport<'_> {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "scenario  {} (sampler {}, {} rollouts per step, seed {})",
            self.scenario, self.sampler, self.samples, self.seed
        )?;
        let share = self.plant_noise;
        let plant = if share == 1.0 {
            "the rollouts' noise (noise.plant = 1)".to_string()
        } else if share == 0.0 {
            "none: a deterministic plant (noise.plant = 0)".to_string()
        } else {
            format!("{share} x the rollouts' nu (noise.plant)")
        };
        writeln!(f, "plant     noise {plant}")?;
        if self.episodes.iter().any(|e| e.start.is_some()) {
            writeln!(
                f,
                "start     drawn per episode on the scenario's rings (each episode's `start` in --json)"
            )?;
        } else {
            writeln!(f, "start     {:?}", self.start)?;
        }
        Episodes {
            title: "path-integral control",
            episodes: self.episodes,
            summary: &self.summary,
        }
        .fmt(f)?;
        if let Some(d) = &self.deterministic {
            Episodes {
                title: "deterministic control (same plant noise)",
                episodes: d.episodes,
                summary: &d.summary,
            }
            .fmt(f)?;
        }
        if let Some(d) = &self.exact {
            Episodes {
                title: "exact optimal control (the closed form's; same plant noise)",
                episodes: d.episodes,
                summary: &d.summary,
            }
            .fmt(f)?;
        }
        if let Some(c) = &self.comparison {
            writeln!(f, "mean |u| over the first half of each episode:")?;
            writeln!(
                f,
                "  path-integral  {:.4} (std error {:.4})",
                c.stochastic_mean_abs_control, c.stochastic_std_error
            )?;
            writeln!(
                f,
                "  deterministic  {:.4} (std error {:.4})",
                c.deterministic_mean_abs_control, c.deterministic_std_error
            )?;
            writeln!(
                f,
                "  difference     {:.4} (std error {:.4}, paired)",
                c.difference, c.difference_std_error
            )?;
        }
        Ok(())
    }
}

/// One controller's table of episodes and its summary lines.
struct Episodes<'a> {
    title: &'a str,
    episodes: &'a [EpisodeReport],
    summary: &'a RunSummary,
}

impl Episodes<'_> {
    /// A line of values per episode, where any episode has one.
    fn per_episode(
        &self,
        f: &mut Formatter<'_>,
        name: &str,
        unit: &str,
        value: impl Fn(&EpisodeReport) -> Option<f64>,
    ) -> fmt::Result {
        if self.episodes.iter().all(|e| value(e).is_none()) {
            return Ok(());
        }
        let values: Vec<String> = self
            .episodes
            .iter()
            .map(|e| value(e).map_or("-".into(), |v| Readable(v, 4).to_string()))
            .collect();
        writeln!(f, "{name} ({unit}): {}", values.join(" "))
    }
}

/// Where a reach counts as arrived (m), as the tests and docs judge the arm tasks.
const REACHED: f64 = 0.02;
/// Where an object counts as placed (m), as judo's cylinder_push judges success.
const PLACED: f64 = 0.3;

/// The median of some values (`None` when there are none).
fn median_of(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    (n > 0).then(|| 0.5 * (values[(n - 1) / 2] + values[n / 2]))
}

impl Episodes<'_> {
    /// The run in one line, by the task's own measure, and a plain warning when the weights
    /// collapsed (a control resting on one or two rollouts, whatever its error bars say).
    fn verdict(&self, f: &mut Formatter<'_>) -> fmt::Result {
        let n = self.episodes.len();
        let survived = self.episodes.iter().filter(|e| e.survived).count();
        let mut parts = vec![format!("{survived} of {n} survived")];
        let within = |value: fn(&EpisodeReport) -> Option<f64>, bound: f64| {
            let alive: Vec<f64> = self
                .episodes
                .iter()
                .filter(|e| e.survived)
                .filter_map(value)
                .collect();
            let count = alive.iter().filter(|d| **d < bound).count();
            median_of(alive).map(|m| (count, m))
        };
        if let Some((count, m)) = within(|e| e.reach_error, REACHED) {
            parts.push(format!(
                "{count} of {n} within {} cm of the target (median {:.1} mm)",
                100.0 * REACHED,
                1e3 * m
            ));
        }
        if let Some((count, m)) = within(|e| e.object_error, PLACED) {
            parts.push(format!(
                "{count} of {n} placed within {PLACED} m (median {:.2} cm)",
                100.0 * m
            ));
        }
        writeln!(f, "verdict              {}", parts.join("; "))?;
        let s = self.summary;
        let unreliable = s.unreliable_steps as f64 / s.steps.max(1) as f64;
        if s.mean_draws > 0.0 && (s.median_ess < crate::estimator::RELIABLE_ESS || unreliable > 0.5)
        {
            writeln!(
                f,
                "warning              the weights collapsed: median ESS {:.1}, {:.0}% of the steps \
                 unreliable; the controls rest on a few rollouts each (more samples, a longer \
                 controller.deadline_ms, or a noise nearer the task's scale)",
                s.median_ess,
                100.0 * unreliable
            )?;
        }
        Ok(())
    }
}

impl Display for Episodes<'_> {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        let s = self.summary;
        // A controller that draws no rollouts has no step times worth a column (it computes
        // a closed form), no ESS, no dead or fallback steps.
        let sampled = s.mean_draws > 0.0;
        writeln!(f, "{}:", self.title)?;
        write!(
            f,
            "{:>7} {:>8} {:>10} {:>10} {:>10} {:>10} {:>6}",
            "episode", "survived", "cost", "control", "running", "terminal", "steps"
        )?;
        if sampled {
            write!(f, " {:>8} {:>9} {:>8}", "all-dead", "step ms", "ESS")?;
        }
        writeln!(f)?;
        for (i, e) in self.episodes.iter().enumerate() {
            write!(
                f,
                "{:>7} {:>8} {:>10} {:>10} {:>10} {:>10} {:>6}",
                i,
                e.survived,
                Readable(e.cost, 4),
                Readable(e.control_cost, 4),
                Readable(e.running_cost, 4),
                Readable(e.terminal_cost, 4),
                e.steps,
            )?;
            if sampled {
                write!(
                    f,
                    " {:>8} {:>9.3} {:>8.1}",
                    e.dead_steps, e.step_times.median_step_ms, e.median_ess
                )?;
            }
            writeln!(f)?;
        }
        self.per_episode(f, "reach error", "m, end of each episode", |e| {
            e.reach_error
        })?;
        self.per_episode(f, "orientation error", "rad, end of each episode", |e| {
            e.orientation_error
        })?;
        self.per_episode(f, "object error", "m, end of each episode", |e| {
            e.object_error
        })?;
        self.per_episode(
            f,
            "object settle time",
            "s, from when it stayed within 5 cm to the end; - not at the end",
            |e| e.object_settle_time.flatten(),
        )?;
        self.per_episode(
            f,
            "peak speed",
            "fraction of the URDF velocity limit, each episode",
            |e| e.peak_speed_fraction,
        )?;
        self.per_episode(
            f,
            "peak effort",
            "largest control plus plant noise, as a fraction of the drive's limit, each episode",
            |e| e.peak_effort_fraction,
        )?;
        self.per_episode(
            f,
            "peak control",
            "largest control, as a fraction of the drive's limit, each episode",
            |e| e.peak_control_fraction,
        )?;
        for (i, e) in self.episodes.iter().enumerate() {
            if let Some(d) = &e.death {
                writeln!(f, "episode {i} died: {d}")?;
            }
        }
        writeln!(f, "survival_fraction    {:.4}", s.survival_fraction)?;
        writeln!(
            f,
            "mean_cost_survivors  {} (std error {})",
            Readable(s.mean_cost_survivors, 4),
            if s.std_error_cost.is_finite() {
                Readable(s.std_error_cost, 4).to_string()
            } else {
                "n/a: fewer than two survivors".to_string()
            }
        )?;
        if let (Some(d), Some(within)) = (s.median_object_error, s.object_within_30cm) {
            writeln!(
                f,
                "object_error         median {} m; {within} of {} episodes within 0.3 m",
                Readable(d, 4),
                s.episodes
            )?;
        }
        if let Some(t) = s.median_object_settle_time {
            writeln!(
                f,
                "object_settle_time   median {} s (first within 5 cm; inf: never)",
                Readable(t, 4)
            )?;
        }
        if let Some(m) = &s.model_mismatch {
            writeln!(
                f,
                "model_mismatch       the rollouts' model against the simulator ({}): the \
                 tool parts by {} mm a step (median), p99 {} mm, max {} mm; the velocities by \
                 {} (median), p99 {}, max {} (rad/s or m/s)",
                m.simulator,
                Readable(1e3 * m.median_m, 3),
                Readable(1e3 * m.p99_m, 3),
                Readable(1e3 * m.max_m, 3),
                Readable(m.velocity_median, 3),
                Readable(m.velocity_p99, 3),
                Readable(m.velocity_max, 3)
            )?;
        }
        let t = &s.step_times;
        if sampled {
            writeln!(
                f,
                "step_ms              median {:.3}, p90 {:.3}, p99 {:.3}, max {:.3}",
                t.median_step_ms, t.p90_step_ms, t.p99_step_ms, t.max_step_ms
            )?;
            writeln!(
                f,
                "deadline_misses      {} of {} steps over {:.3} ms",
                t.deadline_misses, s.steps, s.deadline_ms
            )?;
            if s.warmup_ms >= 0.1 {
                writeln!(
                    f,
                    "warmup_ms            {:.1} (the longest pre-start plan)",
                    s.warmup_ms
                )?;
            }
            if s.late_controls > 0 {
                writeln!(
                    f,
                    "late_controls        {} (the plant held the previous control for {} steps)",
                    s.late_controls, s.held_steps
                )?;
            }
            if s.abandoned_steps > 0 {
                writeln!(
                    f,
                    "abandoned_steps      {} (a draw still running at the deadline was dropped whole; in {} of them no draw had finished and the warm start was applied)",
                    s.abandoned_steps, s.unestimated_steps
                )?;
            }
        }
        if let Some(jerk) = s.mean_squared_jerk {
            writeln!(
                f,
                "mean_squared_jerk    {} (per step and coordinate, (d3q/dt3)^2; mean over episodes)",
                Readable(jerk, 4)
            )?;
        }
        if !sampled {
            return self.verdict(f);
        }
        writeln!(
            f,
            "median_ess           {:.1} (median {:.1}% of the rollouts a step weighs; {:.2} draws per step)",
            s.median_ess,
            100.0 * s.median_ess_fraction,
            s.mean_draws
        )?;
        writeln!(
            f,
            "median_pareto_k      {} (the weights' tail shape; above min(1 - 1/log10 S, 0.7) for S rollouts a step is unreliable)",
            Readable(s.median_pareto_k, 3)
        )?;
        if s.unreliable_steps > 0 {
            writeln!(
                f,
                "unreliable_steps     {} (control steps with ESS below 10 or pareto_k above min(1 - 1/log10 S, 0.7), {} of them the latter: their error bars mean little)",
                s.unreliable_steps, s.heavy_tailed_steps
            )?;
        }
        if s.diverged_rollouts > 0 {
            writeln!(
                f,
                "diverged_rollouts    {} (state or cost stopped being finite; counted as dead)",
                s.diverged_rollouts
            )?;
        }
        writeln!(
            f,
            "fallback_steps       {} (control steps where every rollout of the proposal died; redrawn from the uncontrolled diffusion)",
            s.fallback_steps
        )?;
        if s.saturated_steps > 0 {
            writeln!(
                f,
                "saturated_steps      {} (control steps whose control was clipped at a drive's limit)",
                s.saturated_steps
            )?;
        }
        writeln!(
            f,
            "dead_steps           {} (control steps where every rollout died; the warm start was applied)",
            s.dead_steps
        )?;
        self.verdict(f)
    }
}
