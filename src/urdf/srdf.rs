//! The parts of an SRDF (MoveIt's semantic robot description) a controller needs: the link
//! pairs whose contact is not checked (`disable_collisions`) and the named joint
//! configurations (`group_state`).

use super::RobotModel;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// A named joint configuration (`<group_state name group>` with its `<joint name value>`s).
#[derive(Clone, Debug, PartialEq)]
pub struct GroupState {
    /// Its name (`default`, `ready`, ...).
    pub name: String,
    /// The planning group it belongs to.
    pub group: String,
    /// Joint positions, in file order.
    pub joints: Vec<(String, f64)>,
}

/// A parsed SRDF.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Srdf {
    /// The file it came from.
    pub path: PathBuf,
    /// Link pairs whose contact is not checked.
    pub disabled_pairs: Vec<(String, String)>,
    /// Named configurations.
    pub group_states: Vec<GroupState>,
}

impl Srdf {
    /// Reads and parses an SRDF file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::input(format!("{}: cannot read the SRDF: {e}", path.display())))?;
        Self::parse(&text, path)
    }

    /// Parses SRDF text; `path` names it in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let bad = |why: String| Error::input(format!("{}: {why}", path.display()));
        let doc = roxmltree::Document::parse(text).map_err(|e| bad(format!("not XML: {e}")))?;
        let root = doc.root_element();
        if root.tag_name().name() != "robot" {
            return Err(bad(format!(
                "an SRDF's root element is <robot>, not <{}>",
                root.tag_name().name()
            )));
        }
        let attr = |n: roxmltree::Node, key: &str| {
            n.attribute(key).map(str::to_string).ok_or_else(|| {
                bad(format!(
                    "line {}: <{}> needs `{key}`",
                    doc.text_pos_at(n.range().start).row,
                    n.tag_name().name()
                ))
            })
        };
        let mut srdf = Srdf {
            path: path.to_path_buf(),
            ..Srdf::default()
        };
        for n in root.children().filter(|n| n.is_element()) {
            match n.tag_name().name() {
                "disable_collisions" => srdf
                    .disabled_pairs
                    .push((attr(n, "link1")?, attr(n, "link2")?)),
                "group_state" => {
                    let mut joints = Vec::new();
                    for j in n.children().filter(|j| j.has_tag_name("joint")) {
                        let name = attr(j, "name")?;
                        let value = attr(j, "value")?;
                        // A multi-dof joint lists several values; pathint's joints have one.
                        let v = value
                            .trim()
                            .parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite())
                            .ok_or_else(|| {
                                bad(format!(
                                    "group state `{}`: joint `{name}` has value `{value}`, \
                                     not one finite number",
                                    n.attribute("name").unwrap_or("?")
                                ))
                            })?;
                        joints.push((name, v));
                    }
                    srdf.group_states.push(GroupState {
                        name: attr(n, "name")?,
                        group: attr(n, "group")?,
                        joints,
                    });
                }
                _ => {}
            }
        }
        Ok(srdf)
    }

    /// The SRDF of a URDF where robot packages keep it: `<pkg>/srdf/<stem>.srdf` for
    /// `<pkg>/urdf/<stem>.urdf`, or beside the URDF.
    pub fn beside(urdf: &Path) -> Option<PathBuf> {
        let stem = urdf.file_stem()?;
        let file = Path::new(stem).with_extension("srdf");
        let dir = urdf.parent()?;
        [dir.join("../srdf").join(&file), dir.join(&file)]
            .into_iter()
            .find(|p| p.is_file())
    }

    /// The named configuration, or an error listing the names there are.
    pub fn group_state(&self, name: &str) -> Result<&GroupState> {
        self.group_states
            .iter()
            .find(|g| g.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = self.group_states.iter().map(|g| g.name.as_str()).collect();
                Error::input(format!(
                    "{} has no group state `{name}`; it has: {}",
                    self.path.display(),
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ))
            })
    }

    /// The disabled pairs between links the robot has, and a warning for each pair that
    /// names a link it does not have (an SRDF written for a variant of the robot).
    pub fn pairs_for(&self, model: &RobotModel) -> (Vec<(String, String)>, Vec<String>) {
        let mut pairs = Vec::new();
        let mut warnings = Vec::new();
        for (a, b) in &self.disabled_pairs {
            match [a, b].into_iter().find(|l| model.link_index(l).is_none()) {
                Some(missing) => warnings.push(format!(
                    "{}: disable_collisions `{a}`-`{b}` skipped: `{missing}` is not a link of {}",
                    self.path.display(),
                    model.name
                )),
                None => pairs.push((a.clone(), b.clone())),
            }
        }
        (pairs, warnings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_pairs_and_group_states() {
        let text = r#"<?xml version="1.0"?>
<robot name="r">
  <group name="arm"><joint name="j1"/></group>
  <group_state name="home" group="arm">
    <joint name="j1" value="0.5"/>
    <joint name="j2" value="-1e-1"/>
  </group_state>
  <disable_collisions link1="a" link2="b" reason="Adjacent"/>
</robot>"#;
        let s = Srdf::parse(text, Path::new("r.srdf")).unwrap();
        assert_eq!(s.disabled_pairs, vec![("a".into(), "b".into())]);
        let home = s.group_state("home").unwrap();
        assert_eq!(home.group, "arm");
        assert_eq!(
            home.joints,
            vec![("j1".to_string(), 0.5), ("j2".to_string(), -0.1)]
        );
        let e = s.group_state("ready").unwrap_err().to_string();
        assert!(
            e.contains("no group state `ready`") && e.contains("home"),
            "{e}"
        );
    }

    #[test]
    fn bad_srdf_is_an_error_naming_the_line() {
        let e = Srdf::parse(
            "<robot>\n<disable_collisions link1=\"a\"/></robot>",
            Path::new("x.srdf"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("x.srdf") && e.contains("line 2") && e.contains("link2"),
            "{e}"
        );
        let e = Srdf::parse(
            "<robot><group_state name=\"g\" group=\"a\"><joint name=\"j\" value=\"nan\"/></group_state></robot>",
            Path::new("x.srdf"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("`nan`"), "{e}");
        assert!(Srdf::parse("<urdf/>", Path::new("x")).is_err());
        assert!(Srdf::parse("not xml", Path::new("x")).is_err());
    }
}
