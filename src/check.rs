//! The validity checker: is this cage really a cage of this mesh?
//!
//! In: the dense mesh and a cage (both triangle meshes; a quad cage is checked as the split its
//! triangles define). Out: a [`CheckReport`] with the cage's topology (closed, manifold,
//! oriented, outward, degenerate faces, components, genus), its self-intersecting face pairs,
//! enclosure (mesh vertices not strictly inside, mesh faces touching the cage, the smallest gap)
//! and tightness figures, and one verdict. The contract is the one in `docs/METHOD.md`: closed,
//! outward 2-manifold, no degenerate face, no two faces meeting except along their shared edge
//! or vertex, every mesh point inside with winding number 1, and every cage face at least the
//! margin from every mesh face.
//!
//! Every sign that decides the verdict is exact (the kernel's predicates). Enclosure is decided
//! from the intersection test and one winding number per connected part of the mesh: a
//! connected part that meets no cage face lies wholly on one side of the cage, so one point of
//! it tells for all of it. Queries over triangles go through the kernel's bounding volume
//! hierarchy; the mesh side is prepared once in a [`MeshIndex`] and shared with the smoothing.
//! The contract is written out in `docs/METHOD.md`.

use crate::geom::bvh::{Aabb, Bvh};
use crate::geom::predicates::{self, meeting_pairs};
pub use crate::geom::shape::TriangleShape;
use crate::geom::winding::WindingIndex;
use crate::mesh::{enclosed_volume, facts, ComponentFacts, MeshFacts, MeshIndex, TriMesh};
use glam::DVec3;
use predicates::{
    is_degenerate, tri_aabb, tri_box_overlap, tri_tri_intersect, tri_tri_separated, Tri,
};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};

/// Options of [`check`]; deserialized, every field is optional.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct CheckOptions {
    /// Smallest gap allowed between cage and mesh, absolute; zero asks only that they do not
    /// touch. Default value: 0.
    pub margin: f64,
    /// Points sampled on the cage for the mean distance. Default value: 10000.
    pub samples: usize,
    /// Compute the mesh's convex hull for the hull volume ratio. Default value: true.
    pub hull: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            margin: 0.0,
            samples: 10_000,
            hull: true,
        }
    }
}

impl CheckOptions {
    /// With a margin.
    pub fn with_margin(mut self, margin: f64) -> Self {
        self.margin = margin;
        self
    }

    /// With or without the convex-hull volume ratio.
    pub fn with_hull(mut self, hull: bool) -> Self {
        self.hull = hull;
        self
    }
}

/// The cage's own properties.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct CageFacts {
    /// Vertices used by faces.
    pub vertices: usize,
    /// Triangles.
    pub faces: usize,
    /// Connected components.
    pub components: usize,
    /// Every edge has two faces.
    pub closed: bool,
    /// No edge with more than two faces.
    pub edge_manifold: bool,
    /// Every vertex a single fan.
    pub vertex_manifold: bool,
    /// Every edge traversed once each way.
    pub oriented: bool,
    /// Positive enclosed volume.
    pub outward: bool,
    /// Faces with collinear corners (exact).
    pub degenerate_faces: usize,
    /// Euler characteristic.
    pub euler: i64,
    /// Genus per component, when manifold.
    pub genus: Vec<Option<i64>>,
    /// Pairs of faces that meet where they should not.
    pub self_intersecting_pairs: usize,
    /// Up to ten of those pairs.
    pub self_intersection_examples: Vec<[u32; 2]>,
    /// How well shaped the triangles are.
    pub shape: TriangleShape,
}

/// Facts about the dense mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct MeshSummary {
    /// Vertices used by faces.
    pub vertices: usize,
    /// Faces.
    pub faces: usize,
    /// Connected components.
    pub components: usize,
    /// Total genus, when every component is manifold.
    pub genus: Option<i64>,
    /// Every edge has two faces.
    pub watertight: bool,
}

