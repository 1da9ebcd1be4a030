//! One step of Loop and of Catmull-Clark subdivision as a sparse matrix, and the limit-position
//! masks of both, on a checked [`Topology`].
//!
//! Loop (C. Loop, "Smooth subdivision surfaces based on triangles", MS thesis, U. Utah, 1987):
//! a vertex of valence `n` moves to `(1 - n b) v + b sum(neighbours)` with
//! `b = (5/8 - (3/8 + cos(2 pi / n) / 4)^2) / n`; an edge point is `3/8 (a + b) + 1/8 (c + d)`
//! with `c`, `d` the opposite corners; its limit mask is `(w v + sum(neighbours)) / (w + n)` with
//! `w = 3 / (8 b)` (the left eigenvector of the local subdivision matrix).
//!
//! Catmull-Clark (E. Catmull, J. Clark, "Recursively generated B-spline surfaces on arbitrary
//! topological meshes", CAD 10(6), 1978, doi:10.1016/0010-4485(78)90110-0) on quads: face point
//! = mean of the corners, edge point = mean of the two ends and the two face points, vertex point
//! `(F + 2 R + (n - 3) v) / n`; limit mask `(n^2 v + 4 sum(e_j) + sum(d_j)) / (n (n + 5))` with
//! `e_j` the neighbours and `d_j` the diagonal corners of the faces around `v` (Halstead, Kass,
//! DeRose, SIGGRAPH 1993, doi:10.1145/166117.166121).
//!
//! Boundaries follow the cubic B-spline rules of both schemes (Hoppe et al., SIGGRAPH 1994,
//! doi:10.1145/192161.192233): boundary edge point = midpoint, boundary vertex
//! `3/4 v + 1/8 (b1 + b2)`, limit `2/3 v + 1/6 (b1 + b2)`, with `b1`, `b2` the boundary
//! neighbours.

use super::sparse::{RowBuilder, SparseMatrix};
use super::topology::{Topology, NONE};
use super::SubdivError;
use std::f64::consts::PI;

/// One refinement step: the matrix from old to new points, the new faces and the old face each
/// new face lies in.
pub(crate) struct Step<const N: usize> {
    pub matrix: SparseMatrix,
    pub faces: Vec<[u32; N]>,
    pub parents: Vec<u32>,
}

/// Loop's vertex weight `b` for valence `n`.
pub(crate) fn loop_beta(n: usize) -> f64 {
    let n = n as f64;
    let c = 0.375 + 0.25 * (2.0 * PI / n).cos();
    (0.625 - c * c) / n
}

/// Refuses a step whose new vertices (the sum of `parts`) `u32` indices cannot address.
fn check_count(parts: &[usize]) -> Result<(), SubdivError> {
    let total: usize = parts.iter().sum();
    if total > u32::MAX as usize - 1 {
        return Err(SubdivError::TooLarge { count: total });
    }
    Ok(())
}

/// Third corner of triangle `t` beside edge `(a, b)`.
fn opposite(tri: &[u32; 3], a: u32, b: u32) -> u32 {
    tri.iter().copied().find(|&v| v != a && v != b).unwrap_or(a)
}

