//! The guarded cage: the one owner of the invariant that every intermediate cage is valid
//! (`docs/METHOD.md`, "What a valid cage is", items 1-3; paper section 3.4, made exact).
//!
//! In: a valid cage (closed, outward, embedded, at least the margin from the mesh, every part
//! of the mesh inside), the mesh's [`MeshIndex`] and the [`Tolerances`]. Out: the same cage
//! after any sequence of edits, each done only when the cage stays valid and refused with a
//! typed [`Refusal`] otherwise: [`GuardedCage::try_move`] (one vertex),
//! [`GuardedCage::move_jointly`] (many vertices at once, steps cut back where faces fail),
//! [`GuardedCage::try_collapse`] (an edge to a point) and [`GuardedCage::try_flip`] (an edge to
//! the other diagonal of its two faces). The smoothing and the simplification are policies over
//! it: they choose the edits, the cage judges them.
//!
//! The tests of a changed face: it is not degenerate, not flipped and no sliver (a float test,
//! since it only refuses); the box of its old and new positions holds no representative point
//! of the mesh, so the straight motion from the old face to the new sweeps over no part of the
//! mesh, whose winding number then stays 1; it keeps the margin from every mesh face (exact
//! predicates; a per-face lower bound of the clearance, less the most any point of the face
//! moved, settles most moves without a query); and it meets no other cage face (exact
//! predicates, over the cage's dynamic hierarchy). A collapse also keeps the link condition (the
//! two ends share exactly the two neighbours opposite the edge), so the cage stays a 2-manifold
//! of the same genus, and the valences in bounds; a flip makes no double edge.

use crate::geom::bvh::{Aabb, Bvh};
use crate::geom::predicates::{faces_meet_with, not_flipped_nor_sliver, tri_aabb, Tri};
use crate::mesh::MeshIndex;
use glam::DVec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Smallest ratio of twice a face's area to its longest edge squared (about its smallest
/// angle, in radians) that an edit may leave.
const SLIVER: f64 = 1e-3;

/// Largest valence a collapse or a flip may create: a vertex of very high valence is
/// surrounded by slivers, which block every later edit near it.
pub(crate) const MAX_VALENCE: usize = 10;

/// Halvings of a step in [`GuardedCage::move_jointly`] before it is dropped.
const JOINT_HALVINGS: u8 = 3;

/// Rounds of [`GuardedCage::move_jointly`] after which failing steps are dropped at once.
const JOINT_ROUNDS: usize = 6;

/// The one set of tolerances every edit is judged by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Tolerances {
    /// Smallest gap to the mesh, absolute, raised by a relative 1e-9 so the accepted gap stays
    /// strictly above the margin whatever the rounding of the distance sums: the final check
    /// then agrees.
    pub(crate) need: f64,
    /// See [`SLIVER`].
    pub(crate) sliver: f64,
    /// How far beyond the margin a clearance query looks, absolute: larger values make fewer
    /// but slower queries.
    pub(crate) cap: f64,
}

impl Tolerances {
    /// For a margin (absolute) and a clearance cap (absolute, about a voxel edge).
    pub(crate) fn new(margin: f64, cap: f64) -> Tolerances {
        Tolerances {
            need: margin * (1.0 + 1e-9),
            sliver: SLIVER,
            cap,
        }
    }
}

/// Why an edit was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub(crate) enum Refusal {
    /// The collapse would break the 2-manifold (the link condition) or the flip would make a
    /// double edge.
    Link,
    /// A vertex would be left with too few or too many neighbours.
    Valence,
    /// A changed face would be flipped, degenerate or a sliver.
    Sliver { face: u32 },
    /// The box a changed face sweeps holds a representative point of the mesh.
    Sweeps { face: u32 },
    /// A changed face would come within the margin of the mesh.
    Margin { face: u32 },
    /// A changed face would meet another face of the cage.
    Meets { face: u32, other: u32 },
}

/// A collapse of edge (`u`, `v`) that keeps the 2-manifold: `v` is merged into `u`.
#[derive(Clone, Debug)]
pub(crate) struct Collapse {
    pub(crate) u: usize,
    pub(crate) v: usize,
    /// The two faces on the edge, which die.
    pub(crate) on_edge: [u32; 2],
    /// Every face at `u` or `v`, sorted.
    pub(crate) changed: Vec<u32>,
}

/// A flip of edge (`a`, `b`) shared by faces `f` = (a, b, c) and `g` = (b, a, d), up to
/// rotation: they become (a, d, c) and (d, b, c).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Flip {
    pub(crate) f: u32,
    pub(crate) g: u32,
    /// The corners a, b, c, d.
    pub(crate) abcd: [u32; 4],
}

impl Flip {
    /// The two faces after the flip, in place of `f` and `g`.
    pub(crate) fn new_faces(&self) -> [[u32; 3]; 2] {
        let [a, b, c, d] = self.abcd;
        [[a, d, c], [d, b, c]]
    }
}

/// What a joint move did.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct JointMove {
    /// Largest move of a vertex.
    pub(crate) max_move: f64,
    /// Steps halved at least once.
    pub(crate) halved: usize,
    /// Steps dropped.
    pub(crate) dropped: usize,
}

