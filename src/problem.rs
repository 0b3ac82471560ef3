//! A control problem: the plant, its noise, the task's costs and the time grid.

use crate::cost::{Costs, ProbeSet};
use crate::error::{Error, Result};
use crate::noise::NoiseModel;
use crate::plant::{Plant, PlantState, RolloutBatch, Transition};
use parry3d::math::Pose;

/// Times are compared on the `dt` grid with this relative tolerance.
const GRID_TOLERANCE: f64 = 1e-6;

/// Everything the estimator needs to know about the world, independent of how it samples.
pub struct Problem<P: Plant> {
    /// The simulated robot.
    pub plant: P,
    /// Noise on the actuated channels, and with it `lambda` and `R`.
    pub noise: NoiseModel,
    /// End cost, running costs and hazards.
    pub costs: Costs,
    /// Physics and control time step (s).
    pub dt: f64,
    /// The end time `t_f` (s); time starts at 0.
    pub final_time: f64,
    /// The plant's probes with their bounding boxes, for the kill and potential queries.
    probes: ProbeSet,
}

impl<P: Plant> Problem<P> {
    /// Checks that `dt > 0`, that `t_f` is a whole number of steps, and that the plant and the
    /// noise have the same channels.
    pub fn new(
        plant: P,
        noise: NoiseModel,
        costs: Costs,
        dt: f64,
        final_time: f64,
    ) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::input(format!("dt must be > 0, got {dt}")));
        }
        if !(final_time.is_finite() && final_time >= dt) {
            return Err(Error::input(format!(
                "the duration must be at least one time step ({dt} s), got {final_time}"
            )));
        }
        if plant.channels().len() != noise.dim() {
            return Err(Error::input(format!(
                "the plant has {} actuated channels but nu is {}x{}",
                plant.channels().len(),
                noise.dim(),
                noise.dim()
            )));
        }
        let problem = Self {
            probes: ProbeSet::new(plant.probes()),
            plant,
            noise,
            costs,
            dt,
            final_time,
        };
        problem.steps_between(0.0, final_time)?;
        Ok(problem)
    }

    /// Number of actuated channels.
    pub fn channels(&self) -> usize {
        self.noise.dim()
    }

    /// Total number of steps from time 0 to `t_f`.
    pub fn total_steps(&self) -> usize {
        (self.final_time / self.dt).round() as usize
    }

    /// Steps from `from` to `to`, which must both lie on the `dt` grid.
    pub fn steps_between(&self, from: f64, to: f64) -> Result<usize> {
        let span = (to - from) / self.dt;
        let steps = span.round();
        if !(span.is_finite() && steps >= 0.0)
            || (span - steps).abs() > GRID_TOLERANCE * steps.max(1.0)
        {
            return Err(Error::input(format!(
                "the time span {from} .. {to} is not a whole number of time steps of {} s",
                self.dt
            )));
        }
        Ok(steps as usize)
    }

    /// Steps a rollout from `time` runs: to `t_f`, or to `time + horizon` if that comes first.
    pub fn rollout_steps(&self, time: f64, horizon: Option<f64>) -> Result<usize> {
        if !(time.is_finite() && time >= 0.0 && time < self.final_time) {
            return Err(Error::input(format!(
                "time {time} is outside [0, {}) (the task's duration)",
                self.final_time
            )));
        }
        let to_end = self.steps_between(time, self.final_time)?;
        // Within half a grid tolerance of t_f the time is on the grid but leaves no step:
        // nothing to sample, and a rollout of no steps has no control to return.
        if to_end == 0 {
            return Err(Error::input(format!(
                "time {time} leaves no time step before t_f = {} (dt = {} s): the last control \
                 step starts at {}",
                self.final_time,
                self.dt,
                self.final_time - self.dt
            )));
        }
        Ok(match horizon {
            Some(h) => to_end.min(((h / self.dt).round() as usize).max(1)),
            None => to_end,
        })
    }

    /// The plant's probes with their bounding boxes (for [`crate::cost::Hazards`] queries).
    pub fn probes(&self) -> &ProbeSet {
        &self.probes
    }

    /// Does a replica die in `step`: it touched a killing set on the way, or the plant forbids
    /// the step (where it ended, or its links' overlap on the way).
    pub fn dies(&self, step: &Transition) -> bool {
        self.costs
            .hazards
            .kills_any(&self.probes, step.from, step.to)
            || self.plant.forbidden(step)
    }

    /// Why [`Problem::dies`] is true, in words (`None` when it is false): which probe touched
    /// which obstacle (numbered from 1 in the scenario's order), or what the plant forbids.
    pub fn death_reason(&self, step: &Transition) -> Option<String> {
        let (from, to) = (step.from, step.to);
        if let Some((probe, obstacle)) = self.costs.hazards.first_kill(&self.probes, from, to) {
            let touched = self
                .costs
                .hazards
                .first_contact(&self.probes, from, to)
                .is_some_and(|(p, o)| (p, o) == (probe, obstacle));
            let how = if touched || self.costs.hazards.contact.is_none() {
                "touched"
            } else {
                "came within its clearance of"
            };
            return Some(format!(
                "{} {how} obstacle {}",
                self.plant.probe_name(probe),
                obstacle + 1
            ));
        }
        self.plant.forbidden_reason(step)
    }

    /// Does the plant itself die in `step`: an obstacle as it is
    /// touched (not grown by its clearance, as rollouts see it), or a state the plant
    /// forbids? Without clearances, [`Problem::dies`].
    pub fn touches(&self, step: &Transition) -> bool {
        match &self.costs.hazards.contact {
            None => self.dies(step),
            Some(_) => {
                self.costs
                    .hazards
                    .first_contact(&self.probes, step.from, step.to)
                    .is_some()
                    || self.plant.forbidden(step)
            }
        }
    }

    /// Why [`Problem::touches`] is true, in words (`None` when it is false).
    pub fn contact_reason(&self, step: &Transition) -> Option<String> {
        if self.costs.hazards.contact.is_none() {
            return self.death_reason(step);
        }
        if let Some((probe, obstacle)) =
            self.costs
                .hazards
                .first_contact(&self.probes, step.from, step.to)
        {
            return Some(format!(
                "{} touched obstacle {}",
                self.plant.probe_name(probe),
                obstacle + 1
            ));
        }
        self.plant.forbidden_reason(step)
    }

    /// End cost of replica `slot` of `batch`, at `state`.
    pub fn terminal_cost<B: RolloutBatch>(
        &self,
        batch: &B,
        slot: usize,
        state: &PlantState,
    ) -> f64 {
        let mut frames = vec![Pose::IDENTITY; self.plant.frame_count()];
        batch.frame_poses(slot, &mut frames);
        self.costs.terminal(state, &frames)
    }

    /// Checks a state against the plant (dimensions, finite values).
    pub fn check_state(&self, state: &PlantState) -> Result<()> {
        self.plant.check_state(state)
    }

    /// Checks a state to start from: as [`Problem::check_state`], and outside every killing
    /// set. A start inside one is an input error that says what is touched and how to change
    /// that, not an episode that is dead before it began.
    pub fn check_start(&self, state: &PlantState) -> Result<()> {
        self.check_state(state)?;
        let poses = self.plant.probe_poses_at(state);
        match self.death_reason(&Transition::still(state, &poses)) {
            None => Ok(()),
            Some(reason) => Err(Error::input(format!(
                "the start is inside a killing set: {reason}. Start elsewhere; links that \
                 touch by design are declared in the robot's SRDF (`plant.srdf`, its \
                 disable_collisions) or in `plant.self_collision_ignore`, and \
                 `plant.joint_limits` can make limits a potential"
            ))),
        }
    }
}