/// One Loop step. New vertex `i < n` is the moved vertex `i`; vertex `n + e` is the point of
/// edge `e`. Triangle `t = (a, b, c)` becomes `4t..4t+4`: `(a, ab, ca)`, `(b, bc, ab)`,
/// `(c, ca, bc)`, `(ab, bc, ca)`.
pub(crate) fn loop_step(topo: &Topology, tris: &[[u32; 3]]) -> Result<Step<3>, SubdivError> {
    let n = topo.n;
    check_count(&[n, topo.edges.len()])?;
    let mut b = RowBuilder::new(n);
    let mut row = Vec::new();
    for v in 0..n {
        row.clear();
        if let Some([p, q]) = topo.boundary[v] {
            row.extend([(v as u32, 0.75), (p, 0.125), (q, 0.125)]);
        } else {
            let nb = topo.neighbours(v);
            let beta = loop_beta(nb.len());
            row.push((v as u32, 1.0 - nb.len() as f64 * beta));
            row.extend(nb.iter().map(|&u| (u, beta)));
        }
        b.push_row(&row);
    }
    for (e, &[p, q]) in topo.edges.iter().enumerate() {
        row.clear();
        let [f0, f1] = topo.edge_faces[e];
        if f1 == NONE {
            row.extend([(p, 0.5), (q, 0.5)]);
        } else {
            let c = opposite(&tris[f0 as usize], p, q);
            let d = opposite(&tris[f1 as usize], p, q);
            row.extend([(p, 0.375), (q, 0.375), (c, 0.125), (d, 0.125)]);
        }
        b.push_row(&row);
    }
    let mut faces = Vec::with_capacity(4 * tris.len());
    let mut parents = Vec::with_capacity(4 * tris.len());
    for (t, &[a, bb, c]) in tris.iter().enumerate() {
        let e = |i: usize| (n + topo.face_edges[3 * t + i] as usize) as u32;
        let (ab, bc, ca) = (e(0), e(1), e(2));
        faces.extend([[a, ab, ca], [bb, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        parents.extend([t as u32; 4]);
    }
    Ok(Step {
        matrix: b.finish()?,
        faces,
        parents,
    })
}

/// Loop limit positions of the mesh's own vertices.
pub(crate) fn loop_limit(topo: &Topology) -> Result<SparseMatrix, SubdivError> {
    let n = topo.n;
    let mut b = RowBuilder::new(n);
    let mut row = Vec::new();
    for v in 0..n {
        row.clear();
        if let Some([p, q]) = topo.boundary[v] {
            row.extend([(v as u32, 2.0 / 3.0), (p, 1.0 / 6.0), (q, 1.0 / 6.0)]);
        } else {
            let nb = topo.neighbours(v);
            let w = 3.0 / (8.0 * loop_beta(nb.len()));
            let s = 1.0 / (w + nb.len() as f64);
            row.push((v as u32, w * s));
            row.extend(nb.iter().map(|&u| (u, s)));
        }
        b.push_row(&row);
    }
    b.finish()
}

/// One Catmull-Clark step on quads. New vertex `i < n` is the moved vertex `i`, `n + e` the point
/// of edge `e`, `n + E + f` the point of face `f`. Quad `f = (v0, v1, v2, v3)` becomes
/// `4f..4f+4`, child `i` being `(v_i, edge(i, i+1), face, edge(i-1, i))`.
pub(crate) fn catmull_clark_step(
    topo: &Topology,
    quads: &[[u32; 4]],
) -> Result<Step<4>, SubdivError> {
    let n = topo.n;
    let ne = topo.edges.len();
    check_count(&[n, ne, quads.len()])?;
    let mut b = RowBuilder::new(n);
    let mut row = Vec::new();
    for v in 0..n {
        row.clear();
        if let Some([p, q]) = topo.boundary[v] {
            row.extend([(v as u32, 0.75), (p, 0.125), (q, 0.125)]);
        } else {
            // (F + 2R + (n - 3) v) / n with F the mean face point and R the mean edge midpoint,
            // expanded over the control points: the corners of each face get 1/(4 n^2).
            let k = topo.neighbours(v).len() as f64;
            row.push((v as u32, (k - 2.0) / k));
            let wn = 1.0 / (k * k);
            row.extend(topo.neighbours(v).iter().map(|&u| (u, wn)));
            let wf = 0.25 / (k * k);
            for &f in topo.faces_of(v) {
                row.extend(quads[f as usize].iter().map(|&u| (u, wf)));
            }
        }
        b.push_row(&row);
    }
    for (e, &[p, q]) in topo.edges.iter().enumerate() {
        row.clear();
        let [f0, f1] = topo.edge_faces[e];
        if f1 == NONE {
            row.extend([(p, 0.5), (q, 0.5)]);
        } else {
            row.extend([(p, 0.25), (q, 0.25)]);
            for f in [f0, f1] {
                row.extend(quads[f as usize].iter().map(|&u| (u, 0.0625)));
            }
        }
        b.push_row(&row);
    }
    for quad in quads {
        row.clear();
        row.extend(quad.iter().map(|&u| (u, 0.25)));
        b.push_row(&row);
    }
    let mut faces = Vec::with_capacity(4 * quads.len());
    let mut parents = Vec::with_capacity(4 * quads.len());
    for (f, quad) in quads.iter().enumerate() {
        let e = |i: usize| (n + topo.face_edges[4 * f + i] as usize) as u32;
        let c = (n + ne + f) as u32;
        for i in 0..4 {
            faces.push([quad[i], e(i), c, e((i + 3) % 4)]);
        }
        parents.extend([f as u32; 4]);
    }
    Ok(Step {
        matrix: b.finish()?,
        faces,
        parents,
    })
}

/// Catmull-Clark limit positions of the vertices of a quad mesh.
pub(crate) fn catmull_clark_limit(
    topo: &Topology,
    quads: &[[u32; 4]],
) -> Result<SparseMatrix, SubdivError> {
    let n = topo.n;
    let mut b = RowBuilder::new(n);
    let mut row = Vec::new();
    for v in 0..n {
        row.clear();
        if let Some([p, q]) = topo.boundary[v] {
            row.extend([(v as u32, 2.0 / 3.0), (p, 1.0 / 6.0), (q, 1.0 / 6.0)]);
        } else {
            let k = topo.neighbours(v).len() as f64;
            let s = 1.0 / (k * (k + 5.0));
            row.push((v as u32, k * k * s));
            row.extend(topo.neighbours(v).iter().map(|&u| (u, 4.0 * s)));
            for &f in topo.faces_of(v) {
                let quad = &quads[f as usize];
                if let Some(i) = quad.iter().position(|&u| u as usize == v) {
                    row.push((quad[(i + 2) % 4], s));
                }
            }
        }
        b.push_row(&row);
    }
    b.finish()
}
