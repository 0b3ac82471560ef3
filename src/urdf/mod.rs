//! URDF files as users bring them: parsed with urdf-rs (through rapier3d-urdf), checked
//! (missing links, loops, mimic leaders, meshes), with every mesh path resolved and every
//! mesh loaded once so that a bad one is an error here rather than a silently missing
//! collider later.

pub mod inspect;
pub mod mesh;
mod numbers;
pub mod srdf;
pub mod stl;
pub mod visual;
pub mod xml;

use crate::error::{Error, Result};
pub use mesh::PackagePaths;
use rapier3d_urdf::urdf_rs;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Joint kinds pathint simulates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// A hinge with limits.
    Revolute,
    /// A hinge without limits (whatever its `<limit>` tag says).
    Continuous,
    /// A slider.
    Prismatic,
    /// No motion.
    Fixed,
}

impl JointKind {
    /// The URDF spelling.
    pub fn name(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
        }
    }
}

/// `q_follower = multiplier * q_leader + offset`.
#[derive(Clone, Debug, PartialEq)]
pub struct Mimic {
    /// Index of the leading joint in [`RobotModel::joints`].
    pub leader: usize,
    /// Multiplier.
    pub multiplier: f64,
    /// Offset.
    pub offset: f64,
}

/// One URDF joint, as simulated.
#[derive(Clone, Debug)]
pub struct JointInfo {
    /// Its name.
    pub name: String,
    /// Its kind.
    pub kind: JointKind,
    /// Index of the parent link in [`RobotModel::links`].
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// Unit axis in the joint frame.
    pub axis: [f64; 3],
    /// Joint frame in the parent link frame: translation and URDF roll-pitch-yaw.
    pub origin: ([f64; 3], [f64; 3]),
    /// Position limits (`None` for continuous joints and for joints without a range).
    pub limits: Option<(f64, f64)>,
    /// Speed limit `<limit velocity>` (rad/s or m/s); `None` when absent or 0.
    pub velocity_limit: Option<f64>,
    /// Effort limit `<limit effort>` (N m or N); `None` when absent or 0.
    pub effort_limit: Option<f64>,
    /// Viscous damping `<dynamics damping>` (0 when absent).
    pub damping: f64,
    /// It follows another joint.
    pub mimic: Option<Mimic>,
}

impl JointInfo {
    /// A degree of freedom of the state: a moving joint that does not mimic another.
    pub fn is_dof(&self) -> bool {
        self.kind != JointKind::Fixed && self.mimic.is_none()
    }
}

/// A URDF loaded and checked.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// The `<robot name>`.
    pub name: String,
    /// The file it came from.
    pub path: PathBuf,
    /// The parsed robot, with mesh filenames replaced by the files found, and with the small
    /// positive mass given to massless moving links.
    pub robot: urdf_rs::Robot,
    /// Link names, in file order.
    pub links: Vec<String>,
    /// Joints, in file order.
    pub joints: Vec<JointInfo>,
    /// Index of the root link.
    pub root: usize,
    /// What was accepted but deserves the user's attention.
    pub warnings: Vec<String>,
    /// Why visual meshes could not be used (not found, not a mesh): only a recording draws
    /// them, so loading goes on and writing a recording fails with these.
    pub missing_visuals: Vec<String>,
}

/// Mass given to a moving link that has none, so that the dynamics are defined.
pub const MIN_MASS: f64 = 1e-3;
/// Its inertia (kg m^2) on each axis.
pub const MIN_INERTIA: f64 = 1e-6;

