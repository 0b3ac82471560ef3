//! Worlds kept between calls. Building an arm's Rapier world (a multibody inserted per
//! replica) cost about a third of a closed-loop arm step when every call built its own: a
//! control step makes tens of rollout calls (draws, fits, searches), each splitting into
//! batches. A plant keeps the worlds its calls return and hands them out again, restored by
//! the caller as any world is: a restore does not depend on what the world simulated before,
//! so results stay the same whichever world a call gets.

use super::{PlantState, RolloutBatch};
use parry3d::math::Pose;
use std::sync::{Arc, Mutex};

/// Largest number of idle worlds a plant keeps (a few per thread for the batch sizes one
/// control step uses; beyond that the oldest is dropped).
const KEPT: usize = 32;

/// What identifies interchangeable worlds: replica slots and the time step.
type Key = (usize, u64);

/// The idle worlds of one plant. A clone starts empty: it may belong to a plant built
/// differently.
pub struct WorldPool<B> {
    idle: Arc<Mutex<Vec<(Key, B)>>>,
}

impl<B> Default for WorldPool<B> {
    fn default() -> Self {
        Self {
            idle: Arc::new(Mutex::new(Vec::new())),
        }
    }
}

impl<B> Clone for WorldPool<B> {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl<B> std::fmt::Debug for WorldPool<B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let idle = self.idle.lock().map_or(0, |v| v.len());
        write!(f, "WorldPool({idle} idle)")
    }
}

impl<B: RolloutBatch> WorldPool<B> {
    /// An idle world of `capacity` slots stepping by `dt`, or a new one from `build`.
    pub fn take(&self, capacity: usize, dt: f64, build: impl FnOnce() -> B) -> Pooled<B> {
        let key = (capacity, dt.to_bits());
        let found = self.idle.lock().ok().and_then(|mut idle| {
            let i = idle.iter().rposition(|(k, _)| *k == key)?;
            Some(idle.remove(i).1)
        });
        Pooled {
            lent: Some(found.unwrap_or_else(build)),
            key,
            idle: Arc::clone(&self.idle),
        }
    }
}

/// A world lent by a [`WorldPool`]; it goes back when dropped.
pub struct Pooled<B> {
    lent: Option<B>,
    key: Key,
    idle: Arc<Mutex<Vec<(Key, B)>>>,
}

impl<B> std::ops::Deref for Pooled<B> {
    type Target = B;
    fn deref(&self) -> &B {
        self.lent
            .as_ref()
            .expect("a lent world is present until dropped")
    }
}

impl<B> std::ops::DerefMut for Pooled<B> {
    fn deref_mut(&mut self) -> &mut B {
        self.lent
            .as_mut()
            .expect("a lent world is present until dropped")
    }
}

impl<B> Drop for Pooled<B> {
    fn drop(&mut self) {
        if let (Some(world), Ok(mut idle)) = (self.lent.take(), self.idle.lock()) {
            if idle.len() >= KEPT {
                idle.remove(0);
            }
            idle.push((self.key, world));
        }
    }
}

impl<B: RolloutBatch> RolloutBatch for Pooled<B> {
    fn capacity(&self) -> usize {
        (**self).capacity()
    }
    fn begin(&mut self) {
        (**self).begin();
    }
    fn restore(&mut self, slot: usize, state: &PlantState) {
        (**self).restore(slot, state);
    }
    fn apply(&mut self, slot: usize, input: &[f64]) {
        (**self).apply(slot, input);
    }
    fn step(&mut self) {
        (**self).step();
    }
    fn retire(&mut self, slot: usize) {
        (**self).retire(slot);
    }
    fn read(&self, slot: usize, out: &mut PlantState) {
        (**self).read(slot, out);
    }
    fn probe_poses(&self, slot: usize, out: &mut [Pose]) {
        (**self).probe_poses(slot, out);
    }
    fn frame_poses(&self, slot: usize, out: &mut [Pose]) {
        (**self).frame_poses(slot, out);
    }
    fn link_poses(&self, slot: usize, out: &mut [Pose]) {
        (**self).link_poses(slot, out);
    }
    fn trace_point(&self, slot: usize, probe_poses: &[Pose]) -> [f32; 3] {
        (**self).trace_point(slot, probe_poses)
    }
    fn body_points(&self, slot: usize, out: &mut Vec<[f32; 3]>) {
        (**self).body_points(slot, out);
    }
}
