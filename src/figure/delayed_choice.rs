//! Fig. 3 of the paper: the delayed choice. Trajectories (top) and controls (bottom) of the
//! path-integral controller (left) and the deterministic controller (right) on the same plant
//! noise; and `J(x)` for several times to the wall, whose single minimum splits in two at
//! `nu T = 1`.

use super::plot::{Mark, PALETTE, Panel, Series};
use crate::controller::Controller;
use crate::episode::{EpisodeReport, run_episode};
use crate::error::{Error, Result};
use crate::exact::SlitProblem;
use crate::scenario::Scenario;

/// Runs `episodes` episodes of both controllers on the same noise; returns
/// `(stochastic, deterministic)` reports.
pub fn paired_episodes(
    scenario: &Scenario,
    episodes: usize,
    samples: usize,
) -> Result<(Vec<EpisodeReport>, Vec<EpisodeReport>)> {
    let start = scenario.start_state(None);
    let run = |deterministic: bool| -> Result<Vec<EpisodeReport>> {
        let mut settings = scenario.settings.clone();
        settings.samples = samples;
        if deterministic {
            settings.sampler = crate::sampler::SamplerKind::Deterministic;
        }
        let mut c = Controller::new(scenario.point_mass_problem()?, settings)?;
        (0..episodes)
            .map(|e| run_episode(&mut c, &start, e as u64, None))
            .collect()
    };
    Ok((run(false)?, run(true)?))
}

/// The four panels of Fig. 3 from paired episodes.
pub fn trajectory_panels(
    scenario: &Scenario,
    stochastic: &[EpisodeReport],
    deterministic: &[EpisodeReport],
) -> Vec<Panel> {
    let Ok((plant, _)) = scenario.point_mass() else {
        return Vec::new();
    };
    let axis = plant.actuated()[0];
    let dt = scenario.dt;
    let openings = SlitProblem::of(scenario).and_then(|s| {
        let (at, openings) = s.wall?;
        let t1 = (at - scenario.start_state(None).q[s.forward]) / s.speed;
        Some(
            openings
                .iter()
                .flat_map(|(a, b)| [(t1, *a), (t1, *b)])
                .collect::<Vec<_>>(),
        )
    });
    let paths = |reports: &[EpisodeReport], control: bool| -> Vec<Series> {
        let mut series: Vec<Series> = reports
            .iter()
            .enumerate()
            .map(|(i, e)| Series {
                name: format!("episode {i}{}", if e.survived { "" } else { " (killed)" }),
                points: if control {
                    e.controls
                        .iter()
                        .enumerate()
                        .map(|(k, u)| (k as f64 * dt, u[0]))
                        .collect()
                } else {
                    e.states
                        .iter()
                        .enumerate()
                        .map(|(k, s)| (k as f64 * dt, s.q[axis]))
                        .collect()
                },
                mark: Mark::Line,
                color: PALETTE[1 + i % (PALETTE.len() - 1)],
            })
            .collect();
        if let (false, Some(edges)) = (control, &openings) {
            series.push(Series {
                name: "opening edges".into(),
                points: edges.clone(),
                mark: Mark::Dots,
                color: PALETTE[0],
            });
        }
        series
    };
    let panel = |title: &str, y: &str, series| Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y.into(),
        series,
        y_range: None,
    };
    vec![
        panel(
            "path-integral control: trajectories",
            "x",
            paths(stochastic, false),
        ),
        panel(
            "deterministic control: trajectories",
            "x",
            paths(deterministic, false),
        ),
        panel("path-integral control: u", "u", paths(stochastic, true)),
        panel("deterministic control: u", "u", paths(deterministic, true)),
    ]
}

/// `J(x, T) - J(0, T)` for several times to the wall `T`: closed form (lines) and naive
/// Monte Carlo with `samples` rollouts (dots).
pub fn symmetry_panel(
    scenario: &Scenario,
    times_to_wall: &[f64],
    xs: &[f64],
    samples: usize,
) -> Result<Panel> {
    let slit = SlitProblem::of(scenario).ok_or_else(|| {
        Error::Input("figure symmetry needs a slit scenario (one actuated axis, constant forward speed, one wall)".into())
    })?;
    let (at, _) = slit
        .wall
        .clone()
        .ok_or_else(|| Error::Input("the scenario has no wall".into()))?;
    let (plant, start) = scenario.point_mass()?;
    let mut settings = scenario.settings.clone();
    settings.samples = samples;
    let controller = Controller::new(scenario.point_mass_problem()?, settings)?;
    let place = |big_t: f64| -> Result<(f64, f64)> {
        let forward = at - slit.speed * big_t;
        let time = (forward - start[slit.forward]) / slit.speed;
        controller
            .problem()
            .rollout_steps(time, None)
            .map_err(|e| Error::Input(format!("T = {big_t}: {e}")))?;
        Ok((forward, time))
    };
    // Every T is checked before any sampling.
    for &big_t in times_to_wall {
        place(big_t)?;
    }
    let mut series = Vec::new();
    for (i, &big_t) in times_to_wall.iter().enumerate() {
        let (forward, time) = place(big_t)?;
        let color = PALETTE[1 + i % (PALETTE.len() - 1)];
        let exact0 = slit.cost_to_go(0.0, forward, time);
        series.push(Series {
            name: format!("nu T = {:.2}: closed form", slit.nu * big_t),
            points: xs
                .iter()
                .map(|&x| (x, slit.cost_to_go(x, forward, time) - exact0))
                .collect(),
            mark: Mark::Line,
            color,
        });
        let at_x = |x: f64| -> Result<f64> {
            let mut p = start;
            p[slit.axis] = x;
            p[slit.forward] = forward;
            Ok(controller
                .estimate(&plant.state_at(p), time)?
                .estimate
                .cost_to_go)
        };
        let mc0 = at_x(0.0)?;
        let mut points = Vec::with_capacity(xs.len());
        for &x in xs {
            points.push((x, at_x(x)? - mc0));
        }
        series.push(Series {
            name: format!("nu T = {:.2}: Monte Carlo, N = {samples}", slit.nu * big_t),
            points,
            mark: Mark::Dots,
            color,
        });
    }
    Ok(Panel {
        title: format!("{}: J(x, T) - J(0, T)", scenario.name),
        x_label: "x".into(),
        y_label: "J - J(0)".into(),
        series,
        y_range: None,
    })
}
