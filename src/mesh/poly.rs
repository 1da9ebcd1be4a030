//! A polygon mesh that keeps each face's arity, as the mesh files store it. In: positions and
//! faces of any arity (at least 3), pushed one by one or given as flat arrays. Out: the faces as
//! slices, arity facts, the quads when every face is one ([`PolyMesh::quads`]), and the
//! triangle mesh every other stage takes ([`PolyMesh::to_triangles`], a fan split that is
//! exactly what [`crate::io::read_mesh`] returns). Faces are stored CSR-style: face `f` is
//! `indices[face_starts[f]..face_starts[f + 1]]`.

use super::TriMesh;

/// A mesh whose faces are polygons of any arity, in boundary order.
///
/// `positions` is public like [`TriMesh::positions`]; the faces are kept behind accessors so
/// that the offsets stay consistent. Vertex indices are not checked against `positions` (the
/// readers in [`crate::io`] check them).
#[derive(Clone, Debug, PartialEq)]
pub struct PolyMesh {
    /// Vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// Offsets into `indices`: `faces + 1` entries, the first 0, the last `indices.len()`.
    face_starts: Vec<u32>,
    /// The faces' vertex indices, one face after the other.
    indices: Vec<u32>,
}

impl Default for PolyMesh {
    fn default() -> Self {
        Self::new(Vec::new())
    }
}

impl PolyMesh {
    /// A mesh with these positions and no face yet.
    pub fn new(positions: Vec<[f64; 3]>) -> PolyMesh {
        PolyMesh {
            positions,
            face_starts: vec![0],
            indices: Vec::new(),
        }
    }

    /// [`PolyMesh::new`] with room reserved for `faces` faces of `corners` indices in all.
    pub fn with_capacity(positions: Vec<[f64; 3]>, faces: usize, corners: usize) -> PolyMesh {
        let mut face_starts = Vec::with_capacity(faces.saturating_add(1));
        face_starts.push(0);
        PolyMesh {
            positions,
            face_starts,
            indices: Vec::with_capacity(corners),
        }
    }

    /// The mesh from flat CSR arrays, or `None` when `face_starts` is not a valid offset list:
    /// it must start at 0, end at `indices.len()` and grow by at least 3 per face.
    pub fn from_parts(
        positions: Vec<[f64; 3]>,
        face_starts: Vec<u32>,
        indices: Vec<u32>,
    ) -> Option<PolyMesh> {
        let valid = face_starts.first() == Some(&0)
            && face_starts.last().map(|&l| l as usize) == Some(indices.len())
            && face_starts
                .windows(2)
                .all(|w| w[1] >= w[0].saturating_add(3));
        valid.then_some(PolyMesh {
            positions,
            face_starts,
            indices,
        })
    }

    /// A triangle mesh as a polygon mesh (every face of arity 3).
    pub fn from_triangles(mesh: &TriMesh) -> PolyMesh {
        let n = mesh.triangles.len();
        let mut m = PolyMesh::with_capacity(mesh.positions.clone(), n, 3 * n);
        for t in &mesh.triangles {
            m.push_face(t);
        }
        m
    }

    /// Appends a face. Returns `false` and leaves the mesh unchanged when the face has fewer
    /// than 3 vertices or the total index count would pass `u32::MAX`.
    pub fn push_face(&mut self, face: &[u32]) -> bool {
        let end = self.indices.len() + face.len();
        if face.len() < 3 || end > u32::MAX as usize {
            return false;
        }
        self.indices.extend_from_slice(face);
        self.face_starts.push(end as u32);
        true
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.face_starts.len() - 1
    }

    /// Face `f`'s vertex indices in boundary order, or `None` past the last face.
    pub fn face(&self, f: usize) -> Option<&[u32]> {
        let (&a, &b) = (self.face_starts.get(f)?, self.face_starts.get(f + 1)?);
        Some(&self.indices[a as usize..b as usize])
    }

