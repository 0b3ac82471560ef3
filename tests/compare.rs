//! Stochastic against deterministic control on the same plant noise (Kappen 2005, Fig. 3):
//! from x = 0 with T = 2 to the wall, the path-integral control steers between the openings
//! and commits late; the deterministic (lambda -> 0) control commits at once.

mod common;
use common::*;
use pathint::episode::compare_control_magnitude;
use pathint::figure::delayed_choice::paired_episodes;

/// Mean |u| over the first half of each episode, path-integral minus deterministic, paired
/// by episode, and both controllers' survival and mean cost of survivors.
fn compare(episodes: usize) -> (f64, f64, f64, f64) {
    let scenario = bundled("delayed_choice.toml");
    let (stochastic, deterministic) = paired_episodes(&scenario, episodes, 1000).unwrap();
    let c = compare_control_magnitude(&stochastic, &deterministic, 50);
    let ((sm, sse), (dm, dse), (df, dfse)) = (c.first, c.second, c.difference);
    let survival = |r: &[pathint::episode::EpisodeReport]| {
        r.iter().filter(|e| e.survived).count() as f64 / r.len() as f64
    };
    println!(
        "{episodes} episodes: mean |u| first half: path-integral {sm:.4} +- {sse:.4}, deterministic {dm:.4} +- {dse:.4}, \
         difference {df:.4} +- {dfse:.4}; survival {:.3} vs {:.3}",
        survival(&stochastic),
        survival(&deterministic)
    );
    (sm, dm, df, dfse)
}

/// 15 episodes: the 200-episode run's paired difference, -0.202 +- 0.011, gives a standard
/// error of about 0.011 x sqrt(200 / 15) = 0.040 here, so the difference is expected near
/// 5 standard errors: below 3 with a probability of about 2%.
#[test]
fn stochastic_control_delays_the_choice() {
    let (stochastic, deterministic, diff, se) = compare(15);
    assert!(stochastic < deterministic);
    assert!(diff < -3.0 * se, "difference {diff} (se {se})");
}

/// The acceptance run: 200 episodes (about 7 minutes on two cores; docs/results.md quotes it).
#[test]
#[ignore]
fn stochastic_control_delays_the_choice_200_episodes() {
    let (_, _, diff, se) = compare(200);
    assert!(diff < -3.0 * se, "difference {diff} (se {se})");
}
