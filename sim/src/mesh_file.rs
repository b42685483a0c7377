//! Loading triangle meshes from Wavefront OBJ files (through `tobj`).

use std::path::Path;

use crate::error::SimError;

/// A loaded triangle mesh, metres, in the file's frame times the requested scale.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshData {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as indices into `vertices`.
    pub indices: Vec<[u32; 3]>,
}

impl MeshData {
    /// Reads every object of an OBJ file into one mesh, scaled uniformly.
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
            for t in m.indices.chunks_exact(3) {
                mesh.indices.push([base + t[0], base + t[1], base + t[2]]);
            }
        }
        if mesh.indices.is_empty() {
            return Err(err("the file holds no triangles".into()));
        }
        if mesh.vertices.iter().flatten().any(|c| !c.is_finite()) {
            return Err(err("a vertex coordinate is not finite".into()));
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