impl RobotModel {
    /// Reads, checks and resolves a URDF file.
    pub fn load(path: &Path, packages: &PackagePaths) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path, packages)
    }

    /// Checks and resolves URDF text that came from `path` (meshes are looked up from there).
    pub fn parse(text: &str, path: &Path, packages: &PackagePaths) -> Result<Self> {
        let bad = |why: String| Error::input(format!("{}: {why}", path.display()));
        if !text.trim_start().starts_with('<') {
            return Err(bad("not a URDF: the file is not XML".into()));
        }
        let (text, prefixes) = xml::declare_prefixes(text);
        let (text, textures) = xml::drop_unnamed_textures(&text);
        let mut warnings = Vec::new();
        if !textures.is_empty() {
            let at: Vec<String> = textures.iter().map(usize::to_string).collect();
            warnings.push(format!(
                "{}: <texture> without a filename ignored (line {}); the materials keep their \
                 colours",
                path.display(),
                at.join(", ")
            ));
        }
        if !prefixes.is_empty() {
            let list: Vec<String> = prefixes.iter().map(|p| format!("{p}:")).collect();
            warnings.push(format!(
                "{}: extension elements with the undeclared namespace prefix {} are ignored",
                path.display(),
                list.join(", ")
            ));
        }
        let mut robot =
            urdf_rs::read_from_string(&text).map_err(|e| bad(format!("not a valid URDF: {e}")))?;
        let rounded = numbers::zero_rounded_inertias(&mut robot);
        if !rounded.is_empty() {
            warnings.push(format!(
                "{}: links {} have inertia diagonals negative by rounding (above -{:e} kg m^2): \
                 taken as 0",
                path.display(),
                rounded.join(", "),
                numbers::ROUNDING
            ));
        }
        if let Some(problem) = numbers::first_problem(&robot) {
            return Err(bad(problem));
        }

        let links: Vec<String> = robot.links.iter().map(|l| l.name.clone()).collect();
        let mut index: HashMap<&str, usize> = HashMap::new();
        for (i, name) in links.iter().enumerate() {
            if index.insert(name, i).is_some() {
                return Err(bad(format!("link `{name}` is defined twice")));
            }
        }
        if links.is_empty() {
            return Err(bad("the robot has no links".into()));
        }
        let joint_index: HashMap<&str, usize> = robot
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| (j.name.as_str(), i))
            .collect();
        if joint_index.len() != robot.joints.len() {
            return Err(bad("two joints have the same name".into()));
        }

        let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
        let mut joints = Vec::with_capacity(robot.joints.len());
        for (i, j) in robot.joints.iter().enumerate() {
            let find = |role: &str, name: &str| {
                index.get(name).copied().ok_or_else(|| {
                    bad(format!(
                        "joint `{}` names the {role} link `{name}`, which is not defined",
                        j.name
                    ))
                })
            };
            let parent = find("parent", &j.parent.link)?;
            let child = find("child", &j.child.link)?;
            if parent == child {
                return Err(bad(format!(
                    "joint `{}` joins link `{}` to itself",
                    j.name, links[child]
                )));
            }
            if let Some(other) = parent_joint[child] {
                return Err(bad(format!(
                    "kinematic loop: link `{}` is the child of joints `{}` and `{}` (a URDF is a tree)",
                    links[child], robot.joints[other].name, j.name
                )));
            }
            parent_joint[child] = Some(i);
            let kind = match &j.joint_type {
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                other => {
                    return Err(bad(format!(
                        "joint `{}` is of type {other:?}, which is not supported (revolute, \
                         continuous, prismatic and fixed are)",
                        j.name
                    )));
                }
            };
            let a = j.axis.xyz.0;
            let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            if kind != JointKind::Fixed && !(norm.is_finite() && norm > 0.0) {
                return Err(bad(format!("joint `{}` has a zero axis", j.name)));
            }
            let axis = if norm > 0.0 {
                a.map(|v| v / norm)
            } else {
                [1.0, 0.0, 0.0]
            };
            let (lo, hi) = (j.limit.lower, j.limit.upper);
            let limits = match kind {
                JointKind::Revolute | JointKind::Prismatic if lo < hi => Some((lo, hi)),
                JointKind::Revolute | JointKind::Prismatic => {
                    warnings.push(format!(
                        "{}: joint `{}` has no limit range (lower {lo}, upper {hi}): treated as \
                         unlimited",
                        path.display(),
                        j.name
                    ));
                    None
                }
                _ => None,
            };
            joints.push(JointInfo {
                name: j.name.clone(),
                kind,
                parent,
                child,
                axis,
                origin: (j.origin.xyz.0, j.origin.rpy.0),
                limits,
                velocity_limit: positive(j.limit.velocity).filter(|_| kind != JointKind::Fixed),
                effort_limit: positive(j.limit.effort).filter(|_| kind != JointKind::Fixed),
                damping: j.dynamics.as_ref().map_or(0.0, |d| d.damping),
                mimic: None,
            });
        }
        for (i, j) in robot.joints.iter().enumerate() {
            let Some(m) = &j.mimic else { continue };
            let Some(&leader) = joint_index.get(m.joint.as_str()) else {
                // urdfdom keeps such a joint; it moves on its own.
                warnings.push(format!(
                    "{}: joint `{}`: <mimic joint=\"{}\"> names no joint of the robot: ignored, \
                     `{}` moves on its own",
                    path.display(),
                    j.name,
                    m.joint,
                    j.name
                ));
                continue;
            };
            if leader == i
                || joints[leader].kind == JointKind::Fixed
                || robot.joints[leader].mimic.is_some()
            {
                return Err(bad(format!(
                    "joint `{}` mimics `{}`, which is not a moving joint of its own",
                    j.name, m.joint
                )));
            }
            if joints[i].kind != JointKind::Fixed {
                joints[i].mimic = Some(Mimic {
                    leader,
                    multiplier: m.multiplier.unwrap_or(1.0),
                    offset: m.offset.unwrap_or(0.0),
                });
            }
        }

        let roots: Vec<usize> = (0..links.len())
            .filter(|&l| parent_joint[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => {
                return Err(bad(
                    "kinematic loop: every link has a parent, there is no root".into(),
                ));
            }
            many => {
                let names: Vec<&str> = many.iter().map(|&l| links[l].as_str()).collect();
                return Err(bad(format!(
                    "the links do not form one tree: {} have no parent joint",
                    names.join(", ")
                )));
            }
        };
        // With one parent per link and one root, a link that cannot reach the root sits on a
        // cycle.
        for start in 0..links.len() {
            let mut link = start;
            for _ in 0..=links.len() {
                match parent_joint[link] {
                    Some(j) => link = joints[j].parent,
                    None => break,
                }
            }
            if link != root {
                return Err(bad(format!(
                    "kinematic loop through link `{}`",
                    links[start]
                )));
            }
        }

        let missing_visuals = resolve_meshes(&mut robot, path, packages)?;
        if let Some(first) = missing_visuals.first() {
            warnings.push(format!(
                "{} visual mesh(es) unusable; the robot loads without them, a recording \
                 cannot be written: {first}",
                missing_visuals.len()
            ));
        }
        for j in &joints {
            if j.kind == JointKind::Fixed {
                continue;
            }
            let inertial = &mut robot.links[j.child].inertial;
            let i = &inertial.inertia;
            let no_inertia = i.ixx <= 0.0 || i.iyy <= 0.0 || i.izz <= 0.0;
            if inertial.mass.value <= 0.0 || no_inertia {
                warnings.push(format!(
                    "{}: link `{}` moves on joint `{}` but has no mass or inertia: given \
                     {MIN_MASS} kg and {MIN_INERTIA} kg m^2 so that its dynamics are defined",
                    path.display(),
                    links[j.child],
                    j.name
                ));
                inertial.mass.value = inertial.mass.value.max(MIN_MASS);
                let i = &mut inertial.inertia;
                i.ixx = i.ixx.max(MIN_INERTIA);
                i.iyy = i.iyy.max(MIN_INERTIA);
                i.izz = i.izz.max(MIN_INERTIA);
            }
        }

        Ok(Self {
            name: robot.name.clone(),
            path: path.to_path_buf(),
            robot,
            links,
            joints,
            root,
            warnings,
            missing_visuals,
        })
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l == name)
    }

    /// Index of a joint by name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Total mass of the links, kg.
    pub fn total_mass(&self) -> f64 {
        self.robot.links.iter().map(|l| l.inertial.mass.value).sum()
    }

    /// The joints between the root and `link`, root first.
    pub fn chain(&self, link: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut at = link;
        while let Some(j) = self.joints.iter().position(|j| j.child == at) {
            out.push(j);
            at = self.joints[j].parent;
        }
        out.reverse();
        out
    }
}

