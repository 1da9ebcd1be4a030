//! The dense mesh prepared for queries: its triangles in a hierarchy, one point of each
//! connected part, and the clearance and distance queries the smoothing, the simplification,
//! the fitting and the checker ask of it.

use super::{face_components, facts_and_components, MeshFacts, TriMesh};
use crate::geom::bvh::{box_box_distance2, Aabb, Bvh};
use crate::geom::plane::Plane;
use crate::geom::predicates::{self, point_triangle_distance2};
use crate::geom::predicates::{tri_aabb, tri_tri_distance, Tri};
use glam::DVec3;
use rayon::prelude::*;
/// The dense mesh prepared for queries: its triangles, a hierarchy over them, and one point of
/// each connected part. Build it once with [`MeshIndex::new`] and share it between the stages
/// that take one ([`smooth`](crate::stages::smooth), [`simplify`](crate::stages::simplify)).
#[derive(Clone, Debug)]
pub struct MeshIndex {
    /// Triangle corners, in the hierarchy's leaf order (neighbours in space are neighbours in
    /// memory); `tris[k]` is face `face_of[k]` of the mesh.
    pub(crate) tris: Vec<Tri>,
    /// The mesh face of each entry of `tris`.
    pub(crate) face_of: Vec<u32>,
    /// Hierarchy over `tris`.
    pub(crate) bvh: Bvh,
    /// Connected part of each mesh face (mesh face order).
    pub(crate) face_component: Vec<u32>,
    /// One vertex of each connected part (the first corner of its first face).
    pub(crate) representatives: Vec<DVec3>,
    /// Hierarchy over the representatives, as points.
    pub(crate) representative_bvh: Bvh,
    /// Box of the mesh.
    pub(crate) bounds: Aabb,
    /// The first corners of `tris`, each point once, and a hierarchy over them, made when
    /// first asked for ([`MeshIndex::first_corners`]).
    first_corners: std::sync::OnceLock<Points>,
    /// A slab around the triangles under each node of `bvh`, made when first asked for
    /// ([`MeshIndex::slabs`]).
    slabs: std::sync::OnceLock<Vec<Slab>>,
}

/// The two planes across a node's summed normal that hold its triangles between them: on a
/// dense mesh a node's triangles lie nearly in a plane at any orientation, where its box is as
/// thick as it is wide (a cage face hovering over the mesh at about the margin meets the boxes
/// of every node of a few triangles under it, not their slabs).
#[derive(Clone, Copy, Debug)]
struct Slab {
    /// Unit normal, zero when the node has none (a closed or cancelling set of triangles, or
    /// one above [`SLAB_ITEMS`]).
    normal: DVec3,
    /// Least and greatest `normal . x` over the node's corners, widened by more than their
    /// rounding.
    lo: f64,
    hi: f64,
}

/// Nodes of up to this many triangles get a slab: a larger node spans curved parts, where its
/// slab is no thinner than its box, and the nodes near a cage face are small.
const SLAB_ITEMS: usize = 256;

impl Slab {
    const NONE: Slab = Slab {
        normal: DVec3::ZERO,
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// The slab of `tris`.
    fn of(tris: impl Iterator<Item = Tri> + Clone) -> Slab {
        let sum: DVec3 = tris.clone().map(|t| (t[1] - t[0]).cross(t[2] - t[0])).sum();
        let normal = sum.normalize_or_zero();
        if normal == DVec3::ZERO {
            return Slab::NONE;
        }
        let (mut lo, mut hi, mut scale) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        for c in tris.flatten() {
            let h = normal.dot(c);
            (lo, hi, scale) = (lo.min(h), hi.max(h), scale.max(c.abs().max_element()));
        }
        let eps = 1e-12 * scale + f64::MIN_POSITIVE;
        Slab {
            normal,
            lo: lo - eps,
            hi: hi + eps,
        }
    }

    /// A lower bound of the distance from `t` to anything in the slab (at most zero when `t`
    /// reaches into it), `eps` being [`Slab::rounding`] of `t`.
    #[inline]
    fn gap(&self, t: &Tri, eps: f64) -> f64 {
        let [a, b, c] = t.map(|x| self.normal.dot(x));
        (a.min(b).min(c) - self.hi).max(self.lo - a.max(b).max(c)) - eps
    }

    /// More than the rounding of the projections of `t`'s corners onto a unit normal: once
    /// per query, not per node.
    fn rounding(t: &Tri) -> f64 {
        1e-12
            * t.map(|x| x.abs().max_element())
                .into_iter()
                .fold(0.0, f64::max)
    }
}

/// Points and a hierarchy over them (items are indices into `points`).
#[derive(Clone, Debug)]
pub(crate) struct Points {
    pub(crate) bvh: Bvh,
    pub(crate) points: Vec<DVec3>,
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
    pub(crate) fn with_facts(mesh: &TriMesh) -> (MeshIndex, MeshFacts) {
        let (tree, (facts, face_component)) =
            rayon::join(|| Tree::build(mesh), || facts_and_components(mesh));
        (
            tree.with_parts(mesh, facts.components, face_component),
            facts,
        )
    }

