//! Collision meshes: where a URDF `<mesh filename>` points, and reading the file.
//!
//! STL, Wavefront OBJ and COLLADA (`.dae`) files are read with the mesh-loader crate; all
//! meshes of a file become one (a COLLADA file's node transforms and `<unit meter>` are
//! applied by the reader; its `<up_axis>` is ignored, as Pinocchio's mesh reader ignores it). Vertices equal to the bit are merged, the URDF `scale` is applied,
//! and the result is kept as f64 vertices and triangles.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::Point3;

use crate::error::{Error, Result};

/// A triangle mesh read from an STL, OBJ or COLLADA file, in the collision element's frame
/// (the URDF `scale` already applied).
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// The file it was read from.
    pub source: PathBuf,
    /// Vertices (metres).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// The file extensions read (compared without case).
pub const MESH_FORMATS: [&str; 3] = ["stl", "obj", "dae"];

/// Where a mesh filename points: `package://pkg/rest` -> `<root>/pkg/rest`,
/// `file:///abs` -> `/abs`, relative -> `<base>/rel`, absolute as is.
///
/// `package:///pkg/rest` (three slashes, which some exporters write) is read as
/// `package://pkg/rest`; the second value is then `Some` note saying so, for the model's
/// warnings. Any other form is an error message.
pub fn resolve_mesh_path(
    filename: &str,
    base: &Path,
    package_root: Option<&Path>,
) -> std::result::Result<(PathBuf, Option<String>), String> {
    if let Some(rest) = filename.strip_prefix("package://") {
        let root = package_root
            .ok_or_else(|| "a package:// path needs a package root (none was given)".to_string())?;
        let (rest, note) = match rest.strip_prefix('/') {
            Some(r) if !r.is_empty() && !r.starts_with('/') => (
                r,
                Some(format!(
                    "'{filename}' has three slashes after 'package:'; read as 'package://{r}'"
                )),
            ),
            _ => (rest, None),
        };
        if rest.is_empty() || rest.starts_with('/') {
            return Err("package:// path without a package name".to_string());
        }
        Ok((root.join(rest), note))
    } else if let Some(rest) = filename.strip_prefix("file://") {
        Ok((PathBuf::from(rest), None))
    } else if filename.contains("://") {
        Err("only package://, file:// and plain paths are supported".to_string())
    } else {
        let p = Path::new(filename);
        let path = if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        };
        Ok((path, None))
    }
}

/// What [`load_mesh`] needs to name a mesh in an error: the URDF file and the link.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MeshSite<'a> {
    /// The URDF file (or `<string>`).
    pub(crate) urdf: &'a Path,
    /// The link whose collision element names the mesh.
    pub(crate) link: &'a str,
}

