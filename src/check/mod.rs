//! The validity checker: is this cage really a cage of this mesh?
//!
//! In: the dense mesh and a cage (both triangle meshes; a quad cage is checked as the split its
//! triangles define). Out: a [`CheckReport`] with the cage's topology (closed, manifold,
//! oriented, outward, degenerate faces, components, genus), its self-intersecting face pairs,
//! enclosure (mesh vertices not strictly inside, mesh faces touching the cage, the smallest gap)
//! and tightness figures, and one verdict. The contract is the one in METHOD.md: closed,
//! outward 2-manifold, no degenerate face, no two faces meeting except along their shared edge
//! or vertex, every mesh point inside with winding number 1, and every cage face at least the
//! margin from every mesh face.
//!
//! Every sign that decides the verdict is exact ([`predicates`]). Enclosure is decided from the
//! intersection test and one winding number per connected part of the mesh: a connected part
//! that meets no cage face lies wholly on one side of the cage, so one point of it tells for all
//! of it. Queries over triangles go through a [`bvh::Bvh`]; the mesh side is prepared once in a
//! [`MeshIndex`] and shared with the smoothing.

pub mod bvh;
pub mod predicates;
pub mod winding;

use crate::mesh::{face_components, facts, TriMesh};
use bvh::{box_box_distance2, Aabb, Bvh};
use glam::DVec3;
use predicates::{
    is_degenerate, point_triangle_distance2, tri_aabb, tri_box_overlap, tri_tri_distance,
    tri_tri_intersect, tri_tri_intersect_shared_vertex, tri_tri_overlap_shared_edge,
    tri_tri_separated, Tri,
};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use winding::WindingIndex;

/// The dense mesh prepared for queries: its triangles, a hierarchy over them, and one point of
/// each connected part.
#[derive(Clone, Debug)]
pub struct MeshIndex {
    /// Triangle corners, in the hierarchy's leaf order (neighbours in space are neighbours in
    /// memory); `tris[k]` is face `face_of[k]` of the mesh.
    pub tris: Vec<Tri>,
    /// The mesh face of each entry of `tris`.
    pub face_of: Vec<u32>,
    /// Hierarchy over `tris`.
    pub bvh: Bvh,
    /// Connected part of each mesh face (mesh face order).
    pub face_component: Vec<u32>,
    /// One vertex of each connected part (the first corner of its first face).
    pub representatives: Vec<DVec3>,
    /// Hierarchy over the representatives, as points.
    pub representative_bvh: Bvh,
    /// Box of the mesh.
    pub bounds: Aabb,
}

impl MeshIndex {
    /// Prepares `mesh` (world coordinates).
    pub fn new(mesh: &TriMesh) -> MeshIndex {
        let (tree, (n, face_component)) =
            rayon::join(|| Tree::build(mesh), || face_components(mesh));
        tree.with_parts(mesh, n, face_component)
    }

    /// The index and the mesh's [`facts`](crate::mesh::facts), which count the same connected
    /// parts: one pass finds them for both.
    pub fn with_facts(mesh: &TriMesh) -> (MeshIndex, crate::mesh::MeshFacts) {
        let (tree, (facts, face_component)) = rayon::join(
            || Tree::build(mesh),
            || crate::mesh::facts_and_components(mesh),
        );
        (
            tree.with_parts(mesh, facts.components, face_component),
            facts,
        )
    }

    /// Whether triangle `t` keeps at least `margin` from every mesh face (exactly disjoint when
    /// `margin` is zero).
    pub fn clear_of(&self, t: &Tri, margin: f64) -> bool {
        let q = tri_aabb(t).dilate(margin);
        // A node is entered only when the triangle itself, not just its box, comes within the
        // margin of the node's box (max norm): tilted faces have large boxes.
        let slack = DVec3::splat(margin * (1.0 + 1e-9));
        self.bvh.visit(
            |b| b.overlaps(&q) && tri_box_overlap(b.center(), (b.max - b.min) * 0.5 + slack, t),
            |i| tri_tri_separated(t, &self.tris[i as usize], margin),
        )
    }