    /// Makes what the clearance queries use on first need (the nodes' slabs). Call it before
    /// the first query from inside a parallel loop: a lazy cell first filled by a parallel
    /// build inside one can deadlock, when the thread that fills it steals another iteration
    /// that waits for the same cell.
    pub(crate) fn prepare_clearance(&self) {
        self.slabs();
    }

    /// The slab of every node of `bvh` ([`Slab::NONE`] above [`SLAB_ITEMS`] triangles).
    fn slabs(&self) -> &[Slab] {
        self.slabs.get_or_init(|| {
            (0..self.bvh.node_count())
                .into_par_iter()
                .map(|k| {
                    let items = self.bvh.node_items(k);
                    if items.len() > SLAB_ITEMS {
                        return Slab::NONE;
                    }
                    Slab::of(items.iter().map(|&i| self.tris[i as usize]))
                })
                .collect()
        })
    }

    /// The first corner of every entry of `tris`, each point once, with a hierarchy over them
    /// (built in parallel on first use: ask for it first outside a parallel loop, see
    /// [`MeshIndex::prepare_clearance`]):
    /// about every mesh vertex, at half the entries of `tris` and in boxes of points, for the
    /// searches that want the mesh's vertices near a face (the joint descent's contacts).
    pub(crate) fn first_corners(&self) -> &Points {
        self.first_corners.get_or_init(|| {
            let mut points: Vec<DVec3> = self.tris.iter().map(|t| t[0]).collect();
            points.sort_unstable_by_key(|p| p.to_array().map(f64::to_bits));
            points.dedup();
            let boxes: Vec<Aabb> = points.iter().map(|&p| Aabb { min: p, max: p }).collect();
            Points {
                bvh: Bvh::build(&boxes),
                points,
            }
        })
    }

    /// Distance from triangle `t` to the mesh when it is below `cap`, else `cap` (zero when
    /// they meet).
    pub(crate) fn triangle_distance_capped(&self, t: &Tri, cap: f64) -> f64 {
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
    /// with its own size gives its lower bound (from its box, or its slab, [`Slab`]) without
    /// being opened (the opening test of Barnes and Hut), and a mesh face gives the distance of
    /// its box or of its corners to the plane of `t` unless those come within `need`. Only
    /// faces that come that close get the exact distance, so a query costs about the logarithm
    /// of `cap / need` times the mesh faces in view instead of every face within `cap`. What is
    /// proved is the same: `None` only on an exact distance below `need`, otherwise every mesh
    /// face at least the bound away.
    pub(crate) fn clearance(&self, t: &Tri, need: f64, cap: f64) -> Option<f64> {
        self.clearance_with_witness(t, need, cap, &mut None)
    }

    /// Where the mesh crosses itself: the midpoint of the centroids of each pair of faces that
    /// meet beyond a shared edge or vertex, each pair once. Uses this index's hierarchy; `mesh`
    /// is the mesh it was built from (for the shared corners).
    pub(crate) fn crossing_points(&self, mesh: &TriMesh) -> Vec<DVec3> {
        let centroid = |k: u32| {
            let t = &self.tris[k as usize];
            (t[0] + t[1] + t[2]) / 3.0
        };
        let ids = |k: usize| mesh.triangles[self.face_of[k] as usize];
        predicates::meeting_pairs(&self.bvh, &self.tris, ids)
            .into_iter()
            .map(|[a, b]| (centroid(a) + centroid(b)) * 0.5)
            .collect()
    }

    /// Whether entry `w` of `tris` comes within `need` of `t` (exactly: closer than `need`).
    pub(crate) fn witness_within(&self, t: &Tri, w: u32, need: f64) -> bool {
        tri_tri_distance(t, &self.tris[w as usize]) < need
    }

    /// [`MeshIndex::clearance`] that first tries `witness`, an entry of `tris` that came close
    /// before (a face that moved a little usually fails against the same mesh face), and
    /// leaves in it the nearest entry measured exactly, if any.
    pub(crate) fn clearance_with_witness(
        &self,
        t: &Tri,
        need: f64,
        cap: f64,
        witness: &mut Option<u32>,
    ) -> Option<f64> {
        if witness.is_some_and(|w| self.witness_within(t, w, need)) {
            return None;
        }
        /// A subtree is summarised by its box distance when its diagonal is at most this
        /// fraction of that distance: the bound then loses at most about a third.
        const OPEN: f64 = 0.5;
        if self.bvh.is_empty() {
            return Some(need + cap);
        }
        let b = tri_aabb(t);
        let plane = Plane::of(t);
        let (slabs, eps) = (self.slabs(), Slab::rounding(t));
        // Distance from a node's box to the plane of `t`, the box-box distance and the gap
        // between `t` and the node's slab each bound the distance from `t` to anything in the
        // node from below.
        let lower = |k: usize| -> f64 {
            let bx = self.bvh.node_box(k);
            let boxes = box_box_distance2(&b, bx).sqrt().max(plane.box_gap(bx));
            boxes.max(slabs[k].gap(t, eps))
        };
        let mut bound = need + cap;
        let mut nearest = f64::INFINITY;
        let mut stack = [(0usize, 0.0f64); 64];
        let mut top = 1;
        stack[0] = (0, lower(0));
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
                    let [d0, d1, d2] = m.map(|c| plane.signed_distance(c));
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
                self.bvh
                    .push_children_of_nodes(k, &lower, &mut stack, &mut top);
            }
        }
        Some(bound)
    }

