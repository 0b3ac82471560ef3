//! pathint: path-integral stochastic optimal control driving the Rapier physics engine.
pub mod controller;
pub mod cost;
pub mod episode;
pub mod error;
pub mod estimator;
pub mod noise;
pub mod plant;
pub mod problem;
pub mod report;
pub mod rng;
pub mod rollout;
pub mod sampler;
pub mod scenario;
