//! Parameter sweeps and the delayed-choice symmetry breaking at nu T = 1.

use pathint::sweep::{SweepSpec, set_param, sweep};
use std::path::Path;

fn delayed_choice() -> (String, std::path::PathBuf) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/delayed_choice.toml");
    (std::fs::read_to_string(&path).unwrap(), path)
}

/// At T = 1 (time 1, wall at 2) the slope du/dx at x = 0 is (1/(nu T) - 1)/T: positive
/// below nu T = 1, negative above. With N = 200000 its standard error is about 0.07, against
/// slopes of +0.25 and -0.2 at nu T = 0.8 and 1.25.
#[test]
fn slope_changes_sign_between_0_8_and_1_25() {
    let (source, path) = delayed_choice();
    let values = [0.5, 0.8, 1.0, 1.25, 2.0];
    let spec = SweepSpec {
        source: &source,
        file: &path,
        param: "noise.nu",
        states: &[],
        time: 1.0,
        samples: Some(200_000),
        seed: Some(1),
    };
    let s = sweep(&spec, &values, &mut |_, _| {}).unwrap();
    let at = s.sign_change_nu_t.expect("a sign change");
    println!(
        "sign change at nu T = {at:.4}; slopes {:?}",
        s.slopes
            .iter()
            .map(|x| (x.value, x.slope, x.std_error))
            .collect::<Vec<_>>()
    );
    assert!((0.8..=1.25).contains(&at), "nu T = {at}");
    for slope in &s.slopes {
        let theory = slope.theory.unwrap();
        // `theory` is the law's difference quotient over the same +-0.1.
        assert!(
            (slope.slope - theory).abs() < 3.0 * slope.std_error,
            "{slope:?}"
        );
    }
}

#[test]
fn set_param_edits_any_numeric_key() {
    let (source, path) = delayed_choice();
    let edited = set_param(&source, "obstacle.1.center.1", 0.25).unwrap();
    let s = pathint::scenario::Scenario::parse(&edited, &path).unwrap();
    assert_eq!(s.costs.hazards.killing[1].as_box().unwrap().0[1], 0.25);
    let edited = set_param(&source, "task.duration", 3.0).unwrap();
    assert_eq!(
        pathint::scenario::Scenario::parse(&edited, &path)
            .unwrap()
            .duration,
        3.0
    );
    for bad in ["noise.mu", "name", "obstacle.9.center.0", "plant.control"] {
        assert!(set_param(&source, bad, 1.0).is_err(), "{bad}");
    }
}