/// How the cage holds the mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct Enclosure {
    /// Mesh vertices whose winding number is not 1, or that lie on the cage.
    pub vertices_not_inside: usize,
    /// Mesh faces that share a point with a cage face.
    pub faces_touching: usize,
    /// Mesh faces closer to the cage than the margin (touching ones included).
    pub faces_within_margin: usize,
    /// Smallest distance between a cage face and a mesh face.
    pub min_gap: f64,
    /// The margin asked for.
    pub margin: f64,
}

/// How tight the cage is.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct Tightness {
    /// Cage volume over mesh volume, when the mesh is watertight.
    pub volume_ratio: Option<f64>,
    /// Cage volume over the volume of the mesh's convex hull.
    pub hull_volume_ratio: Option<f64>,
    /// Largest distance from a point of the cage's surface to the mesh (the one-sided Hausdorff
    /// distance), over the mesh's box diagonal: the farthest point found by a branch and bound
    /// over the cage's faces, which [`Tightness::hausdorff_upper`] brackets.
    pub hausdorff: f64,
    /// An upper bound of the same distance, within a hundredth of `hausdorff` (`None` in the
    /// rare case the search stopped first at its cap of splits): no point of the cage is
    /// farther from the mesh.
    pub hausdorff_upper: Option<f64>,
    /// Mean distance from a cage point to the mesh, over the mesh's box diagonal.
    pub mean_distance: f64,
}

/// Everything [`check`] found.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct CheckReport {
    /// The cage.
    pub cage: CageFacts,
    /// The mesh.
    pub mesh: MeshSummary,
    /// Enclosure.
    pub enclosure: Enclosure,
    /// Tightness.
    pub tightness: Tightness,
    /// The verdict: no failure.
    pub valid: bool,
    /// Every way the cage breaks the contract; empty when valid.
    pub failures: Vec<Failure>,
}

/// One way a cage breaks the contract of a valid cage (`docs/METHOD.md`, "What a valid cage is").
/// Displayed as a short sentence; serialized as `{"kind": "...", ...fields}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, thiserror::Error)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Failure {
    /// The cage has no faces.
    #[error("the cage has no faces")]
    NoFaces,
    /// Some edges have one face only.
    #[error("not closed ({boundary_edges} boundary edges)")]
    NotClosed {
        /// Edges with one face.
        boundary_edges: usize,
    },
    /// Edges with more than two faces, or vertices whose faces form several fans.
    #[error("not a 2-manifold ({edges} non-manifold edges, {vertices} non-manifold vertices)")]
    NotManifold {
        /// Non-manifold edges.
        edges: usize,
        /// Non-manifold vertices.
        vertices: usize,
    },
    /// Some edges are traversed twice in the same direction.
    #[error("not consistently oriented ({edges} edges)")]
    NotOriented {
        /// Edges used twice in one direction.
        edges: usize,
    },
    /// The cage encloses a negative volume.
    #[error("oriented inward (negative volume)")]
    Inward,
    /// Faces with collinear corners or a repeated index.
    #[error("{faces} degenerate faces")]
    DegenerateFaces {
        /// Degenerate faces.
        faces: usize,
    },
    /// Faces that meet where they should not.
    #[error("self-intersecting ({pairs} face pairs)")]
    SelfIntersecting {
        /// Offending face pairs.
        pairs: usize,
    },
    /// Mesh vertices whose winding number is not 1, or that lie on the cage.
    #[error("{vertices} mesh vertices not strictly inside")]
    VerticesNotInside {
        /// Mesh vertices not inside.
        vertices: usize,
    },
    /// Mesh faces that share a point with a cage face.
    #[error("{faces} mesh faces touch the cage")]
    FacesTouching {
        /// Mesh faces touching the cage.
        faces: usize,
    },
    /// Mesh faces closer to the cage than the margin (none touching).
    #[error("{faces} mesh faces closer than the margin {margin:e} (gap {gap:e})")]
    WithinMargin {
        /// Mesh faces within the margin.
        faces: usize,
        /// The margin asked for.
        margin: f64,
        /// The smallest gap found.
        gap: f64,
    },
}

/// Checks `cage` against `mesh`.
pub fn check(mesh: &TriMesh, cage: &TriMesh, opts: &CheckOptions) -> CheckReport {
    // The passes over the whole mesh are independent; the index and the facts share one
    // search for the connected parts.
    let ((index, mf), hull) = rayon::join(
        || MeshIndex::with_facts(mesh),
        || opts.hull.then(|| hull_volume(mesh)).flatten(),
    );
    check_core(mesh, &index, &mf, hull, cage, opts)
}

