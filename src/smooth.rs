//! Constrained mean-curvature smoothing of a valid cage (paper section 3.4, made exact).
//!
//! In: a valid cage (closed, outward, embedded, at least the margin from the mesh, every part of
//! the mesh inside) and the mesh's [`MeshIndex`]. Out: the same cage with vertices moved by a
//! curvature flow, still valid. Each iteration proposes for every vertex a step along the
//! cotangent Laplacian (the discrete mean-curvature normal of Desbrun et al. 1999, normalised by
//! its weights so the step is scale-free), then keeps only what is provably safe. A changed face
//! is accepted when it is not degenerate and not flipped, stays the margin away from every mesh
//! face, meets no other cage face, and the box of its old and new positions holds no
//! representative point of the mesh. Those conditions keep the cage valid: the straight-line
//! motion from the old cage to the new one sweeps only through those boxes, so the winding
//! number of each representative point, and hence of its whole connected part (which meets
//! neither cage), stays 1. Vertices of a rejected face have their step halved, and after a few
//! halvings dropped; rounds repeat over the faces that changed until every face is accepted.
//! This replaces the paper's tri-value gradient bending (eq. 6), which only watches the vertices.

use crate::geom::bvh::{Aabb, Bvh};
use crate::geom::predicates::faces_meet_with;
use crate::geom::predicates::{not_flipped_nor_sliver, tri_aabb, Tri};
use crate::mesh::MeshIndex;
use glam::DVec3;
use rayon::prelude::*;

/// Options of [`smooth`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct SmoothOptions {
    /// Iterations of the flow. Default value: 20.
    pub iterations: usize,
    /// Step as a fraction of the normalised Laplacian (the paper's `mu dt`), in (0, 1].
    /// Default value: 0.5.
    pub step: f64,
    /// Smallest gap to the mesh, absolute; positive. Set by [`SmoothOptions::for_voxel`] to
    /// the margin fraction times the voxel edge.
    pub margin: f64,
    /// Stop when no vertex moves farther than this, absolute. Set by
    /// [`SmoothOptions::for_voxel`] to 1e-4 voxel edges.
    pub tolerance: f64,
    /// How far beyond twice the margin the distance queries look, absolute; larger values
    /// make fewer but slower queries. Set by [`SmoothOptions::for_voxel`] to one voxel edge.
    pub clearance_cap: f64,
}

impl SmoothOptions {
    /// The options for a cage on a grid of voxel edge `voxel`, keeping `margin` voxel edges from
    /// the mesh (the pipeline's `CageOptions::margin`); 20 iterations of step 0.5.
    pub fn for_voxel(voxel: f64, margin: f64) -> SmoothOptions {
        SmoothOptions {
            iterations: 20,
            step: 0.5,
            margin: margin * voxel,
            tolerance: 1e-4 * voxel,
            clearance_cap: voxel,
        }
    }

    /// With `n` iterations (0 keeps the voxel surface).
    pub fn with_iterations(mut self, n: usize) -> Self {
        self.iterations = n;
        self
    }

    /// With a step in (0, 1].
    pub fn with_step(mut self, step: f64) -> Self {
        self.step = step;
        self
    }
}

/// What the smoothing did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
#[non_exhaustive]
pub struct SmoothStats {
    /// Iterations run.
    pub iterations: usize,
    /// Vertex steps proposed, over all iterations.
    pub proposed: usize,
    /// Vertex steps dropped as unsafe.
    pub dropped: usize,
    /// Vertex steps halved at least once.
    pub halved: usize,
    /// Largest vertex move in the last iteration.
    pub last_max_move: f64,
}

/// Vertex-to-face table of a triangle mesh.
struct Incidence {
    start: Vec<u32>,
    faces: Vec<u32>,
}

impl Incidence {
    fn new(nv: usize, tris: &[[u32; 3]]) -> Incidence {
        let (start, faces) = crate::mesh::vertex_faces_of(nv, tris);
        Incidence { start, faces }
    }

    fn of(&self, v: usize) -> &[u32] {
        &self.faces[self.start[v] as usize..self.start[v + 1] as usize]
    }
}

/// Smooths the cage in place; `positions` and `triangles` are the cage (world coordinates).
pub fn smooth(
    positions: &mut [DVec3],
    triangles: &[[u32; 3]],
    index: &MeshIndex,
    opts: &SmoothOptions,
) -> SmoothStats {
    let mut smoother = Smoother::new(positions, triangles, index, opts);
    for _ in 0..opts.iterations {
        match smoother.iteration(positions) {
            None => break,
            Some(max_move) => {
                if max_move <= opts.tolerance {
                    break;
                }
            }
        }
    }
    smoother.stats
}

