//! What `pathint inspect` reports about a URDF: its links and joints, its mass, and the world
//! pose of a link at given joint values, read back from the Rapier multibody.

use crate::error::{Error, Result};
use crate::plant::{ArmOptions, HullSimplification, UrdfArm};
use crate::urdf::{JointKind, PackagePaths, RobotModel};
use serde::Serialize;
use std::path::Path;

/// One joint as listed.
#[derive(Clone, Debug, Serialize)]
pub struct JointRow {
    /// Name.
    pub name: String,
    /// `revolute`, `continuous`, `prismatic` or `fixed`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Unit axis in the joint frame.
    pub axis: [f64; 3],
    /// Lower limit (`null` when unlimited).
    pub lower: Option<f64>,
    /// Upper limit (`null` when unlimited).
    pub upper: Option<f64>,
    /// A degree of freedom that takes control (every moving joint that mimics none).
    pub actuated: bool,
    /// The joint it mimics, if any.
    pub mimic: Option<String>,
    /// Parent link.
    pub parent: String,
    /// Child link.
    pub child: String,
}

/// A collision hull cut down to the vertex budget.
#[derive(Clone, Debug, Serialize)]
pub struct HullRow {
    /// Its link.
    pub link: String,
    /// Vertices, the budget, how far the collision shape reaches beyond the mesh's hull.
    #[serde(flatten)]
    pub cost: HullSimplification,
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct Inspection {
    /// `<robot name>`.
    pub robot: String,
    /// Link names, in file order.
    pub links: Vec<String>,
    /// Joints, in file order.
    pub joints: Vec<JointRow>,
    /// Total mass, kg (massless moving links counted with the mass they were given).
    pub mass: f64,
    /// Degrees of freedom.
    pub dof: usize,
    /// The link whose pose follows.
    pub link: String,
    /// Its world position, m.
    pub position: [f64; 3],
    /// Its world orientation, quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
    /// Joint values used (every degree of freedom).
    pub q: Vec<(String, f64)>,
    /// Mesh links' collision hulls cut down to the vertex budget, and what that cost.
    pub hulls: Vec<HullRow>,
    /// Accepted input that deserves attention (ignored extension elements, massless links,
    /// joint values outside their limits).
    pub warnings: Vec<String>,
}

/// The arm's tool frame: the link at the end of the longest chain of hinges (revolute and
/// continuous joints, fixed ones between them) from the root, as deep along fixed joints past
/// the last hinge as any; the first such link in the file. Fingers on sliders do not count.
/// The last link of the file when no link hangs on a hinge.
fn tool_link(model: &RobotModel) -> usize {
    // (hinges, joints) on the way from the root; `None` past a slider.
    let depth = |link: usize| -> Option<(usize, usize)> {
        let chain = model.chain(link);
        let kinds = chain.iter().map(|&j| model.joints[j].kind);
        if kinds.clone().any(|k| k == JointKind::Prismatic) {
            return None;
        }
        let hinges = kinds
            .filter(|k| matches!(k, JointKind::Revolute | JointKind::Continuous))
            .count();
        Some((hinges, chain.len()))
    };
    (0..model.links.len())
        .filter_map(|l| depth(l).map(|d| (d, l)))
        .filter(|((hinges, _), _)| *hinges > 0)
        .max_by(|(a, la), (b, lb)| a.cmp(b).then(lb.cmp(la)))
        .map_or(model.links.len() - 1, |(_, l)| l)
}

/// Loads `urdf` with mesh hulls cut down to `hull_vertices` (`None`: whole), sets the named
/// joints (others at 0, or at the nearer limit when 0 is outside them) and reads back the
/// pose of `link` (the tool frame, `tool_link`, when `None`).
pub fn inspect(
    urdf: &Path,
    packages: &PackagePaths,
    q: &[(String, f64)],
    link: Option<&str>,
    hull_vertices: Option<usize>,
) -> Result<Inspection> {
    let model = RobotModel::load(urdf, packages)?;
    let link_index = match link {
        Some(name) => model.link_index(name).ok_or_else(|| {
            Error::input(format!(
                "--link {name}: not a link of {}; its links are: {}",
                model.name,
                model.links.join(", ")
            ))
        })?,
        None => tool_link(&model),
    };
    let joints = model
        .joints
        .iter()
        .map(|j| JointRow {
            name: j.name.clone(),
            kind: j.kind.name(),
            axis: j.axis,
            lower: j.limits.map(|l| l.0),
            upper: j.limits.map(|l| l.1),
            actuated: j.is_dof(),
            mimic: j
                .mimic
                .as_ref()
                .map(|m| model.joints[m.leader].name.clone()),
            parent: model.links[j.parent].clone(),
            child: model.links[j.child].clone(),
        })
        .collect();
    let mut warnings = model.warnings.clone();
    for (name, _) in q {
        if let Some(j) = model.joint_index(name) {
            let j = &model.joints[j];
            if j.kind == JointKind::Fixed {
                return Err(Error::input(format!(
                    "--q {name}: a fixed joint has no value"
                )));
            }
            if let Some(m) = &j.mimic {
                return Err(Error::input(format!(
                    "--q {name}: it mimics `{}`; set that joint instead",
                    model.joints[m.leader].name
                )));
            }
        }
    }
    let arm = UrdfArm::new(
        model,
        ArmOptions {
            self_collision: false,
            hull_vertices,
            ..ArmOptions::default()
        },
    )?;
    let state = arm.state_at(q)?;
    for name in arm.outside_limits(&state) {
        let value = q.iter().find(|(n, _)| *n == name).map_or(0.0, |(_, v)| *v);
        warnings.push(format!(
            "joint `{name}` = {value} is outside its limits; used as given"
        ));
    }
    let poses = arm.link_poses(&state);
    let pose = poses[link_index];
    let model = arm.model();
    let t = pose.translation;
    let r = pose.rotation;
    Ok(Inspection {
        robot: model.name.clone(),
        links: model.links.clone(),
        joints,
        mass: model.total_mass(),
        dof: arm.dof_names().len(),
        link: model.links[link_index].clone(),
        position: [t.x as f64, t.y as f64, t.z as f64],
        rotation: [r.x as f64, r.y as f64, r.z as f64, r.w as f64],
        q: arm
            .dof_names()
            .iter()
            .cloned()
            .zip(state.q.iter().copied())
            .collect(),
        hulls: arm
            .simplified_hulls()
            .into_iter()
            .map(|(link, cost)| HullRow { link, cost })
            .collect(),
        warnings,
    })
}