/// [`check`] against a mesh already prepared in `index`, with its [`facts`] when already known (the pipeline has them), so they
/// are not recomputed for every cage.
pub(crate) fn check_prepared(
    mesh: &TriMesh,
    index: &MeshIndex,
    mesh_facts: Option<&crate::mesh::MeshFacts>,
    cage: &TriMesh,
    opts: &CheckOptions,
) -> CheckReport {
    let (mf, hull) = rayon::join(
        || match mesh_facts {
            Some(f) => std::borrow::Cow::Borrowed(f),
            None => std::borrow::Cow::Owned(facts(mesh)),
        },
        || opts.hull.then(|| hull_volume(mesh)).flatten(),
    );
    check_core(mesh, index, &mf, hull, cage, opts)
}

/// The checks once the mesh's facts and hull volume are known.
fn check_core(
    mesh: &TriMesh,
    index: &MeshIndex,
    mf: &MeshFacts,
    hull: Option<f64>,
    cage: &TriMesh,
    opts: &CheckOptions,
) -> CheckReport {
    let cf = facts(cage);
    let ctris: Vec<Tri> = (0..cage.triangles.len()).map(|t| cage.tri(t)).collect();
    let volume = cage.signed_volume();
    let cage_facts = cage_facts(cage, &cf, &ctris, volume);
    let margin = opts.margin.max(0.0);
    let contacts = Contacts::find(index, &ctris, margin);
    let min_gap = min_gap(index, &ctris);
    let wind = WindingIndex::new(cage);
    let faces_touching = contacts.touching.iter().filter(|&&b| b).count();
    let vertices_not_inside =
        vertices_not_inside(mesh, index, mf, &wind, &contacts.touching, faces_touching);
    let enclosure = Enclosure {
        vertices_not_inside,
        faces_touching,
        faces_within_margin: contacts.within_margin,
        min_gap,
        margin,
    };
    let failures = failures(cage, &cf, &cage_facts, &enclosure);
    CheckReport {
        valid: failures.is_empty(),
        failures,
        tightness: tightness(mesh, index, mf, hull, cage, &ctris, volume, opts.samples),
        cage: cage_facts,
        mesh: MeshSummary {
            vertices: mf.referenced_vertices,
            faces: mf.faces,
            components: mf.components,
            genus: mf.genus,
            watertight: mf.watertight,
        },
        enclosure,
    }
}

/// The cage's own facts: topology, orientation, degenerate faces, self-intersections.
fn cage_facts(cage: &TriMesh, cf: &MeshFacts, ctris: &[Tri], volume: f64) -> CageFacts {
    let degenerate = ctris.par_iter().filter(|t| is_degenerate(t)).count();
    let (pairs, examples) = self_intersections(cage, ctris);
    CageFacts {
        vertices: cf.referenced_vertices,
        faces: cf.faces,
        components: cf.components,
        closed: cf.watertight,
        edge_manifold: cf.per_component.iter().all(|p| p.nonmanifold_edges == 0),
        vertex_manifold: cf.per_component.iter().all(|p| p.nonmanifold_vertices == 0),
        oriented: cf.oriented,
        outward: volume > 0.0,
        degenerate_faces: degenerate,
        euler: cf.euler,
        genus: cf.per_component.iter().map(|p| p.genus).collect(),
        self_intersecting_pairs: pairs,
        self_intersection_examples: examples,
        shape: TriangleShape::of(ctris),
    }
}

/// Which mesh faces touch a cage face, and how many come within the margin.
struct Contacts {
    /// Per mesh face (mesh face order): does it share a point with a cage face?
    touching: Vec<bool>,
    /// Mesh faces closer to the cage than the margin, touching ones included.
    within_margin: usize,
}

