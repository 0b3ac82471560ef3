//! Where a point mass's episodes start: fixed places, or places drawn per episode on a ring
//! (`start = { ring = R, center = [...] }`), as pushing tasks start the pusher and the object at
//! random angles about the goal.

use crate::error::{Error, Result};
use crate::plant::{Object, PlantState};
use crate::rng::{Purpose, StreamKey};
use rand::Rng;

/// A circle in the horizontal plane: the points `center + radius (cos a, sin a, 0)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ring {
    /// Its centre; for an object the third number is the yaw it starts with.
    pub center: [f64; 3],
    /// Its radius, m.
    pub radius: f64,
}

impl Ring {
    /// The point at angle `a` (rad).
    pub fn point(&self, a: f64) -> [f64; 3] {
        let [x, y, z] = self.center;
        [x + self.radius * a.cos(), y + self.radius * a.sin(), z]
    }
}

/// Where something starts: a fixed place, or a ring its place is drawn on per episode.
pub enum Place {
    /// A fixed place.
    At([f64; 3]),
    /// Drawn on a ring.
    Ring(Ring),
}

impl Place {
    /// The fixed place, or the ring's point at angle 0 (where single estimates start).
    pub fn nominal(&self) -> [f64; 3] {
        match self {
            Place::At(p) => *p,
            Place::Ring(r) => r.point(0.0),
        }
    }

    /// The ring, if drawn.
    pub fn ring(&self) -> Option<Ring> {
        match self {
            Place::At(_) => None,
            Place::Ring(r) => Some(*r),
        }
    }
}

/// The parts of a point-mass start drawn per episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StartDraw {
    /// The point mass's position, on a ring.
    pub pusher: Option<Ring>,
    /// Each object's position (in the order of `[[object]]`), on a ring.
    pub objects: Vec<Option<Ring>>,
}

impl StartDraw {
    /// Nothing is drawn.
    pub fn is_fixed(&self) -> bool {
        self.pusher.is_none() && self.objects.iter().all(Option::is_none)
    }
}

/// Draws a start at most this often before giving up on separating the bodies.
const ATTEMPTS: usize = 1000;

impl StartDraw {
    /// Episode `episode`'s start under root seed `seed`: `base` with the random parts drawn
    /// from the episode's own stream (angles uniform on each ring), drawn again while two
    /// bodies' footprints (discs about their planar positions: the point mass's of radius
    /// `radius`, then each of `objects`') overlap.
    pub fn draw(
        &self,
        base: &PlantState,
        radius: f64,
        objects: &[Object],
        seed: u64,
        episode: u64,
    ) -> Result<PlantState> {
        if self.is_fixed() {
            return Ok(base.clone());
        }
        let mut rng = StreamKey {
            seed,
            purpose: Purpose::Start,
            episode,
            step: 0,
            index: 0,
        }
        .rng();
        let tau = std::f64::consts::TAU;
        // Each body's footprint radius and where its coordinates start in `q`.
        let (starts, _) = crate::plant::object::offsets(objects);
        let mut bodies = vec![(radius, 0)];
        bodies.extend(
            objects
                .iter()
                .zip(starts)
                .map(|(o, at)| (o.solid.plan_radius(), 3 + at)),
        );
        for _ in 0..ATTEMPTS {
            let mut state = base.clone();
            if let Some(ring) = &self.pusher {
                let p = ring.point(rng.random::<f64>() * tau);
                state.q[..3].copy_from_slice(&p);
            }
            for (j, ring) in self.objects.iter().enumerate() {
                if let Some(ring) = ring {
                    let p = ring.point(rng.random::<f64>() * tau);
                    let (q, _) = objects[j].at_rest(p);
                    let at = bodies[j + 1].1;
                    state.q[at..at + q.len()].copy_from_slice(&q);
                }
            }
            if separated(&state, &bodies) {
                return Ok(state);
            }
        }
        Err(Error::input(format!(
            "the random starts overlap in each of {ATTEMPTS} draws: the point mass and the \
             objects need rings on which their footprints can lie apart"
        )))
    }
}

/// No two bodies' footprints (discs of their radii about their planar positions, whose
/// coordinates start at their offsets in `q`) overlap.
fn separated(state: &PlantState, bodies: &[(f64, usize)]) -> bool {
    let at = |i: usize| [state.q[bodies[i].1], state.q[bodies[i].1 + 1]];
    (0..bodies.len()).all(|i| {
        (0..i).all(|j| {
            let (a, b) = (at(i), at(j));
            (a[0] - b[0]).hypot(a[1] - b[1]) > bodies[i].0 + bodies[j].0
        })
    })
}
