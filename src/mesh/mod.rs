//! The plain triangle mesh every stage takes and returns, and the facts about it that the
//! pipeline and the checker report: connected components, boundary loops, Euler characteristic,
//! genus and manifoldness. Positions are `f64` triples and faces index into them; nothing else is
//! stored, so the type maps one to one onto the flat arrays of a Python or Blender caller.

use serde::Serialize;

mod poly;
pub use poly::PolyMesh;

/// A triangle mesh as flat arrays: `positions[i]` is vertex `i`, each triangle lists three vertex
/// indices, counter-clockwise seen from outside for an outward-oriented closed mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

use crate::geom::bvh::Aabb;
use crate::geom::predicates::Tri;

mod index;
use glam::DVec3;
pub use index::MeshIndex;

impl TriMesh {
    /// A mesh from its arrays.
    pub fn new(positions: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> TriMesh {
        TriMesh {
            positions,
            triangles,
        }
    }

    /// Corner positions of triangle `t`.
    #[inline]
    pub fn tri(&self, t: usize) -> Tri {
        self.triangles[t].map(|i| DVec3::from(self.positions[i as usize]))
    }

    /// Position of vertex `i`.
    #[inline]
    pub fn pos(&self, i: u32) -> DVec3 {
        DVec3::from(self.positions[i as usize])
    }

    /// Signed volume enclosed (positive for an outward-oriented closed mesh), by the divergence
    /// theorem; summed in a fixed order so the result does not depend on threads.
    pub fn signed_volume(&self) -> f64 {
        let c = self.centroid_hint();
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, d] = t.map(|i| DVec3::from(self.positions[i as usize]) - c);
                a.dot(b.cross(d)) / 6.0
            })
            .sum()
    }

    /// Generalized winding number of the mesh at `p` (Jacobson et al. 2013): 1 inside an
    /// outward closed mesh, 0 outside, fractional near holes. Summed over every face: for
    /// one-off queries on a cage; the pipeline and the checker use a hierarchy.
    ///
    /// ```
    /// use cagegen::TriMesh;
    /// let tet = TriMesh::new(
    ///     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ///     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    /// );
    /// assert!((tet.winding_number([0.1, 0.1, 0.1]) - 1.0).abs() < 1e-12);
    /// assert!(tet.winding_number([2.0, 0.0, 0.0]).abs() < 1e-12);
    /// ```
    pub fn winding_number(&self, p: [f64; 3]) -> f64 {
        let q = DVec3::from(p);
        (0..self.triangles.len())
            .map(|t| crate::geom::winding::triangle_winding(q, &self.tri(t)))
            .sum()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.tri(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }

    /// Bounding box of the vertices that faces use.
    pub fn bounds(&self) -> Aabb {
        use rayon::prelude::*;
        self.triangles
            .par_iter()
            .fold(
                || Aabb::EMPTY,
                |b, t| {
                    t.iter()
                        .fold(b, |b, &i| b.grow(DVec3::from(self.positions[i as usize])))
                },
            )
            .reduce(|| Aabb::EMPTY, Aabb::union)
    }

    /// A point near the mesh, used to keep volume sums well conditioned.
    fn centroid_hint(&self) -> DVec3 {
        let b = self.bounds();
        if b.is_empty() {
            DVec3::ZERO
        } else {
            b.center()
        }
    }
}

/// Disjoint sets over `0..n`, with path halving and union by index (the smaller root wins, so
/// labels are deterministic).
#[derive(Clone, Debug)]
pub struct DisjointSets {
    parent: Vec<u32>,
}

impl DisjointSets {
    /// `n` singletons.
    pub fn new(n: usize) -> DisjointSets {
        DisjointSets {
            parent: (0..n as u32).collect(),
        }
    }

    /// The representative of `x`'s set.
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let g = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = g;
            x = g;
        }
        x
    }

    /// Joins the sets of `a` and `b`.
    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }
}

/// An undirected edge of a mesh with how its faces use it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EdgeUse {
    /// Smaller vertex index.
    pub a: u32,
    /// Larger vertex index.
    pub b: u32,
    /// Faces that use the edge.
    pub faces: u32,
    /// Of those, how many traverse it from `a` to `b`.
    pub forward: u32,
}

