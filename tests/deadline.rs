//! Control steps under a wall-clock deadline: whole draws only, sized to the time left.

mod common;

use pathint::sampler::budget::MIN_DRAW;

/// With a deadline too short for any draw, every step after the first (whose pace is not
/// yet measured) makes one draw of the floor's rollouts, and its estimate is finite: the step
/// stops at whole draws instead of a partial one. Without `realtime` the same deadline
/// changes nothing: every draw has the settings' samples.
#[test]
fn a_step_without_time_makes_one_draw_of_the_floor() {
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
        let first = controller.step(&x, 0.0).unwrap();
        assert_eq!(first.last_draw_size, samples);
        for k in 1..4 {
            let outcome = controller.step(&x, k as f64 * dt).unwrap();
            let expected = if realtime { MIN_DRAW } else { samples };
            assert_eq!(
                outcome.last_draw_size, expected,
                "step {k}, realtime {realtime}"
            );
            if realtime {
                assert_eq!(outcome.draws, 1, "step {k}");
            }
            assert!(outcome.estimate.cost_to_go.is_finite(), "step {k}");
        }
    }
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
