//! Control steps under a wall-clock deadline: whole draws only, sized to the time left, and
//! a draw the deadline overtakes abandoned whole.

mod common;

/// With a deadline too short for any draw, a step under `realtime` abandons its draw at
/// once and applies the warm start's control: no draw, no rollouts, a finite control and no
/// finite cost-to-go (no estimate), and the step is not counted as one whose rollouts all
/// died. Without `realtime` the same deadline changes nothing: every step draws the
/// settings' samples and estimates.
#[test]
fn a_step_without_time_abandons_its_draw_and_applies_the_warm_start() {
    for realtime in [true, false] {
        let mut scenario = common::bundled("double_slit.toml");
        scenario.settings.realtime = realtime;
        scenario.settings.deadline_ms = Some(1e-6);
        scenario.settings.warmup_ms = 0.0;
        let samples = scenario.settings.samples;
        let dt = scenario.dt;
        let mut controller = common::controller(&scenario);
        controller.reset(0);
        let x = common::state(&scenario, [0.0, 1.0, 0.0]);
        for k in 0..4 {
            let outcome = controller.step(&x, k as f64 * dt).unwrap();
            let control = &outcome.estimate.control;
            assert!(
                control.iter().all(|u| u.is_finite()),
                "step {k}: {control:?}"
            );
            assert!(!outcome.all_dead, "step {k}, realtime {realtime}");
            if realtime {
                assert!(outcome.abandoned, "step {k}");
                assert_eq!((outcome.draws, outcome.rollouts.len()), (0, 0), "step {k}");
                assert!(!outcome.estimate.cost_to_go.is_finite(), "step {k}");
            } else {
                assert!(!outcome.abandoned, "step {k}");
                assert_eq!(outcome.last_draw_size, samples, "step {k}");
                assert!(outcome.estimate.cost_to_go.is_finite(), "step {k}");
            }
        }
    }
}

/// A draw abandoned at once reports no rollouts and no work, and a draw whose time to be
/// abandoned is far away gives exactly the rollouts of one without.
#[test]
fn a_draw_is_abandoned_whole_or_not_at_all() {
    use pathint::rollout::{self, RolloutRequest};
    use std::time::{Duration, Instant};
    let scenario = common::bundled("double_slit.toml");
    let problem = scenario.point_mass_problem().unwrap();
    let start = common::state(&scenario, [0.0, 1.0, 0.0]);
    let proposal = pathint::sampler::Proposal::naive();
    let request = RolloutRequest {
        start: &start,
        steps: 50,
        proposal: &proposal,
        samples: 300,
        key: common::rollout_key(3),
        kept_inputs: 1,
        keep_paths: false,
        keep_states: false,
    };
    assert_eq!(
        rollout::sample_within(&problem, &request, Some(Instant::now())).err(),
        Some(0)
    );
    let whole = rollout::sample(&problem, &request);
    let later = Instant::now() + Duration::from_secs(3600);
    let timed = rollout::sample_within(&problem, &request, Some(later)).expect("in time");
    assert_eq!(whole.len(), 300);
    let weights = |r: &[rollout::Rollout]| r.iter().map(|r| r.log_weight).collect::<Vec<_>>();
    assert_eq!(weights(&whole), weights(&timed));
}

/// The pre-start plan is part of the seeded computation: two controllers prepared at the
/// same start give the same first control, and it differs from the unprepared one's (the
/// plan was carried to the first step).
#[test]
fn the_pre_start_plan_is_reproducible_and_carried() {
    let scenario = common::bundled("double_slit.toml");
    let x = common::state(&scenario, [0.0, 1.0, 0.0]);
    let first_control = |prepare: bool| {
        let mut controller = common::controller(&scenario);
        controller.reset(0);
        if prepare {
            assert!(controller.prepare(&x).unwrap() > 0.0);
        }
        controller.step(&x, 0.0).unwrap().estimate.control
    };
    let (a, b) = (first_control(true), first_control(true));
    assert_eq!(a, b);
    assert_ne!(a, first_control(false));
}