/// The boxes of the cage faces at positions `p`, in face order.
fn face_boxes(p: &[DVec3], triangles: &[[u32; 3]]) -> Vec<Aabb> {
    (0..triangles.len())
        .into_par_iter()
        .map(|t| tri_aabb(&corners(p, triangles, t)))
        .collect()
}

/// The corners of cage face `t` at positions `p`.
fn corners(p: &[DVec3], triangles: &[[u32; 3]], t: usize) -> Tri {
    triangles[t].map(|i| p[i as usize])
}

/// The state the smoothing keeps across its iterations and rounds.
struct Smoother<'a> {
    triangles: &'a [[u32; 3]],
    index: &'a MeshIndex,
    opts: &'a SmoothOptions,
    inc: Incidence,
    cage_bvh: Bvh,
    /// A lower bound of each face's distance to the mesh. A face that moved by at most d keeps
    /// at least (clearance - d), so most steps need no query at all; the bound is refreshed by
    /// an exact query when it runs low. Queries look no farther than `opts.clearance_cap`.
    clearance: Vec<f64>,
    /// The bounds at the positions of the iteration under way, adopted when it ends.
    pending: Vec<f64>,
    /// Per face, the mesh face that came nearest in its last exact test (u32::MAX for none).
    witness: Vec<u32>,
    /// Round stamps: which faces changed in a round, and which of them meet another face.
    in_round: Vec<u32>,
    bad_round: Vec<u32>,
    rounds_total: u32,
    stats: SmoothStats,
}

/// One iteration's proposed steps: the positions before and after, which vertices still
/// move, and how often each step was halved.
struct Proposal {
    old: Vec<DVec3>,
    new: Vec<DVec3>,
    moving: Vec<bool>,
    halvings: Vec<u8>,
}

