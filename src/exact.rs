//! Closed forms of the paper, for scenarios that have one: a first-order point mass moving at
//! constant speed along one axis, one actuated axis, and at most one thin wall of
//! axis-aligned boxes across the forward axis (Kappen 2005, eqs. for Fig. 1-3).
//!
//! Before the wall `y` diffuses freely; the wall at time `t1` kills outside its openings;
//! after it, the free solution with the end cost `w (y - c)^2 / 2` is
//! `psi(y, t1) = sqrt(l/(l + w nu T2)) exp(-w (y-c)^2 / (2 (l + w nu T2)))`. Integrating
//! `N(y | x, nu (t1 - t))` over the openings against it is a sum of erf terms.

use crate::plant::{ControlMode, Plant};
use crate::scenario::Scenario;

/// The geometry of a slit problem read off a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct SlitProblem {
    /// Index of the actuated axis (`y` of the paper).
    pub axis: usize,
    /// Index of the forward (unactuated, moving) axis.
    pub forward: usize,
    /// Speed along the forward axis (m/s).
    pub speed: f64,
    /// Forward position of the wall, if there is one, and its openings along `axis`.
    pub wall: Option<(f64, Vec<(f64, f64)>)>,
    /// Weight of the end cost `weight/2 (y - target)^2` (0: none).
    pub weight: f64,
    /// Target of the end cost.
    pub target: f64,
    /// Noise rate on the actuated axis.
    pub nu: f64,
    /// Temperature.
    pub lambda: f64,
    /// `t_f` (s).
    pub final_time: f64,
}

/// Standard normal CDF (erfc-based: accurate in the tails).
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

impl SlitProblem {
    /// The slit structure of a scenario, or `None` when it has no closed form here.
    pub fn of(scenario: &Scenario) -> Option<Self> {
        let Ok((plant, _)) = scenario.point_mass() else {
            return None;
        };
        let closed = plant.control_mode() == ControlMode::Velocity
            && plant.actuated().len() == 1
            && plant.objects().is_empty();
        if !closed {
            return None;
        }
        let axis = plant.actuated()[0];
        let drift = plant.drift();
        if drift[axis] != 0.0 {
            return None;
        }
        let moving: Vec<usize> = (0..3).filter(|&i| i != axis && drift[i] != 0.0).collect();
        let [forward] = moving[..] else { return None };
        let costs = &scenario.costs;
        if !costs.running.is_empty() || !costs.hazards.potentials.is_empty() {
            return None;
        }
        let (weight, target) = match &costs.terminal {
            None => (0.0, 0.0),
            Some(c) if c.indices == [axis] => (c.weight, c.target[0]),
            Some(_) => return None,
        };
        let boxes: Option<Vec<([f64; 3], [f64; 3])>> =
            costs.hazards.killing.iter().map(|r| r.as_box()).collect();
        let boxes = boxes?;
        let wall = if boxes.is_empty() {
            None
        } else {
            let at = boxes[0].0[forward];
            if boxes.iter().any(|(c, h)| {
                (c[forward] - at).abs() > 1e-9
                    || h[forward] > 0.05 * drift[forward].abs() * scenario.dt
            }) {
                return None;
            }
            // Openings: the gaps between the boxes' extents along the axis.
            let mut spans: Vec<(f64, f64)> = boxes
                .iter()
                .map(|(c, h)| (c[axis] - h[axis], c[axis] + h[axis]))
                .collect();
            spans.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut openings = Vec::new();
            let mut reach = spans[0].1;
            for (lo, hi) in &spans[1..] {
                if *lo > reach {
                    openings.push((reach, *lo));
                }
                reach = reach.max(*hi);
            }
            Some((at, openings))
        };
        let nu = scenario.noise.nu()[(0, 0)];
        Some(Self {
            axis,
            forward,
            speed: drift[forward],
            wall,
            weight,
            target,
            nu,
            lambda: scenario.noise.lambda(),
            final_time: scenario.duration,
        })
    }

    /// `log psi` at lateral position `y`, forward position `f` and time `t`.
    pub fn log_psi(&self, y: f64, f: f64, t: f64) -> f64 {
        let (l, nu) = (self.lambda, self.nu);
        let to_end = self.final_time - t;
        let wall_time = self
            .wall
            .as_ref()
            .map(|(at, _)| (at - f) / self.speed)
            .filter(|s| *s > 0.0 && *s < to_end);
        let y = y - self.target;
        let Some(t1) = wall_time else {
            return self.free_log_psi(y, to_end);
        };
        let openings: Vec<(f64, f64)> = self
            .wall
            .as_ref()
            .unwrap()
            .1
            .iter()
            .map(|(a, b)| (a - self.target, b - self.target))
            .collect();
        let s1 = nu * t1;
        if self.weight == 0.0 {
            let p: f64 = openings
                .iter()
                .map(|(a, b)| normal_cdf((b - y) / s1.sqrt()) - normal_cdf((a - y) / s1.sqrt()))
                .sum();
            return p.ln();
        }
        let s2 = l / self.weight + nu * (to_end - t1);
        let s = s1 * s2 / (s1 + s2);
        let m = y * s2 / (s1 + s2);
        let mass: f64 = openings
            .iter()
            .map(|(a, b)| normal_cdf((b - m) / s.sqrt()) - normal_cdf((a - m) / s.sqrt()))
            .sum();
        0.5 * ((l / self.weight) / s2).ln() + 0.5 * (s / s1).ln() - y * y / (2.0 * (s1 + s2))
            + mass.ln()
    }

    fn free_log_psi(&self, y: f64, to_end: f64) -> f64 {
        if self.weight == 0.0 {
            return 0.0;
        }
        let s = self.lambda / self.weight + self.nu * to_end;
        0.5 * ((self.lambda / self.weight) / s).ln() - y * y / (2.0 * s)
    }

    /// `J = -lambda log psi`.
    pub fn cost_to_go(&self, y: f64, f: f64, t: f64) -> f64 {
        -self.lambda * self.log_psi(y, f, t)
    }

    /// `u = nu d/dy log psi` by central differences of the closed form.
    pub fn control(&self, y: f64, f: f64, t: f64) -> f64 {
        let h = 1e-5 * (1.0 + y.abs());
        self.nu * (self.log_psi(y + h, f, t) - self.log_psi(y - h, f, t)) / (2.0 * h)
    }
}