/// How [`vertex_normals`] weights each face's normal at a corner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum NormalWeights {
    /// By the face's area (the cross product of two edges is twice it).
    Area,
    /// By the face's angle at the corner (Thürmer and Wüthrich 1998): a sliver weighs its small
    /// angle there, not its area's share, and a fine strip of faces counts no more than one
    /// face over the same angle.
    Angle,
}

/// Vertex normals of `triangles` over `n` vertices whose positions `position` gives, in the
/// triangles' own winding: unit, or zero where no incident face has a normal.
pub(crate) fn vertex_normals(
    n: usize,
    triangles: &[[u32; 3]],
    position: impl Fn(u32) -> DVec3,
    weights: NormalWeights,
) -> Vec<DVec3> {
    let mut acc = vec![DVec3::ZERO; n];
    for t in triangles {
        let p = t.map(&position);
        let cross = (p[1] - p[0]).cross(p[2] - p[0]);
        for k in 0..3 {
            acc[t[k] as usize] += match weights {
                NormalWeights::Area => cross,
                NormalWeights::Angle => {
                    let angle = (p[(k + 1) % 3] - p[k]).angle_between(p[(k + 2) % 3] - p[k]);
                    if angle.is_finite() {
                        cross.normalize_or_zero() * angle
                    } else {
                        DVec3::ZERO
                    }
                }
            };
        }
    }
    for v in &mut acc {
        *v = v.normalize_or_zero();
    }
    acc
}

/// All undirected edges of the faces, each once, sorted by `(a, b)`. Faces that repeat a vertex
/// index are skipped. Linear time: a counting sort on the smaller endpoint, then a small sort
/// per vertex.
pub fn edges(mesh: &TriMesh) -> Vec<EdgeUse> {
    edges_of(mesh.positions.len(), &mesh.triangles)
}

/// [`edges`] of `triangles` over `n` vertices.
pub(crate) fn edges_of(n: usize, triangles: &[[u32; 3]]) -> Vec<EdgeUse> {
    let mut start = vec![0u32; n + 1];
    let good = |t: &[u32; 3]| t[0] != t[1] && t[1] != t[2] && t[2] != t[0];
    for t in triangles.iter().filter(|t| good(t)) {
        for i in 0..3 {
            start[t[i].min(t[(i + 1) % 3]) as usize + 1] += 1;
        }
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    // (other endpoint, forward?) per half-edge, bucketed by the smaller endpoint.
    let mut slots = vec![(0u32, false); start[n] as usize];
    for t in triangles.iter().filter(|t| good(t)) {
        for i in 0..3 {
            let (u, v) = (t[i], t[(i + 1) % 3]);
            let (lo, hi) = (u.min(v), u.max(v));
            slots[fill[lo as usize] as usize] = (hi, u < v);
            fill[lo as usize] += 1;
        }
    }
    let mut out = Vec::with_capacity(slots.len() / 2 + 1);
    for a in 0..n {
        let s = &mut slots[start[a] as usize..start[a + 1] as usize];
        s.sort_unstable();
        let mut i = 0;
        while i < s.len() {
            let b = s[i].0;
            let mut e = EdgeUse {
                a: a as u32,
                b,
                faces: 0,
                forward: 0,
            };
            while i < s.len() && s[i].0 == b {
                e.faces += 1;
                e.forward += s[i].1 as u32;
                i += 1;
            }
            out.push(e);
        }
    }
    out
}

/// Connected components of the faces (faces sharing a vertex are connected): the number of
/// components and, for every face, its component in `0..count`, numbered in order of first face.
pub fn face_components(mesh: &TriMesh) -> (usize, Vec<u32>) {
    let mut ds = DisjointSets::new(mesh.positions.len());
    for t in &mesh.triangles {
        ds.union(t[0], t[1]);
        ds.union(t[1], t[2]);
    }
    let mut label = vec![u32::MAX; mesh.positions.len()];
    let mut count = 0u32;
    let faces = mesh
        .triangles
        .iter()
        .map(|t| {
            let r = ds.find(t[0]) as usize;
            if label[r] == u32::MAX {
                label[r] = count;
                count += 1;
            }
            label[r]
        })
        .collect();
    (count as usize, faces)
}

/// Topological facts about one connected component.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct ComponentFacts {
    /// Faces in the component.
    pub faces: usize,
    /// Vertices its faces use.
    pub vertices: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges with one face.
    pub boundary_edges: usize,
    /// Connected loops of boundary edges.
    pub boundary_loops: usize,
    /// Edges with more than two faces.
    pub nonmanifold_edges: usize,
    /// Vertices whose faces do not form a single fan.
    pub nonmanifold_vertices: usize,
    /// Manifold edges whose two faces traverse them the same way.
    pub misoriented_edges: usize,
    /// Euler characteristic `V - E + F`.
    pub euler: i64,
    /// Genus from `chi = 2 - 2g - b`, when the component is a manifold.
    pub genus: Option<i64>,
}