    /// Distance from triangle `t` to the mesh when it is below `cap`, else `cap` (zero when
    /// they meet).
    pub fn triangle_distance_capped(&self, t: &Tri, cap: f64) -> f64 {
        let b = tri_aabb(t);
        let mut best = cap * cap;
        // Distance to the face's plane bounds the distance to the face from below; for a box,
        // its nearest corner along the normal gives the bound.
        let plane = Plane::of(t);
        let plane_gap = |bx: &Aabb| -> f64 {
            let g = plane.box_gap(bx);
            if g > 0.0 {
                g * g
            } else {
                0.0
            }
        };
        self.bvh
            .nearest_by(
                cap * cap,
                |nb| box_box_distance2(&b, nb).max(plane_gap(nb)),
                &mut |i| {
                    let m = &self.tris[i as usize];
                    // The boxes bound the distance from below; skip what cannot beat the best.
                    let mb = tri_aabb(m);
                    if box_box_distance2(&b, &mb).max(plane_gap(&mb)) >= best {
                        return f64::INFINITY;
                    }
                    let d = tri_tri_distance(t, m);
                    best = best.min(d * d);
                    d * d
                },
            )
            .map_or(cap, |(_, d2)| d2.sqrt())
    }

    /// A lower bound of the distance from triangle `t` to the mesh, when that distance is at
    /// least `need`; `None` when some mesh face comes closer than `need`. The bound is at most
    /// `need + cap`, and it is loose by design: a subtree whose box is far from `t` compared
    /// with its own size gives its box distance without being opened (the opening test of
    /// Barnes and Hut), and a mesh face gives the distance of its box or of its corners to the
    /// plane of `t` unless those come within `need`. Only faces that come that close get the
    /// exact distance, so a query costs about the logarithm of `cap / need` times the mesh
    /// faces in view instead of every face within `cap`. What is proved is the same: `None`
    /// only on an exact distance below `need`, otherwise every mesh face at least the bound away.
    pub fn clearance(&self, t: &Tri, need: f64, cap: f64) -> Option<f64> {
        self.clearance_with_witness(t, need, cap, &mut None)
    }

    /// [`MeshIndex::clearance`] that first tries `witness`, an entry of `tris` that came close
    /// before (a face that moved a little usually fails against the same mesh face), and
    /// leaves in it the nearest entry measured exactly, if any.
    pub fn clearance_with_witness(
        &self,
        t: &Tri,
        need: f64,
        cap: f64,
        witness: &mut Option<u32>,
    ) -> Option<f64> {
        if let Some(w) = *witness {
            if tri_tri_distance(t, &self.tris[w as usize]) < need {
                return None;
            }
        }
        /// A subtree is summarised by its box distance when its diagonal is at most this
        /// fraction of that distance: the bound then loses at most about a third.
        const OPEN: f64 = 0.5;
        if self.bvh.is_empty() {
            return Some(need + cap);
        }
        let b = tri_aabb(t);
        let plane = Plane::of(t);
        let (o, n) = (plane.o, plane.n);
        // Distance from a box to the plane of `t` and the box-box distance both bound the
        // distance from `t` to anything in the box from below.
        let lower = |bx: &Aabb| -> f64 { box_box_distance2(&b, bx).sqrt().max(plane.box_gap(bx)) };
        let mut bound = need + cap;
        let mut nearest = f64::INFINITY;
        let mut stack = [(0usize, 0.0f64); 64];
        let mut top = 1;
        stack[0] = (0, lower(self.bvh.node_box(0)));
        while top > 0 {
            top -= 1;
            let (k, lb) = stack[top];
            if lb >= bound {
                continue;
            }
            let bx = self.bvh.node_box(k);
            if lb >= need && (bx.max - bx.min).length() <= OPEN * lb {
                bound = lb;
                continue;
            }
            if self.bvh.is_leaf(k) {
                for &i in self.bvh.leaf_items(k) {
                    let m = &self.tris[i as usize];
                    let mb = tri_aabb(m);
                    // The corners' distances to the plane of `t`, when all on one side.
                    let (d0, d1, d2) = (n.dot(m[0] - o), n.dot(m[1] - o), n.dot(m[2] - o));
                    let side = if d0 > 0.0 && d1 > 0.0 && d2 > 0.0 {
                        d0.min(d1).min(d2)
                    } else if d0 < 0.0 && d1 < 0.0 && d2 < 0.0 {
                        (-d0).min(-d1).min(-d2)
                    } else {
                        0.0
                    };
                    let lm = box_box_distance2(&b, &mb).sqrt().max(side);
                    if lm >= bound {
                        continue;
                    }
                    if lm >= need {
                        bound = lm;
                        continue;
                    }
                    let d = tri_tri_distance(t, m);
                    if d < need {
                        *witness = Some(i);
                        return None;
                    }
                    if d < nearest {
                        nearest = d;
                        *witness = Some(i);
                    }
                    bound = bound.min(d);
                }
            } else {
                self.bvh.push_children(k, &lower, &mut stack, &mut top);
            }
        }
        Some(bound)
    }

