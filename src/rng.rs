//! Independent random streams keyed by what they are for.
//!
//! Every rollout draws from its own ChaCha8 stream whose key is (seed, purpose, episode, control
//! step, rollout index). The numbers a rollout sees therefore do not depend on which thread ran
//! it or in which order: results are bit-identical for any thread count.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What a stream is used for; distinct purposes never share numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Noise of a sampled rollout inside one control step or estimate.
    Rollout = 1,
    /// Noise of the true (simulated) plant in a closed-loop episode.
    Plant = 2,
    /// Choices a sampler makes (e.g. which proposal a rollout uses).
    Proposal = 3,
    /// Choices of a recording (which rollouts are drawn); never feeds back into control.
    Record = 4,
    /// Noise of the rollouts drawn again from the uncontrolled diffusion after every rollout
    /// of a step died under its proposal.
    Fallback = 5,
    /// Noise of the pre-start plan's rollouts, before an episode's first step.
    Warmup = 6,
    /// An episode's random start (places drawn on rings).
    Start = 7,
}

/// Identifies one stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StreamKey {
    /// The user's root seed.
    pub seed: u64,
    /// What the stream is for.
    pub purpose: Purpose,
    /// Closed-loop episode number.
    pub episode: u64,
    /// Control step within the episode.
    pub step: u64,
    /// Rollout number within the step (0 for a single stream).
    pub index: u64,
}

impl StreamKey {
    /// A fresh generator for this key; equal keys give equal streams.
    pub fn rng(&self) -> ChaCha8Rng {
        let mut key = [0u8; 32];
        let words = [
            self.seed,
            (self.purpose as u64) << 48 ^ self.episode,
            self.step,
            self.index,
        ];
        for (chunk, w) in key.chunks_exact_mut(8).zip(words) {
            chunk.copy_from_slice(&w.to_le_bytes());
        }
        ChaCha8Rng::from_seed(key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn distinct_keys_give_distinct_streams() {
        let base = StreamKey {
            seed: 1,
            purpose: Purpose::Rollout,
            episode: 0,
            step: 0,
            index: 0,
        };
        let a: u64 = base.rng().random();
        let b: u64 = StreamKey { index: 1, ..base }.rng().random();
        let c: u64 = StreamKey {
            purpose: Purpose::Plant,
            ..base
        }
        .rng()
        .random();
        let a2: u64 = base.rng().random();
        assert_eq!(a, a2);
        assert_ne!(a, b);
        assert_ne!(a, c);
    }
}