/// Replaces every mesh filename by the file it refers to, after loading it once. A collision
/// mesh that cannot be used is an error; a visual one is returned as the reason, its filename
/// left as written.
fn resolve_meshes(
    robot: &mut urdf_rs::Robot,
    path: &Path,
    packages: &PackagePaths,
) -> Result<Vec<String>> {
    let mut checked: HashMap<PathBuf, ()> = HashMap::new();
    let mut missing_visuals = Vec::new();
    for link in &mut robot.links {
        let name = link.name.clone();
        let geometries = link
            .visual
            .iter_mut()
            .map(|v| (true, &mut v.geometry))
            .chain(link.collision.iter_mut().map(|c| (false, &mut c.geometry)));
        for (visual, geometry) in geometries {
            if let urdf_rs::Geometry::Mesh { filename, scale } = geometry {
                let resolved = mesh::resolve(filename, &name, path, packages).and_then(|found| {
                    let found = found.canonicalize().unwrap_or(found);
                    if !checked.contains_key(&found) {
                        let s = scale.map(|s| s.0).unwrap_or([1.0; 3]);
                        mesh::load(&found, s, &name, path)?;
                        checked.insert(found.clone(), ());
                    }
                    // The multibody builder reads the file again, through the same loader.
                    Ok(stl::readable(&found).map_or(found.clone(), |p| p.into_owned()))
                });
                match resolved {
                    Ok(found) => *filename = found.to_string_lossy().into_owned(),
                    Err(e) if visual => missing_visuals.push(e.to_string()),
                    Err(e) => return Err(e),
                }
            }
        }
    }
    Ok(missing_visuals)
}

/// A URDF limit that is set: `velocity` and `effort` of 0 (their default) mean none.
fn positive(x: f64) -> Option<f64> {
    (x > 0.0).then_some(x)
}