    /// Whether the closed box holds a representative point.
    pub fn box_holds_representative(&self, b: &Aabb) -> bool {
        !self
            .representative_bvh
            .visit_overlapping(b, |i| !b.contains(self.representatives[i as usize]))
    }

    /// Whether some mesh face comes within `r` of `p` (closed). Cheaper than
    /// [`MeshIndex::closest_point`]: the search stops at the first face found.
    pub fn within(&self, p: DVec3, r: f64) -> bool {
        let r2 = r * r;
        !self.bvh.visit(
            |b| b.distance_squared(p) <= r2,
            |i| point_triangle_distance2(p, &self.tris[i as usize]) > r2,
        )
    }

    /// Distance from `p` to the mesh and the nearest point.
    pub fn closest_point(&self, p: DVec3) -> Option<(DVec3, f64)> {
        let (i, d2) = self
            .bvh
            .nearest(p, |i| point_triangle_distance2(p, &self.tris[i as usize]))?;
        Some((
            predicates::closest_point_triangle(p, &self.tris[i as usize]),
            d2.sqrt(),
        ))
    }

    /// Distance from `p` to the mesh, searching first below the distance to entry `hint` of
    /// `tris` (the nearest entry of a point close by, when known) and updating `hint` to the
    /// nearest entry of `p`. A good hint prunes most of the hierarchy from the start.
    pub fn distance_with_hint(&self, p: DVec3, hint: &mut Option<u32>) -> f64 {
        let mut best = f64::INFINITY;
        if let Some(h) = *hint {
            // Slightly above, so that the hinted face itself still counts.
            best = point_triangle_distance2(p, &self.tris[h as usize]) * (1.0 + 1e-9)
                + f64::MIN_POSITIVE;
        }
        for bound in [best, f64::INFINITY] {
            let mut cut = bound;
            let found = self.bvh.nearest_within(p, bound, &mut |i| {
                let m = &self.tris[i as usize];
                // Most faces of a leaf are farther than the best by their box alone.
                if tri_aabb(m).distance_squared(p) >= cut {
                    return f64::INFINITY;
                }
                let d = point_triangle_distance2(p, m);
                cut = cut.min(d);
                d
            });
            if let Some((i, d2)) = found {
                *hint = Some(i);
                return d2.sqrt();
            }
            if bound == f64::INFINITY {
                break;
            }
        }
        *hint = None;
        0.0
    }

    /// Smallest distance from triangle `t` to the mesh.
    pub fn triangle_distance(&self, t: &Tri) -> f64 {
        let b = tri_aabb(t);
        self.bvh
            .nearest_by(f64::INFINITY, |n| box_box_distance2(&b, n), &mut |i| {
                let d = tri_tri_distance(t, &self.tris[i as usize]);
                d * d
            })
            .map_or(f64::INFINITY, |(_, d2)| d2.sqrt())
    }
}