/// Facts about a whole mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct MeshFacts {
    /// Vertex records.
    pub vertices: usize,
    /// Vertices used by a face.
    pub referenced_vertices: usize,
    /// Faces.
    pub faces: usize,
    /// Faces that repeat a vertex index.
    pub index_degenerate_faces: usize,
    /// Connected components.
    pub components: usize,
    /// Every edge has exactly two faces.
    pub watertight: bool,
    /// No edge has more than two faces and every vertex is a single fan.
    pub manifold: bool,
    /// Every manifold edge is traversed once each way.
    pub oriented: bool,
    /// Sum of the components' Euler characteristics.
    pub euler: i64,
    /// Sum of the components' genera, when all are manifold.
    pub genus: Option<i64>,
    /// Total boundary loops.
    pub boundary_loops: usize,
    /// Per component, in component order.
    pub per_component: Vec<ComponentFacts>,
}

/// The volume `mesh` encloses, from its [`facts`]: the absolute signed volume when it is
/// closed and consistently oriented (an inward-wound mesh too), else `None` (also when zero).
/// The checker's volume ratio and the simplification's refinement both divide by it.
pub(crate) fn enclosed_volume(mesh: &TriMesh, facts: &MeshFacts) -> Option<f64> {
    (facts.watertight && facts.oriented)
        .then(|| mesh.signed_volume().abs())
        .filter(|&v| v > 0.0)
}

/// Computes [`MeshFacts`] in time linear in the mesh size.
pub fn facts(mesh: &TriMesh) -> MeshFacts {
    facts_and_components(mesh).0
}

/// [`facts`] and the connected component of every face ([`face_components`]), which the facts
/// are counted by: for callers that need both.
pub fn facts_and_components(mesh: &TriMesh) -> (MeshFacts, Vec<u32>) {
    let nv = mesh.positions.len();
    // Three independent linear passes.
    let ((ncomp, face_comp), (es, fans)) = rayon::join(
        || face_components(mesh),
        || rayon::join(|| edges(mesh), || vertex_fans(mesh)),
    );
    let mut comp_of_vertex = vec![u32::MAX; nv];
    for (t, &c) in mesh.triangles.iter().zip(&face_comp) {
        for &i in t {
            comp_of_vertex[i as usize] = c;
        }
    }
    let (mut per, index_degenerate) =
        count_faces_and_vertices(mesh, ncomp, &face_comp, &comp_of_vertex);
    count_edges_and_loops(&mut per, &es, &comp_of_vertex);
    for (v, fans) in fans.into_iter().enumerate() {
        if fans > 1 {
            per[comp_of_vertex[v] as usize].nonmanifold_vertices += 1;
        }
    }
    for p in &mut per {
        p.euler = p.vertices as i64 - p.edges as i64 + p.faces as i64;
        if p.nonmanifold_edges == 0 && p.nonmanifold_vertices == 0 {
            let twice_g = 2 - p.euler - p.boundary_loops as i64;
            if twice_g >= 0 && twice_g % 2 == 0 {
                p.genus = Some(twice_g / 2);
            }
        }
    }
    let referenced = comp_of_vertex.iter().filter(|&&c| c != u32::MAX).count();
    let facts = MeshFacts {
        vertices: nv,
        referenced_vertices: referenced,
        faces: mesh.triangles.len(),
        index_degenerate_faces: index_degenerate,
        components: ncomp,
        watertight: !mesh.triangles.is_empty() && es.iter().all(|e| e.faces == 2),
        manifold: per
            .iter()
            .all(|p| p.nonmanifold_edges == 0 && p.nonmanifold_vertices == 0),
        oriented: per.iter().all(|p| p.misoriented_edges == 0),
        euler: per.iter().map(|p| p.euler).sum(),
        genus: per.iter().map(|p| p.genus).sum(),
        boundary_loops: per.iter().map(|p| p.boundary_loops).sum(),
        per_component: per,
    };
    (facts, face_comp)
}

