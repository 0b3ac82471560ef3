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
    /// The planning group it belongs to (`None` when the file gives none; the joints are
    /// used all the same).
    pub group: Option<String>,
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
    /// Malformed entries that were skipped, each naming the file, its line and the element
    /// (MoveIt's srdfdom logs and skips them too).
    pub warnings: Vec<String>,
    /// Group states skipped as malformed: the name (when it had one) and why.
    skipped_states: Vec<(String, String)>,
}

impl Srdf {
    /// Reads and parses an SRDF file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::input(format!("{}: cannot read the SRDF: {e}", path.display())))?;
        Self::parse(&text, path)
    }

    /// Parses SRDF text; `path` names it in messages. A document that is not an SRDF is an
    /// error; a malformed entry in one is skipped with a warning, as srdfdom does.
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
        let line = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
        let mut srdf = Srdf {
            path: path.to_path_buf(),
            ..Srdf::default()
        };
        for n in root.children().filter(|n| n.is_element()) {
            match n.tag_name().name() {
                "disable_collisions" => match (n.attribute("link1"), n.attribute("link2")) {
                    (Some(a), Some(b)) => srdf.disabled_pairs.push((a.into(), b.into())),
                    _ => srdf.warnings.push(format!(
                        "{}: line {}: <disable_collisions> needs `link1` and `link2`: skipped",
                        path.display(),
                        line(n)
                    )),
                },
                "group_state" => match group_state(n) {
                    Ok(g) => {
                        if g.group.is_none() {
                            srdf.warnings.push(format!(
                                "{}: line {}: <group_state name=\"{}\"> has no `group` \
                                 (srdfdom skips such a state): kept, its joints as given",
                                path.display(),
                                line(n),
                                g.name
                            ));
                        }
                        srdf.group_states.push(g);
                    }
                    Err(why) => {
                        let name = n.attribute("name").unwrap_or_default();
                        srdf.warnings.push(format!(
                            "{}: line {}: <group_state{}> skipped: {why}",
                            path.display(),
                            line(n),
                            if name.is_empty() {
                                String::new()
                            } else {
                                format!(" name=\"{name}\"")
                            }
                        ));
                        srdf.skipped_states.push((name.to_string(), why));
                    }
                },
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
                if let Some((_, why)) = self.skipped_states.iter().find(|(n, _)| n == name) {
                    return Error::input(format!(
                        "{}: group state `{name}` was skipped as malformed: {why}",
                        self.path.display()
                    ));
                }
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

/// A `<group_state name group>` with its `<joint name value>`s, or why it is malformed.
fn group_state(n: roxmltree::Node) -> std::result::Result<GroupState, String> {
    let Some(name) = n.attribute("name") else {
        return Err("a group state needs a `name`".into());
    };
    let mut joints = Vec::new();
    for j in n.children().filter(|j| j.has_tag_name("joint")) {
        let (Some(joint), Some(value)) = (j.attribute("name"), j.attribute("value")) else {
            return Err("each of its <joint>s needs `name` and `value`".into());
        };
        // A multi-dof joint lists several values; pathint's joints have one.
        let v = value
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("joint `{joint}` has value `{value}`, not one finite number"))?;
        joints.push((joint.to_string(), v));
    }
    Ok(GroupState {
        name: name.into(),
        group: n.attribute("group").map(str::to_string),
        joints,
    })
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
        assert_eq!(home.group.as_deref(), Some("arm"));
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
    fn malformed_entries_are_skipped_with_a_warning_naming_the_line() {
        let s = Srdf::parse(
            "<robot>\n<disable_collisions link1=\"a\"/>\n<group_state group=\"a\">\n\
             <joint name=\"j\" value=\"0\"/></group_state>\n\
             <group_state name=\"g\" group=\"a\"><joint name=\"j\" value=\"nan\"/></group_state>\n\
             <group_state name=\"ok\" group=\"a\"><joint name=\"j\" value=\"1\"/></group_state>\n\
             <group_state name=\"free\"><joint name=\"j\" value=\"2\"/></group_state></robot>",
            Path::new("x.srdf"),
        )
        .unwrap();
        assert!(s.disabled_pairs.is_empty());
        assert_eq!(s.group_states.len(), 2, "{:?}", s.group_states);
        assert_eq!(s.group_state("ok").unwrap().joints, vec![("j".into(), 1.0)]);
        // A state without a group is kept (its joints are what a start needs), with a warning.
        let free = s.group_state("free").unwrap();
        assert_eq!(
            (free.group.as_deref(), &free.joints[..]),
            (None, &[("j".into(), 2.0)][..])
        );
        let [pair, unnamed, nan, no_group] = &s.warnings[..] else {
            panic!("{:?}", s.warnings)
        };
        assert!(
            pair.contains("x.srdf: line 2") && pair.contains("link2"),
            "{pair}"
        );
        assert!(
            unnamed.contains("line 3") && unnamed.contains("`name`"),
            "{unnamed}"
        );
        assert!(nan.contains("line 5") && nan.contains("`nan`"), "{nan}");
        assert!(
            no_group.contains("line 7") && no_group.contains("name=\"free\""),
            "{no_group}"
        );
        // A skipped state used by name says why it is not there.
        let e = s.group_state("g").unwrap_err().to_string();
        assert!(e.contains("skipped") && e.contains("`nan`"), "{e}");
    }

    #[test]
    fn a_document_that_is_not_an_srdf_is_an_error() {
        assert!(Srdf::parse("<urdf/>", Path::new("x")).is_err());
        assert!(Srdf::parse("not xml", Path::new("x")).is_err());
    }
}