impl Contacts {
    fn find(index: &MeshIndex, ctris: &[Tri], margin: f64) -> Contacts {
        let flags = || -> Vec<AtomicBool> {
            (0..index.tris.len())
                .map(|_| AtomicBool::new(false))
                .collect()
        };
        let (touching, close) = (flags(), flags());
        let slack = DVec3::splat(margin * (1.0 + 1e-9));
        ctris.par_iter().for_each(|t| {
            let q = tri_aabb(t).dilate(margin);
            index.bvh.visit(
                |b| b.overlaps(&q) && tri_box_overlap(b.center(), (b.max - b.min) * 0.5 + slack, t),
                |i| {
                    let m = &index.tris[i as usize];
                    if !tri_tri_separated(t, m, margin) {
                        close[i as usize].store(true, Ordering::Relaxed);
                        if tri_tri_intersect(t, m) {
                            touching[i as usize].store(true, Ordering::Relaxed);
                        }
                    }
                    true
                },
            );
        });
        // Back from leaf order to mesh face order.
        let mut touching_faces = vec![false; index.tris.len()];
        for (k, a) in touching.into_iter().enumerate() {
            if a.into_inner() {
                touching_faces[index.face_of[k] as usize] = true;
            }
        }
        Contacts {
            touching: touching_faces,
            within_margin: close
                .into_iter()
                .filter(|a| a.load(Ordering::Relaxed))
                .count(),
        }
    }
}

/// Smallest distance between a cage face and a mesh face.
fn min_gap(index: &MeshIndex, ctris: &[Tri]) -> f64 {
    // Each face only needs to beat the best gap found so far, which bounds its search.
    let best = std::sync::atomic::AtomicU64::new(f64::INFINITY.to_bits());
    ctris.par_iter().for_each(|t| {
        let cap = f64::from_bits(best.load(Ordering::Relaxed));
        let d = index.triangle_distance_capped(t, cap);
        best.fetch_min(d.to_bits(), Ordering::Relaxed);
    });
    f64::from_bits(best.into_inner())
}

/// Volume ratios and cage-to-mesh distances.
#[allow(clippy::too_many_arguments)]
fn tightness(
    mesh: &TriMesh,
    index: &MeshIndex,
    mf: &MeshFacts,
    hull: Option<f64>,
    cage: &TriMesh,
    ctris: &[Tri],
    volume: f64,
    samples: usize,
) -> Tightness {
    let diag = (index.bounds.max - index.bounds.min)
        .length()
        .max(f64::MIN_POSITIVE);
    let mean = mean_distance(cage, ctris, index, samples);
    // Within a hundredth, or a billionth of the diagonal for a cage at the mesh.
    let (hausdorff, upper) = hausdorff_bounds(ctris, index, 0.01, 1e-9 * diag, HAUSDORFF_SPLITS);
    Tightness {
        volume_ratio: enclosed_volume(mesh, mf).map(|v| volume / v),
        hull_volume_ratio: hull.map(|h| volume / h),
        hausdorff: hausdorff / diag,
        hausdorff_upper: upper.map(|u| u / diag),
        mean_distance: mean / diag,
    }
}

/// Every way the cage breaks the contract, in the order of [`Failure`]'s variants.
fn failures(cage: &TriMesh, cf: &MeshFacts, c: &CageFacts, e: &Enclosure) -> Vec<Failure> {
    let sum = |f: fn(&ComponentFacts) -> usize| cf.per_component.iter().map(f).sum::<usize>();
    let mut out = Vec::new();
    if cage.triangles.is_empty() {
        out.push(Failure::NoFaces);
    }
    if !c.closed {
        out.push(Failure::NotClosed {
            boundary_edges: sum(|p| p.boundary_edges),
        });
    }
    if !c.edge_manifold || !c.vertex_manifold {
        out.push(Failure::NotManifold {
            edges: sum(|p| p.nonmanifold_edges),
            vertices: sum(|p| p.nonmanifold_vertices),
        });
    }
    if !c.oriented {
        out.push(Failure::NotOriented {
            edges: sum(|p| p.misoriented_edges),
        });
    }
    if !c.outward && !cage.triangles.is_empty() {
        out.push(Failure::Inward);
    }
    if c.degenerate_faces > 0 || cf.index_degenerate_faces > 0 {
        out.push(Failure::DegenerateFaces {
            faces: c.degenerate_faces.max(cf.index_degenerate_faces),
        });
    }
    if c.self_intersecting_pairs > 0 {
        out.push(Failure::SelfIntersecting {
            pairs: c.self_intersecting_pairs,
        });
    }
    if e.vertices_not_inside > 0 {
        out.push(Failure::VerticesNotInside {
            vertices: e.vertices_not_inside,
        });
    }
    if e.faces_touching > 0 {
        out.push(Failure::FacesTouching {
            faces: e.faces_touching,
        });
    } else if e.faces_within_margin > 0 {
        out.push(Failure::WithinMargin {
            faces: e.faces_within_margin,
            margin: e.margin,
            gap: e.min_gap,
        });
    }
    out
}

