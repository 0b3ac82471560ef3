//! An arm's forward kinematics from its joint coordinates alone, with the joints' frames of
//! Rapier's multibody: where the links are at any time of a step.
//!
//! Within a step every joint coordinate moves linearly in time: the integrators take
//! `q' = q + dt v'` with the step's velocity held over the step (semi-implicit Euler, in
//! torque mode; the commanded velocity, in velocity and acceleration mode). So a link's path
//! within a step is the joints' arc, and [`Chain::poses_at`] computes it at any time from the
//! two ends' coordinates. [`Chain::travel`] bounds how far any point of one link can move in
//! another link's frame along that arc, which is what the swept self-collision test
//! ([`super::self_contact`]) advances by.

use crate::plant::PlantState;
use parry3d::bounding_volume::BoundingSphere;
use parry3d::math::{Pose, Rotation, Vector};
use rapier3d_urdf::UrdfRobot;

/// How a joint moves its child: along or about one axis of its frame (Rapier's
/// `local_frame1` and `local_frame2`), or not at all.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Freedom {
    Fixed,
    Slide(usize),
    Turn(usize),
}

/// Unit vector `i` of a frame.
fn axis(i: usize) -> Vector {
    let mut v = Vector::ZERO;
    v[i] = 1.0;
    v
}

/// Where a joint's coordinate comes from in a state.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Coordinate {
    /// Degree of freedom `i` of the state.
    Dof(usize),
    /// `multiplier q_leader + offset`, the leader being degree of freedom `leader`.
    Mimic {
        leader: usize,
        multiplier: f64,
        offset: f64,
    },
}

impl Coordinate {
    fn value(self, state: &PlantState) -> f64 {
        match self {
            Coordinate::Dof(i) => state.q[i],
            Coordinate::Mimic {
                leader,
                multiplier,
                offset,
            } => multiplier * state.q[leader] + offset,
        }
    }
}

/// The joint above a link.
#[derive(Clone, Debug)]
struct Joint {
    parent: usize,
    frame1: Pose,
    frame2_inverse: Pose,
    freedom: Freedom,
    coordinate: Option<Coordinate>,
}

impl Joint {
    /// The child's pose in the parent's frame at coordinate `c`, as Rapier's
    /// `MultibodyJoint::body_to_parent` composes it.
    fn child_to_parent(&self, c: f64) -> Pose {
        let c = c as f32;
        let motion = match self.freedom {
            Freedom::Fixed => self.frame2_inverse,
            Freedom::Slide(i) => Pose::from_translation(c * axis(i)) * self.frame2_inverse,
            Freedom::Turn(i) => {
                Pose::from_rotation(Rotation::from_axis_angle(axis(i), c)) * self.frame2_inverse
            }
        };
        self.frame1 * motion
    }

    /// The joint's axis of motion in the child's frame (zero for a fixed joint).
    fn axis(&self) -> Vector {
        let frame2 = self.frame2_inverse.inverse();
        match self.freedom {
            Freedom::Fixed => Vector::ZERO,
            Freedom::Slide(i) | Freedom::Turn(i) => frame2.rotation * axis(i),
        }
    }

    /// The joint's anchor (a point of its axis) in the parent's and in the child's frame, at
    /// zero coordinate.
    fn anchors(&self) -> (Vector, Vector) {
        (
            self.frame1.translation,
            self.frame2_inverse.inverse().translation,
        )
    }
}

/// One joint crossed on the way from one link to another (see [`Chain::path`]).
#[derive(Clone, Debug)]
pub(crate) struct Crossing {
    /// The link below the joint.
    link: usize,
    /// The joint's anchor (a point of its axis) and its axis (for a hinge) in that link's
    /// frame.
    anchor: Vector,
    axis: Vector,
    /// A hinge (else a slider).
    hinge: bool,
    /// How far the joint's axis is from the far link's probe along the path's fixed
    /// offsets, not counting the sliders crossed after it (see `sliders`): a bound that
    /// holds in every configuration.
    reach: f32,
    /// The sliders crossed after it (their extension adds to that distance).
    sliders: Vec<usize>,
}

/// How much each joint moves in one step: `|dq|` by link (0 for a fixed joint and the
/// root), and a slider's largest extension `max(|q|, |q'|)`.
#[derive(Clone, Debug, Default)]
pub(crate) struct StepMotion {
    moved: Vec<f32>,
    extension: Vec<f32>,
}