/// Per component, its faces and referenced vertices counted (the other counts zero); and the
/// number of faces with a repeated corner.
fn count_faces_and_vertices(
    mesh: &TriMesh,
    ncomp: usize,
    face_comp: &[u32],
    comp_of_vertex: &[u32],
) -> (Vec<ComponentFacts>, usize) {
    let mut per: Vec<ComponentFacts> = (0..ncomp)
        .map(|_| ComponentFacts {
            faces: 0,
            vertices: 0,
            edges: 0,
            boundary_edges: 0,
            boundary_loops: 0,
            nonmanifold_edges: 0,
            nonmanifold_vertices: 0,
            misoriented_edges: 0,
            euler: 0,
            genus: None,
        })
        .collect();
    let mut index_degenerate = 0;
    for (t, &c) in mesh.triangles.iter().zip(face_comp) {
        per[c as usize].faces += 1;
        if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
            index_degenerate += 1;
        }
    }
    for &c in comp_of_vertex {
        if c != u32::MAX {
            per[c as usize].vertices += 1;
        }
    }
    (per, index_degenerate)
}

/// Adds to each component's facts its edges by kind (boundary, misoriented, non-manifold) and
/// its boundary loops (the sets of boundary vertices joined by boundary edges).
fn count_edges_and_loops(per: &mut [ComponentFacts], es: &[EdgeUse], comp_of_vertex: &[u32]) {
    let nv = comp_of_vertex.len();
    let mut boundary = DisjointSets::new(nv);
    let mut on_boundary = vec![false; nv];
    for e in es {
        let p = &mut per[comp_of_vertex[e.a as usize] as usize];
        p.edges += 1;
        match e.faces {
            1 => {
                p.boundary_edges += 1;
                boundary.union(e.a, e.b);
                on_boundary[e.a as usize] = true;
                on_boundary[e.b as usize] = true;
            }
            2 => {
                if e.forward != 1 {
                    p.misoriented_edges += 1;
                }
            }
            _ => p.nonmanifold_edges += 1,
        }
    }
    for v in 0..nv {
        if on_boundary[v] && boundary.find(v as u32) == v as u32 {
            per[comp_of_vertex[v] as usize].boundary_loops += 1;
        }
    }
}