/// Volume of the convex hull of the vertices the mesh's faces use, when it has one.
fn hull_volume(mesh: &TriMesh) -> Option<f64> {
    let mut used = vec![false; mesh.positions.len()];
    for t in &mesh.triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    let pts: Vec<[f64; 3]> = mesh
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(p, _)| *p)
        .collect();
    crate::hull::convex_hull_volume(&pts)
        .ok()
        .filter(|&v| v > 0.0)
}

/// Face pairs of `cage` that meet beyond a shared edge or vertex: the count and a few examples.
pub(crate) fn self_intersections(cage: &TriMesh, tris: &[Tri]) -> (usize, Vec<[u32; 2]>) {
    let found = self_intersecting_pairs(cage, tris);
    let n = found.len();
    (n, found.into_iter().take(10).collect())
}

/// Every face pair of `cage` that meets beyond a shared edge or vertex, in face order.
pub(crate) fn self_intersecting_pairs(cage: &TriMesh, tris: &[Tri]) -> Vec<[u32; 2]> {
    let boxes: Vec<Aabb> = tris.iter().map(tri_aabb).collect();
    meeting_pairs(&Bvh::build(&boxes), tris, |t| cage.triangles[t])
}

fn vertices_not_inside(
    mesh: &TriMesh,
    index: &MeshIndex,
    mf: &crate::mesh::MeshFacts,
    wind: &WindingIndex,
    touching: &[bool],
    faces_touching: usize,
) -> usize {
    let ncomp = index.representatives.len();
    if faces_touching == 0 && mf.per_component.len() == ncomp {
        // Every part is judged by one point: count the vertices of the parts outside.
        return (0..ncomp)
            .into_par_iter()
            .filter(|&c| !wind.inside(index.representatives[c]))
            .map(|c| mf.per_component[c].vertices)
            .sum();
    }
    // A part with a touching face is judged vertex by vertex; the others by one point.
    let mut part_touches = vec![false; ncomp];
    for (t, &c) in index.face_component.iter().enumerate() {
        if touching[t] {
            part_touches[c as usize] = true;
        }
    }
    let part_inside: Vec<bool> = (0..ncomp)
        .into_par_iter()
        .map(|c| part_touches[c] || wind.inside(index.representatives[c]))
        .collect();
    let mut vertex_part = vec![u32::MAX; mesh.positions.len()];
    for (t, &c) in mesh.triangles.iter().zip(&index.face_component) {
        for &i in t {
            vertex_part[i as usize] = c;
        }
    }
    let mut on_touching_face = vec![false; mesh.positions.len()];
    for (t, f) in mesh.triangles.iter().enumerate() {
        if touching[t] {
            for &i in f {
                on_touching_face[i as usize] = true;
            }
        }
    }
    (0..mesh.positions.len())
        .into_par_iter()
        .filter(|&v| {
            let c = vertex_part[v];
            if c == u32::MAX {
                return false;
            }
            if !part_touches[c as usize] {
                return !part_inside[c as usize];
            }
            // A vertex of a touching face may lie on the cage itself: not strictly inside.
            on_touching_face[v] || !wind.inside(mesh.pos(v as u32))
        })
        .count()
}

/// Splits of cage faces [`hausdorff_bounds`] may make (at most about 170 MB of open pieces):
/// the shared meshes' cages of 250 and 1000 vertices close the bracket in 3,000 to 41,000.
const HAUSDORFF_SPLITS: usize = 500_000;