    /// The faces in order, each as its vertex indices.
    pub fn faces(&self) -> impl ExactSizeIterator<Item = &[u32]> + '_ {
        self.face_starts
            .windows(2)
            .map(|w| &self.indices[w[0] as usize..w[1] as usize])
    }

    /// Number of vertices of face `f`, or `None` past the last face.
    pub fn arity(&self, f: usize) -> Option<usize> {
        self.face(f).map(<[u32]>::len)
    }

    /// The largest face arity (0 without faces).
    pub fn max_arity(&self) -> usize {
        self.faces().map(<[u32]>::len).max().unwrap_or(0)
    }

    /// The offsets: face `f` is `indices()[face_starts()[f]..face_starts()[f + 1]]`.
    pub fn face_starts(&self) -> &[u32] {
        &self.face_starts
    }

    /// All faces' vertex indices, one face after the other.
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }

    /// True when there are faces and every one is a triangle.
    pub fn is_all_triangles(&self) -> bool {
        self.face_count() > 0 && self.indices.len() == 3 * self.face_count()
    }

    /// True when there are faces and every one is a quad.
    pub fn is_all_quads(&self) -> bool {
        self.face_count() > 0 && self.faces().all(|f| f.len() == 4)
    }

    /// The faces as quads when every face is one (and there is at least one), else `None`.
    pub fn quads(&self) -> Option<Vec<[u32; 4]>> {
        if !self.is_all_quads() {
            return None;
        }
        Some(
            self.indices
                .chunks_exact(4)
                .map(|q| [q[0], q[1], q[2], q[3]])
                .collect(),
        )
    }

    /// Number of triangles of the fan split: `arity - 2` per face.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() - 2 * self.face_count()
    }

    /// The triangle mesh: each face `v0 v1 .. vk` split into the fan `(v0, vi, vi+1)`, faces in
    /// order. A quad `(a, b, c, d)` becomes `(a, b, c)`, `(a, c, d)`.
    pub fn to_triangles(&self) -> TriMesh {
        TriMesh {
            positions: self.positions.clone(),
            triangles: self.fan_triangles(),
        }
    }

    /// [`PolyMesh::to_triangles`] without copying the positions.
    pub fn into_triangles(self) -> TriMesh {
        let triangles = self.fan_triangles();
        TriMesh {
            positions: self.positions,
            triangles,
        }
    }

    fn fan_triangles(&self) -> Vec<[u32; 3]> {
        let mut out = Vec::with_capacity(self.triangle_count());
        for f in self.faces() {
            let (&first, rest) = f.split_first().expect("faces have at least 3 vertices");
            for pair in rest.windows(2) {
                out.push([first, pair[0], pair[1]]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mixed() -> PolyMesh {
        let mut m = PolyMesh::new(vec![[0.0; 3]; 6]);
        assert!(m.push_face(&[0, 1, 2, 3]));
        assert!(m.push_face(&[3, 2, 4]));
        assert!(m.push_face(&[0, 1, 4, 5, 2]));
        m
    }

    #[test]
    fn fan_split_and_arity() {
        let m = mixed();
        assert_eq!(m.face_count(), 3);
        assert_eq!(m.face_starts(), &[0, 4, 7, 12]);
        assert_eq!(m.arity(0), Some(4));
        assert_eq!(m.arity(2), Some(5));
        assert_eq!(m.arity(3), None);
        assert_eq!(m.max_arity(), 5);
        assert_eq!(m.face(1), Some(&[3, 2, 4][..]));
        assert!(!m.is_all_quads() && !m.is_all_triangles());
        assert_eq!(m.quads(), None);
        assert_eq!(m.triangle_count(), 6);
        let t = m.to_triangles();
        assert_eq!(
            t.triangles,
            vec![
                [0, 1, 2],
                [0, 2, 3],
                [3, 2, 4],
                [0, 1, 4],
                [0, 4, 5],
                [0, 5, 2]
            ]
        );
        assert_eq!(m.clone().into_triangles(), t);
    }

    #[test]
    fn quads_and_triangles() {
        let mut q = PolyMesh::new(vec![[0.0; 3]; 5]);
        assert!(!q.is_all_quads(), "no face is not all quads");
        q.push_face(&[0, 1, 2, 3]);
        q.push_face(&[1, 0, 4, 2]);
        assert!(q.is_all_quads());
        assert_eq!(q.quads(), Some(vec![[0, 1, 2, 3], [1, 0, 4, 2]]));
        let t = q.to_triangles();
        let back = PolyMesh::from_triangles(&t);
        assert!(back.is_all_triangles() && !back.is_all_quads());
        assert_eq!(back.to_triangles(), t);
    }

    #[test]
    fn bad_faces_and_parts_are_refused() {
        let mut m = mixed();
        let before = m.clone();
        assert!(!m.push_face(&[1, 2]));
        assert_eq!(m, before);
        let p = vec![[0.0; 3]; 4];
        assert!(PolyMesh::from_parts(p.clone(), vec![0, 3], vec![0, 1, 2]).is_some());
        assert!(PolyMesh::from_parts(p.clone(), vec![0, 2], vec![0, 1]).is_none());
        assert!(PolyMesh::from_parts(p.clone(), vec![1, 4], vec![0, 1, 2, 3]).is_none());
        assert!(PolyMesh::from_parts(p.clone(), vec![0, 3], vec![0, 1, 2, 3]).is_none());
        assert!(PolyMesh::from_parts(p, vec![], vec![]).is_none());
    }
}
