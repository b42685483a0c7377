//! Triangle meshes and the primitive shapes robots and scenes are built from.
//!
//! A [`Mesh`] is CPU data in its own frame (metres, Z up); [`crate::Renderer::add_mesh`]
//! uploads it once. The `unit_*` shapes fit the cube `[-0.5, 0.5]^3`, so an instance's `scale`
//! is the shape's full bounding-box size (a 0.2 x 0.1 x 0.05 m box has scale (0.2, 0.1, 0.05);
//! a cylinder of radius r and length l has scale (2r, 2r, l)). [`Mesh::capsule`] and
//! [`Mesh::plane`] take real dimensions instead, since a capsule cannot be scaled
//! non-uniformly. Triangles wind counter-clockwise seen from outside, and the renderer culls
//! back faces: a [`Mesh::plane`] is visible from +Z only, and a trimesh must be wound
//! consistently outwards (as collider meshes are).

use std::f32::consts::{PI, TAU};

use crate::error::RenderError;

/// An indexed triangle mesh with per-vertex normals, in the mesh's own frame (metres).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<[f32; 3]>,
    /// Triangle list: three indices into `positions` per triangle.
    pub indices: Vec<u32>,
}

impl Mesh {
    /// The cube `[-0.5, 0.5]^3` with flat faces (24 vertices, 12 triangles); scale by the full
    /// extents.
    pub fn unit_box() -> Self {
        let mut mesh = Self::default();
        // (normal axis, sign) for the six faces.
        for axis in 0..3 {
            for sign in [1.0f32, -1.0] {
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut n = [0.0; 3];
                n[axis] = sign;
                let base = mesh.positions.len() as u32;
                for (a, b) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                    let mut p = [0.0; 3];
                    p[axis] = 0.5 * sign;
                    p[u] = a;
                    p[v] = b * sign; // mirror on the negative face to keep CCW winding
                    mesh.positions.push(p);
                    mesh.normals.push(n);
                }
                mesh.indices.extend_from_slice(&[
                    base,
                    base + 1,
                    base + 2,
                    base,
                    base + 2,
                    base + 3,
                ]);
            }
        }
        mesh
    }

    /// A closed cylinder along +Z with radius 0.5 and z in `[-0.5, 0.5]` (diameter and length
    /// 1); scale by (2 r, 2 r, length). `segments` (at least 3) facets around the axis; smooth
    /// side normals, flat caps.
    pub fn unit_cylinder(segments: u32) -> Self {
        let n = segments.max(3);
        let mut mesh = Self::default();
        for i in 0..=n {
            let a = TAU * i as f32 / n as f32;
            let (s, c) = a.sin_cos();
            for z in [-0.5, 0.5] {
                mesh.positions.push([0.5 * c, 0.5 * s, z]);
                mesh.normals.push([c, s, 0.0]);
            }
        }
        for i in 0..n {
            let b = 2 * i;
            mesh.indices
                .extend_from_slice(&[b, b + 2, b + 3, b, b + 3, b + 1]);
        }
        for (z, nz) in [(0.5f32, 1.0f32), (-0.5, -1.0)] {
            let centre = mesh.positions.len() as u32;
            mesh.positions.push([0.0, 0.0, z]);
            mesh.normals.push([0.0, 0.0, nz]);
            for i in 0..=n {
                let (s, c) = (TAU * i as f32 / n as f32).sin_cos();
                mesh.positions.push([0.5 * c, 0.5 * s, z]);
                mesh.normals.push([0.0, 0.0, nz]);
            }
            for i in 0..n {
                let (a, b) = (centre + 1 + i, centre + 2 + i);
                if nz > 0.0 {
                    mesh.indices.extend_from_slice(&[centre, a, b]);
                } else {
                    mesh.indices.extend_from_slice(&[centre, b, a]);
                }
            }
        }
        mesh
    }

    /// A UV sphere of radius 0.5 (diameter 1) centred at the origin; scale by the diameter.
    /// `rings` (at least 2) latitude bands and `segments` (at least 3) longitude facets.
    pub fn unit_sphere(rings: u32, segments: u32) -> Self {
        let mut mesh = Self::default();
        push_sphere_band(&mut mesh, 0.5, 0.0, 0.0, PI, rings.max(2), segments.max(3));
        mesh
    }

    /// A capsule along +Z: a cylinder of `radius` and length `2 half_height` (metres) with
    /// hemispherical caps, total length `2 (half_height + radius)`. Use scale (1, 1, 1).
    /// `segments` (at least 3) facets around the axis, `rings` (at least 1) bands per cap.
    pub fn capsule(radius: f32, half_height: f32, segments: u32, rings: u32) -> Self {
        let (segments, rings) = (segments.max(3), rings.max(1));
        let mut mesh = Self::default();
        let h = half_height.max(0.0);
        push_sphere_band(&mut mesh, radius, h, 0.0, 0.5 * PI, rings, segments);
        // Cylinder body: a band from the equator at +h to the equator at -h.
        let base = mesh.positions.len() as u32;
        for i in 0..=segments {
            let (s, c) = (TAU * i as f32 / segments as f32).sin_cos();
            for z in [h, -h] {
                mesh.positions.push([radius * c, radius * s, z]);
                mesh.normals.push([c, s, 0.0]);
            }
        }
        for i in 0..segments {
            let b = base + 2 * i;
            mesh.indices
                .extend_from_slice(&[b, b + 1, b + 3, b, b + 3, b + 2]);
        }
        push_sphere_band(&mut mesh, radius, -h, 0.5 * PI, PI, rings, segments);
        mesh
    }

    /// The square `[-half_extent, half_extent]^2` in the plane z = 0, normal +Z (metres).
    pub fn plane(half_extent: f32) -> Self {
        let e = half_extent;
        Self {
            positions: vec![[-e, -e, 0.0], [e, -e, 0.0], [e, e, 0.0], [-e, e, 0.0]],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            indices: vec![0, 1, 2, 0, 2, 3],
        }
    }

    /// A mesh from a triangle soup or indexed mesh (e.g. a collider's trimesh), with flat
    /// normals: each triangle gets its own three vertices. Degenerate triangles get normal +Z.
    pub fn from_trimesh(vertices: &[[f32; 3]], indices: &[[u32; 3]]) -> Result<Self, RenderError> {
        let mut mesh = Self::default();
        for (t, tri) in indices.iter().enumerate() {
            let mut p = [[0.0f32; 3]; 3];
            for (k, &i) in tri.iter().enumerate() {
                p[k] = *vertices.get(i as usize).ok_or_else(|| {
                    RenderError::InvalidMesh(format!(
                        "triangle {t} uses vertex {i}, but there are {} vertices",
                        vertices.len()
                    ))
                })?;
            }
            let n = face_normal(p[0], p[1], p[2]);
            let base = mesh.positions.len() as u32;
            mesh.positions.extend_from_slice(&p);
            mesh.normals.extend_from_slice(&[n; 3]);
            mesh.indices.extend_from_slice(&[base, base + 1, base + 2]);
        }
        Ok(mesh)
    }

    /// Checks lengths, index range and finiteness; [`crate::Renderer::add_mesh`] calls it.
    pub fn validate(&self) -> Result<(), RenderError> {
        if self.positions.len() != self.normals.len() {
            return Err(RenderError::InvalidMesh(format!(
                "{} positions but {} normals",
                self.positions.len(),
                self.normals.len()
            )));
        }
        if !self.indices.len().is_multiple_of(3) {
            return Err(RenderError::InvalidMesh(format!(
                "{} indices is not a whole number of triangles",
                self.indices.len()
            )));
        }
        if let Some(&i) = self
            .indices
            .iter()
            .find(|&&i| i as usize >= self.positions.len())
        {
            return Err(RenderError::InvalidMesh(format!(
                "index {i} out of range for {} vertices",
                self.positions.len()
            )));
        }
        let finite = |v: &[f32; 3]| v.iter().all(|c| c.is_finite());
        if !self.positions.iter().all(finite) || !self.normals.iter().all(finite) {
            return Err(RenderError::NonFinite("mesh vertex data".into()));
        }
        Ok(())
    }
}