/// Reads the mesh file `resolved` (named `filename` in the URDF) and applies `scale`.
/// Errors are [`Error::Mesh`] naming the URDF file, the link, the filename and the file.
pub(crate) fn load_mesh(
    site: MeshSite<'_>,
    filename: &str,
    resolved: &Path,
    scale: [f64; 3],
) -> Result<Mesh> {
    let err = |message: String| Error::Mesh {
        path: site.urdf.to_path_buf(),
        link: site.link.to_string(),
        filename: filename.to_string(),
        resolved: resolved.to_path_buf(),
        message,
    };
    let ext = resolved
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if !MESH_FORMATS.contains(&ext.as_str()) {
        return Err(err(format!(
            "unsupported mesh format '{ext}' (STL, OBJ and COLLADA .dae are read)"
        )));
    }
    let bytes = std::fs::read(resolved).map_err(|e| err(e.to_string()))?;
    // A binary STL whose 80-byte header begins with "solid" would be read as ASCII.
    let bytes = if ext == "stl" {
        binary_stl_with_neutral_header(&bytes).unwrap_or(bytes)
    } else {
        bytes
    };
    // The reader decides the format by the extension, which is one of ours; lower-case it
    // so that `.DAE` and `.STL` are read as well.
    let as_named = resolved.with_extension(&ext);
    // Not merged by the reader: each mesh's faces index its own vertices here.
    let loader = mesh_loader::Loader::default();
    let scene = std::panic::catch_unwind(|| loader.load_from_slice(&bytes, &as_named))
        .map_err(|_| err(format!("the {ext} reader panicked on this file")))?
        .map_err(|e| err(format!("invalid {}: {e}", ext.to_ascii_uppercase())))?;
    let mut vertices: Vec<Point3<f64>> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut seen: HashMap<[u32; 3], u32> = HashMap::new();
    for m in &scene.meshes {
        let mut index = Vec::with_capacity(m.vertices.len());
        for v in &m.vertices {
            let key = v.map(f32::to_bits);
            let i = *seen.entry(key).or_insert_with(|| {
                vertices.push(Point3::new(
                    f64::from(v[0]) * scale[0],
                    f64::from(v[1]) * scale[1],
                    f64::from(v[2]) * scale[2],
                ));
                (vertices.len() - 1) as u32
            });
            index.push(i);
        }
        for f in &m.faces {
            let mut t = [0u32; 3];
            for (k, &i) in f.iter().enumerate() {
                t[k] = *index
                    .get(i as usize)
                    .ok_or_else(|| err(format!("triangle index {i} out of range")))?;
            }
            triangles.push(t);
        }
    }
    if vertices.is_empty() {
        return Err(err("mesh has no vertices".to_string()));
    }
    Ok(Mesh {
        source: resolved.to_path_buf(),
        vertices,
        triangles,
    })
}

/// A binary STL (its size is exactly 84 bytes plus 50 per triangle, the count at bytes
/// 80..84) whose header begins with `solid`, with that header zeroed; `None` otherwise.
/// Exporters often write `solid` there, and mesh-loader then takes the file for ASCII;
/// the header carries nothing the model uses.
fn binary_stl_with_neutral_header(bytes: &[u8]) -> Option<Vec<u8>> {
    let count = u32::from_le_bytes(bytes.get(80..84)?.try_into().ok()?) as u64;
    let binary_size = 84 + 50 * count == bytes.len() as u64;
    let says_solid = bytes[..80].trim_ascii_start().starts_with(b"solid");
    (binary_size && says_solid).then(|| {
        let mut b = bytes.to_vec();
        b[..80].fill(0);
        b
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_stl_headers_that_say_solid_are_neutralised() {
        let mut b = vec![0u8; 84 + 50];
        b[..11].copy_from_slice(b"solid thing");
        b[80] = 1;
        let fixed = binary_stl_with_neutral_header(&b).expect("binary");
        assert!(fixed[..80].iter().all(|&c| c == 0));
        assert_eq!(fixed[80..], b[80..]);
        // ASCII files and short or odd-sized buffers are left alone.
        assert!(binary_stl_with_neutral_header(b"solid t\nendsolid t\n").is_none());
        assert!(binary_stl_with_neutral_header(&b[..100]).is_none());
        b[..11].copy_from_slice(b"binary file");
        assert!(binary_stl_with_neutral_header(&b).is_none());
    }

    #[test]
    fn three_slashes_are_read_as_two_with_a_note() {
        let root = Path::new("/share");
        let (p, note) = resolve_mesh_path("package:///pkg/m.stl", Path::new("."), Some(root))
            .expect("tolerated");
        assert_eq!(p, root.join("pkg/m.stl"));
        assert!(note.expect("a note").contains("three slashes"));
        let (p, note) =
            resolve_mesh_path("package://pkg/m.stl", Path::new("."), Some(root)).unwrap();
        assert_eq!((p, note), (root.join("pkg/m.stl"), None));
        for bad in ["package://", "package:///", "package:////pkg/m.stl"] {
            assert!(
                resolve_mesh_path(bad, Path::new("."), Some(root)).is_err(),
                "{bad}"
            );
        }
    }
}