/// For every vertex, the number of fans its faces form (faces around a vertex are in one fan
/// when they are linked through edges at that vertex); 0 for unused vertices.
pub fn vertex_fans(mesh: &TriMesh) -> Vec<u32> {
    use rayon::prelude::*;
    let nv = mesh.positions.len();
    let (start, incident) = vertex_faces(mesh);
    fn root(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    // Each vertex is on its own; the scratch lists are reused within a thread.
    (0..nv)
        .into_par_iter()
        .map_init(
            || (Vec::<u32>::new(), Vec::<usize>::new()),
            |(local, parent), v| {
                let faces = &incident[start[v] as usize..start[v + 1] as usize];
                if faces.is_empty() {
                    return 0;
                }
                // Union the link vertices of each face at v; fans are the link's components.
                local.clear();
                parent.clear();
                let mut id = |x: u32, parent: &mut Vec<usize>| -> usize {
                    if let Some(k) = local.iter().position(|&y| y == x) {
                        return k;
                    }
                    local.push(x);
                    parent.push(parent.len());
                    parent.len() - 1
                };
                for &f in faces {
                    let t = mesh.triangles[f as usize];
                    let k = t.iter().position(|&x| x == v as u32).unwrap_or(0);
                    let (a, b) = (t[(k + 1) % 3], t[(k + 2) % 3]);
                    let ia = id(a, parent);
                    let ib = id(b, parent);
                    let (ra, rb) = (root(parent, ia), root(parent, ib));
                    parent[ra.max(rb)] = ra.min(rb);
                }
                let n = parent.len();
                (0..n).filter(|&x| root(parent, x) == x).count() as u32
            },
        )
        .collect()
}

/// Faces around each vertex as a compressed table: the faces of vertex `v` are
/// `faces[start[v]..start[v + 1]]`, in increasing order.
pub fn vertex_faces(mesh: &TriMesh) -> (Vec<u32>, Vec<u32>) {
    vertex_faces_of(mesh.positions.len(), &mesh.triangles)
}

/// [`vertex_faces`] for `nv` vertices and these triangles.
pub fn vertex_faces_of(nv: usize, triangles: &[[u32; 3]]) -> (Vec<u32>, Vec<u32>) {
    let pairs = triangles
        .iter()
        .enumerate()
        .flat_map(|(f, t)| t.iter().map(move |&i| (i, f as u32)));
    let (start, faces) = group_by_key(nv, pairs);
    (start.into_iter().map(|s| s as u32).collect(), faces)
}

/// Groups `(key, value)` pairs with keys below `n` into a compressed table: the values of key
/// `k` are `values[start[k]..start[k + 1]]`, in input order.
pub(crate) fn group_by_key(
    n: usize,
    pairs: impl Iterator<Item = (u32, u32)> + Clone,
) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; n + 1];
    for (k, _) in pairs.clone() {
        start[k as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut values = vec![0u32; start[n]];
    for (k, v) in pairs {
        values[fill[k as usize]] = v;
        fill[k as usize] += 1;
    }
    (start, values)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A closed octahedron, outward.
    pub(crate) fn octahedron() -> TriMesh {
        let p = vec![
            [1., 0., 0.],
            [-1., 0., 0.],
            [0., 1., 0.],
            [0., -1., 0.],
            [0., 0., 1.],
            [0., 0., -1.],
        ];
        let t = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        TriMesh::new(p, t)
    }

    /// The enclosed volume: the closed octahedron's, also wound inward; none for one face
    /// turned against the others (still watertight), nor for an open one.
    #[test]
    fn the_enclosed_volume_needs_a_closed_oriented_mesh() {
        let m = octahedron();
        let of = |m: &TriMesh| enclosed_volume(m, &facts(m));
        assert!((of(&m).unwrap() - 4.0 / 3.0).abs() < 1e-12);
        let mut inward = m.clone();
        inward.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert!((of(&inward).unwrap() - 4.0 / 3.0).abs() < 1e-12);
        let mut turned = m.clone();
        turned.triangles[0].swap(1, 2);
        assert!(facts(&turned).watertight);
        assert_eq!(of(&turned), None);
        let mut open = m.clone();
        open.triangles.pop();
        assert_eq!(of(&open), None);
    }

    #[test]
    fn octahedron_facts() {
        let m = octahedron();
        let f = facts(&m);
        assert!(f.watertight && f.manifold && f.oriented);
        assert_eq!((f.euler, f.genus, f.components), (2, Some(0), 1));
        assert!(m.signed_volume() > 0.0);
        assert!((m.signed_volume() - 4.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn open_and_flipped() {
        let mut m = octahedron();
        m.triangles.pop();
        let f = facts(&m);
        assert!(!f.watertight);
        assert_eq!((f.boundary_loops, f.genus), (1, Some(0)));
        let mut m = octahedron();
        m.triangles[0].swap(1, 2);
        assert!(!facts(&m).oriented);
    }

    #[test]
    fn two_octahedra_sharing_a_vertex_are_not_manifold() {
        let a = octahedron();
        let mut m = a.clone();
        // Second copy shifted by 2 along x, its vertex 1 (at -1,0,0 -> 1,0,0) merged with vertex 0.
        let off = m.positions.len() as u32;
        for p in &a.positions {
            m.positions.push([p[0] + 2.0, p[1], p[2]]);
        }
        for t in &a.triangles {
            m.triangles
                .push(t.map(|i| if i == 1 { 0 } else { i + off }));
        }
        let f = facts(&m);
        assert_eq!(f.components, 1);
        assert!(!f.manifold);
        assert_eq!(f.per_component[0].nonmanifold_vertices, 1);
        assert_eq!(f.genus, None);
    }
}
