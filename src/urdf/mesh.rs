//! Where a URDF's meshes are: `package://NAME/REST`, `file://PATH` and plain paths, looked up
//! the way the three layouts found in the field need, and checked to be meshes.

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// The folders `package://` URIs are looked up in, in order.
#[derive(Clone, Debug, Default)]
pub struct PackagePaths {
    /// The scenario's `package_paths` and `--package-path` folders.
    pub explicit: Vec<PathBuf>,
    /// The entries of `ROS_PACKAGE_PATH`.
    pub ros: Vec<PathBuf>,
}

impl PackagePaths {
    /// The explicit folders and those of the `ROS_PACKAGE_PATH` environment variable.
    pub fn with_environment(explicit: Vec<PathBuf>) -> Self {
        let ros = std::env::var_os("ROS_PACKAGE_PATH")
            .map(|v| std::env::split_paths(&v).collect())
            .unwrap_or_default();
        Self { explicit, ros }
    }
}

/// Candidate files for a mesh reference of the URDF at `urdf`, in lookup order.
///
/// `package://NAME/REST` is `NAME/REST` under each package path, each `ROS_PACKAGE_PATH`
/// entry, the URDF's folder and every folder above it. That finds (a) a package under a package
/// path, (b) the package the URDF sits in, and (c) `package://meshes/...` with `meshes` a plain
/// folder beside the URDF. `file://` paths and plain paths are taken relative to the URDF's
/// folder unless absolute.
pub fn candidates(reference: &str, urdf: &Path, packages: &PackagePaths) -> Vec<PathBuf> {
    // The folders above the URDF are those of its canonical path: a URDF named relative to
    // the working directory (`ur5_robot.urdf`) has no parent folders to search otherwise.
    let canonical = urdf
        .canonicalize()
        .or_else(|_| std::path::absolute(urdf))
        .unwrap_or_else(|_| urdf.to_path_buf());
    let base = canonical.parent().unwrap_or(Path::new("."));
    if let Some(rest) = reference.strip_prefix("package://") {
        let mut dirs: Vec<PathBuf> = packages.explicit.clone();
        dirs.extend(packages.ros.iter().cloned());
        dirs.extend(base.ancestors().map(Path::to_path_buf));
        return dirs.into_iter().map(|d| d.join(rest)).collect();
    }
    let path = reference.strip_prefix("file://").unwrap_or(reference);
    vec![base.join(path)]
}

/// The first candidate that exists, or an error that names the link, the reference and every
/// place looked in.
pub fn resolve(
    reference: &str,
    link: &str,
    urdf: &Path,
    packages: &PackagePaths,
) -> Result<PathBuf> {
    let tried = candidates(reference, urdf, packages);
    if let Some(found) = tried.iter().find(|p| p.is_file()) {
        return Ok(found.clone());
    }
    let looked: Vec<String> = tried.iter().map(|p| p.display().to_string()).collect();
    let hint = if reference.starts_with("package://") {
        " (add the folder that holds the package with --package-path or the scenario's \
         package_paths)"
    } else {
        ""
    };
    Err(Error::input(format!(
        "{}: link `{link}`: mesh `{reference}` not found{hint}; looked in: {}",
        urdf.display(),
        looked.join(", ")
    )))
}

/// Loads a mesh file as triangles (scaled), or explains why it is not a mesh.
pub fn load(path: &Path, scale: [f64; 3], link: &str, urdf: &Path) -> Result<Vec<Triangles>> {
    read(path, scale).map_err(|why| {
        Error::input(format!(
            "{}: link `{link}`: {} is not a readable mesh: {why}",
            urdf.display(),
            path.display()
        ))
    })
}

/// Reads a mesh file (STL, OBJ or DAE) as triangles (scaled), or says why it is not a mesh.
pub fn read(path: &Path, scale: [f64; 3]) -> std::result::Result<Vec<Triangles>, String> {
    use rapier3d::prelude::MeshConverter;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if !["stl", "obj", "dae"].contains(&ext.as_str()) {
        return Err(format!(
            "the format `.{ext}` is not supported (STL, OBJ and DAE are)"
        ));
    }
    let scale = rapier3d::math::Vector::new(scale[0] as f32, scale[1] as f32, scale[2] as f32);
    let path = super::stl::readable(path).map_err(|e| e.to_string())?;
    let loaded = rapier3d_meshloader::load_from_path(&path, &MeshConverter::TriMesh, scale)
        .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for mesh in loaded {
        let mesh = mesh.map_err(|e| e.to_string())?;
        let raw = &mesh.raw_mesh;
        if raw.faces.is_empty() {
            continue;
        }
        out.push(Triangles {
            vertices: raw
                .vertices
                .iter()
                .map(|v| [v[0] * scale.x, v[1] * scale.y, v[2] * scale.z])
                .collect(),
            faces: raw.faces.clone(),
        });
    }
    if out.is_empty() {
        return Err("it holds no triangles".into());
    }
    Ok(out)
}

/// A triangle mesh in its file's frame, scaled.
#[derive(Clone, Debug)]
pub struct Triangles {
    /// Vertex positions.
    pub vertices: Vec<[f32; 3]>,
    /// Vertex indices of each triangle.
    pub faces: Vec<[u32; 3]>,
}