/// Pieces [`hausdorff_bounds`] splits at once.
const SPLIT_BATCH: usize = 64;

/// Mean distance from points spread over the cage to the mesh: every cage vertex, and inside
/// each face a barycentric lattice dense in proportion to its area (about `samples` points in
/// all, at least one per face).
fn mean_distance(cage: &TriMesh, ctris: &[Tri], index: &MeshIndex, samples: usize) -> f64 {
    if ctris.is_empty() || index.tris.is_empty() {
        return 0.0;
    }
    let area: f64 = ctris
        .iter()
        .map(|t| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length())
        .sum();
    let per_area = samples as f64 / area.max(f64::MIN_POSITIVE);
    let mut used = vec![false; cage.positions.len()];
    for t in &cage.triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    let corners = (0..cage.positions.len())
        .filter(|&i| used[i])
        .map(|i| cage.pos(i as u32));
    let pts: Vec<DVec3> = corners
        .chain(ctris.iter().flat_map(|t| {
            let a = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
            // Points per side of the lattice; its interior points are the samples.
            let k = (((2.0 * a * per_area).sqrt().ceil() as usize) + 1).clamp(3, 64);
            let mut v = Vec::new();
            for i in 1..k {
                for j in 1..(k - i) {
                    let (u, w) = (i as f64 / k as f64, j as f64 / k as f64);
                    v.push(t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * w);
                }
            }
            v
        }))
        .collect();
    // Neighbouring samples have neighbouring nearest faces: each chunk passes its last
    // answer on as the next query's starting bound.
    let d: Vec<f64> = pts
        .par_chunks(64)
        .flat_map_iter(|chunk| {
            let mut hint = None;
            chunk
                .iter()
                .map(|&p| index.distance_with_hint(p, &mut hint))
                .collect::<Vec<_>>()
        })
        .collect();
    d.iter().sum::<f64>() / d.len() as f64
}

/// A piece still open in the search of [`hausdorff_bounds`], ordered by its upper bound's bits.
struct Open(u64, Piece);

impl PartialEq for Open {
    fn eq(&self, o: &Open) -> bool {
        self.0 == o.0
    }
}

impl Eq for Open {}

impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Open) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

impl Ord for Open {
    fn cmp(&self, o: &Open) -> std::cmp::Ordering {
        self.0.cmp(&o.0)
    }
}

/// A piece of a cage face in the search of [`hausdorff_bounds`]: its corners, each corner's
/// distance to the mesh and nearest mesh face.
#[derive(Clone, Copy)]
struct Piece {
    corners: Tri,
    dist: [f64; 3],
    near: [u32; 3],
}

