//! # pathint
//!
//! Path-integral stochastic optimal control (Kappen 2005) driving the Rapier physics engine.
//!
//! Under the noise condition `lambda I = R nu` the cost-to-go is `J = -lambda log psi`, and
//! `psi` is an expectation over the *uncontrolled* diffusion in which particles touching an
//! obstacle die. Each control step forks sampled rollouts of the simulated plant
//! ([`rollout::sample`]) from a proposal (by default one adapted to the step's own weighted
//! rollouts, [`sampler::Adaptive`]), weighs them exactly for the uncontrolled diffusion
//! ([`estimator::estimate`]), and returns the control as the weighted average of their inputs
//! over the first steps, less the plain mean of their noise there: with the uncontrolled
//! diffusion as proposal and a one-step window, the paper's weighted average of the initial
//! noise.
//!
//! ## Embedding
//!
//! Build a [`problem::Problem`] from a plant ([`plant::PointMass`]), a
//! [`noise::NoiseModel`] and [`cost::Costs`] (end cost, running costs, killing sets), wrap it
//! in a [`controller::Controller`] and call [`controller::Controller::step`] with the current
//! state every control step. `examples/embed.rs` shows a whole loop in a Rapier program.
//!
//! [`prelude`] names what an embedder needs, the crates' types included: `use
//! pathint::prelude::*;` and a Cargo.toml that names `pathint` only. The crates themselves are
//! re-exported at the versions this one is built with ([`rapier3d`], [`parry3d`],
//! [`nalgebra`], [`rapier3d_urdf`] and its `urdf_rs`, and [`rand`] for the noise's draws), so that a world built with them is one
//! the controller's types accept.
//!
//! ## Scenario files
//!
//! [`scenario::Scenario::load`] reads the TOML format of the command-line tool and builds the
//! same objects.
//!
//! The core does not depend on any viewer: a step returns plain data
//! ([`controller::StepOutcome`]: the rollouts, their weights, deaths, J and ESS).

#![warn(missing_docs)]

pub use nalgebra;
pub use parry3d;
pub use rand;
pub use rapier3d;
pub use rapier3d_urdf;
pub use rapier3d_urdf::urdf_rs;

/// What an embedder needs in one import: the controller and its settings, the problem's
/// parts (plants, noise, costs, obstacles), scenario files, errors, and the math and physics
/// types they are written in (`rapier3d`'s own prelude included).
pub mod prelude {
    pub use crate::controller::{Controller, Settings, StepOutcome};
    pub use crate::cost::{Costs, Hazards, QuadraticCost, ReachCost, Region, RunningCost};
    pub use crate::episode::{EpisodeEnd, EpisodeObserver, StepView};
    pub use crate::error::{Error, Result};
    pub use crate::noise::NoiseModel;
    pub use crate::plant::{
        ArmControl, ArmOptions, ControlMode, Plant, PlantState, PointMass, UrdfArm,
    };
    pub use crate::problem::Problem;
    #[cfg(feature = "rerun")]
    pub use crate::record::{RecordSettings, Recorder, Scene, Sink};
    pub use crate::sampler::SamplerKind;
    pub use crate::scenario::Scenario;
    pub use nalgebra::{DMatrix, DVector};
    pub use parry3d::math::Pose;
    pub use rapier3d::prelude::*;
}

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
