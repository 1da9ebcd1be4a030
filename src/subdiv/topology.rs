//! Connectivity of a control mesh, built once per level and checked: vertex indices in range,
//! no repeated corner, every edge on one or two faces with opposite directions, every vertex on
//! one fan of faces. Boundaries (edges on one face) are allowed.

use super::SubdivError;
use crate::mesh::{group_by_key as csr, DisjointSets};
use std::collections::HashMap;

/// Stands for "no face" on the far side of a boundary edge.
pub(crate) const NONE: u32 = u32::MAX;

/// Edges, incidences and boundary facts of a polygon mesh whose faces all have `N` corners.
pub(crate) struct Topology {
    /// Vertex count.
    pub n: usize,
    /// Unique edges in order of first appearance (faces in order, corner `i` to `i + 1`), as
    /// first seen.
    pub edges: Vec<[u32; 2]>,
    /// The face that first used each edge, then the other one or [`NONE`].
    pub edge_faces: Vec<[u32; 2]>,
    /// `N` per face: the edge from corner `i` to corner `i + 1`.
    pub face_edges: Vec<u32>,
    /// Neighbours of vertex `v` are `nbrs[nbr_ptr[v]..nbr_ptr[v + 1]]`.
    pub nbr_ptr: Vec<usize>,
    /// See `nbr_ptr`.
    pub nbrs: Vec<u32>,
    /// Faces around vertex `v` are `vfaces[vface_ptr[v]..vface_ptr[v + 1]]`.
    pub vface_ptr: Vec<usize>,
    /// See `vface_ptr`.
    pub vfaces: Vec<u32>,
    /// For a boundary vertex, its two neighbours along the boundary.
    pub boundary: Vec<Option<[u32; 2]>>,
}

impl Topology {
    /// Builds and checks the connectivity of `faces` over `n` vertices.
    pub fn new<const N: usize>(faces: &[[u32; N]], n: usize) -> Result<Topology, SubdivError> {
        check_corners(faces, n)?;
        let EdgeTable {
            edges,
            edge_faces,
            face_edges,
        } = EdgeTable::new(faces)?;
        let (nbr_ptr, nbrs) = csr(n, edges.iter().flat_map(|&[a, b]| [(a, b), (b, a)]));
        let (vface_ptr, vfaces) = csr(
            n,
            faces
                .iter()
                .enumerate()
                .flat_map(|(f, face)| face.iter().map(move |&v| (v, f as u32))),
        );
        if let Some(v) = (0..n).find(|&v| vface_ptr[v] == vface_ptr[v + 1]) {
            return Err(SubdivError::UnreferencedVertex { vertex: v as u32 });
        }
        let mut boundary = vec![None; n];
        let mut ends: Vec<Vec<u32>> = vec![Vec::new(); n];
        for (e, &[a, b]) in edges.iter().enumerate() {
            if edge_faces[e][1] == NONE {
                ends[a as usize].push(b);
                ends[b as usize].push(a);
            }
        }
        let topo = Topology {
            n,
            edges,
            edge_faces,
            face_edges,
            nbr_ptr,
            nbrs,
            vface_ptr,
            vfaces,
            boundary: Vec::new(),
        };
        topo.check_fans::<N>()?;
        for (v, e) in ends.into_iter().enumerate() {
            match e.len() {
                0 => {}
                2 => boundary[v] = Some([e[0], e[1]]),
                // A single fan has zero or two boundary edges; more means several fans, which
                // check_fans has refused already.
                _ => return Err(SubdivError::NonManifoldVertex { vertex: v as u32 }),
            }
        }
        Ok(Topology { boundary, ..topo })
    }

    /// Neighbours of `v`.
    pub fn neighbours(&self, v: usize) -> &[u32] {
        &self.nbrs[self.nbr_ptr[v]..self.nbr_ptr[v + 1]]
    }

    /// Faces around `v`.
    pub fn faces_of(&self, v: usize) -> &[u32] {
        &self.vfaces[self.vface_ptr[v]..self.vface_ptr[v + 1]]
    }

    /// Refuses a vertex whose faces split into several fans (joined only through the vertex).
    fn check_fans<const N: usize>(&self) -> Result<(), SubdivError> {
        for v in 0..self.n {
            let around = self.faces_of(v);
            if around.len() < 2 {
                continue;
            }
            let mut sets = DisjointSets::new(around.len());
            let local = |f: u32| around.iter().position(|&g| g == f);
            for &f in around {
                for i in 0..N {
                    let e = self.face_edges[f as usize * N + i] as usize;
                    let [a, b] = self.edges[e];
                    if a as usize != v && b as usize != v {
                        continue;
                    }
                    let [f0, f1] = self.edge_faces[e];
                    if f1 == NONE {
                        continue;
                    }
                    if let (Some(x), Some(y)) = (local(f0), local(f1)) {
                        sets.union(x as u32, y as u32);
                    }
                }
            }
            let root = sets.find(0);
            if (1..around.len() as u32).any(|k| sets.find(k) != root) {
                return Err(SubdivError::NonManifoldVertex { vertex: v as u32 });
            }
        }
        Ok(())
    }
}

/// Refuses an empty face list, a corner out of range and a face with a repeated corner.
fn check_corners<const N: usize>(faces: &[[u32; N]], n: usize) -> Result<(), SubdivError> {
    if faces.is_empty() {
        return Err(SubdivError::NoFaces);
    }
    for (f, face) in faces.iter().enumerate() {
        for (i, &v) in face.iter().enumerate() {
            if v as usize >= n {
                return Err(SubdivError::VertexOutOfRange {
                    face: f,
                    vertex: v,
                    count: n,
                });
            }
            if face[..i].contains(&v) {
                return Err(SubdivError::DegenerateFace { face: f });
            }
        }
    }
    Ok(())
}

/// The unique edges of a face list and their faces, as in [`Topology`].
struct EdgeTable {
    edges: Vec<[u32; 2]>,
    edge_faces: Vec<[u32; 2]>,
    face_edges: Vec<u32>,
}

impl EdgeTable {
    /// Numbers the edges of `faces` in order of first appearance; refuses an edge on more than
    /// two faces or used twice in the same direction.
    fn new<const N: usize>(faces: &[[u32; N]]) -> Result<EdgeTable, SubdivError> {
        let mut index: HashMap<u64, u32> = HashMap::with_capacity(faces.len() * N / 2 + 1);
        let mut edges: Vec<[u32; 2]> = Vec::with_capacity(faces.len() * N / 2 + 1);
        let mut edge_faces: Vec<[u32; 2]> = Vec::with_capacity(edges.capacity());
        let mut face_edges = Vec::with_capacity(faces.len() * N);
        for (f, face) in faces.iter().enumerate() {
            for i in 0..N {
                let (a, b) = (face[i], face[(i + 1) % N]);
                let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
                let e = *index.entry(key).or_insert_with(|| {
                    edges.push([a, b]);
                    edge_faces.push([f as u32, NONE]);
                    (edges.len() - 1) as u32
                });
                let slot = &mut edge_faces[e as usize];
                if slot[0] != f as u32 {
                    if slot[1] != NONE {
                        return Err(SubdivError::NonManifoldEdge {
                            a: a.min(b),
                            b: a.max(b),
                        });
                    }
                    if edges[e as usize] == [a, b] {
                        return Err(SubdivError::InconsistentOrientation {
                            a: a.min(b),
                            b: a.max(b),
                        });
                    }
                    slot[1] = f as u32;
                }
                face_edges.push(e);
            }
        }
        Ok(EdgeTable {
            edges,
            edge_faces,
            face_edges,
        })
    }
}