/// Unit normal of triangle (a, b, c) wound counter-clockwise; +Z when degenerate.
fn face_normal(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> [f32; 3] {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 && len.is_finite() {
        [n[0] / len, n[1] / len, n[2] / len]
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// Appends a band of a sphere of `radius` centred at (0, 0, `z_offset`) between polar angles
/// `theta0` and `theta1` (0 = +Z pole), with smooth normals.
fn push_sphere_band(
    mesh: &mut Mesh,
    radius: f32,
    z_offset: f32,
    theta0: f32,
    theta1: f32,
    rings: u32,
    segments: u32,
) {
    let base = mesh.positions.len() as u32;
    for r in 0..=rings {
        let theta = theta0 + (theta1 - theta0) * r as f32 / rings as f32;
        let (st, ct) = theta.sin_cos();
        for s in 0..=segments {
            let (sp, cp) = (TAU * s as f32 / segments as f32).sin_cos();
            let n = [st * cp, st * sp, ct];
            mesh.positions
                .push([radius * n[0], radius * n[1], z_offset + radius * n[2]]);
            mesh.normals.push(n);
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = base + r * row + s;
            let b = a + row;
            mesh.indices
                .extend_from_slice(&[a, b, b + 1, a, b + 1, a + 1]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every non-degenerate triangle's winding agrees with its vertex normals (counter-
    /// clockwise seen from outside).
    fn winding_matches_normals(mesh: &Mesh) -> bool {
        mesh.indices.chunks(3).all(|t| {
            let [a, b, c] = [0, 1, 2].map(|k| mesh.positions[t[k] as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let vn = [0, 1, 2].map(|k| mesh.normals[t[0] as usize][k]);
            let area2 = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            area2 < 1e-6 || n[0] * vn[0] + n[1] * vn[1] + n[2] * vn[2] > 0.0
        })
    }

    #[test]
    fn primitives_are_valid_and_outward() {
        for mesh in [
            Mesh::unit_box(),
            Mesh::unit_cylinder(12),
            Mesh::unit_sphere(8, 12),
            Mesh::capsule(0.1, 0.2, 12, 4),
            Mesh::plane(2.0),
        ] {
            mesh.validate().expect("valid primitive");
            assert!(winding_matches_normals(&mesh));
        }
    }

    #[test]
    fn unit_shapes_fit_the_unit_cube() {
        for mesh in [
            Mesh::unit_box(),
            Mesh::unit_cylinder(16),
            Mesh::unit_sphere(8, 16),
        ] {
            for axis in 0..3 {
                let max = mesh
                    .positions
                    .iter()
                    .map(|p| p[axis])
                    .fold(f32::MIN, f32::max);
                let min = mesh
                    .positions
                    .iter()
                    .map(|p| p[axis])
                    .fold(f32::MAX, f32::min);
                assert!((max - 0.5).abs() < 1e-6 && (min + 0.5).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn trimesh_rejects_bad_indices() {
        let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let m = Mesh::from_trimesh(&v, &[[0, 1, 2]]).expect("valid");
        assert_eq!(m.normals[0], [0.0, 0.0, 1.0]);
        assert!(Mesh::from_trimesh(&v, &[[0, 1, 3]]).is_err());
    }
}