impl<'a> Smoother<'a> {
    /// The cage's incidence, face hierarchy and clearance bounds at its starting positions.
    fn new(
        positions: &[DVec3],
        triangles: &'a [[u32; 3]],
        index: &'a MeshIndex,
        opts: &'a SmoothOptions,
    ) -> Smoother<'a> {
        let inc = Incidence::new(positions.len(), triangles);
        let cage_bvh = Bvh::build(&face_boxes(positions, triangles));
        let cap = opts.clearance_cap;
        let need = opts.margin * (1.0 + 1e-9);
        let clearance: Vec<f64> = (0..triangles.len())
            .into_par_iter()
            .map(|t| {
                index
                    .clearance(&corners(positions, triangles, t), need, cap)
                    .unwrap_or(0.0)
            })
            .collect();
        let pending = clearance.clone();
        Smoother {
            triangles,
            index,
            opts,
            inc,
            cage_bvh,
            clearance,
            pending,
            witness: vec![u32::MAX; triangles.len()],
            in_round: vec![u32::MAX; triangles.len()],
            bad_round: vec![u32::MAX; triangles.len()],
            rounds_total: 0,
            stats: SmoothStats::default(),
        }
    }

    /// One iteration of the flow: proposes the steps, then cuts back the unsafe ones round by
    /// round until every changed face is accepted, and moves `positions`. The largest vertex
    /// move, or `None` when no vertex had a step worth taking.
    fn iteration(&mut self, positions: &mut [DVec3]) -> Option<f64> {
        let mut prop = self.propose(positions);
        self.stats.proposed += prop.moving.iter().filter(|&&m| m).count();
        let nv = positions.len() as u32;
        let mut dirty_vertices: Vec<u32> = (0..nv).filter(|&v| prop.moving[v as usize]).collect();
        if dirty_vertices.is_empty() {
            return None;
        }
        self.stats.iterations += 1;
        let mut rounds = 0;
        while !dirty_vertices.is_empty() {
            rounds += 1;
            let blame = self.round(&prop, &dirty_vertices);
            // Past a few rounds, stop halving and drop steps outright so the loop ends fast.
            self.cut_back(&mut prop, &blame, rounds > 6);
            dirty_vertices = blame;
        }
        let max_move = prop
            .old
            .iter()
            .zip(&prop.new)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        positions.copy_from_slice(&prop.new);
        self.clearance.copy_from_slice(&self.pending);
        self.stats.last_max_move = max_move;
        Some(max_move)
    }

    /// The Laplacian step of every vertex from `positions`, and which of them are worth taking.
    fn propose(&self, positions: &[DVec3]) -> Proposal {
        let nv = positions.len();
        let old: Vec<DVec3> = positions.to_vec();
        let step: Vec<DVec3> = (0..nv)
            .into_par_iter()
            .map(|v| laplacian(&old, self.triangles, self.inc.of(v), v as u32) * self.opts.step)
            .collect();
        let new: Vec<DVec3> = old.iter().zip(&step).map(|(p, s)| *p + *s).collect();
        let moving: Vec<bool> = step
            .iter()
            .map(|s| s.length() > self.opts.tolerance.max(0.0) && s.length() > 0.0)
            .collect();
        Proposal {
            old,
            new,
            moving,
            halvings: vec![0u8; nv],
        }
    }

    /// One round: tests every face at a vertex of `dirty_vertices` at its proposed position and
    /// records the new clearance bounds. The moving vertices of the faces that failed, sorted.
    fn round(&mut self, prop: &Proposal, dirty_vertices: &[u32]) -> Vec<u32> {
        let mut dirty_faces: Vec<u32> = dirty_vertices
            .iter()
            .flat_map(|&v| self.inc.of(v as usize).iter().copied())
            .collect();
        dirty_faces.sort_unstable();
        dirty_faces.dedup();
        let boxes = face_boxes(&prop.new, self.triangles);
        self.cage_bvh.refit(&boxes);
        let stamp = self.rounds_total;
        self.rounds_total += 1;
        for &t in &dirty_faces {
            self.in_round[t as usize] = stamp;
        }
        let ctx = FaceCheck {
            old: &prop.old,
            new: &prop.new,
            tris: self.triangles,
            cage_bvh: &self.cage_bvh,
            index: self.index,
            margin: self.opts.margin,
            cap: self.opts.clearance_cap,
        };
        // Pairs first, each once: a pair of two changed faces is tested by the one with
        // the smaller index. Every pair with a changed face is tested whatever else fails,
        // so after the last round every pair has been seen at its final positions.
        let in_round = &self.in_round;
        let meets: Vec<[u32; 2]> = dirty_faces
            .par_iter()
            .flat_map_iter(|&t| ctx.pairs_meeting(t, |u| in_round[u as usize] == stamp))
            .collect();
        for &[t, u] in &meets {
            for f in [t, u] {
                self.bad_round[f as usize] = stamp;
                // Valid at the old position, where a face without a moving corner stays.
                self.pending[f as usize] = self.clearance[f as usize];
            }
        }
        let (bad_round, clearance, witness) = (&self.bad_round, &self.clearance, &self.witness);
        let results: Vec<(u32, Result<f64, ()>, u32)> = dirty_faces
            .par_iter()
            .filter(|&&t| bad_round[t as usize] != stamp)
            .map(|&t| {
                let mut w = Some(witness[t as usize]).filter(|&w| w != u32::MAX);
                let r = ctx.face_ok(t as usize, clearance[t as usize], &mut w);
                (t, r, w.unwrap_or(u32::MAX))
            })
            .collect();
        let failed = self.record(results);
        let mut blame: Vec<u32> = failed
            .iter()
            .chain(meets.iter().flatten())
            .flat_map(|&t| self.triangles[t as usize])
            .filter(|&v| prop.moving[v as usize])
            .collect();
        blame.sort_unstable();
        blame.dedup();
        blame
    }

    /// Keeps the witnesses and bounds of the face tests; the faces that failed, in order.
    fn record(&mut self, results: Vec<(u32, Result<f64, ()>, u32)>) -> Vec<u32> {
        let mut failed: Vec<u32> = Vec::new();
        for (t, r, w) in results {
            self.witness[t as usize] = w;
            match r {
                Ok(c) => self.pending[t as usize] = c,
                Err(()) => {
                    self.pending[t as usize] = self.clearance[t as usize];
                    failed.push(t);
                }
            }
        }
        failed
    }

    /// Halves the steps of the `blame`d vertices, or drops them after a few halvings (or at
    /// once with `drop_now`).
    fn cut_back(&mut self, prop: &mut Proposal, blame: &[u32], drop_now: bool) {
        for &v in blame {
            let v = v as usize;
            if prop.halvings[v] == 0 {
                self.stats.halved += 1;
            }
            prop.halvings[v] += 1;
            if prop.halvings[v] > 3 || drop_now {
                prop.new[v] = prop.old[v];
                prop.moving[v] = false;
                self.stats.dropped += 1;
            } else {
                prop.new[v] = prop.old[v] + (prop.new[v] - prop.old[v]) * 0.5;
            }
        }
    }
}