/// A changed face as an edit would leave it.
struct NewFace {
    face: u32,
    tri: [u32; 3],
    corners: Tri,
    old: Tri,
    /// The most any point of the face moves (infinite when it is not a deformation of `old`).
    moved: f64,
}

/// The cage and everything that judges its edits.
pub(crate) struct GuardedCage<'a> {
    pos: Vec<DVec3>,
    tris: Vec<[u32; 3]>,
    face_alive: Vec<bool>,
    vertex_faces: Vec<Vec<u32>>,
    vertex_alive: Vec<bool>,
    alive: usize,
    index: &'a MeshIndex,
    tol: Tolerances,
    boxes: Vec<Aabb>,
    bvh: Bvh,
    slots: Vec<u32>,
    /// A lower bound of each face's distance to the mesh, at most `need + cap`.
    clearance: Vec<f64>,
    /// Dead faces, whose slots in the hierarchy a split reuses.
    free_faces: Vec<u32>,
    /// Per face, the mesh face that came nearest in its last exact test (u32::MAX for none):
    /// tried first, since a face that moved a little usually fails against the same one. It
    /// only speeds the answer up, never changes it, so threads may race on it.
    witness: Vec<AtomicU32>,
}

impl Clone for GuardedCage<'_> {
    fn clone(&self) -> Self {
        GuardedCage {
            pos: self.pos.clone(),
            tris: self.tris.clone(),
            face_alive: self.face_alive.clone(),
            vertex_faces: self.vertex_faces.clone(),
            vertex_alive: self.vertex_alive.clone(),
            alive: self.alive,
            index: self.index,
            tol: self.tol,
            boxes: self.boxes.clone(),
            bvh: self.bvh.clone(),
            slots: self.slots.clone(),
            clearance: self.clearance.clone(),
            free_faces: self.free_faces.clone(),
            witness: self
                .witness
                .iter()
                .map(|w| AtomicU32::new(w.load(Relaxed)))
                .collect(),
        }
    }
}

