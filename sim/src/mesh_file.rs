//! Loading triangle meshes from Wavefront OBJ files (through `tobj`).

use std::path::Path;

use crate::error::SimError;

/// The largest vertex coordinate a mesh may have after scaling, metres: the physics runs
/// in f32, whose resolution at 10^5 m is 8 mm.
pub const MAX_COORD_M: f64 = 1e5;

/// A loaded triangle mesh, metres, in the file's frame times the requested scale.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshData {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as indices into `vertices`.
    pub indices: Vec<[u32; 3]>,
}

impl MeshData {
    /// Reads every object of an OBJ file into one mesh, scaled uniformly. Rejects files with out-of-range faces, non-finite or too large coordinates, or no
    /// triangle of non-zero area.
    pub fn load_obj(path: &Path, scale: f64) -> Result<Self, SimError> {
        let err = |message: String| SimError::Mesh {
            path: path.to_path_buf(),
            message,
        };
        let options = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _materials) =
            tobj::load_obj(path, &options).map_err(|e| err(e.to_string()))?;
        let mut mesh = MeshData::default();
        for model in models {
            let base = mesh.vertices.len() as u32;
            let m = model.mesh;
            for p in m.positions.chunks_exact(3) {
                mesh.vertices.push([
                    p[0] as f64 * scale,
                    p[1] as f64 * scale,
                    p[2] as f64 * scale,
                ]);
            }
            let count = (m.positions.len() / 3) as u32;
            for t in m.indices.chunks_exact(3) {
                if let Some(bad) = t.iter().find(|&&k| k >= count) {
                    return Err(err(format!(
                        "a face refers to vertex {bad}, but the object has {count} vertices"
                    )));
                }
                mesh.indices.push([base + t[0], base + t[1], base + t[2]]);
            }
        }
        if mesh.indices.is_empty() {
            return Err(err("the file holds no triangles".into()));
        }
        if mesh.vertices.iter().flatten().any(|c| !c.is_finite()) {
            return Err(err("a vertex coordinate is not finite".into()));
        }
        if let Some(c) = mesh
            .vertices
            .iter()
            .flatten()
            .find(|c| c.abs() > MAX_COORD_M)
        {
            return Err(err(format!(
                "a vertex coordinate is {c} m (scaled); at most {MAX_COORD_M} m"
            )));
        }
        let area2 = |t: &[u32; 3]| {
            let [a, b, c] = t.map(|k| nalgebra::Vector3::from(mesh.vertices[k as usize]));
            (b - a).cross(&(c - a)).norm()
        };
        if !mesh.indices.iter().any(|t| area2(t) > 1e-12) {
            return Err(err("every triangle has zero area".into()));
        }
        Ok(mesh)
    }

    /// Lowest z of any vertex, metres.
    pub fn min_z(&self) -> f64 {
        self.vertices
            .iter()
            .map(|v| v[2])
            .fold(f64::INFINITY, f64::min)
    }
}