/// The links' tree with each joint's frames and coordinate.
#[derive(Clone, Debug)]
pub(crate) struct Chain {
    /// By URDF link: the joint above it (`None` for the root).
    joints: Vec<Option<Joint>>,
    /// Links, parents first.
    order: Vec<usize>,
    root_pose: Pose,
}

impl Chain {
    /// The chain of a loaded robot: `coordinate(urdf joint)` says where a moving joint's
    /// coordinate comes from (`None` for a fixed joint).
    ///
    /// `None` when a joint has more than one degree of freedom or the links are not a tree.
    pub(crate) fn new(
        robot: &UrdfRobot,
        root: usize,
        coordinate: impl Fn(usize) -> Option<Coordinate>,
    ) -> Option<Self> {
        let n = robot.links.len();
        let mut joints: Vec<Option<Joint>> = vec![None; n];
        for j in &robot.joints {
            let data = &j.joint;
            let free = !data.locked_axes.bits();
            let moving: Vec<usize> = (0..6).filter(|i| free & (1 << i) != 0).collect();
            let freedom = match moving[..] {
                [] => Freedom::Fixed,
                [i] if i < 3 => Freedom::Slide(i),
                [i] => Freedom::Turn(i - 3),
                _ => return None,
            };
            let coordinate = coordinate(j.urdf_joint_index);
            if (freedom == Freedom::Fixed) != coordinate.is_none() {
                return None;
            }
            if joints[j.link2].is_some() {
                return None;
            }
            joints[j.link2] = Some(Joint {
                parent: j.link1,
                frame1: data.local_frame1,
                frame2_inverse: data.local_frame2.inverse(),
                freedom,
                coordinate,
            });
        }
        let mut order = vec![root];
        let mut k = 0;
        while k < order.len() {
            let parent = order[k];
            order
                .extend((0..n).filter(|&l| joints[l].as_ref().is_some_and(|j| j.parent == parent)));
            k += 1;
        }
        if order.len() != n || joints[root].is_some() {
            return None;
        }
        Some(Self {
            joints,
            order,
            root_pose: *robot.links[root].body.position(),
        })
    }

    /// Every link's world pose at time `t` of the step from `before` to `after` (coordinates
    /// linear in `t`), into `out` (one per link).
    pub(crate) fn poses_at(
        &self,
        before: &PlantState,
        after: &PlantState,
        t: f64,
        out: &mut [Pose],
    ) {
        self.place(&self.order, before, after, t, out);
    }

    /// The links from the root to `a` and to `b`, parents first: all that the relative pose
    /// of the two needs ([`Chain::place`]).
    pub(crate) fn lineage(&self, a: usize, b: usize) -> Vec<usize> {
        let mut needed = vec![false; self.joints.len()];
        for mut l in [a, b] {
            needed[l] = true;
            while let Some(j) = &self.joints[l] {
                l = j.parent;
                needed[l] = true;
            }
        }
        self.order.iter().copied().filter(|&l| needed[l]).collect()
    }

    /// The world poses of `links` (parents first, each after its parent) at time `t` of the
    /// step from `before` to `after`, into `out` (indexed by link).
    pub(crate) fn place(
        &self,
        links: &[usize],
        before: &PlantState,
        after: &PlantState,
        t: f64,
        out: &mut [Pose],
    ) {
        for &l in links {
            out[l] = match &self.joints[l] {
                None => self.root_pose,
                Some(j) => {
                    let c = j.coordinate.map_or(0.0, |c| {
                        let (c0, c1) = (c.value(before), c.value(after));
                        c0 + t * (c1 - c0)
                    });
                    out[j.parent] * j.child_to_parent(c)
                }
            };
        }
    }

    /// How much each joint moves over the step from `before` to `after`, into `out`.
    pub(crate) fn step_motion(
        &self,
        before: &PlantState,
        after: &PlantState,
        out: &mut StepMotion,
    ) {
        out.moved.clear();
        out.extension.clear();
        for joint in &self.joints {
            let (q0, q1) = joint
                .as_ref()
                .and_then(|j| j.coordinate)
                .map_or((0.0, 0.0), |q| (q.value(before), q.value(after)));
            out.moved.push((q1 - q0).abs() as f32);
            out.extension.push(q0.abs().max(q1.abs()) as f32);
        }
    }

