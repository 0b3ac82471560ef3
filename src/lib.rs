//! # pathint
//!
//! Path-integral stochastic optimal control (Kappen 2005) driving the Rapier physics engine.
//!
//! Under the noise condition `lambda I = R nu` the cost-to-go is `J = -lambda log psi`, and
//! `psi` is an expectation over the *uncontrolled* diffusion in which particles touching an
//! obstacle die. Each control step forks sampled rollouts of the simulated plant
//! ([`rollout::sample`]), weighs them ([`estimator::estimate`]) and returns the control as the
//! weighted average of their initial noise.
//!
//! ## Embedding
//!
//! Build a [`problem::Problem`] from a plant ([`plant::PointMass`]), a
//! [`noise::NoiseModel`] and [`cost::Costs`] (end cost, running costs, killing sets), wrap it
//! in a [`controller::Controller`] and call [`controller::Controller::step`] with the current
//! state every control step. `examples/embed.rs` shows a whole loop in a Rapier program.
//!
//! ## Scenario files
//!
//! [`scenario::Scenario::load`] reads the TOML format of the command-line tool and builds the
//! same objects.
//!
//! The core does not depend on any viewer: a step returns plain data
//! ([`controller::StepOutcome`]: the rollouts, their weights, deaths, J and ESS).

#![warn(missing_docs)]

pub mod controller;
pub mod cost;
pub mod engine;
pub mod episode;
pub mod error;
pub mod estimator;
pub mod exact;
#[cfg(feature = "figures")]
pub mod figure;
pub mod laplace;
pub mod lqr;
pub mod math;
pub mod motion;
pub mod noise;
pub mod pareto;
pub mod plant;
pub mod problem;
pub mod progress;
pub mod proposal;
#[cfg(feature = "rerun")]
pub mod record;
pub mod report;
pub mod rng;
pub mod rollout;
pub mod sampler;
pub mod scenario;
pub mod shard;
pub mod summary;
pub mod sweep;
pub mod timing;
pub mod urdf;