/// The part of a [`MeshIndex`] that does not depend on the connected parts.
struct Tree {
    tris: Vec<Tri>,
    face_of: Vec<u32>,
    bvh: Bvh,
    bounds: Aabb,
}

impl Tree {
    fn build(mesh: &TriMesh) -> Tree {
        let boxes: Vec<Aabb> = (0..mesh.triangles.len())
            .into_par_iter()
            .map(|t| tri_aabb(&mesh.tri(t)))
            .collect();
        let mut bvh = Bvh::build(&boxes);
        let face_of = bvh.renumber_in_leaf_order();
        let tris: Vec<Tri> = face_of.par_iter().map(|&f| mesh.tri(f as usize)).collect();
        Tree {
            tris,
            face_of,
            bvh,
            bounds: bvh_root(&boxes),
        }
    }

    /// The index, given the `n` connected parts and the part of every face.
    fn with_parts(self, mesh: &TriMesh, n: usize, face_component: Vec<u32>) -> MeshIndex {
        let mut representatives = vec![DVec3::ZERO; n];
        let mut seen = vec![false; n];
        for (t, &c) in face_component.iter().enumerate() {
            if !seen[c as usize] {
                seen[c as usize] = true;
                representatives[c as usize] = mesh.tri(t)[0];
            }
        }
        let rboxes: Vec<Aabb> = representatives
            .iter()
            .map(|&p| Aabb { min: p, max: p })
            .collect();
        MeshIndex {
            tris: self.tris,
            face_of: self.face_of,
            bvh: self.bvh,
            face_component,
            representative_bvh: Bvh::build(&rboxes),
            representatives,
            bounds: self.bounds,
        }
    }
}

/// The plane of a triangle, for lower bounds of distances to it.
struct Plane {
    /// A corner: everything is measured from it, since far from the origin `n . p - n . o`
    /// would cancel the gap away.
    o: DVec3,
    /// Unit normal (zero for a degenerate triangle, which makes every gap zero).
    n: DVec3,
    nabs: DVec3,
}

impl Plane {
    fn of(t: &Tri) -> Plane {
        let o = t[0];
        let n = (t[1] - o).cross(t[2] - o).normalize_or_zero();
        Plane {
            o,
            n,
            nabs: n.abs(),
        }
    }

    /// Distance from the plane to the box when the box is on one side, else at most zero.
    #[inline]
    fn box_gap(&self, bx: &Aabb) -> f64 {
        let (lo, hi) = (bx.min - self.o, bx.max - self.o);
        let c = self.n.dot((lo + hi) * 0.5);
        let r = self.nabs.dot((hi - lo) * 0.5);
        c.abs() - r
    }
}

/// The union of the boxes.
fn bvh_root(boxes: &[Aabb]) -> Aabb {
    boxes
        .par_iter()
        .copied()
        .reduce(|| Aabb::EMPTY, Aabb::union)
}

/// Options of [`check`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct CheckOptions {
    /// Smallest gap allowed between cage and mesh, absolute; zero asks only that they do not
    /// touch. Default value: 0.
    pub margin: f64,
    /// Points sampled on the cage for the distance figures. Default value: 10000.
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
}

/// Facts about the dense mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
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
pub struct Tightness {
    /// Cage volume over mesh volume, when the mesh is watertight.
    pub volume_ratio: Option<f64>,
    /// Cage volume over the volume of the mesh's convex hull.
    pub hull_volume_ratio: Option<f64>,
    /// Largest distance from a cage point to the mesh, over the mesh's box diagonal.
    pub hausdorff: f64,
    /// Mean distance from a cage point to the mesh, over the mesh's box diagonal.
    pub mean_distance: f64,
}

/// Everything [`check`] found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckReport {
    /// The cage.
    pub cage: CageFacts,
    /// The mesh.
    pub mesh: MeshSummary,
    /// Enclosure.
    pub enclosure: Enclosure,
    /// Tightness.
    pub tightness: Tightness,
    /// The verdict.
    pub valid: bool,
    /// Why not, when not.
    pub reasons: Vec<String>,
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

