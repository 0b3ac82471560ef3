//! The LQR expansion around a path includes the reach cost: an arm's feedback is not zero, and
//! following it shrinks the spread of the end cost under the plant's noise.

mod common;
use common::{bundled, rollout_key};
use pathint::lqr::linear_law;
use pathint::rollout::{self, RolloutRequest};
use pathint::sampler::{Component, Proposal};

fn spread(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// arm_reach from its start pose, held still (zero drift): the feedback of the expansion
/// around that path is non-zero in the last step, and with it the end cost of 200 noisy
/// rollouts spreads less than a third as much as without it (the tool is held near its
/// path's end instead of wandering 5 cm; measured: 0.15 of it). A sample standard deviation
/// of 200 values is within about 5% of its own, so a feedback without effect (ratio 1) would
/// be many standard errors from a third.
#[test]
fn reach_costs_give_an_arm_feedback_that_holds_the_tool() {
    let scenario = bundled("arm_reach.toml");
    let problem = scenario.arm_problem().unwrap();
    let start = scenario.start_state(None);
    let steps = 50;
    let m = 7;
    let path = vec![start.clone(); steps + 1];
    let law = linear_law(&problem, &path, &vec![0.0; steps * m]);
    let n = start.q.len() + start.v.len();
    let last = &law.feedback.gains[(steps - 1) * m * n..];
    let norm = last.iter().map(|g| g * g).sum::<f64>().sqrt();
    println!("last step's gain norm {norm:.2}");
    assert!(
        norm > 1.0,
        "the reach cost was not expanded: gain norm {norm}"
    );
    let key = rollout_key(1);
    let end_costs = |proposal: &Proposal| -> Vec<f64> {
        let request = RolloutRequest {
            start: &start,
            steps,
            proposal,
            samples: 200,
            key,
            kept_inputs: 1,
            keep_paths: false,
            keep_states: false,
            noise_free: false,
        };
        rollout::sample(&problem, &request)
            .iter()
            .filter(|r| r.alive())
            .map(|r| r.state_cost)
            .collect()
    };
    let free = end_costs(&Proposal::naive());
    let held = end_costs(
        &Proposal::mixture(vec![Component {
            feedback: Some(law.feedback.clone()),
            ..Component::open_loop(vec![0.0; steps * m], 1.0)
        }])
        .unwrap(),
    );
    let (a, b) = (spread(&free), spread(&held));
    println!("end cost spread: free {a:.4}, with the feedback {b:.4}");
    assert!(b < a / 3.0, "free {a}, held {b}");
}