    /// The moving joints between link `from` and link `to`, in order (up from `from` to the
    /// links' common ancestor, then down to `to`), with their reach to `probe`, a bounding
    /// sphere in `to`'s frame.
    pub(crate) fn path(&self, from: usize, to: usize, probe: &BoundingSphere) -> Vec<Crossing> {
        let above = |mut l: usize| {
            let mut up = vec![l];
            while let Some(j) = &self.joints[l] {
                l = j.parent;
                up.push(l);
            }
            up
        };
        let (up_a, up_b) = (above(from), above(to));
        let common = *up_a.iter().find(|l| up_b.contains(l)).expect("one tree");
        // Hops from `from` to `to`: (the joint's child link, whether the path goes up it).
        let mut hops: Vec<(usize, bool)> = up_a
            .iter()
            .take_while(|&&l| l != common)
            .map(|&l| (l, true))
            .collect();
        let down: Vec<usize> = up_b.iter().take_while(|&&l| l != common).copied().collect();
        hops.extend(down.iter().rev().map(|&l| (l, false)));
        let joint = |l: usize| self.joints[l].as_ref().expect("a joint above");
        // Each hop's entry point in the link it enters, and that link's exit point towards
        // the next hop.
        let entry = |&(l, up): &(usize, bool)| {
            let (in_parent, in_child) = joint(l).anchors();
            if up { in_parent } else { in_child }
        };
        let exit = |&(l, up): &(usize, bool)| {
            let (in_parent, in_child) = joint(l).anchors();
            if up { in_child } else { in_parent }
        };
        let mut crossings = Vec::new();
        for (i, hop) in hops.iter().enumerate() {
            let freedom = joint(hop.0).freedom;
            if freedom == Freedom::Fixed {
                continue;
            }
            let (mut reach, mut sliders, mut at) = (0.0, Vec::new(), entry(hop));
            for next in &hops[i + 1..] {
                reach += (exit(next) - at).length();
                if matches!(joint(next.0).freedom, Freedom::Slide(_)) {
                    sliders.push(next.0);
                }
                at = entry(next);
            }
            reach += (probe.center - at).length() + probe.radius;
            crossings.push(Crossing {
                link: hop.0,
                anchor: joint(hop.0).anchors().1,
                axis: joint(hop.0).axis(),
                hinge: matches!(freedom, Freedom::Turn(_)),
                reach,
                sliders,
            });
        }
        crossings
    }

    /// A bound on how far any point of the path's far probe moves in the frame of its first
    /// link over a step, along the joints' arc, from the path's fixed offsets alone: each hinge
    /// crossed turns it by `|dq|` about an axis at most its reach away (grown by the sliders'
    /// extension), each slider moves it by `|dq|`. Cheap, for screening.
    pub(crate) fn coarse_travel(&self, path: &[Crossing], motion: &StepMotion) -> f32 {
        path.iter()
            .map(|c| {
                let moved = motion.moved[c.link];
                if c.hinge {
                    let extension: f32 = c.sliders.iter().map(|&s| motion.extension[s]).sum();
                    moved * (c.reach + extension)
                } else {
                    moved
                }
            })
            .sum()
    }

    /// A tighter bound than [`Chain::coarse_travel`], from the configuration at the step's
    /// start (`start`, the links' poses there): the probe is `probe`, a bounding sphere in
    /// link `to`'s frame.
    ///
    /// A point's velocity in the first link's frame is the sum of each crossed joint's: `dq`
    /// about a hinge's axis at its distance from the axis, `dq` along a slider. So the travel
    /// is `sum m_i`, `m_i = |dq_i|` for a slider and `|dq_i| R_i` for a hinge, where `R_i`
    /// bounds the distance from hinge `i`'s axis to the probe's points over the step: the
    /// probe centre's distance from the axis line at the start, plus the probe's radius, plus
    /// what the joints after it on the path can move the probe (`sum_{k > i} m_k`; the joints
    /// before it move hinge and probe together).
    pub(crate) fn travel(
        &self,
        path: &[Crossing],
        to: usize,
        probe: &BoundingSphere,
        motion: &StepMotion,
        start: &[Pose],
    ) -> f32 {
        let centre = start[to] * probe.center;
        let mut beyond = 0.0;
        for c in path.iter().rev() {
            let moved = motion.moved[c.link];
            beyond += if c.hinge {
                // The distance from the axis line, not from the anchor: a link spinning about
                // its own axis moves its points by their distance from it.
                let offset = centre - start[c.link] * c.anchor;
                let along = offset.dot(start[c.link].rotation * c.axis);
                let reach = (offset.length_squared() - along * along).max(0.0).sqrt();
                moved * (reach + probe.radius + beyond)
            } else {
                moved
            };
        }
        beyond
    }
}