    /// Whether the closed box holds a representative point.
    pub(crate) fn box_holds_representative(&self, b: &Aabb) -> bool {
        !self
            .representative_bvh
            .visit_overlapping(b, |i| !b.contains(self.representatives[i as usize]))
    }

    /// Whether some mesh face comes within `r` of `p` (closed). Cheaper than
    /// [`MeshIndex::closest_point`]: the search stops at the first face found. `hint` is
    /// tried first (points asked about together are near each other, and so is what is
    /// within reach of them) and left holding the face found, if any.
    pub(crate) fn within(&self, p: DVec3, r: f64, hint: &mut Option<u32>) -> bool {
        let r2 = r * r;
        if hint.is_some_and(|h| point_triangle_distance2(p, &self.tris[h as usize]) <= r2) {
            return true;
        }
        let mut found = None;
        let none = self.bvh.visit(
            |b| b.distance_squared(p) <= r2,
            |i| {
                let near = point_triangle_distance2(p, &self.tris[i as usize]) <= r2;
                if near {
                    found = Some(i);
                }
                !near
            },
        );
        if found.is_some() {
            *hint = found;
        }
        !none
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
    pub(crate) fn distance_with_hint(&self, p: DVec3, hint: &mut Option<u32>) -> f64 {
        let best = hint.map_or(f64::INFINITY, |h| self.hinted_bound(p, h));
        for bound in [best, f64::INFINITY] {
            if let Some((i, d2)) = self.nearest_below(p, bound) {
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

    /// Distance from `p` to the mesh when it is at most `r`, else `None`; like
    /// [`MeshIndex::distance_with_hint`] (which it leaves `hint` as when found), but a point
    /// farther prunes the whole hierarchy beyond `r` at once.
    pub(crate) fn distance_within(&self, p: DVec3, r: f64, hint: &mut Option<u32>) -> Option<f64> {
        // Slightly above, so that a face at `r` exactly still counts.
        let mut bound = widened(r * r);
        if let Some(h) = *hint {
            bound = bound.min(self.hinted_bound(p, h));
        }
        let (i, d2) = self.nearest_below(p, bound)?;
        let d = d2.sqrt();
        *hint = Some(i);
        (d <= r).then_some(d)
    }

    /// A bound for a search from `p` that entry `h` of `tris` passes: its squared distance,
    /// slightly raised, so that the hinted face itself still counts.
    fn hinted_bound(&self, p: DVec3, h: u32) -> f64 {
        widened(point_triangle_distance2(p, &self.tris[h as usize]))
    }

    /// The entry of `tris` nearest `p` among those whose squared distance is below `bound2`,
    /// with that squared distance.
    fn nearest_below(&self, p: DVec3, bound2: f64) -> Option<(u32, f64)> {
        let mut cut = bound2;
        self.bvh.nearest_within(p, bound2, &mut |i| {
            let m = &self.tris[i as usize];
            // Most faces of a leaf are farther than the best by their box alone.
            if tri_aabb(m).distance_squared(p) >= cut {
                return f64::INFINITY;
            }
            let d = point_triangle_distance2(p, m);
            cut = cut.min(d);
            d
        })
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
            first_corners: std::sync::OnceLock::new(),
            slabs: std::sync::OnceLock::new(),
        }
    }
}

/// `d2` raised by a little more than its rounding, for a strict search bound that `d2` passes.
fn widened(d2: f64) -> f64 {
    d2 * (1.0 + 1e-9) + f64::MIN_POSITIVE
}

/// The union of the boxes.
fn bvh_root(boxes: &[Aabb]) -> Aabb {
    boxes
        .par_iter()
        .copied()
        .reduce(|| Aabb::EMPTY, Aabb::union)
}