/// Checks `cage` against a mesh already prepared in `index`.
pub fn check_indexed(
    mesh: &TriMesh,
    index: &MeshIndex,
    cage: &TriMesh,
    opts: &CheckOptions,
) -> CheckReport {
    check_prepared(mesh, index, None, cage, opts)
}

/// [`check_indexed`] with the mesh's [`facts`] already known (the pipeline has them), so they
/// are not recomputed for every cage.
pub fn check_prepared(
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
    mf: &crate::mesh::MeshFacts,
    hull: Option<f64>,
    cage: &TriMesh,
    opts: &CheckOptions,
) -> CheckReport {
    let cf = facts(cage);
    let ctris: Vec<Tri> = (0..cage.triangles.len()).map(|t| cage.tri(t)).collect();
    let degenerate = ctris.par_iter().filter(|t| is_degenerate(t)).count();
    let (pairs, examples) = self_intersections(cage, &ctris);
    let volume = cage.signed_volume();

    let margin = opts.margin.max(0.0);
    let touching: Vec<AtomicBool> = (0..index.tris.len())
        .map(|_| AtomicBool::new(false))
        .collect();
    let close: Vec<AtomicBool> = (0..index.tris.len())
        .map(|_| AtomicBool::new(false))
        .collect();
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
    let touching = touching_faces;
    let faces_touching = touching.iter().filter(|&&b| b).count();
    let faces_within_margin = close
        .into_iter()
        .filter(|a| a.load(Ordering::Relaxed))
        .count();
    // Each face only needs to beat the best gap found so far, which bounds its search.
    let best = std::sync::atomic::AtomicU64::new(f64::INFINITY.to_bits());
    ctris.par_iter().for_each(|t| {
        let cap = f64::from_bits(best.load(Ordering::Relaxed));
        let d = index.triangle_distance_capped(t, cap);
        best.fetch_min(d.to_bits(), Ordering::Relaxed);
    });
    let min_gap = f64::from_bits(best.into_inner());

    let wind = WindingIndex::new(cage);
    let not_inside = vertices_not_inside(mesh, index, mf, &wind, &touching, faces_touching);

    let diag = (index.bounds.max - index.bounds.min)
        .length()
        .max(f64::MIN_POSITIVE);
    let (hausdorff, mean) = cage_to_mesh_distances(cage, &ctris, index, opts.samples);
    let mesh_volume = if mf.watertight {
        Some(mesh.signed_volume().abs())
    } else {
        None
    };
    let tight = Tightness {
        volume_ratio: mesh_volume.filter(|&v| v > 0.0).map(|v| volume / v),
        hull_volume_ratio: hull.map(|h| volume / h),
        hausdorff: hausdorff / diag,
        mean_distance: mean / diag,
    };

    let cage_facts = CageFacts {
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
    };
    let mut reasons = Vec::new();
    if cage.triangles.is_empty() {
        reasons.push("the cage has no faces".to_string());
    }
    if !cage_facts.closed {
        let open = cf
            .per_component
            .iter()
            .map(|p| p.boundary_edges)
            .sum::<usize>();
        reasons.push(format!("not closed ({open} boundary edges)"));
    }
    if !cage_facts.edge_manifold || !cage_facts.vertex_manifold {
        let e: usize = cf.per_component.iter().map(|p| p.nonmanifold_edges).sum();
        let v: usize = cf
            .per_component
            .iter()
            .map(|p| p.nonmanifold_vertices)
            .sum();
        reasons.push(format!(
            "not a 2-manifold ({e} non-manifold edges, {v} non-manifold vertices)"
        ));
    }
    if !cage_facts.oriented {
        let m: usize = cf.per_component.iter().map(|p| p.misoriented_edges).sum();
        reasons.push(format!("not consistently oriented ({m} edges)"));
    }
    if !cage_facts.outward && !cage.triangles.is_empty() {
        reasons.push("oriented inward (negative volume)".to_string());
    }
    if cf.index_degenerate_faces > 0 || degenerate > 0 {
        reasons.push(format!(
            "{} degenerate faces",
            degenerate.max(cf.index_degenerate_faces)
        ));
    }
    if pairs > 0 {
        reasons.push(format!("self-intersecting ({pairs} face pairs)"));
    }
    if not_inside > 0 {
        reasons.push(format!("{not_inside} mesh vertices not strictly inside"));
    }
    if faces_touching > 0 {
        reasons.push(format!("{faces_touching} mesh faces touch the cage"));
    } else if faces_within_margin > 0 {
        reasons.push(format!(
            "{faces_within_margin} mesh faces closer than the margin {margin:e} (gap {min_gap:e})"
        ));
    }
    CheckReport {
        valid: reasons.is_empty(),
        reasons,
        cage: cage_facts,
        mesh: MeshSummary {
            vertices: mf.referenced_vertices,
            faces: mf.faces,
            components: mf.components,
            genus: mf.genus,
            watertight: mf.watertight,
        },
        enclosure: Enclosure {
            vertices_not_inside: not_inside,
            faces_touching,
            faces_within_margin,
            min_gap,
            margin,
        },
        tightness: tight,
    }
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
pub fn self_intersections(cage: &TriMesh, tris: &[Tri]) -> (usize, Vec<[u32; 2]>) {
    let boxes: Vec<Aabb> = tris.iter().map(tri_aabb).collect();
    let bvh = Bvh::build(&boxes);
    let found: Vec<[u32; 2]> = (0..tris.len())
        .into_par_iter()
        .flat_map_iter(|t| {
            let mut hits = Vec::new();
            bvh.visit_overlapping(&boxes[t], |u| {
                if (u as usize) > t && faces_meet(cage, tris, t, u as usize) {
                    hits.push([t as u32, u]);
                }
                true
            });
            hits
        })
        .collect();
    let n = found.len();
    (n, found.into_iter().take(10).collect())
}

/// Whether faces `t` and `u` of a cage meet other than along what they share.
pub fn faces_meet(cage: &TriMesh, tris: &[Tri], t: usize, u: usize) -> bool {
    let (ft, fu) = (cage.triangles[t], cage.triangles[u]);
    faces_meet_with(ft, &tris[t], fu, &tris[u])
}

/// [`faces_meet`] on explicit corners: `ft`/`fu` are the vertex indices of the faces with
/// corners `a`/`b`.
pub fn faces_meet_with(ft: [u32; 3], a: &Tri, fu: [u32; 3], b: &Tri) -> bool {
    let mut shared = [(0usize, 0usize); 3];
    let mut n = 0;
    for i in 0..3 {
        for j in 0..3 {
            if ft[i] == fu[j] && n < 3 {
                shared[n] = (i, j);
                n += 1;
            }
        }
    }
    match n {
        0 => tri_tri_intersect(a, b),
        1 => {
            let (i, j) = shared[0];
            let ra = [a[i], a[(i + 1) % 3], a[(i + 2) % 3]];
            let rb = [b[j], b[(j + 1) % 3], b[(j + 2) % 3]];
            tri_tri_intersect_shared_vertex(&ra, &rb)
        }
        2 => {
            let ((i0, j0), (i1, j1)) = (shared[0], shared[1]);
            tri_tri_overlap_shared_edge(a[i0], a[i1], a[3 - i0 - i1], b[3 - j0 - j1])
        }
        _ => true,
    }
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

/// Largest and mean distance from points spread over the cage to the mesh: every cage vertex,
/// and inside each face a barycentric lattice dense in proportion to its area (about `samples`
/// points in all, at least one per face).
fn cage_to_mesh_distances(
    cage: &TriMesh,
    ctris: &[Tri],
    index: &MeshIndex,
    samples: usize,
) -> (f64, f64) {
    if ctris.is_empty() || index.tris.is_empty() {
        return (0.0, 0.0);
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
    let max = d.iter().copied().fold(0.0, f64::max);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (max, mean)
}