/// The normalised cotangent Laplacian at `v`: the weighted mean of its neighbours minus `v`,
/// with weights `cot alpha + cot beta` clamped to be non-negative (uniform when they vanish).
fn laplacian(p: &[DVec3], tris: &[[u32; 3]], faces: &[u32], v: u32) -> DVec3 {
    let (mut num, mut den) = (DVec3::ZERO, 0.0);
    let (mut unum, mut uden) = (DVec3::ZERO, 0.0);
    let pv = p[v as usize];
    for &f in faces {
        let t = tris[f as usize];
        let k = t.iter().position(|&x| x == v).unwrap_or(0);
        let (a, b) = (p[t[(k + 1) % 3] as usize], p[t[(k + 2) % 3] as usize]);
        // The angle at b faces edge (v, a); the angle at a faces edge (v, b).
        let cot_b = cot(pv - b, a - b).clamp(0.0, 10.0);
        let cot_a = cot(pv - a, b - a).clamp(0.0, 10.0);
        num += (a - pv) * cot_b + (b - pv) * cot_a;
        den += cot_a + cot_b;
        unum += (a - pv) + (b - pv);
        uden += 2.0;
    }
    if den > 1e-9 * uden {
        num / den
    } else if uden > 0.0 {
        unum / uden
    } else {
        DVec3::ZERO
    }
}

#[inline]
fn cot(u: DVec3, w: DVec3) -> f64 {
    let c = u.cross(w).length();
    if c > 0.0 {
        u.dot(w) / c
    } else {
        0.0
    }
}

/// What a face check reads.
struct FaceCheck<'a> {
    old: &'a [DVec3],
    new: &'a [DVec3],
    tris: &'a [[u32; 3]],
    cage_bvh: &'a Bvh,
    index: &'a MeshIndex,
    margin: f64,
    cap: f64,
}

impl FaceCheck<'_> {
    /// Whether face `t` at its new position is safe apart from the other cage faces, given a
    /// lower bound `clearance` of its distance to the mesh at its old position. On success, a
    /// lower bound at the new position. `witness` is the mesh face that came nearest to it
    /// before, tried first, and updated.
    fn face_ok(&self, t: usize, clearance: f64, witness: &mut Option<u32>) -> Result<f64, ()> {
        let f = self.tris[t];
        let a: Tri = f.map(|i| self.new[i as usize]);
        let a0: Tri = f.map(|i| self.old[i as usize]);
        if a == a0 {
            return Ok(clearance);
        }
        // Not flipped, and no sliver (an angle of about 1e-4 radians).
        let n0 = (a0[1] - a0[0]).cross(a0[2] - a0[0]);
        if !not_flipped_nor_sliver(&a, n0, 1e-4) {
            return Err(());
        }
        let swept = tri_aabb(&a).union(tri_aabb(&a0));
        if self.index.box_holds_representative(&swept) {
            return Err(());
        }
        // Every point of the face moved by at most the largest corner move.
        let moved = (0..3).map(|i| a[i].distance(a0[i])).fold(0.0, f64::max);
        // The small factor keeps the accepted gap strictly above the margin whatever the
        // rounding of the distance sums: the final check then agrees.
        let need = self.margin * (1.0 + 1e-9);
        let bound = clearance - moved;
        if bound >= need {
            return Ok(bound);
        }
        self.index
            .clearance_with_witness(&a, need, self.cap, witness)
            .ok_or(())
    }

    /// The pairs `[t, u]` of face `t` with the cage faces it meets at the new positions,
    /// leaving out the faces `u < t` for which `changed(u)` holds (they test the pair).
    fn pairs_meeting(&self, t: u32, changed: impl Fn(u32) -> bool) -> Vec<[u32; 2]> {
        let f = self.tris[t as usize];
        let a: Tri = f.map(|i| self.new[i as usize]);
        let ba = tri_aabb(&a);
        let mut hits = Vec::new();
        self.cage_bvh.visit_overlapping(&ba, |u| {
            if u == t || (u < t && changed(u)) {
                return true;
            }
            let g = self.tris[u as usize];
            let b: Tri = g.map(|i| self.new[i as usize]);
            if tri_aabb(&b).overlaps(&ba) && faces_meet_with(f, &a, g, &b) {
                hits.push([t, u]);
            }
            true
        });
        hits
    }
}