impl<'a> GuardedCage<'a> {
    /// The cage (`positions`, `triangles`), which must be valid, with its incidence, face
    /// hierarchy and clearance bounds.
    pub(crate) fn new(
        positions: &[DVec3],
        triangles: &[[u32; 3]],
        index: &'a MeshIndex,
        tol: Tolerances,
    ) -> GuardedCage<'a> {
        let nv = positions.len();
        let mut vertex_faces = vec![Vec::new(); nv];
        for (f, t) in triangles.iter().enumerate() {
            for &i in t {
                vertex_faces[i as usize].push(f as u32);
            }
        }
        let vertex_alive: Vec<bool> = vertex_faces.iter().map(|f| !f.is_empty()).collect();
        let alive = vertex_alive.iter().filter(|&&a| a).count();
        let corners = |t: &[u32; 3]| t.map(|i| positions[i as usize]);
        let boxes: Vec<Aabb> = triangles
            .par_iter()
            .map(|t| tri_aabb(&corners(t)))
            .collect();
        index.prepare_clearance();
        let clearance: Vec<f64> = triangles
            .par_iter()
            .map(|t| {
                index
                    .clearance(&corners(t), tol.need, tol.cap)
                    .unwrap_or(0.0)
            })
            .collect();
        let bvh = Bvh::build(&boxes);
        let slots = bvh.leaf_slots();
        GuardedCage {
            pos: positions.to_vec(),
            tris: triangles.to_vec(),
            face_alive: vec![true; triangles.len()],
            vertex_faces,
            vertex_alive,
            alive,
            index,
            tol,
            boxes,
            bvh,
            slots,
            clearance,
            free_faces: Vec::new(),
            witness: (0..triangles.len())
                .map(|_| AtomicU32::new(u32::MAX))
                .collect(),
        }
    }

    /// Vertex positions, dead vertices included.
    pub(crate) fn positions(&self) -> &[DVec3] {
        &self.pos
    }

    /// Faces, dead ones included.
    pub(crate) fn triangles(&self) -> &[[u32; 3]] {
        &self.tris
    }

    /// The live faces at vertex `v`, sorted.
    pub(crate) fn faces_at(&self, v: usize) -> &[u32] {
        &self.vertex_faces[v]
    }

    pub(crate) fn vertex_alive(&self, v: usize) -> bool {
        self.vertex_alive[v]
    }

    pub(crate) fn face_alive(&self, f: usize) -> bool {
        self.face_alive[f]
    }

    /// Live vertices.
    pub(crate) fn alive(&self) -> usize {
        self.alive
    }

    pub(crate) fn tolerances(&self) -> Tolerances {
        self.tol
    }

    /// The corners of face `f`.
    pub(crate) fn corners(&self, f: u32) -> Tri {
        self.tris[f as usize].map(|i| self.pos[i as usize])
    }

    /// The neighbours of vertex `v`, sorted.
    pub(crate) fn neighbours(&self, v: usize) -> Vec<u32> {
        let mut n: Vec<u32> = self.vertex_faces[v]
            .iter()
            .flat_map(|&f| self.tris[f as usize])
            .filter(|&x| x as usize != v)
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    /// The live cage (positions and triangles), renumbered without the dead vertices.
    pub(crate) fn compact(&self) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut map = vec![u32::MAX; self.pos.len()];
        let mut pos = Vec::with_capacity(self.alive);
        for (i, p) in self.pos.iter().enumerate() {
            if self.vertex_alive[i] {
                map[i] = pos.len() as u32;
                pos.push(*p);
            }
        }
        let tris = self
            .tris
            .iter()
            .zip(&self.face_alive)
            .filter(|(_, &a)| a)
            .map(|(t, _)| t.map(|i| map[i as usize]))
            .collect();
        (pos, tris)
    }

    /// The tests of one changed face on its own: not a sliver nor flipped (against `n0`, the
    /// normal direction before), sweeping no representative point, the margin away from the
    /// mesh. A lower bound of its clearance when it passes.
    fn face_alone(&self, nf: &NewFace, n0: DVec3) -> Result<f64, Refusal> {
        match self.screen_face(nf, n0)? {
            Some(bound) => Ok(bound),
            None => self.clearance_query(nf.face, &nf.corners),
        }
    }

    /// The tests of [`GuardedCage::face_alone`] that need no search of the mesh's hierarchy
    /// for the clearance: the shape, the bound the face had less how far it moved, the distance
    /// to its witness (the mesh face that came nearest before) when that bound fails, and the
    /// sweep. The clearance bound when the old one still holds; `None` when a query must settle
    /// it.
    fn screen_face(&self, nf: &NewFace, n0: DVec3) -> Result<Option<f64>, Refusal> {
        let face = nf.face;
        if !not_flipped_nor_sliver(&nf.corners, n0, self.tol.sliver) {
            return Err(Refusal::Sliver { face });
        }
        let bound = self.clearance[face as usize] - nf.moved;
        let held = bound >= self.tol.need;
        let witness = self.witness[face as usize].load(Relaxed);
        if !held
            && witness != u32::MAX
            && self
                .index
                .witness_within(&nf.corners, witness, self.tol.need)
        {
            return Err(Refusal::Margin { face });
        }
        let swept = tri_aabb(&nf.old).union(tri_aabb(&nf.corners));
        if self.index.box_holds_representative(&swept) {
            return Err(Refusal::Sweeps { face });
        }
        Ok(held.then_some(bound))
    }

    /// A lower bound of the clearance of face `f` at `corners` by a search of the mesh's
    /// hierarchy, which leaves the nearest mesh face measured as the face's witness; `Margin`
    /// when it comes within the margin.
    fn clearance_query(&self, f: u32, corners: &Tri) -> Result<f64, Refusal> {
        // The witness was measured in the screening: the search need not try it again.
        let mut w = None;
        let r = self
            .index
            .clearance_with_witness(corners, self.tol.need, self.tol.cap, &mut w);
        if let Some(w) = w {
            self.witness[f as usize].store(w, Relaxed);
        }
        r.ok_or(Refusal::Margin { face: f })
    }

    /// The first live cage face other than those for which `skip` holds that `tri` at
    /// `corners` meets.
    fn first_met(&self, tri: [u32; 3], corners: &Tri, skip: impl Fn(u32) -> bool) -> Option<u32> {
        let mut met = None;
        self.bvh.visit_overlapping(&tri_aabb(corners), |g| {
            if !self.face_alive[g as usize] || skip(g) {
                return true;
            }
            let gt = self.tris[g as usize];
            if faces_meet_with(tri, corners, gt, &gt.map(|i| self.pos[i as usize])) {
                met = Some(g);
            }
            met.is_none()
        });
        met
    }

    /// Every test of the faces an edit changes (`news`, in place of the sorted faces
    /// `changed`), with `n0` the normal direction each is held to: their new clearance bounds,
    /// or why not.
    fn judge(&self, news: &[NewFace], n0: &[DVec3], changed: &[u32]) -> Result<Vec<f64>, Refusal> {
        // Every face's screening before any face's search: nearly every tightening move is
        // refused, most by one face's witness, and a search for another face before it is
        // wasted (on the Kitten at 250 vertices, 40k searches for 463 moves done).
        let screened = news
            .iter()
            .zip(n0)
            .map(|(nf, &n)| self.screen_face(nf, n))
            .collect::<Result<Vec<_>, _>>()?;
        let bounds = news
            .iter()
            .zip(screened)
            .map(|(nf, s)| s.map_or_else(|| self.clearance_query(nf.face, &nf.corners), Ok))
            .collect::<Result<Vec<_>, _>>()?;
        let skip = |g: u32| changed.binary_search(&g).is_ok();
        for nf in news {
            if let Some(other) = self.first_met(nf.tri, &nf.corners, skip) {
                return Err(Refusal::Meets {
                    face: nf.face,
                    other,
                });
            }
        }
        for (i, a) in news.iter().enumerate() {
            for b in &news[i + 1..] {
                if faces_meet_with(a.tri, &a.corners, b.tri, &b.corners) {
                    return Err(Refusal::Meets {
                        face: a.face,
                        other: b.face,
                    });
                }
            }
        }
        Ok(bounds)
    }

    /// After face `f` changed (a corner moved, was renamed, or the face died): its box in the
    /// hierarchy (empty once dead) and its clearance bound.
    fn refresh_face(&mut self, f: u32, clearance: f64) {
        let f = f as usize;
        self.boxes[f] = if self.face_alive[f] {
            tri_aabb(&self.tris[f].map(|i| self.pos[i as usize]))
        } else {
            Aabb::EMPTY
        };
        self.clearance[f] = clearance;
        self.bvh.update_item(f as u32, &self.slots, &self.boxes);
    }

    /// The faces at `v` as they would be with `v` at `p`.
    fn moved_faces(&self, v: usize, p: DVec3) -> (Vec<NewFace>, Vec<DVec3>) {
        let moved = p.distance(self.pos[v]);
        self.vertex_faces[v]
            .iter()
            .map(|&f| {
                let tri = self.tris[f as usize];
                let old = self.corners(f);
                let corners = tri.map(|i| {
                    if i as usize == v {
                        p
                    } else {
                        self.pos[i as usize]
                    }
                });
                let n0 = (old[1] - old[0]).cross(old[2] - old[0]);
                let nf = NewFace {
                    face: f,
                    tri,
                    corners,
                    old,
                    moved,
                };
                (nf, n0)
            })
            .unzip()
    }

    /// Moves vertex `v` to `p` when the cage stays valid.
    pub(crate) fn try_move(&mut self, v: usize, p: DVec3) -> Result<(), Refusal> {
        let (news, n0) = self.moved_faces(v, p);
        let bounds = self.judge(&news, &n0, &self.vertex_faces[v])?;
        self.pos[v] = p;
        for (nf, b) in news.iter().zip(bounds) {
            self.refresh_face(nf.face, b);
        }
        Ok(())
    }

    /// Moves vertex `v` to the first of `ps` that keeps the cage valid; which one, if any.
    pub(crate) fn try_move_first(&mut self, v: usize, ps: &[DVec3]) -> Option<usize> {
        ps.iter().position(|&p| self.try_move(v, p).is_ok())
    }

    /// The collapse of edge (`u`, `v`) when it keeps a 2-manifold of the same genus and the
    /// valences in bounds.
    pub(crate) fn collapse(&self, u: usize, v: usize) -> Result<Collapse, Refusal> {
        let on_edge: Vec<u32> = self.vertex_faces[u]
            .iter()
            .copied()
            .filter(|&f| self.tris[f as usize].contains(&(v as u32)))
            .collect();
        let &[e0, e1] = on_edge.as_slice() else {
            return Err(Refusal::Link);
        };
        let (nu, nv) = (self.neighbours(u), self.neighbours(v));
        let common = nu.iter().filter(|x| nv.binary_search(x).is_ok()).count();
        if common != 2 {
            return Err(Refusal::Link);
        }
        // A tetrahedron is as far as a closed component can go.
        if nu.len() < 3 || nv.len() < 3 || (nu.len() == 3 && nv.len() == 3) {
            return Err(Refusal::Valence);
        }
        if nu.len() + nv.len() - 4 > MAX_VALENCE {
            return Err(Refusal::Valence);
        }
        let mut changed: Vec<u32> = self.vertex_faces[u].clone();
        changed.extend(self.vertex_faces[v].iter().copied());
        changed.sort_unstable();
        changed.dedup();
        Ok(Collapse {
            u,
            v,
            on_edge: [e0, e1],
            changed,
        })
    }

    /// Face `f`'s indices and corners after collapse `c` to `p`.
    pub(crate) fn collapsed_face(&self, c: &Collapse, f: u32, p: DVec3) -> ([u32; 3], Tri) {
        let t = self.tris[f as usize].map(|i| if i as usize == c.v { c.u as u32 } else { i });
        let corners = t.map(|i| {
            if i as usize == c.u {
                p
            } else {
                self.pos[i as usize]
            }
        });
        (t, corners)
    }

    /// Every test of collapse `c` to `p`: the clearance bounds of the surviving changed faces.
    fn judge_collapse(&self, c: &Collapse, p: DVec3) -> Result<(Vec<NewFace>, Vec<f64>), Refusal> {
        let mut news = Vec::with_capacity(c.changed.len());
        let mut n0 = Vec::with_capacity(c.changed.len());
        for &f in &c.changed {
            let old = self.corners(f);
            if c.on_edge.contains(&f) {
                // It shrinks to a segment; what it sweeps must hold no part of the mesh.
                if self.index.box_holds_representative(&tri_aabb(&old).grow(p)) {
                    return Err(Refusal::Sweeps { face: f });
                }
                continue;
            }
            let (tri, corners) = self.collapsed_face(c, f, p);
            let end = if self.tris[f as usize].contains(&(c.u as u32)) {
                c.u
            } else {
                c.v
            };
            n0.push((old[1] - old[0]).cross(old[2] - old[0]));
            news.push(NewFace {
                face: f,
                tri,
                corners,
                old,
                moved: p.distance(self.pos[end]),
            });
        }
        let bounds = self.judge(&news, &n0, &c.changed)?;
        Ok((news, bounds))
    }

    /// Whether collapse `c` to `p` would keep the cage valid, without doing it.
    #[cfg(test)]
    pub(crate) fn judge_collapse_only(&self, c: &Collapse, p: DVec3) -> Result<(), Refusal> {
        self.judge_collapse(c, p).map(|_| ())
    }

    /// Collapses `c` to `p` when the cage stays valid.
    pub(crate) fn try_collapse(&mut self, c: &Collapse, p: DVec3) -> Result<(), Refusal> {
        let (news, bounds) = self.judge_collapse(c, p)?;
        self.apply_collapse(c, p);
        for &f in &c.on_edge {
            self.refresh_face(f, 0.0);
            self.free_faces.push(f);
        }
        for (nf, b) in news.iter().zip(bounds) {
            self.refresh_face(nf.face, b);
        }
        Ok(())
    }

    fn apply_collapse(&mut self, c: &Collapse, p: DVec3) {
        let (u, v) = (c.u, c.v);
        for &f in &c.on_edge {
            self.face_alive[f as usize] = false;
            for &x in &self.tris[f as usize] {
                self.vertex_faces[x as usize].retain(|&g| g != f);
            }
        }
        for f in std::mem::take(&mut self.vertex_faces[v]) {
            for x in self.tris[f as usize].iter_mut() {
                if *x as usize == v {
                    *x = u as u32;
                }
            }
            self.vertex_faces[u].push(f);
        }
        self.vertex_faces[u].sort_unstable();
        self.vertex_faces[u].dedup();
        self.pos[u] = p;
        self.vertex_alive[v] = false;
        self.alive -= 1;
    }

    /// The flip of edge (`a`, `b`) of face `f`, when it keeps the valences in bounds and makes
    /// no double edge.
    pub(crate) fn flip(&self, f: u32, a: u32, b: u32) -> Result<Flip, Refusal> {
        let g = *self.vertex_faces[a as usize]
            .iter()
            .find(|&&g| g != f && self.tris[g as usize].contains(&b))
            .ok_or(Refusal::Link)?;
        let third = |t: [u32; 3]| t.into_iter().find(|&x| x != a && x != b);
        let (Some(c), Some(d)) = (third(self.tris[f as usize]), third(self.tris[g as usize]))
        else {
            return Err(Refusal::Link);
        };
        if self.neighbours(c as usize).contains(&d) {
            return Err(Refusal::Link);
        }
        if self.vertex_faces[a as usize].len() <= 3
            || self.vertex_faces[b as usize].len() <= 3
            || self.vertex_faces[c as usize].len() >= MAX_VALENCE
            || self.vertex_faces[d as usize].len() >= MAX_VALENCE
        {
            return Err(Refusal::Valence);
        }
        Ok(Flip {
            f,
            g,
            abcd: [a, b, c, d],
        })
    }

    /// Flips `fl` when the cage stays valid. The two new faces are held to the summed normal
    /// of the old two, and their motion is no deformation, so their clearance is measured.
    pub(crate) fn try_flip(&mut self, fl: &Flip) -> Result<(), Refusal> {
        let (of, og) = (self.corners(fl.f), self.corners(fl.g));
        let n0 = (of[1] - of[0]).cross(of[2] - of[0]) + (og[1] - og[0]).cross(og[2] - og[0]);
        // Both new faces lie in the hull of the four corners, inside both old boxes' union.
        let swept = tri_aabb(&of).union(tri_aabb(&og));
        let news: Vec<NewFace> = [fl.f, fl.g]
            .into_iter()
            .zip(fl.new_faces())
            .map(|(face, tri)| NewFace {
                face,
                tri,
                corners: tri.map(|i| self.pos[i as usize]),
                old: if face == fl.f { of } else { og },
                moved: f64::INFINITY,
            })
            .collect();
        if self.index.box_holds_representative(&swept) {
            return Err(Refusal::Sweeps { face: fl.f });
        }
        let mut changed = [fl.f, fl.g];
        changed.sort_unstable();
        let bounds = self.judge(&news, &[n0, n0], &changed)?;
        let [a, b, c, d] = fl.abcd;
        let [nf, ng] = fl.new_faces();
        self.tris[fl.f as usize] = nf;
        self.tris[fl.g as usize] = ng;
        self.vertex_faces[a as usize].retain(|&h| h != fl.g);
        self.vertex_faces[b as usize].retain(|&h| h != fl.f);
        for (v, h) in [(c, fl.g), (d, fl.f)] {
            let vf = &mut self.vertex_faces[v as usize];
            vf.push(h);
            vf.sort_unstable();
        }
        for (nf, bound) in news.iter().zip(bounds) {
            self.refresh_face(nf.face, bound);
        }
        Ok(())
    }

    /// Splits edge (`a`, `b`), of face `f` where `b` follows `a`, at its midpoint: a new vertex
    /// (returned) and two new faces. The surface does not move, so the cage stays valid as long
    /// as no new face is a sliver and no valence passes the bound; each new face inherits the
    /// clearance bound of the face it is part of.
    pub(crate) fn try_split(&mut self, f: u32, a: u32, b: u32) -> Result<u32, Refusal> {
        let ft = self.tris[f as usize];
        let k = (0..3)
            .find(|&k| ft[k] == a && ft[(k + 1) % 3] == b)
            .ok_or(Refusal::Link)?;
        let c = ft[(k + 2) % 3];
        let g = *self.vertex_faces[a as usize]
            .iter()
            .find(|&&g| g != f && self.tris[g as usize].contains(&b))
            .ok_or(Refusal::Link)?;
        let d = self.tris[g as usize]
            .into_iter()
            .find(|&x| x != a && x != b)
            .ok_or(Refusal::Link)?;
        if self.vertex_faces[c as usize].len() >= MAX_VALENCE
            || self.vertex_faces[d as usize].len() >= MAX_VALENCE
        {
            return Err(Refusal::Valence);
        }
        let m = self.pos.len() as u32;
        let pm = (self.pos[a as usize] + self.pos[b as usize]) * 0.5;
        // f = (a, b, c) becomes (a, m, c) and (m, b, c); g = (b, a, d) becomes (b, m, d) and
        // (m, a, d).
        let parts = [
            (f, [a, m, c], f),
            (g, [b, m, d], g),
            (u32::MAX, [m, b, c], f),
            (u32::MAX, [m, a, d], g),
        ];
        for &(_, tri, parent) in &parts {
            let old = self.corners(parent);
            let corners = tri.map(|i| if i == m { pm } else { self.pos[i as usize] });
            let n0 = (old[1] - old[0]).cross(old[2] - old[0]);
            if !not_flipped_nor_sliver(&corners, n0, self.tol.sliver) {
                return Err(Refusal::Sliver { face: parent });
            }
        }
        self.pos.push(pm);
        self.vertex_alive.push(true);
        self.vertex_faces.push(Vec::new());
        self.alive += 1;
        let bounds = [f, g].map(|h| self.clearance[h as usize]);
        let grown = self.free_faces.len() < 2;
        while self.free_faces.len() < 2 {
            self.free_faces.push(self.tris.len() as u32);
            self.tris.push([m; 3]);
            self.face_alive.push(false);
            self.boxes.push(Aabb::EMPTY);
            self.clearance.push(0.0);
            self.witness.push(AtomicU32::new(u32::MAX));
        }
        if grown {
            // New faces need slots: a new hierarchy (no edit kills a face without freeing one,
            // so this happens only before the first collapse).
            self.bvh = Bvh::build(&self.boxes);
            self.slots = self.bvh.leaf_slots();
        }
        for (k, (slot, tri, parent)) in parts.into_iter().enumerate() {
            let h = if slot == u32::MAX {
                self.nearest_free_face(self.boxes[parent as usize].center())
            } else {
                slot
            };
            for &x in &self.tris[h as usize] {
                if self.face_alive[h as usize] {
                    self.vertex_faces[x as usize].retain(|&y| y != h);
                }
            }
            self.tris[h as usize] = tri;
            self.face_alive[h as usize] = true;
            for x in tri {
                let vf = &mut self.vertex_faces[x as usize];
                vf.push(h);
                vf.sort_unstable();
                vf.dedup();
            }
            self.refresh_face(h, bounds[k % 2]);
        }
        Ok(m)
    }

    /// Takes the dead face whose last box was nearest `p` off the free list: its slot in the
    /// hierarchy is in the right region, so the boxes above it grow little.
    fn nearest_free_face(&mut self, p: DVec3) -> u32 {
        let tris = &self.tris;
        let pos = &self.pos;
        let k = (0..self.free_faces.len())
            .min_by(|&i, &j| {
                let d = |k: usize| {
                    let t = tris[self.free_faces[k] as usize];
                    (pos[t[0] as usize] - p).length_squared()
                };
                d(i).total_cmp(&d(j))
            })
            .unwrap_or(0);
        self.free_faces.swap_remove(k)
    }

    /// Moves every vertex `v` with `moving[v]` toward `target[v]` at once. The faces they
    /// change are tested together, in parallel (pairs of changed faces at their new
    /// positions, each pair once); the vertices of a failing face have their steps halved, up
    /// to [`JOINT_HALVINGS`] times and then dropped (at once after [`JOINT_ROUNDS`] rounds), and
    /// the rounds repeat over the faces that changed until every one passes.
    pub(crate) fn move_jointly(&mut self, target: &[DVec3], moving: &[bool]) -> JointMove {
        let old = self.pos.clone();
        let mut new = old.clone();
        let mut moving = moving.to_vec();
        for v in 0..new.len() {
            if moving[v] {
                new[v] = target[v];
            }
        }
        let mut halvings = vec![0u8; new.len()];
        let mut stats = JointMove::default();
        let mut pending = self.clearance.clone();
        let mut dirty: Vec<u32> = (0..new.len() as u32)
            .filter(|&v| moving[v as usize])
            .collect();
        let mut rounds = 0;
        let mut in_round = vec![false; self.tris.len()];
        while !dirty.is_empty() {
            rounds += 1;
            self.pos.copy_from_slice(&new);
            let failed = self.joint_round(&old, &dirty, &mut pending, &mut in_round);
            let mut blame: Vec<u32> = failed
                .iter()
                .flat_map(|&f| self.tris[f as usize])
                .filter(|&v| moving[v as usize])
                .collect();
            blame.sort_unstable();
            blame.dedup();
            for &v in &blame {
                let v = v as usize;
                if halvings[v] == 0 {
                    stats.halved += 1;
                }
                halvings[v] += 1;
                if halvings[v] > JOINT_HALVINGS || rounds > JOINT_ROUNDS {
                    new[v] = old[v];
                    moving[v] = false;
                    stats.dropped += 1;
                } else {
                    new[v] = old[v] + (new[v] - old[v]) * 0.5;
                }
            }
            dirty = blame;
        }
        self.pos.copy_from_slice(&new);
        self.refit();
        self.clearance = pending;
        stats.max_move = old
            .iter()
            .zip(&new)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        stats
    }

    /// Every face's box at the present positions, and the hierarchy refitted to them.
    fn refit(&mut self) {
        let boxes: Vec<Aabb> = (0..self.tris.len())
            .into_par_iter()
            .map(|f| {
                if self.face_alive[f] {
                    tri_aabb(&self.corners(f as u32))
                } else {
                    Aabb::EMPTY
                }
            })
            .collect();
        self.boxes = boxes;
        self.bvh.refit(&self.boxes);
    }

    /// One round of [`GuardedCage::move_jointly`], the positions already moved (from `old`):
    /// tests every face at a vertex of `dirty` and records the bounds of those that pass in
    /// `pending`; the faces that failed.
    fn joint_round(
        &mut self,
        old: &[DVec3],
        dirty: &[u32],
        pending: &mut [f64],
        in_round: &mut [bool],
    ) -> Vec<u32> {
        let mut faces: Vec<u32> = dirty
            .iter()
            .flat_map(|&v| self.vertex_faces[v as usize].iter().copied())
            .collect();
        faces.sort_unstable();
        faces.dedup();
        self.refit();
        for &f in &faces {
            in_round[f as usize] = true;
        }
        let this = &*self;
        let marks: &[bool] = in_round;
        // Pairs first, each once: a pair of two changed faces is tested by the one with the
        // smaller index. Every pair with a changed face is tested whatever else fails, so
        // after the last round every pair has been seen at its final positions.
        let met: Vec<u32> = faces
            .par_iter()
            .flat_map_iter(|&f| this.faces_met(f, |g| marks[g as usize] && g < f))
            .collect();
        let mut bad = vec![false; faces.len()];
        for &f in &met {
            if let Ok(k) = faces.binary_search(&f) {
                bad[k] = true;
            }
        }
        let alone: Vec<Option<f64>> = faces
            .par_iter()
            .zip(&bad)
            .map(|(&f, &bad)| {
                if bad {
                    return None;
                }
                let corners = this.corners(f);
                let before = this.tris[f as usize].map(|i| old[i as usize]);
                if corners == before {
                    return Some(this.clearance[f as usize]);
                }
                let moved = (0..3)
                    .map(|k| corners[k].distance(before[k]))
                    .fold(0.0, f64::max);
                let n0 = (before[1] - before[0]).cross(before[2] - before[0]);
                let nf = NewFace {
                    face: f,
                    tri: this.tris[f as usize],
                    corners,
                    old: before,
                    moved,
                };
                this.face_alone(&nf, n0).ok()
            })
            .collect();
        for &f in &faces {
            in_round[f as usize] = false;
        }
        let mut failed: Vec<u32> = met;
        for (&f, r) in faces.iter().zip(alone) {
            match r {
                Some(c) => pending[f as usize] = c,
                None => {
                    // Valid at the old position, where a face without a moving corner stays.
                    pending[f as usize] = self.clearance[f as usize];
                    failed.push(f);
                }
            }
        }
        failed
    }

    /// Face `f` and each live face it meets (both, for every pair), leaving out the faces
    /// for which `skip` holds.
    fn faces_met(&self, f: u32, skip: impl Fn(u32) -> bool) -> Vec<u32> {
        let tri = self.tris[f as usize];
        let corners = self.corners(f);
        let bf = tri_aabb(&corners);
        let mut hits = Vec::new();
        self.bvh.visit_overlapping(&bf, |g| {
            if g == f || !self.face_alive[g as usize] || skip(g) {
                return true;
            }
            let gt = self.tris[g as usize];
            let gc = gt.map(|i| self.pos[i as usize]);
            if tri_aabb(&gc).overlaps(&bf) && faces_meet_with(tri, &corners, gt, &gc) {
                hits.push(f);
                hits.push(g);
            }
            true
        });
        hits
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TriMesh;

    /// The octahedron of radius `r` about the origin, outward.
    fn octahedron(r: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let m = crate::mesh::tests::octahedron();
        let p = m.positions.iter().map(|&q| DVec3::from(q) * r).collect();
        (p, m.triangles)
    }

    impl GuardedCage<'_> {
        /// `try_move` on a copy.
        fn clone_move(&self, v: usize, p: DVec3) -> Result<(), Refusal> {
            let (news, n0) = self.moved_faces(v, p);
            self.judge(&news, &n0, &self.vertex_faces[v]).map(|_| ())
        }
    }

    /// The octahedron of radius 1 centred 1.5 below the origin: low in the cage of
    /// `octahedron(3.0)`, whose top vertex's faces stand clear of it.
    fn low_mesh() -> TriMesh {
        let (mp, mt) = octahedron(1.0);
        TriMesh::new(
            mp.iter()
                .map(|p| (*p - DVec3::Z * 1.5).to_array())
                .collect(),
            mt,
        )
    }

    fn volume(cage: &GuardedCage) -> f64 {
        let (p, t) = cage.compact();
        t.iter()
            .map(|t| p[t[0] as usize].dot(p[t[1] as usize].cross(p[t[2] as usize])))
            .sum::<f64>()
            / 6.0
    }

    /// A copy is a cage of its own: after edits on both, each judges moves as a cage built
    /// afresh at its own positions does (its bounds, witnesses and hierarchy are its own and
    /// current), and the original keeps its positions (the reshaping tries each round on a
    /// copy and drops it).
    #[test]
    fn a_copy_edits_apart_from_its_original() {
        // The top vertex's faces sweep none of the mesh.
        let mesh = low_mesh();
        let index = MeshIndex::new(&mesh);
        let (cp, ct) = octahedron(3.0);
        let tol = Tolerances::new(0.1, 1.0);
        let mut cage = GuardedCage::new(&cp, &ct, &index, tol);
        // Edited before the copy: the copy starts from bounds an edit left, not fresh ones.
        assert!(cage.try_move(4, DVec3::Z * 3.5).is_ok());
        let mut copy = cage.clone();
        assert!(copy.try_move(4, DVec3::Z * 1.0).is_ok());
        assert!(copy.try_move(4, DVec3::Z * 1.2).is_ok());
        assert_eq!(cage.positions()[4], DVec3::Z * 3.5);
        assert!(volume(&copy) < volume(&cage));
        let zs = [3.5, 2.0, 1.0, 0.3, -0.45, -2.0];
        for (c, which) in [(&cage, "original"), (&copy, "copy")] {
            let (p, t) = c.compact();
            let fresh = GuardedCage::new(&p, &t, &index, tol);
            let judged = zs.map(|z| c.clone_move(4, DVec3::Z * z));
            assert_eq!(
                judged,
                zs.map(|z| fresh.clone_move(4, DVec3::Z * z)),
                "{which}"
            );
            assert!(
                judged[0].is_ok() && judged[5].is_err(),
                "{which}: {judged:?}"
            );
        }
    }

    /// Each edit is judged by the exact tests and refused with its reason: a move through the
    /// mesh sweeps it, a move to within the margin is refused for the margin, a collapse of
    /// two vertices without an edge breaks the link; the edits that keep the cage valid are
    /// done, and the independent checker agrees with the result.
    #[test]
    fn edits_are_judged_and_refusals_say_why() {
        // The mesh sits low in the cage, 0.29 from its lower faces.
        let mesh = low_mesh();
        let index = MeshIndex::new(&mesh);
        let (cp, ct) = octahedron(3.0);
        let margin = 0.1;
        let mut cage = GuardedCage::new(&cp, &ct, &index, Tolerances::new(margin, 1.0));
        // The top vertex through the mesh to below it.
        assert!(matches!(
            cage.try_move(4, DVec3::Z * -2.0),
            Err(Refusal::Sweeps { .. } | Refusal::Sliver { .. })
        ));
        // With a margin of 0.2, the top vertex down to -0.4: its faces come within 0.1 of the
        // mesh's top at z = -0.5, and the box they sweep (z from -0.4 up) holds none of it.
        let strict = GuardedCage::new(&cp, &ct, &index, Tolerances::new(0.2, 1.0));
        let r = strict.clone_move(4, DVec3::Z * -0.4);
        assert!(matches!(r, Err(Refusal::Margin { .. })), "{r:?}");
        assert_eq!(cage.positions()[4], DVec3::Z * 3.0);
        assert!(cage.try_move(4, DVec3::Z * 3.5).is_ok());
        assert_eq!(cage.positions()[4], DVec3::Z * 3.5);
        // Opposite vertices share no edge.
        assert_eq!(cage.collapse(4, 5).unwrap_err(), Refusal::Link);
        // Every collapse here moves a face whose box holds part of the mesh.
        let c = cage.collapse(0, 4).unwrap();
        let r = cage.try_collapse(&c, DVec3::new(2.0, 0.0, 2.0));
        assert!(matches!(r, Err(Refusal::Sweeps { .. })), "{r:?}");
        assert_eq!(cage.alive(), 6);
        // A split leaves the surface where it was and adds a vertex and two faces.
        let f = cage.faces_at(4)[0];
        let mid = volume(&cage);
        let t = cage.triangles()[f as usize];
        let m = cage.try_split(f, t[0], t[1]).unwrap();
        assert_eq!(cage.alive(), 7);
        assert!((volume(&cage) - mid).abs() <= 1e-12 * mid);
        assert_eq!(cage.faces_at(m as usize).len(), 4);
        assert_eq!(cage.compact().1.len(), 10);
        // The new faces are in the hierarchy: the new vertex cannot move through the old faces.
        let r = cage.try_move(m as usize, DVec3::new(0.0, 0.0, -3.5));
        assert!(r.is_err());
        let (p, t) = cage.compact();
        let out = TriMesh::new(p.iter().map(|p| p.to_array()).collect(), t);
        let r = crate::check(
            &mesh,
            &out,
            &crate::CheckOptions::default().with_margin(margin),
        );
        assert!(r.valid, "{:?}", r.failures);
    }
}