impl Piece {
    /// The piece split in four at its edges' midpoints, measured by `measure` (a point's
    /// distance and nearest mesh face, the search started at the face given).
    fn split(&self, measure: &(impl Fn(DVec3, Option<u32>) -> (f64, u32) + Sync)) -> [Piece; 4] {
        let [a, b, c] = self.corners;
        let mids = [(a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5];
        // Each midpoint's search starts at the nearest mesh face of the corner before it.
        let [ab, bc, ca] = [0, 1, 2].map(|i| measure(mids[i], Some(self.near[i])));
        let [da, db, dc] = [0, 1, 2].map(|k| (self.dist[k], self.near[k]));
        [
            ([a, mids[0], mids[2]], [da, ab, ca]),
            ([mids[0], b, mids[1]], [ab, db, bc]),
            ([mids[2], mids[1], c], [ca, bc, dc]),
            ([mids[0], mids[1], mids[2]], [ab, bc, ca]),
        ]
        .map(|(corners, dn)| Piece {
            corners,
            dist: dn.map(|x| x.0),
            near: dn.map(|x| x.1),
        })
    }

    /// An upper bound of the distance to the mesh over the piece: the distance to one mesh face
    /// is convex, so over the piece it is largest at a corner, and the mesh is no farther than
    /// any one face (each corner's nearest is tried); and the distance is 1-Lipschitz, so no
    /// point is farther than its nearest corner's distance plus the longest edge over sqrt 3
    /// (no point of a triangle is farther than that from all three corners).
    fn upper(&self, index: &MeshIndex) -> f64 {
        let c = &self.corners;
        let convex = self
            .near
            .iter()
            .map(|&m| {
                let t = &index.tris[m as usize];
                c.iter()
                    .map(|&p| predicates::point_triangle_distance2(p, t))
                    .fold(0.0, f64::max)
                    .sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        let longest = (c[1] - c[0])
            .length()
            .max((c[2] - c[1]).length())
            .max((c[0] - c[2]).length());
        let lipschitz = self.dist.iter().copied().fold(0.0, f64::max) + longest / 3f64.sqrt();
        convex.min(lipschitz)
    }
}

/// The largest distance from the cage's surface to the mesh (the one-sided Hausdorff distance),
/// bracketed: a lower bound (the farthest point measured) and an upper bound within `rel` of it
/// (or `abs`, absolute, when larger). A branch and bound over the faces, split in four where
/// the upper bound of [`Piece::upper`] is still above the bracket, farthest first; `None` for
/// the upper bound when `max_splits` splits did not close the bracket.
pub(crate) fn hausdorff_bounds(
    ctris: &[Tri],
    index: &MeshIndex,
    rel: f64,
    abs: f64,
    max_splits: usize,
) -> (f64, Option<f64>) {
    use std::collections::BinaryHeap;
    if ctris.is_empty() || index.tris.is_empty() {
        return (0.0, Some(0.0));
    }
    let measure = |p: DVec3, from: Option<u32>| {
        let mut hint = from;
        let d = index.distance_with_hint(p, &mut hint);
        (d, hint.unwrap_or(0))
    };
    // Whether an upper bound `u` is within the bracket of the farthest point found, `lower`.
    let closed = |u: f64, lower: f64| u <= lower + (lower * rel).max(abs);
    let pieces: Vec<Piece> = ctris
        .par_iter()
        .map(|t| {
            let m0 = measure(t[0], None);
            let m = [m0, measure(t[1], Some(m0.1)), measure(t[2], Some(m0.1))];
            Piece {
                corners: *t,
                dist: m.map(|x| x.0),
                near: m.map(|x| x.1),
            }
        })
        .collect();
    let mut lower = pieces.iter().flat_map(|p| p.dist).fold(0.0, f64::max);
    // Pieces by their upper bound, the largest first (non-negative floats order like their
    // bits); a piece split is dropped, so the memory is the pieces still open.
    let mut heap: BinaryHeap<Open> = pieces
        .into_iter()
        .map(|p| Open(p.upper(index).to_bits(), p))
        .collect();
    let mut splits = 0;
    // The largest upper bound of a piece left out of the search as within the bracket.
    let mut dropped = 0.0f64;
    // Whether the farthest piece still open is outside the bracket.
    let open = |heap: &BinaryHeap<Open>, lower: f64| {
        heap.peek()
            .is_some_and(|Open(ub, _)| !closed(f64::from_bits(*ub), lower))
    };
    loop {
        if !open(&heap, lower) {
            let top = heap.peek().map_or(0.0, |Open(ub, _)| f64::from_bits(*ub));
            return (lower, Some(top.max(dropped).max(lower)));
        }
        if splits >= max_splits {
            return (lower, None);
        }
        // The farthest open pieces are split together, on rayon's threads; the batch depends
        // only on the search so far, so the result does not depend on the thread count.
        let mut batch = Vec::with_capacity(SPLIT_BATCH);
        while batch.len() < SPLIT_BATCH && splits + batch.len() < max_splits {
            if !open(&heap, lower) {
                break;
            }
            if let Some(Open(_, p)) = heap.pop() {
                batch.push(p);
            }
        }
        splits += batch.len();
        let children: Vec<[(f64, Piece); 4]> = batch
            .par_iter()
            .map(|p| p.split(&measure).map(|q| (q.upper(index), q)))
            .collect();
        for &(_, q) in children.iter().flatten() {
            lower = q.dist.iter().copied().fold(lower, f64::max);
        }
        for (u, q) in children.into_iter().flatten() {
            if closed(u, lower) {
                dropped = dropped.max(u);
            } else {
                heap.push(Open(u.to_bits(), q));
            }
        }
    }
}
