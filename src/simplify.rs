//! Enclosure-preserving simplification to an exact vertex count (`docs/METHOD.md`, section 8).
//!
//! In: a valid cage (closed, outward, embedded, the margin away from the mesh, holding every part
//! of it), the mesh's [`MeshIndex`] and a list of target vertex counts (and, from the pipeline,
//! the mesh's enclosed volume when it has one). Out: the cage simplified by
//! edge collapses to each target in turn and tightened there, every intermediate cage valid.
//! This module is policy only: which edit to try next. Whether an edit keeps the cage valid is
//! decided by the guarded cage (`guard.rs`), which owns the connectivity, the cage hierarchy,
//! the clearance bounds and the tolerances, and refuses an edit with its reason.
//!
//! Edges are taken in the order of the quadric error of Garland and Heckbert (SIGGRAPH 1997,
//! doi:10.1145/258734.258849) at the best of a few candidate positions (the quadric optimum, the
//! midpoint, either end, and the optimum pushed outward), plus a term for how much farther from the
//! mesh the new faces' centroids stand (weighted by their longest edge squared), evaluated lazily
//! when an edge comes first since the quadric key bounds the cost from below. A collapse is tried
//! only when every changed face stays within a reach of the mesh (at its centroid, its new edges'
//! midpoints and the new vertex; the reach starts at about a voxel and grows by 2% whenever
//! nothing else collapses, so the cage does not web across holes and between limbs early). The
//! link condition keeps the surface a 2-manifold of the same genus, as in progressive hulls
//! (Sander et al. 2000) and Nested Cages (Sacht et al. 2015, doi:10.1145/2816795.2818093), which
//! collapse under similar constraints.
//!
//! At each target the cage is polished. Tightening: every vertex moves by the longest valid step
//! toward its closest point on the mesh, against its normal (the steepest descent of the volume)
//! or slanted in a cone around it (which slides along a face already at the margin), and edges are
//! flipped where that lowers the volume, in passes until nothing changes. Relaxation: a few rounds
//! of tangential smoothing (each vertex toward its neighbours' centroid in its tangent plane)
//! and of flips between nearly coplanar faces that raise their smallest angle, evening out the
//! triangles, each followed by the tightening again. Joint descent: a quadratic
//! program moves every vertex at once down the volume's gradient, within a trust radius, under
//! linear constraints that keep each face off the mesh points nearest to it (solved by
//! Hildreth's method), and the steps are applied one vertex at a time; single-vertex moves stop
//! as soon as every face around a vertex touches, where a joint step still turns faces about
//! their contacts. Shape rounds: relaxation and tightening again, now refusing the flips that
//! make a triangle under 10 degrees, since the descent leaves long triangles behind.
//! Refinement: the collapse order never looks at the farthest distance from the mesh, which is
//! what the Hausdorff distance measures, so last come rounds that split an edge
//! of the face farthest from the mesh, pull the new vertex in, and collapse the cheapest edge
//! elsewhere with the reach set to the farthest distance so far (so no collapse puts a point
//! farther out). Of the cages it passes through, the one kept has the least product of its
//! farthest distance and its volume above the mesh's, each relative to the first cage's
//! (`refinement_score`); the least farthest distance when the mesh's volume is not known.
//! Last, up to two rounds of relaxation, flips that widen triangles (between faces up to 60
//! degrees apart) and tightening, each kept only if the volume, the farthest distance and the
//! triangle shapes are all no worse (`reshaped`).

use crate::geom::bvh::Aabb;
use crate::geom::predicates::{closest_point_triangle, smallest_angle, tri_aabb, Tri};
use crate::geom::shape::TriangleShape;
use crate::guard::{Collapse, Flip, GuardedCage, Refusal, Tolerances};
use crate::mesh::MeshIndex;
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use std::cell::Cell;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Instant;

/// What the simplification did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
#[non_exhaustive]
pub struct SimplifyStats {
    /// Collapses done.
    pub collapses: usize,
    /// Candidate collapses refused because they would break validity or the manifold.
    pub refused: usize,
    /// Vertices at the end.
    pub vertices: usize,
    /// Vertex moves toward the mesh done by the tightening at the targets.
    pub moves: usize,
    /// Where the time went, summed over the targets.
    pub seconds: SimplifySeconds,
}

/// Wall seconds of the simplification's phases (see the module documentation), summed over
/// the targets: what the pipeline bench and the report show as where the time goes. The setup
/// before the first target (the guarded cage's hierarchy and clearance bounds, the queue) is
/// in none of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
#[non_exhaustive]
pub struct SimplifySeconds {
    /// Collapsing, cheapest edge first, down to each target.
    pub collapse: f64,
    /// The polish at each target: tightening, relaxation, the joint descent, shape rounds.
    pub polish: f64,
    /// The refinement toward the farthest points, at the target's count.
    pub refine: f64,
    /// The reshaping rounds after the refinement.
    pub reshape: f64,
}

/// Errors of the simplification.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum SimplifyError {
    /// `keep_going` answered false.
    #[error("cancelled")]
    Cancelled,
    /// No further collapse keeps the cage valid before the target.
    #[error("stopped at {reached} vertices: no further edge collapse keeps the cage valid (target {target})")]
    Stuck {
        /// Vertices reached.
        reached: usize,
        /// The target asked for.
        target: usize,
    },
}

/// Candidate collapses, cheapest first: (cost bits, u, v, version of u, version of v); an entry
/// is stale when either version has moved on.
type EdgeHeap = BinaryHeap<Reverse<(u64, u32, u32, u32, u32, bool)>>;

/// Passes of the tightening over the vertices at each target.
const TIGHTEN_PASSES: usize = 12;

/// Halvings of the step a tightening move tries along each direction, after the full step:
/// more were no tighter once the relaxation runs, and slower.
const TIGHTEN_HALVINGS: usize = 2;

/// Rounds of tangential relaxation, each followed by a tightening, at each target: the
/// volume ratios settle after about five (0.01-0.015 lower than without).
const RELAX_ROUNDS: usize = 5;

/// Relative volume gain below which a round of relaxation ends them.
const RELAX_GAIN: f64 = 1e-6;

/// Weight of the distance term in the collapse cost (see `State::distance_cost`).
const DIST_WEIGHT: f64 = 1.0;

/// The first reach, in margins: about a voxel edge at the default margin, where the fine
/// cage stands about half a voxel off the mesh.
pub(crate) const FIRST_REACH: f64 = 20.0;

/// Factor the reach grows by when nothing collapses within it: slow growth keeps the cage from
/// webbing across the gaps between limbs, which it does once the reach spans them. From a fine
/// cage of 20 times the target, the elephant's legs merged at 1.5 (volume ratio 1.20 against
/// 1.12 at 1.05); from 80 times, 1.02 took another 0.01-0.015 off the kitten and the torus and
/// 1.1 was looser everywhere.
const REACH_GROWTH: f64 = 1.02;

/// Rounds of joint descent at each target, at most, each of [`DESCENT_STEPS`] steps and a
/// tightening pass: the volume settles after about six.
const DESCENT_ROUNDS: usize = 6;

/// A round of joint descent that lowers the volume by less than this fraction ends the descent.
/// At 1000 vertices the rounds after the first gain 1e-4 to 9e-4 of the volume each (the
/// Kitten's last five: 0.0007 of volume ratio together), at about 0.45 s a round; at 250 the
/// rounds gain more and all six run. 5e-4 stopped the Kitten at 250 early, looser than Nested
/// Cages (BENCHMARKS.md, session 14).
const DESCENT_GAIN: f64 = 2e-4;

/// Steps of a round of joint descent.
const DESCENT_STEPS: usize = 5;

/// Trust radius of a descent step, in mean lengths of the vertex's edges (0.3 was 0.001-0.004
/// tighter than 0.2, from a fine cage of 80 times the target).
const TRUST: f64 = 0.3;

/// Gap the descent's linear constraints ask for, in margins: a little more than the exact
/// tests need, for what the linearisation misses.
const DESCENT_GAP: f64 = 1.5;

/// Sweeps of Hildreth's method per descent step.
const HILDRETH_SWEEPS: usize = 100;

/// Rounds of [`Collapses::refine`]: one per this many target vertices.
const REFINE_PER: usize = 4;

/// Rounds of [`Collapses::refine`] without a new smallest farthest distance before it stops.
const REFINE_PATIENCE: usize = 12;

/// Weight of the squared edge length in the collapse cost. With the shape rules below, 0.2 was
/// tighter than 0.05 on the torus, the fandisk (1.038 against 1.050) and the Kitten at 250 and
/// 1000 vertices, 0.002 looser on the elephant, and a little worse shaped on the fandisk and the
/// Kitten at 1000 (BENCHMARKS.md, session 9); 1.0 was looser on the fandisk.
const EDGE_WEIGHT: f64 = 0.2;

/// In the last rounds of the polish ([`SHAPE_ROUNDS`]), a volume-lowering flip may not make a
/// triangle whose smallest angle is under this many degrees, unless one of the two it replaces
/// already was. Held from the start of the polish, the rule left fewer slivers but cost the
/// elephant 0.005 of volume ratio at 250 vertices (1.109 against 1.104).
const FLIP_SMALLEST_ANGLE: f64 = 10.0;

/// Rounds of relaxation and tightening after the descent, under [`FLIP_SMALLEST_ANGLE`]: the
/// descent's joint steps leave long triangles behind (a fifth of the Kitten's under 10 degrees
/// at 1000 vertices), and three rounds took that to 5 % at about no cost in volume; six did no
/// better.
const SHAPE_ROUNDS: usize = 3;

/// Rounds of relaxation and tightening a simplification may spend to go on when no collapse
/// passes at the widest reach, before it reports [`SimplifyError::Stuck`].
const UNSTICK_ROUNDS: usize = 4;

/// Shape flips: between faces whose normals are at most this many degrees apart (so the flip
/// hardly moves the surface) ...
const SHAPE_FLAT: f64 = 30.0;

/// After the refinement ([`reshaped`]), shape flips between faces whose normals are up to
/// this many degrees apart, in rounds kept only when no figure gets worse. At 250 vertices the
/// Kitten went from 1.6 % of its triangles under 10 degrees and a median smallest angle of
/// 36.5 to 1.0 % and 37.1 (1.4 % and 36.7 with [`SHAPE_FLAT`] alone); the elephant's rounds at
/// 45 or 60 degrees raise its Hausdorff distance from 1.8 % to 2.6 % and are not kept.
const RESHAPE_FLAT: f64 = 60.0;

/// Rounds of [`reshaped`], at most.
const RESHAPE_ROUNDS: usize = 2;

/// ... that raise the pair's smallest angle by at least this many degrees.
const SHAPE_GAIN: f64 = 1.0;

/// A refused collapse, and what could make it pass.
#[derive(Clone)]
struct Refused {
    /// The versions of the edge's ends when it was refused: the refusal is not trusted once
    /// either changes, unless [`Refused::deciders`] vouch for it.
    versions: (u32, u32),
    /// The reach below which it cannot pass while those versions hold: infinite when the
    /// validity tests alone refused it, else the least distance to the mesh of a point that
    /// was out of reach. The reach grows slowly; this spares about a tenth of the tries.
    reach: f64,
    /// The corners, sorted, of every face whose geometry decided a candidate's refusal (the
    /// face refused, the face it met, the face with the point out of reach): while none of
    /// them moves, every candidate is refused again, if not always for the same reason. A point
    /// found out of reach stays out of it, so `reach` stays a bound on the reach a candidate
    /// needs even where another face, changed, would now be found out of reach first.
    /// `None` when a reason depends on more (the outward candidates, which follow every face
    /// around the edge).
    deciders: Option<Vec<u32>>,
}

/// A symmetric 4x4 quadric `[A b; b^T c]` for the squared distance to a set of planes.
#[derive(Clone, Copy, Debug, Default)]
struct Quadric {
    a: DMat3,
    b: DVec3,
    c: f64,
}

impl Quadric {
    fn of_plane(n: DVec3, d: f64, w: f64) -> Quadric {
        Quadric {
            a: DMat3::from_cols(n * n.x, n * n.y, n * n.z) * w,
            b: n * (d * w),
            c: d * d * w,
        }
    }

    fn add(&self, o: &Quadric) -> Quadric {
        Quadric {
            a: self.a + o.a,
            b: self.b + o.b,
            c: self.c + o.c,
        }
    }

    fn cost(&self, p: DVec3) -> f64 {
        (p.dot(self.a * p) + 2.0 * self.b.dot(p) + self.c).max(0.0)
    }

    /// The minimiser, when the system is well conditioned.
    fn optimum(&self) -> Option<DVec3> {
        let det = self.a.determinant();
        let scale = self.a.x_axis.length() * self.a.y_axis.length() * self.a.z_axis.length();
        if det.is_nan() || det.abs() <= 1e-9 * scale {
            return None;
        }
        let p = self.a.inverse() * -self.b;
        p.is_finite().then_some(p)
    }
}

/// The cage being simplified: the guarded cage, and what the policies keep beside it.
#[derive(Clone)]
struct State<'a> {
    cage: GuardedCage<'a>,
    version: Vec<u32>,
    quadric: Vec<Quadric>,
    index: &'a MeshIndex,
    /// Whether collapses may place the vertex off the surface, outward.
    allow_outward: bool,
    /// Farthest a changed face may come to stand from the mesh (absolute), raised by
    /// [`REACH_GROWTH`] each time nothing collapses within it.
    reach: f64,
    /// The diagonal of the mesh's box: a reach beyond it bounds nothing.
    diagonal: f64,
    /// Refused edges ([`Refused`]), by their ends, smaller first.
    refused: std::collections::HashMap<(u32, u32), Refused>,
    /// Each face's term of [`State::distance_cost`] at its present corners, NaN until asked
    /// for and again whenever the face changes: most faces around a popped edge were around
    /// an edge popped before.
    face_term: Vec<f64>,
    /// The nearest mesh face to each face's centroid when its `face_term` was measured
    /// (`u32::MAX` before): where the next measure near it starts.
    face_hint: Vec<u32>,
    /// Each face's farthest lattice point from the mesh and the corner starting the edge
    /// nearest it ([`State::farthest_face`]), NaN until asked for and whenever the face changes.
    face_far: Vec<(f64, usize)>,
    /// Largest angle, in degrees, between the normals of two faces a shape flip may flip
    /// between ([`SHAPE_FLAT`], or [`RESHAPE_FLAT`] in [`reshaped`]).
    shape_flat: f64,
    /// Whether the volume-lowering flips keep [`FLIP_SMALLEST_ANGLE`] (the polish's last
    /// rounds).
    keep_shape: bool,
}

/// Simplifies the cage (`positions`, `triangles`) to each of `targets` (vertex counts, in any
/// order: the largest is reached first), calling `at_target(target, positions, triangles)`
/// with a compact copy of the valid cage each time one is reached. `margin` is the smallest
/// gap to keep (absolute). `keep_going(vertices)` is asked every few dozen collapses and
/// between the steps at a target; when it answers false the simplification ends with
/// [`SimplifyError::Cancelled`]. The index does not tell whether the mesh is closed, so the
/// refinement here keeps the cage of the least farthest distance; the pipeline, which knows,
/// weighs it against the volume (see the module documentation).
pub fn simplify(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    index: &MeshIndex,
    margin: f64,
    targets: &[usize],
    keep_going: &(dyn Fn(usize) -> bool + Sync),
    at_target: impl FnMut(usize, Vec<DVec3>, Vec<[u32; 3]>),
) -> Result<SimplifyStats, SimplifyError> {
    let within = Within {
        margin,
        reach: FIRST_REACH * margin,
        mesh_volume: None,
    };
    simplify_within(
        positions, triangles, index, within, targets, keep_going, at_target,
    )
}

/// What [`simplify_within`] holds the cage to, and knows of the mesh beside its index.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Within {
    /// The smallest gap to keep (absolute).
    pub(crate) margin: f64,
    /// How far from the mesh the collapses may first leave a face (absolute).
    pub(crate) reach: f64,
    /// The mesh's volume when it is closed, which the refinement weighs the farthest distance
    /// against.
    pub(crate) mesh_volume: Option<f64>,
}

/// [`simplify`] with the first reach given, absolute, beside the margin: `FIRST_REACH` times
/// the margin suits a cage whose faces stand about a voxel from the mesh, but a cage from a
/// locally refined grid keeps the margin of its finest cells while most of it stands about a
/// coarse cell off (a block refined from 5.4 to 0.39: 1.1 million refused collapses while the
/// reach grew 130 times by [`REACH_GROWTH`]). The mesh's volume, when known, comes in
/// [`Within`] too.
pub(crate) fn simplify_within(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    index: &MeshIndex,
    within: Within,
    targets: &[usize],
    keep_going: &(dyn Fn(usize) -> bool + Sync),
    mut at_target: impl FnMut(usize, Vec<DVec3>, Vec<[u32; 3]>),
) -> Result<SimplifyStats, SimplifyError> {
    let Within { margin, reach, .. } = within;
    let st = State::new(positions, triangles, index, margin, reach);
    let mut run = Collapses::new(st, within.mesh_volume);
    let mut targets: Vec<usize> = targets.to_vec();
    targets.sort_unstable_by(|a, b| b.cmp(a));
    for &target in &targets {
        let clock = Instant::now();
        run.collapse_to(target, keep_going)?;
        if !keep_going(run.st.alive()) {
            return Err(SimplifyError::Cancelled);
        }
        let collapsed = Instant::now();
        run.polish();
        let polished = Instant::now();
        let (p, t) = run.refine(target, keep_going)?;
        let refined = Instant::now();
        let (p, t) = reshaped(p, t, index, within);
        let seconds = &mut run.stats.seconds;
        seconds.collapse += (collapsed - clock).as_secs_f64();
        seconds.polish += (polished - collapsed).as_secs_f64();
        seconds.refine += (refined - polished).as_secs_f64();
        seconds.reshape += refined.elapsed().as_secs_f64();
        at_target(target, p, t);
    }
    run.stats.vertices = run.st.alive();
    Ok(run.stats)
}

/// The cage (`positions`, `triangles`) after up to [`RESHAPE_ROUNDS`] rounds of relaxation,
/// shape flips and tightening, each kept only when it leaves the cage's volume, its farthest
/// point from the mesh (over the lattice [`State::farthest_face`] measures, and the vertices)
/// and its share of triangles under 10 degrees no larger, and its median smallest angle no
/// smaller: shape flips between faces up to [`RESHAPE_FLAT`] degrees apart first, the
/// polish's [`SHAPE_FLAT`] when that round is not kept (and from then on). The refinement's
/// splits and collapses leave slivers behind, and the polish's flips, held to nearly coplanar
/// faces while the volume still falls, leave needles on curved parts.
fn reshaped(
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    index: &MeshIndex,
    within: Within,
) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let Within { margin, reach, .. } = within;
    let mut kept = State::new(&positions, &triangles, index, margin, reach);
    let measure = |st: &mut State| (st.volume(), st.farthest(), st.shape());
    let mut at = measure(&mut kept);
    // A flatness whose round was not kept is not tried again: the next round starts from
    // about the same cage.
    let mut flats = vec![RESHAPE_FLAT, SHAPE_FLAT];
    for _ in 0..RESHAPE_ROUNDS {
        let mut refused = Vec::new();
        let round = flats.iter().find_map(|&flat| {
            // Each round tries on a copy: the edits of one not kept are dropped with it.
            let mut st = kept.clone();
            st.keep_shape = true;
            st.shape_flat = flat;
            let moved = st.relax() + st.tighten(1);
            let now = measure(&mut st);
            let no_worse = now.0 <= at.0
                && now.1 <= at.1
                && now.2.under_10_degrees <= at.2.under_10_degrees
                && now.2.median_smallest_angle >= at.2.median_smallest_angle;
            if !(moved > 0 && no_worse) {
                refused.push(flat);
                return None;
            }
            Some((st, now))
        });
        flats.retain(|f| !refused.contains(f));
        let Some((st, now)) = round else {
            break;
        };
        kept = st;
        at = now;
    }
    kept.compact()
}

/// How a cage the refinement passes through compares with the first, lower being better:
/// `(farthest distance, volume)` of the cage `now` and of the `first`, each relative to the
/// first's; with the mesh's volume, the product of the farthest distance's ratio and that of
/// the volume between cage and mesh (whichever way the cage `now` stands, when the first stands
/// above the mesh's volume). The Hausdorff distance and the volume ratio are both
/// tightness, and a round that brings the farthest point in by a few percent can cost more
/// than that of the volume between them: on the igea at 250 vertices the least farthest
/// distance (4.5 % in) came with 7 % more volume between, a volume ratio of 1.0431 against
/// 1.0403 (Nested Cages 1.042). Without the mesh's volume (an open mesh), or when the first
/// cage does not stand above it, the farthest distance's ratio alone.
fn refinement_score(now: (f64, f64), first: (f64, f64), mesh_volume: Option<f64>) -> f64 {
    // A first cage at the mesh (no margin) leaves the distances themselves to compare.
    let far = if first.0 > 0.0 {
        now.0 / first.0
    } else {
        now.0
    };
    match mesh_volume {
        // A cage below the mesh's volume (a mesh whose volume is wrong) has no volume between.
        Some(m) if first.1 > m => far * ((now.1 - m).max(0.0) / (first.1 - m)),
        _ => far,
    }
}

/// The cage being simplified, with its queue of candidate edges.
struct Collapses<'a> {
    st: State<'a>,
    heap: EdgeHeap,
    stats: SimplifyStats,
    /// Whether a collapse was done since every edge was last pushed.
    progressed: bool,
    /// Rounds of relaxation and tightening done so far to go on when nothing collapses at the
    /// widest reach ([`UNSTICK_ROUNDS`]).
    unsticks: usize,
    /// Whether an empty queue widens the reach (or allows outward positions) and goes on;
    /// off in the refinement, whose reach is a bound it must keep.
    may_widen: bool,
    /// The mesh's volume, when it is closed: what the refinement's pick weighs the farthest
    /// distance against ([`refinement_score`]).
    mesh_volume: Option<f64>,
}

impl<'a> Collapses<'a> {
    /// The cage of `st` with every edge queued, around a mesh of volume `mesh_volume` when it
    /// is closed.
    fn new(st: State<'a>, mesh_volume: Option<f64>) -> Collapses<'a> {
        let mut heap: EdgeHeap = BinaryHeap::new();
        for t in st.cage.triangles() {
            for k in 0..3 {
                let (u, v) = (t[k], t[(k + 1) % 3]);
                if u < v {
                    st.push_edge(&mut heap, u, v);
                }
            }
        }
        Collapses {
            st,
            heap,
            stats: SimplifyStats::default(),
            progressed: true,
            unsticks: 0,
            may_widen: true,
            mesh_volume,
        }
    }

    /// Collapses edges, cheapest first, until at most `target` vertices are left.
    fn collapse_to(
        &mut self,
        target: usize,
        keep_going: &(dyn Fn(usize) -> bool + Sync),
    ) -> Result<(), SimplifyError> {
        while self.st.alive() > target {
            let Some(Reverse((key, u, v, vu, vv, exact))) = self.heap.pop() else {
                if !self.may_widen {
                    return Err(SimplifyError::Stuck {
                        reached: self.st.alive(),
                        target,
                    });
                }
                self.widen(target)?;
                continue;
            };
            let (u, v) = (u as usize, v as usize);
            let st = &self.st;
            if !st.cage.vertex_alive(u)
                || !st.cage.vertex_alive(v)
                || st.version[u] != vu
                || st.version[v] != vv
            {
                continue;
            }
            if !exact {
                // The key left out the distance to the mesh, so it is a lower bound: settle
                // the true cost now, and go on only if it still comes first.
                let cost = f64::from_bits(key) + self.st.distance_cost(u, v);
                let bits = cost.max(0.0).to_bits();
                if self.heap.peek().is_some_and(|Reverse(e)| e.0 < bits) {
                    self.heap
                        .push(Reverse((bits, u as u32, v as u32, vu, vv, true)));
                    continue;
                }
            }
            match self.st.try_collapse(u, v) {
                Some(keep) => {
                    self.stats.collapses += 1;
                    self.progressed = true;
                    if self.stats.collapses.is_multiple_of(64) && !keep_going(self.st.alive()) {
                        return Err(SimplifyError::Cancelled);
                    }
                    self.requeue_around(keep, if keep == u { v } else { u });
                }
                None => self.stats.refused += 1,
            }
        }
        Ok(())
    }

    /// With the queue empty short of `target`: widens the reach, or allows outward positions,
    /// and queues every edge again; an error when neither is left to try.
    fn widen(&mut self, target: usize) -> Result<(), SimplifyError> {
        let st = &mut self.st;
        if self.progressed && st.reach < st.diagonal {
            // Nothing collapses within the reach: widen it and try every edge again.
            st.reach *= REACH_GROWTH;
            self.progressed = false;
            st.push_all(&mut self.heap);
            return Ok(());
        }
        if st.allow_outward {
            if st.reach < st.diagonal {
                st.reach *= REACH_GROWTH;
                self.progressed = false;
                st.push_all(&mut self.heap);
                return Ok(());
            }
            if self.unsticks < UNSTICK_ROUNDS {
                // Moving the vertices and flipping edges changes what every collapse meets
                // (a tetrahedron's nested cages of 40 and 12 vertices stopped at 15 without).
                self.unsticks += 1;
                if st.relax() + st.tighten(TIGHTEN_PASSES) > 0 {
                    st.refused.clear();
                    st.push_all(&mut self.heap);
                    return Ok(());
                }
            }
            return Err(SimplifyError::Stuck {
                reached: st.alive(),
                target,
            });
        }
        // Nothing collapses on the surface any more: allow outward positions and
        // try every edge again.
        st.allow_outward = true;
        // New candidates: what the tests refused may pass now.
        st.refused.clear();
        st.push_all(&mut self.heap);
        Ok(())
    }

    /// Queues again the edges whose cost or refusal the collapse of `merged` into `keep` may
    /// have changed.
    fn requeue_around(&mut self, keep: usize, merged: usize) {
        // Costs changed on the edges of the merged vertex, and the refusals of the edges one
        // ring out may no longer hold: those whose deciding faces did not change still do,
        // and are not tried again (at 250 vertices most tries were such edges refused again).
        let st = &mut self.st;
        let ring = st.cage.neighbours(keep);
        for &w in &ring {
            st.push_edge(&mut self.heap, keep as u32, w);
        }
        for &w in &ring {
            let around = st.cage.neighbours(w as usize);
            let held: Vec<bool> = around
                .iter()
                .map(|&x| x as usize != keep && st.refusal_holds(w, x, keep, merged))
                .collect();
            st.version[w as usize] += 1;
            for (&x, held) in around.iter().zip(held) {
                if held {
                    #[cfg(test)]
                    st.audit_held(w, x, &self.heap);
                    st.renew_refusal(w, x);
                } else {
                    st.push_edge(&mut self.heap, w, x);
                }
            }
        }
    }

    /// Moves vertices to where the cage is farthest from the mesh, keeping `target` vertices:
    /// up to `target / REFINE_PER + 1` rounds, each splitting an edge of the face farthest from
    /// the mesh, pulling the new vertex in, and collapsing the cheapest edge elsewhere. The
    /// farthest distance is what the cage-to-mesh Hausdorff distance measures, and the
    /// collapse order never looks at it. The rounds go on while the farthest distance falls
    /// (within [`REFINE_PATIENCE`]); they return, of the cages seen (the one before the rounds
    /// included), the one of the least [`refinement_score`].
    fn refine(
        &mut self,
        target: usize,
        keep_going: &(dyn Fn(usize) -> bool + Sync),
    ) -> Result<(Vec<DVec3>, Vec<[u32; 3]>), SimplifyError> {
        // The least farthest distance so far, and the cage of the least score so far.
        let mut least = f64::INFINITY;
        let mut kept = (f64::INFINITY, (Vec::new(), Vec::new()));
        let mut first = None;
        let mut since_least = 0;
        let reach = self.st.reach;
        // The polish moved every vertex since the refusals were recorded. From here on the
        // reach only shrinks, and every edit bumps the versions around what it moved, so a
        // refusal recorded in one round still holds in the next: without it, each round tried
        // again every edge of a cage at the margin (the elephant at 1000 vertices: 700 refused
        // tries per round).
        self.st.refused.clear();
        for _ in 0..=target / REFINE_PER {
            let (Some(far), (fv, dv)) = (self.st.farthest_face(), self.st.farthest_vertex()) else {
                break;
            };
            let worst = far.1.max(dv);
            let now = (worst, self.st.volume());
            let score = refinement_score(now, *first.get_or_insert(now), self.mesh_volume);
            if score < kept.0 {
                kept = (score, self.st.compact());
            }
            if worst < least {
                least = worst;
                since_least = 0;
            } else {
                since_least += 1;
                if since_least > REFINE_PATIENCE {
                    break;
                }
            }
            // No collapse may leave a point farther than the least so far: at the reach, the
            // collapses only trade where the farthest points are for nearer ones.
            self.st.reach = least;
            if dv >= far.1 {
                // The farthest point is a vertex: merge it into a neighbour, then split where
                // the cage is farthest to keep the count.
                if !self.st.drop_vertex(fv) {
                    break;
                }
                let Some(far) = self.st.farthest_face() else {
                    break;
                };
                if self.st.split_farthest(far).is_none() {
                    break;
                }
            } else {
                if self.st.split_farthest(far).is_none() {
                    break;
                }
                self.heap.clear();
                self.st.push_all(&mut self.heap);
                self.may_widen = false;
                let collapsed = self.collapse_to(target, keep_going);
                self.may_widen = true;
                match collapsed {
                    // The best cage so far has the count; a later target collapses on from here.
                    Err(SimplifyError::Stuck { .. }) => break,
                    done => done?,
                }
            }
        }
        self.st.reach = reach;
        if kept.0.is_infinite() {
            kept.1 = self.st.compact();
        }
        Ok(kept.1)
    }

    /// Moves the vertices of the cage at a target to lower its volume.
    fn polish(&mut self) {
        let (st, stats) = (&mut self.st, &mut self.stats);
        stats.moves += st.tighten(TIGHTEN_PASSES);
        // Relaxing evens out the triangles, which frees moves the tightening could not make.
        let mut volume = st.volume();
        for _ in 0..RELAX_ROUNDS {
            let moved = st.relax();
            if moved == 0 {
                break;
            }
            stats.moves += moved + st.tighten(TIGHTEN_PASSES);
            // A round that freed nothing leaves the next one nothing to free either (on the
            // horse at 250 vertices, four such rounds took 2 s).
            let now = st.volume();
            if now > volume * (1.0 - RELAX_GAIN) {
                break;
            }
            volume = now;
        }
        // Moving vertices together frees what single moves cannot: a face at the margin
        // turns about its contact while its corners move in and out.
        let mut volume = st.volume();
        for _ in 0..DESCENT_ROUNDS {
            stats.moves += st.descend(DESCENT_STEPS) + st.tighten(1);
            let now = st.volume();
            if now > volume * (1.0 - DESCENT_GAIN) {
                break;
            }
            volume = now;
        }
        st.keep_shape = true;
        for _ in 0..SHAPE_ROUNDS {
            stats.moves += st.relax() + st.tighten(1);
        }
        st.keep_shape = false;
    }
}

impl<'a> State<'a> {
    /// The state of the cage (`positions`, `triangles`) kept `margin` from the mesh, whose
    /// collapses first stay within `reach` of it (both absolute).
    fn new(
        positions: &[DVec3],
        triangles: &[[u32; 3]],
        index: &'a MeshIndex,
        margin: f64,
        reach: f64,
    ) -> Self {
        let nv = positions.len();
        let mut quadric = vec![Quadric::default(); nv];
        for t in triangles {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let cr = (b - a).cross(c - a);
            let area = 0.5 * cr.length();
            let n = cr.normalize_or_zero();
            let q = Quadric::of_plane(n, -n.dot(a), area);
            for &i in t {
                quadric[i as usize] = quadric[i as usize].add(&q);
            }
        }
        // Clearance queries look about a voxel beyond the margin, as the smoothing's do.
        let tol = Tolerances::new(margin, reach);
        State {
            cage: GuardedCage::new(positions, triangles, index, tol),
            version: vec![0; nv],
            quadric,
            index,
            allow_outward: false,
            reach,
            diagonal: (index.bounds.max - index.bounds.min).length(),
            refused: std::collections::HashMap::new(),
            face_term: vec![f64::NAN; triangles.len()],
            face_hint: vec![u32::MAX; triangles.len()],
            face_far: vec![(f64::NAN, 0); triangles.len()],
            keep_shape: false,
            shape_flat: SHAPE_FLAT,
        }
    }

    fn alive(&self) -> usize {
        self.cage.alive()
    }

    fn pos(&self, v: u32) -> DVec3 {
        self.cage.positions()[v as usize]
    }

    fn push_all(&self, heap: &mut EdgeHeap) {
        for (f, t) in self.cage.triangles().iter().enumerate() {
            if self.cage.face_alive(f) {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    if a < b && self.trusted_refusal(a, b).is_none() {
                        self.push_edge(heap, a, b);
                    }
                }
            }
        }
    }

    /// Whether every changed face stays within the reach of the mesh after collapse `col` to
    /// `p`, measured at the new vertex, the faces' centroids and the midpoints of their new
    /// edges: `None` when it does, else the first of those points out of reach and the face
    /// of `col.changed` it is on (`None` for the new vertex).
    fn out_of_reach(&self, col: &Collapse, p: DVec3) -> Option<(DVec3, Option<u32>)> {
        let mut hint = None;
        let mut near = |x: DVec3| self.index.within(x, self.reach, &mut hint);
        if !near(p) {
            return Some((p, None));
        }
        for &f in &col.changed {
            if col.on_edge.contains(&f) {
                continue;
            }
            let (t, c) = self.cage.collapsed_face(col, f, p);
            let k = t.iter().position(|&i| i as usize == col.u).unwrap_or(0);
            let (a, b) = (c[(k + 1) % 3], c[(k + 2) % 3]);
            for x in [(p + a + b) / 3.0, (p + a) * 0.5, (p + b) * 0.5] {
                if !near(x) {
                    return Some((x, Some(f)));
                }
            }
        }
        None
    }

    fn candidates(&self, u: usize, v: usize) -> Vec<DVec3> {
        let q = self.quadric[u].add(&self.quadric[v]);
        let (pu, pv) = (self.pos(u as u32), self.pos(v as u32));
        let mid = (pu + pv) * 0.5;
        let mut c = Vec::with_capacity(6);
        if let Some(p) = q.optimum() {
            // An optimum far from the edge is a sign of a near-singular quadric: keep it near.
            if p.distance(mid) <= 2.0 * pu.distance(pv) {
                c.push(p);
            }
        }
        c.push(mid);
        c.push(pu);
        c.push(pv);
        c.sort_by(|a, b| q.cost(*a).total_cmp(&q.cost(*b)));
        if self.allow_outward {
            // Last resorts, outward of the faces around the edge: room away from the mesh at
            // the price of a looser cage, so only once nothing on the surface works.
            let n = self
                .area_vector(self.cage.faces_at(u).iter().chain(self.cage.faces_at(v)))
                .normalize_or_zero();
            let l = pu.distance(pv);
            let base = c[0];
            c.push(base + n * (0.25 * l));
            c.push(base + n * (0.5 * l));
        }
        c
    }

    fn push_edge(&self, heap: &mut EdgeHeap, a: u32, b: u32) {
        let (u, v) = (a.min(b), a.max(b));
        let q = self.quadric[u as usize].add(&self.quadric[v as usize]);
        // The quadric alone lets long edges collapse into fans of slivers on flat parts; a
        // term in the edge length (same units, length^4) keeps the triangles even.
        let l2 = self.pos(u).distance_squared(self.pos(v));
        let cost = self
            .candidates(u as usize, v as usize)
            .first()
            .map_or(f64::INFINITY, |&p| q.cost(p))
            + EDGE_WEIGHT * l2 * l2;
        // Non-negative floats order like their bits.
        heap.push(Reverse((
            cost.max(0.0).to_bits(),
            u,
            v,
            self.version[u as usize],
            self.version[v as usize],
            false,
        )));
    }

    /// The part of the collapse cost of edge (`u`, `v`) the quadric does not see: the squared
    /// distance from the merged vertex to the mesh, weighted by the area around it as the
    /// quadric's planes are. It keeps the cage from leaving the mesh where the fine cage's
    /// planes say nothing, as across a hole. Infinite for an edge that cannot collapse.
    fn distance_cost(&mut self, u: usize, v: usize) -> f64 {
        let Some(&p) = self.candidates(u, v).first() else {
            return f64::INFINITY;
        };
        let Ok(col) = self.cage.collapse(u, v) else {
            return f64::INFINITY;
        };
        // The centroids are close together: each query starts from the last one's face, the
        // first from the nearest mesh face of a changed face when it was last measured.
        let mut hint = col
            .changed
            .iter()
            .map(|&f| self.face_hint[f as usize])
            .find(|&h| h != u32::MAX);
        let index = self.index;
        let term = |c: &Tri, hint: &mut Option<u32>| {
            let longest = (c[1] - c[0])
                .length_squared()
                .max((c[2] - c[1]).length_squared())
                .max((c[0] - c[2]).length_squared());
            let d = index.distance_with_hint((c[0] + c[1] + c[2]) / 3.0, hint);
            longest * d * d
        };
        let (mut before, mut after) = (0.0, 0.0);
        for &f in &col.changed {
            let known = self.face_term[f as usize];
            before += if known.is_nan() {
                let x = term(&self.cage.corners(f), &mut hint);
                self.face_term[f as usize] = x;
                self.face_hint[f as usize] = hint.unwrap_or(u32::MAX);
                x
            } else {
                known
            };
            if col.on_edge.contains(&f) {
                continue;
            }
            after += term(&self.cage.collapsed_face(&col, f, p).1, &mut hint);
        }
        DIST_WEIGHT * (after - before).max(0.0)
    }

    /// Collapses `v` into `u` at the first candidate position within reach that keeps the
    /// cage valid; returns the kept vertex.
    fn try_collapse(&mut self, u: usize, v: usize) -> Option<usize> {
        let col = self.cage.collapse(u, v).ok()?;
        let mut far = Vec::new();
        // The faces that decided each refusal; the outward candidates follow every face.
        let mut deciders = (!self.allow_outward).then(Vec::new);
        for p in self.candidates(u, v) {
            if let Some((x, face)) = self.out_of_reach(&col, p) {
                far.push(x);
                if let Some(d) = deciders.as_mut() {
                    d.extend(face);
                }
                continue;
            }
            match self.collapse_at(&col, p) {
                Ok(()) => return Some(u),
                Err(r) => match (deciders.as_mut(), r) {
                    (
                        Some(d),
                        Refusal::Sliver { face }
                        | Refusal::Sweeps { face }
                        | Refusal::Margin { face },
                    ) => d.push(face),
                    (Some(d), Refusal::Meets { face, other }) => d.extend([face, other]),
                    _ => deciders = None,
                },
            }
        }
        // Refused by the tests alone, a wider reach changes nothing until the neighbourhood
        // does; else not before it takes in the nearest of the points that were out of it.
        let mut hint = None;
        let needed = far
            .iter()
            .map(|&x| self.index.distance_with_hint(x, &mut hint) * (1.0 - 1e-12))
            .fold(f64::INFINITY, f64::min);
        let deciders = deciders.map(|faces| {
            let mut corners: Vec<u32> = faces
                .iter()
                .flat_map(|&f| self.cage.triangles()[f as usize])
                .collect();
            corners.sort_unstable();
            corners.dedup();
            corners
        });
        self.refused.insert(
            (u as u32, v as u32),
            Refused {
                versions: (self.version[u], self.version[v]),
                reach: needed,
                deciders,
            },
        );
        None
    }

    /// Whether the refusal of edge (`a`, `b`) holds after the collapse that merged `merged`
    /// into `keep`: it was trusted until then, and none of the faces that decided it had
    /// `keep` or `merged` for a corner (no other face changed), and the reach has not grown to
    /// take in a point that was out of it.
    fn refusal_holds(&self, a: u32, b: u32, keep: usize, merged: usize) -> bool {
        self.trusted_refusal(a, b).is_some_and(|r| {
            r.deciders.as_ref().is_some_and(|d| {
                d.binary_search(&(keep as u32)).is_err()
                    && d.binary_search(&(merged as u32)).is_err()
            })
        })
    }

    /// The refusal of edge (`a`, `b`) while it is trusted as it stands: its ends' versions
    /// are those it was refused (or renewed) at, and the reach has not grown to its bound.
    fn trusted_refusal(&self, a: u32, b: u32) -> Option<&Refused> {
        let (a, b) = (a.min(b), a.max(b));
        self.refused.get(&(a, b)).filter(|r| {
            r.versions == (self.version[a as usize], self.version[b as usize])
                && self.reach < r.reach
        })
    }

    /// In the unit tests: counts a refusal held without a try, and fails when the collapse
    /// of edge (`a`, `b`) would pass at any candidate, or when the queue still holds a try
    /// of it (which the version bump would drop).
    #[cfg(test)]
    fn audit_held(&self, a: u32, b: u32, heap: &EdgeHeap) {
        let (u, v) = (a.min(b) as usize, a.max(b) as usize);
        tests::HELD.with(|h| h.set(h.get() + 1));
        let now = (self.version[u], self.version[v]);
        assert!(
            !heap
                .iter()
                .any(|Reverse(e)| (e.1 as usize, e.2 as usize) == (u, v) && (e.3, e.4) == now),
            "the refusal of ({u}, {v}) was held while a try of it was queued"
        );
        let Ok(col) = self.cage.collapse(u, v) else {
            return;
        };
        for p in self.candidates(u, v) {
            assert!(
                self.out_of_reach(&col, p).is_some()
                    || self.cage.judge_collapse_only(&col, p).is_err(),
                "the refusal of ({u}, {v}) was held, but it collapses to {p}"
            );
        }
    }

    /// Trusts the refusal of edge (`a`, `b`) at its ends' present versions.
    fn renew_refusal(&mut self, a: u32, b: u32) {
        let (a, b) = (a.min(b), a.max(b));
        let versions = (self.version[a as usize], self.version[b as usize]);
        if let Some(r) = self.refused.get_mut(&(a, b)) {
            r.versions = versions;
        }
    }

    /// Collapses `col` to `p` when the guarded cage accepts it, and brings the policy's state
    /// along: the merged quadric, the ends' versions, the changed faces' caches.
    fn collapse_at(&mut self, col: &Collapse, p: DVec3) -> Result<(), Refusal> {
        self.cage.try_collapse(col, p)?;
        let (u, v) = (col.u, col.v);
        self.quadric[u] = self.quadric[u].add(&self.quadric[v]);
        self.version[u] += 1;
        self.version[v] += 1;
        for &f in &col.changed {
            self.forget_face(f);
        }
        Ok(())
    }

    /// Moves vertex `u` to the first of `ps` the guarded cage accepts.
    fn try_moves(&mut self, u: usize, ps: &[DVec3]) -> bool {
        if self.cage.try_move_first(u, ps).is_none() {
            return false;
        }
        for f in self.cage.faces_at(u).to_vec() {
            self.forget_face(f);
        }
        true
    }

    /// Tightens the cage over up to `passes` passes, each moving every vertex as far inward
    /// as the exact tests let it and then flipping every edge whose flip lowers the volume and
    /// keeps the cage valid; returns the moves and flips done.
    fn tighten(&mut self, passes: usize) -> usize {
        let nv = self.cage.positions().len();
        let mut done = 0;
        // Only vertices whose neighbourhood changed in the last pass can move now, and only
        // edges at such vertices flip.
        let mut active: Vec<bool> = (0..nv).map(|v| self.cage.vertex_alive(v)).collect();
        for _ in 0..passes {
            let mut next = vec![false; nv];
            let mut changed = 0;
            for u in 0..nv {
                if active[u] && self.cage.vertex_alive(u) && self.move_inward(u) {
                    changed += 1;
                    next[u] = true;
                    for w in self.cage.neighbours(u) {
                        next[w as usize] = true;
                    }
                }
            }
            for (a, n) in active.iter_mut().zip(&next) {
                *a |= *n;
            }
            changed += self.flip_pass(&active, &mut next);
            done += changed;
            if changed == 0 {
                break;
            }
            active = next;
        }
        done
    }

    /// Moves vertex `u` to lower the volume (or, first, toward its closest point on the mesh)
    /// by the longest valid step along one of a few directions: toward the mesh, against the
    /// area-weighted normal (the steepest descent of the volume, which is linear in one vertex)
    /// and around it in a cone, since a step straight in is blocked as soon as one incident
    /// face touches the margin while a slanted one may slide along it.
    fn move_inward(&mut self, u: usize) -> bool {
        let gap = 2.0 * self.cage.tolerances().need;
        let x = self.pos(u as u32);
        let Some((c, d)) = self.index.closest_point(x) else {
            return false;
        };
        if d <= 2.0 * gap {
            return false;
        }
        let n = self.area_vector(self.cage.faces_at(u)).normalize_or_zero();
        if n == DVec3::ZERO {
            return false;
        }
        let len = d - gap;
        let mut dirs: Vec<DVec3> = Vec::with_capacity(14);
        let toward = (c - x) / d;
        if toward.dot(n) < 0.0 {
            dirs.push(toward);
        }
        dirs.push(-n);
        let t1 = n.any_orthonormal_vector();
        let t2 = n.cross(t1);
        // Two rings of six, at 45 and 75 degrees from straight in.
        for deg in [45.0f64, 75.0] {
            let (sin_t, cos_t) = deg.to_radians().sin_cos();
            for k in 0..6 {
                let phi = std::f64::consts::PI * k as f64 / 3.0;
                dirs.push(-n * cos_t + (t1 * phi.cos() + t2 * phi.sin()) * sin_t);
            }
        }
        let mut ps = Vec::with_capacity(dirs.len() * (TIGHTEN_HALVINGS + 1));
        for dir in dirs {
            let mut t = len;
            for _ in 0..=TIGHTEN_HALVINGS {
                ps.push(x + dir * t);
                t *= 0.5;
            }
        }
        self.try_moves(u, &ps)
    }

    /// Tangential relaxation: every vertex moves toward the centroid of its neighbours within
    /// its tangent plane (the full step or half of it), under the same exact tests, so that the
    /// triangles even out and vertices drift toward where the cage needs them; returns the
    /// moves done.
    fn relax(&mut self) -> usize {
        let mut done = 0;
        for u in 0..self.cage.positions().len() {
            if !self.cage.vertex_alive(u) {
                continue;
            }
            let x = self.pos(u as u32);
            let n = self.area_vector(self.cage.faces_at(u)).normalize_or_zero();
            let nb = self.cage.neighbours(u);
            if n == DVec3::ZERO || nb.is_empty() {
                continue;
            }
            let c = nb.iter().map(|&w| self.pos(w)).sum::<DVec3>() / nb.len() as f64;
            let d = (c - x) - n * n.dot(c - x);
            if self.try_moves(u, &[x + d, x + d * 0.5]) {
                done += 1;
            }
        }
        done + self.shape_flips()
    }

    /// Flips each edge between nearly coplanar faces ([`SHAPE_FLAT`]) whose flip raises the
    /// pair's smallest angle by [`SHAPE_GAIN`], when the guarded cage accepts it; returns the
    /// flips done. The volume may rise a little; the tightening that follows takes it back.
    fn shape_flips(&mut self) -> usize {
        let cos_flat = self.shape_flat.to_radians().cos();
        self.flip_edges(|st, f, a, b| st.try_shape_flip(f, a, b, cos_flat))
    }

    /// The shape flip of edge (`a`, `b`) of face `f` ([`State::shape_flips`]).
    fn try_shape_flip(&mut self, f: u32, a: u32, b: u32, cos_flat: f64) -> bool {
        let Ok(fl) = self.cage.flip(f, a, b) else {
            return false;
        };
        // The normals first: they rule out most edges, and cost less than the six angles.
        if self.flip_cos(&fl) < cos_flat {
            return false;
        }
        let (before, after) = self.flip_shapes(&fl);
        if after < before + SHAPE_GAIN || self.cage.try_flip(&fl).is_err() {
            return false;
        }
        self.forget_face(fl.f);
        self.forget_face(fl.g);
        true
    }

    /// Offers each edge (`a`, `b`) of each live face `f`, in order, to `flip_at(self, f, a, b)`,
    /// going on to the next face once one flips; returns the flips done.
    fn flip_edges(&mut self, mut flip_at: impl FnMut(&mut Self, u32, u32, u32) -> bool) -> usize {
        let mut flips = 0;
        for f in 0..self.cage.triangles().len() {
            if !self.cage.face_alive(f) {
                continue;
            }
            for k in 0..3 {
                let t = self.cage.triangles()[f];
                if flip_at(self, f as u32, t[k], t[(k + 1) % 3]) {
                    flips += 1;
                    break;
                }
            }
        }
        flips
    }

    /// The smallest angle of the two faces of `fl` before and after the flip, in degrees.
    fn flip_shapes(&self, fl: &Flip) -> (f64, f64) {
        let corners = |t: [u32; 3]| t.map(|i| self.pos(i));
        let [nf, ng] = fl.new_faces();
        let before =
            smallest_angle(&self.cage.corners(fl.f)).min(smallest_angle(&self.cage.corners(fl.g)));
        let after = smallest_angle(&corners(nf)).min(smallest_angle(&corners(ng)));
        (before, after)
    }

    /// Whether the flip `fl` makes a triangle under [`FLIP_SMALLEST_ANGLE`] where there was
    /// none.
    fn makes_sliver(&self, fl: &Flip) -> bool {
        let (before, after) = self.flip_shapes(fl);
        after < FLIP_SMALLEST_ANGLE.min(before)
    }

    /// The cosine of the angle between the normals of the two faces of `fl`.
    fn flip_cos(&self, fl: &Flip) -> f64 {
        let normal = |f: u32| {
            let [a, b, c] = self.cage.corners(f);
            (b - a).cross(c - a).normalize_or_zero()
        };
        normal(fl.f).dot(normal(fl.g))
    }

    /// One pass of volume-lowering edge flips; returns the flips done.
    /// The edges tried are those with an end in `active`; the ends of a flipped edge and its
    /// two opposite vertices are marked in `touched`.
    fn flip_pass(&mut self, active: &[bool], touched: &mut [bool]) -> usize {
        self.flip_edges(|st, f, a, b| {
            let flipped =
                a < b && (active[a as usize] || active[b as usize]) && st.try_flip(f, a, b);
            if flipped {
                for x in st.cage.triangles()[f as usize] {
                    touched[x as usize] = true;
                }
                touched[a as usize] = true;
                touched[b as usize] = true;
            }
            flipped
        })
    }

    /// Flips edge (`a`, `b`) of face `f` when that lowers the volume, makes no sliver in the
    /// polish's last rounds ([`State::makes_sliver`]) and the guarded cage accepts the two new
    /// faces.
    fn try_flip(&mut self, f: u32, a: u32, b: u32) -> bool {
        let Ok(fl) = self.cage.flip(f, a, b) else {
            return false;
        };
        if self.keep_shape && self.makes_sliver(&fl)
            || self.flip_gain_too_small(fl.f, fl.g, fl.new_faces(), fl.abcd)
            || self.cage.try_flip(&fl).is_err()
        {
            return false;
        }
        for h in [fl.f, fl.g] {
            self.forget_face(h);
        }
        true
    }

    /// Whether faces `news` in place of `f` and `g` (on the corners `abcd`) fail to lower the
    /// volume by more than the rounding of the sums.
    fn flip_gain_too_small(&self, f: u32, g: u32, news: [[u32; 3]; 2], abcd: [u32; 4]) -> bool {
        let p = |i: u32| self.pos(i);
        let vol = |t: [u32; 3]| p(t[0]).dot(p(t[1]).cross(p(t[2])));
        let tris = self.cage.triangles();
        let before = vol(tris[f as usize]) + vol(tris[g as usize]);
        let after = vol(news[0]) + vol(news[1]);
        let scale = abcd
            .map(|i| p(i).length())
            .iter()
            .fold(0.0f64, |m, &l| m.max(l));
        // Only a real decrease, well above the rounding of the sums.
        before - after <= 1e-9 * scale * scale * scale
    }

    /// Twice the area vector of `faces` (the sum of their corners' cross products): the
    /// direction of a vertex's area-weighted normal, and, for its ring, the volume's gradient.
    fn area_vector<'f>(&self, faces: impl IntoIterator<Item = &'f u32>) -> DVec3 {
        let mut n = DVec3::ZERO;
        for &f in faces {
            let [a, b, c] = self.cage.corners(f);
            n += (b - a).cross(c - a);
        }
        n
    }

    fn volume(&self) -> f64 {
        let mut v = 0.0;
        for (f, t) in self.cage.triangles().iter().enumerate() {
            if self.cage.face_alive(f) {
                let [a, b, c] = t.map(|i| self.pos(i));
                v += a.dot(b.cross(c));
            }
        }
        v / 6.0
    }

    /// Joint descent of the volume over up to `steps` steps; returns the vertex moves done.
    /// Each step is a quadratic program over every vertex's displacement `dx`: minimise the
    /// linearised volume `g . dx` plus `|dx_i|^2 / (2 tau_i)`, where `tau_i` makes the
    /// unconstrained step of vertex `i` its trust radius, under the linear constraints of
    /// [`State::contacts`]. Hildreth's dual coordinate ascent solves it (the Hessian is
    /// diagonal, so each sweep is one pass over the constraints). The steps are then applied
    /// vertex by vertex, those that raise the volume first (they make the room the others
    /// take), each under the exact tests at full or half length. A step that does not lower
    /// the volume halves the trust radius.
    fn descend(&mut self, steps: usize) -> usize {
        let n = self.cage.positions().len();
        let mut done = 0;
        let mut trust = TRUST;
        for _ in 0..steps {
            let mut g = vec![DVec3::ZERO; n];
            let mut edges = vec![(0.0f64, 0usize); n];
            for (f, t) in self.cage.triangles().iter().enumerate() {
                if !self.cage.face_alive(f) {
                    continue;
                }
                let c = t.map(|i| self.pos(i));
                // d(volume)/d(corner) summed over the ring is a third of the area vector.
                let cr = (c[1] - c[0]).cross(c[2] - c[0]) / 6.0;
                for k in 0..3 {
                    let e = &mut edges[t[k] as usize];
                    g[t[k] as usize] += cr;
                    e.0 += c[k].distance(c[(k + 1) % 3]);
                    e.1 += 1;
                }
            }
            let radius: Vec<f64> = (0..n)
                .map(|i| {
                    if self.cage.vertex_alive(i) && edges[i].1 > 0 && g[i] != DVec3::ZERO {
                        trust * edges[i].0 / edges[i].1 as f64
                    } else {
                        0.0
                    }
                })
                .collect();
            let tau: Vec<f64> = (0..n)
                .map(|i| {
                    if radius[i] > 0.0 {
                        radius[i] / g[i].length()
                    } else {
                        0.0
                    }
                })
                .collect();
            // Each face's contacts are independent of the others'; collected in face order, so
            // the result does not depend on the thread count. The mesh's points and their
            // hierarchy are made here, before the parallel loop (see `prepare_clearance`).
            self.index.first_corners();
            let cons: Vec<Contact> = (0..self.cage.triangles().len())
                .into_par_iter()
                .filter(|&f| self.cage.face_alive(f))
                .flat_map_iter(|f| {
                    let t = self.cage.triangles()[f];
                    let band = t
                        .iter()
                        .map(|&i| 2.0 * radius[i as usize])
                        .fold(0.0, f64::max);
                    self.contacts(t, band, DESCENT_GAP * self.cage.tolerances().need)
                })
                .collect();
            let dx = hildreth(&cons, &g, &tau);
            let before = self.volume();
            let mut order: Vec<usize> = (0..n).filter(|&i| tau[i] > 0.0).collect();
            order.sort_by(|&a, &b| g[b].dot(dx[b]).total_cmp(&g[a].dot(dx[a])));
            for &i in &order {
                let x = self.pos(i as u32);
                if self.try_moves(i, &[x + dx[i], x + dx[i] * 0.5]) {
                    done += 1;
                }
            }
            if self.volume() > before * (1.0 - 1e-5) {
                trust *= 0.5;
                if trust < 0.05 * TRUST {
                    break;
                }
            }
        }
        done
    }

    /// The descent's constraints for face `t` (corners in cage order): mesh points
    /// behind the face within `band` of it, with the closest point of the face to each, must
    /// stay `gap` away along the direction between the two, to first order in the corners'
    /// displacements. Two kinds of mesh points, each kept only as the nearest in each of 16
    /// parts of the face (a barycentric grid) and overall: mesh vertices (dense meshes), and the
    /// mesh's closest points to 15 points of the face (coarse meshes, whose faces come nearer
    /// between their vertices).
    fn contacts(&self, t: [u32; 3], band: f64, gap: f64) -> Vec<Contact> {
        self.contacts_searched(t, band, gap, true).0
    }

    /// [`State::contacts`] and the number of hierarchy leaves searched, where `prune: false`
    /// searches every box in reach (for the tests, which check that the pruning changes
    /// nothing).
    fn contacts_searched(
        &self,
        t: [u32; 3],
        band: f64,
        gap: f64,
        prune: bool,
    ) -> (Vec<Contact>, usize) {
        const K: usize = 4;
        let c: Tri = t.map(|i| self.pos(i));
        let cr = (c[1] - c[0]).cross(c[2] - c[0]);
        let a2 = cr.length_squared();
        if a2 == 0.0 {
            return (Vec::new(), 0);
        }
        let band = band + gap;
        let nn = cr / a2.sqrt();
        let bary = |q: DVec3| {
            let w0 = (c[1] - q).cross(c[2] - q).dot(cr) / a2;
            let w1 = (c[2] - q).cross(c[0] - q).dot(cr) / a2;
            [w0, w1, 1.0 - w0 - w1]
        };
        let cell = |x: f64| ((x * K as f64).max(0.0) as usize).min(K - 1);
        // (distance, barycentrics of the face's point, unit direction from the mesh point).
        let best = [(); K * K + 1].map(|_| Cell::new((f64::INFINITY, [0.0; 3], DVec3::ZERO)));
        let keep = |d: f64, w: [f64; 3], u: DVec3| {
            for k in [cell(w[0]) * K + cell(w[1]), K * K] {
                if d < best[k].get().0 {
                    best[k].set((d, w, u));
                }
            }
        };
        const G: usize = 4;
        let mut hint = None;
        for i in 0..=G {
            for j in 0..=G - i {
                let w = [i, j, G - i - j].map(|x| x as f64 / G as f64);
                let s = c[0] * w[0] + c[1] * w[1] + c[2] * w[2];
                // Only the points within the band count: the search need not look farther.
                let d = self.index.distance_within(s, band, &mut hint);
                if let (Some(h), Some(d)) = (hint, d.filter(|&d| d > 0.0)) {
                    let q = closest_point_triangle(s, &self.index.tris[h as usize]);
                    keep(d, w, (s - q) / d);
                }
            }
        }
        let bx = tri_aabb(&c).dilate(band);
        let na = nn.abs();
        // The barycentrics are affine in the point: their gradients bound them over a box.
        let signed = [cr.cross(c[2] - c[1]) / a2, cr.cross(c[0] - c[2]) / a2];
        let grad = [signed[0], signed[1], -signed[0] - signed[1]].map(DVec3::abs);
        // Rounding slack for the depth bound, far above the error of either side's arithmetic.
        let slack = 1e-9 * (1.0 + c[0].abs().max_element() + (bx.max - bx.min).max_element());
        // The farthest of the kept distances in the parts of the face that a box's points can
        // fall in. Part (i, j) holds the points with w0 in [i, i + 1) / K and w1 in
        // [j, j + 1) / K, so i + j < K but on the edge w2 = 0 (its quarter points, as the
        // samples above, fall in parts with i + j = K). A box within the face (barycentrics
        // bounded with a slack far above their rounding) reaches the parts its barycentrics
        // span; a box beyond an edge reaches any part, through the closest points on the edges.
        let farthest_kept = |centre: DVec3, half: DVec3| {
            let w0 = 1.0 + signed[0].dot(centre - c[0]);
            let w1 = signed[1].dot(centre - c[0]);
            let w = [w0, w1, 1.0 - w0 - w1];
            let lo = [0, 1, 2].map(|k| w[k] - grad[k].dot(half) - 1e-6);
            let hi = [0, 1].map(|k| w[k] + grad[k].dot(half) + 1e-6);
            let (mut i0, mut i1, mut j0, mut j1) = (0, K - 1, 0, K - 1);
            let within = lo.iter().all(|&x| x >= 0.0);
            if within {
                (i0, i1, j0, j1) = (cell(lo[0]), cell(hi[0]), cell(lo[1]), cell(hi[1]));
            }
            let mut far = 0.0f64;
            for i in i0..=i1 {
                for j in j0..=j1 {
                    if i + j < K || (i + j == K && !within) {
                        far = far.max(best[i * K + j].get().0);
                    }
                }
            }
            far
        };
        // Only the slab behind the face's plane, `band` deep, can hold a constraint; and a box
        // can change nothing kept when even its nearest possible point is no nearer than what
        // is kept in every part of the face it can reach (a point's distance is never less than
        // its depth behind the plane). Both are conservative: what is kept is as without them.
        // The boxes nearest the plane are searched first, so that the parts fill early, and
        // after the samples above: against the search before (samples last, boxes in tree
        // order) only exact ties between two points' distances can go the other way (the
        // cages of session 19's measurements came out byte-identical).
        let depth = |b: &Aabb| nn.dot(c[0] - b.center()) - na.dot((b.max - b.min) * 0.5);
        let can_change = |b: &Aabb, depth: f64| {
            let half = (b.max - b.min) * 0.5;
            b.overlaps(&bx)
                && depth <= band
                && depth + 2.0 * na.dot(half) >= 0.0
                && (!prune || depth - slack < farthest_kept(b.center(), half))
        };
        let corners = self.index.first_corners();
        let tree = &corners.bvh;
        let mut stack = [(0usize, 0.0f64); 64];
        let (mut top, mut leaves) = (0, 0);
        if !tree.is_empty() {
            stack[0] = (0, depth(tree.node_box(0)));
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (k, lower) = stack[top];
            if !can_change(tree.node_box(k), lower) {
                continue;
            }
            if !tree.is_leaf(k) {
                tree.push_children(k, &depth, &mut stack, &mut top);
                continue;
            }
            leaves += 1;
            for &m in tree.leaf_items(k) {
                let p = corners.points[m as usize];
                let h = nn.dot(c[0] - p);
                if !bx.contains(p) || h <= 0.0 || h > band {
                    continue;
                }
                let w = bary(p);
                if w.iter().all(|&x| x >= 0.0) {
                    keep(h, w, nn);
                } else if w.iter().all(|&x| x >= -0.5) {
                    // Beside the face, nearest to an edge or corner of it.
                    let q = closest_point_triangle(p, &c);
                    let d = q.distance(p);
                    if d > 0.0 && d <= band {
                        keep(d, bary(q), (q - p) / d);
                    }
                }
            }
        }
        let best = best.map(Cell::into_inner);
        let nearest = best[K * K].0;
        let cons = best[..K * K]
            .iter()
            .filter(|&&(d, _, _)| d < nearest + band)
            .map(|&(d, w, u)| Contact {
                corners: t,
                a: w.map(|x| u * x),
                rhs: gap - d,
            })
            .collect();
        (cons, leaves)
    }

    fn compact(&self) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        self.cage.compact()
    }

    /// After face `f` changed: its cached distance term and farthest point are unknown.
    fn forget_face(&mut self, f: u32) {
        self.face_term[f as usize] = f64::NAN;
        self.face_far[f as usize].0 = f64::NAN;
    }

    /// The live face with the point farthest from the mesh among the points of a barycentric
    /// lattice on it (fourths, its corners left out), that distance, and the edge to split
    /// there (as a corner and the next): the one nearest the farthest point. Only the faces
    /// changed since the last call are measured.
    fn farthest_face(&mut self) -> Option<(u32, f64, u32, u32)> {
        let stale: Vec<usize> = (0..self.cage.triangles().len())
            .filter(|&f| self.cage.face_alive(f) && self.face_far[f].0.is_nan())
            .collect();
        let fresh: Vec<(f64, usize)> = stale.par_iter().map(|&f| self.face_far_of(f)).collect();
        for (f, far) in stale.into_iter().zip(fresh) {
            self.face_far[f] = far;
        }
        // The first of the farthest.
        let mut best: Option<(usize, f64, usize)> = None;
        for f in 0..self.cage.triangles().len() {
            let (d, k) = self.face_far[f];
            if self.cage.face_alive(f) && best.is_none_or(|b| d > b.1) {
                best = Some((f, d, k));
            }
        }
        let (f, d, k) = best?;
        let t = self.cage.triangles()[f];
        Some((f as u32, d, t[k], t[(k + 1) % 3]))
    }

    /// Face `f`'s farthest lattice point from the mesh (see [`State::farthest_face`]): its
    /// distance and the corner starting the edge nearest it.
    fn face_far_of(&self, f: usize) -> (f64, usize) {
        const K: usize = 4;
        let c = self.cage.corners(f as u32);
        let mut hint = None;
        let mut best = (f64::NEG_INFINITY, 0usize);
        for i in 0..=K {
            for j in 0..=K - i {
                let w = [i, j, K - i - j];
                if w.contains(&K) {
                    continue;
                }
                let x = (c[0] * w[0] as f64 + c[1] * w[1] as f64 + c[2] * w[2] as f64) / K as f64;
                let d = self.index.distance_with_hint(x, &mut hint);
                if d > best.0 {
                    // The edge opposite the corner of least weight is nearest.
                    let least = (0..3).min_by_key(|&k| w[k]).unwrap_or(0);
                    best = (d, (least + 1) % 3);
                }
            }
        }
        best
    }

    /// The shape figures of the live faces.
    fn shape(&self) -> TriangleShape {
        let tris: Vec<Tri> = (0..self.cage.triangles().len())
            .filter(|&f| self.cage.face_alive(f))
            .map(|f| self.cage.corners(f as u32))
            .collect();
        TriangleShape::of(&tris)
    }

    /// The farthest distance from the mesh that [`State::farthest_face`] and
    /// [`State::farthest_vertex`] find.
    fn farthest(&mut self) -> f64 {
        let face = self.farthest_face().map_or(0.0, |f| f.1);
        face.max(self.farthest_vertex().1)
    }

    /// The live vertex farthest from the mesh, and its distance.
    fn farthest_vertex(&self) -> (u32, f64) {
        (0..self.cage.positions().len())
            .into_par_iter()
            .filter(|&v| self.cage.vertex_alive(v))
            .map(|v| {
                let d = self.index.distance_with_hint(self.pos(v as u32), &mut None);
                (v as u32, d)
            })
            .reduce_with(|a, b| {
                if b.1 > a.1 || (b.1 == a.1 && b.0 < a.0) {
                    b
                } else {
                    a
                }
            })
            .unwrap_or((0, 0.0))
    }

    /// Merges vertex `v` into one of its neighbours (at the neighbour or at the edge's
    /// midpoint), within the reach; whether one was found.
    fn drop_vertex(&mut self, v: u32) -> bool {
        let v = v as usize;
        for u in self.cage.neighbours(v) {
            let u = u as usize;
            let Ok(col) = self.cage.collapse(u, v) else {
                continue;
            };
            let (pu, pv) = (self.pos(u as u32), self.pos(v as u32));
            for p in [pu, (pu + pv) * 0.5] {
                if self.out_of_reach(&col, p).is_none() && self.collapse_at(&col, p).is_ok() {
                    self.touch(u);
                    return true;
                }
            }
        }
        false
    }

    /// Splits the edge `farthest_face` names and moves the new vertex, then its neighbours,
    /// toward the mesh; the new vertex, or `None` when the split is refused.
    fn split_farthest(&mut self, (f, _, a, b): (u32, f64, u32, u32)) -> Option<u32> {
        let m = self.cage.try_split(f, a, b).ok()?;
        self.version.push(0);
        let q = self.quadric[a as usize].add(&self.quadric[b as usize]);
        self.quadric.push(q);
        self.face_term.resize(self.cage.triangles().len(), f64::NAN);
        self.face_hint.resize(self.cage.triangles().len(), u32::MAX);
        self.face_far
            .resize(self.cage.triangles().len(), (f64::NAN, 0));
        for h in self.cage.faces_at(m as usize).to_vec() {
            self.forget_face(h);
        }
        self.move_inward(m as usize);
        let ring = self.cage.neighbours(m as usize);
        for &w in &ring {
            self.move_inward(w as usize);
        }
        self.touch(m as usize);
        for &w in &ring {
            self.touch(w as usize);
        }
        Some(m)
    }

    /// After vertex `v` moved or its faces changed: bumps the versions of `v` and its
    /// neighbours, the ends of every edge whose collapse would change a face at `v`, so that
    /// none of their refusals is trusted any more.
    fn touch(&mut self, v: usize) {
        self.version[v] += 1;
        for w in self.cage.neighbours(v) {
            self.version[w as usize] += 1;
        }
    }
}

/// A linear constraint of the joint descent on the displacements `dx` of a face's corners:
/// `sum_k a[k] . dx[corners[k]] >= rhs`.
#[cfg_attr(test, derive(Debug, PartialEq))]
struct Contact {
    corners: [u32; 3],
    a: [DVec3; 3],
    rhs: f64,
}

/// Hildreth's method for `min g . dx + sum_i |dx_i|^2 / (2 tau_i)` under `cons`: coordinate
/// ascent on the dual, where `dx_i = tau_i (sum_j lambda_j a_ji - g_i)` and each `lambda_j >= 0`
/// in turn takes its best value with the others fixed. Converges to the optimum; a fixed number
/// of sweeps leaves it close, and the exact tests judge the result anyway.
fn hildreth(cons: &[Contact], g: &[DVec3], tau: &[f64]) -> Vec<DVec3> {
    let mut dx: Vec<DVec3> = g.iter().zip(tau).map(|(&g, &t)| -g * t).collect();
    let norm: Vec<f64> = cons
        .iter()
        .map(|c| {
            (0..3)
                .map(|k| tau[c.corners[k] as usize] * c.a[k].length_squared())
                .sum()
        })
        .collect();
    let mut lambda = vec![0.0f64; cons.len()];
    for _ in 0..HILDRETH_SWEEPS {
        for (j, c) in cons.iter().enumerate() {
            if norm[j] <= 0.0 {
                continue;
            }
            let ax: f64 = (0..3).map(|k| c.a[k].dot(dx[c.corners[k] as usize])).sum();
            let next = (lambda[j] + (c.rhs - ax) / norm[j]).max(0.0);
            let step = next - lambda[j];
            if step != 0.0 {
                for k in 0..3 {
                    let i = c.corners[k] as usize;
                    dx[i] += c.a[k] * (tau[i] * step);
                }
                lambda[j] = next;
            }
        }
    }
    dx
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(corners: [u32; 3], a: [DVec3; 3], rhs: f64) -> Contact {
        Contact { corners, a, rhs }
    }

    #[test]
    fn hildreth_solves_small_programs() {
        // One vertex pulled along -x by the gradient, held at x >= 0.5 and y >= 0.25.
        let g = [DVec3::X];
        let cons = [
            contact([0, 0, 0], [DVec3::X, DVec3::ZERO, DVec3::ZERO], 0.5),
            contact([0, 0, 0], [DVec3::Y, DVec3::ZERO, DVec3::ZERO], 0.25),
        ];
        let dx = hildreth(&cons, &g, &[1.0]);
        assert!(
            dx[0].distance(DVec3::new(0.5, 0.25, 0.0)) < 1e-12,
            "{:?}",
            dx[0]
        );
        // No gradient, one constraint shared by two vertices with weights 1/2 each: the
        // shortest steps meeting it are equal, (1, 0, 0) each; with the second vertex twice as
        // free (tau 2), it takes twice the step: 1/2 x0 + 1/2 (2 x0) = 1 gives x0 = 2/3.
        let g = [DVec3::ZERO; 2];
        let half = DVec3::X * 0.5;
        let cons = [contact([0, 1, 1], [half, half, DVec3::ZERO], 1.0)];
        let dx = hildreth(&cons, &g, &[1.0, 1.0]);
        assert!(dx[0].distance(DVec3::X) < 1e-12 && dx[1].distance(DVec3::X) < 1e-12);
        let dx = hildreth(&cons, &g, &[1.0, 2.0]);
        assert!((dx[0].x - 2.0 / 3.0).abs() < 1e-12 && (dx[1].x - 4.0 / 3.0).abs() < 1e-12);
        // A constraint already met changes nothing.
        let cons = [contact([0, 1, 1], [half, half, DVec3::ZERO], -1.0)];
        let dx = hildreth(&cons, &[-DVec3::X, DVec3::ZERO], &[1.0, 1.0]);
        assert_eq!(dx, vec![DVec3::X, DVec3::ZERO]);
    }

    /// A torus about the z axis (radii 1 and 0.35), `n` x `m` quads split in two.
    fn torus(n: u32, m: u32) -> crate::TriMesh {
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for i in 0..n {
            let u = std::f64::consts::TAU * i as f64 / n as f64;
            for j in 0..m {
                let v = std::f64::consts::TAU * j as f64 / m as f64;
                let r = 1.0 + 0.35 * v.cos();
                positions.push([r * u.cos(), r * u.sin(), 0.35 * v.sin()]);
                let at = |a: u32, b: u32| (a % n) * m + b % m;
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            }
        }
        crate::TriMesh {
            positions,
            triangles,
        }
    }

    /// The joint descent on its own, from the smoothed voxel cage: its steps are linearised
    /// and Hildreth's solve is stopped early, so only the exact tests under which each vertex
    /// moves keep the cage valid. The independent check of the result, at the same margin,
    /// says they do, and the volume goes down.
    #[test]
    fn the_descent_keeps_the_cage_valid_and_lowers_its_volume() {
        let mesh = torus(64, 24);
        let (pos, tris, margin) = voxel_cage(&mesh);
        let index = MeshIndex::new(&mesh);
        let mut st = State::new(&pos, &tris, &index, margin, FIRST_REACH * margin);
        let before = st.volume();
        let moved = st.descend(DESCENT_STEPS);
        assert!(moved > 0);
        assert!(st.volume() < 0.99 * before, "{} -> {}", before, st.volume());
        let (p, t) = st.compact();
        assert_valid(&mesh, &p, t, margin);
    }

    /// The descent's constraints are the same whether the search prunes the boxes that can
    /// change nothing or not, for every face of cages held tight around a built torus and, when
    /// present, the shared horse (48k vertices, where the pruning matters), at bands from a
    /// tenth of an edge to two edges; and the pruning searches fewer leaves.
    #[test]
    fn the_contact_search_prunes_nothing_it_keeps() {
        let mut meshes = vec![("torus", torus(64, 24))];
        let path = shared_mesh("horse.ply");
        match crate::io::read_mesh(&path) {
            Ok(horse) => meshes.push(("horse", horse)),
            Err(_) => println!("skipped the horse: {} not readable", path.display()),
        }
        for (name, mesh) in &meshes {
            let (pos, tris, margin) = voxel_cage(mesh);
            let index = MeshIndex::new(mesh);
            let mut st = State::new(&pos, &tris, &index, margin, FIRST_REACH * margin);
            st.tighten(TIGHTEN_PASSES);
            let (mut leaves, mut pruned) = (0, 0);
            let mut kept = 0;
            for (f, &t) in st.cage.triangles().iter().enumerate() {
                if !st.cage.face_alive(f) {
                    continue;
                }
                let edge = st.pos(t[0]).distance(st.pos(t[1]));
                for band in [0.1 * edge, 0.6 * edge, 2.0 * edge] {
                    let gap = DESCENT_GAP * margin;
                    let (all, n) = st.contacts_searched(t, band, gap, false);
                    let (some, m) = st.contacts_searched(t, band, gap, true);
                    assert_eq!(all, some, "{name}: face {f} at band {band}");
                    (leaves, pruned, kept) = (leaves + n, pruned + m, kept + all.len());
                }
            }
            assert!(kept > 0, "{name}: no contacts at all");
            assert!(pruned < leaves, "{name}: {pruned} of {leaves} leaves");
            println!("{name}: {kept} contacts, {pruned} of {leaves} leaves searched");
        }
    }

    /// The public entry, which does not know the mesh's volume: targets given in any order
    /// are reached largest first, each with its exact count and valid by the independent
    /// check; a `keep_going` that answers false cancels.
    #[test]
    fn the_public_simplification_reaches_each_target_valid() {
        let mesh = torus(64, 24);
        let (pos, tris, margin) = voxel_cage(&mesh);
        let index = MeshIndex::new(&mesh);
        let mut reached = Vec::new();
        let go = |_: usize| true;
        let stats = simplify(&pos, &tris, &index, margin, &[60, 120], &go, |n, p, t| {
            assert_eq!(p.len(), n);
            assert_valid(&mesh, &p, t, margin);
            reached.push(n);
        })
        .unwrap();
        assert_eq!(reached, [120, 60]);
        assert_eq!(stats.vertices, 60);
        assert!(stats.collapses >= pos.len() - 60, "{stats:?}");
        let stop = |_: usize| false;
        let r = simplify(&pos, &tris, &index, margin, &[60], &stop, |_, _, _| {
            panic!("no target is reached once cancelled")
        });
        assert_eq!(r, Err(SimplifyError::Cancelled));
    }

    /// The shared mesh `name` (`CAGEGEN_MESHES` or `../shared/meshes`).
    fn shared_mesh(name: &str) -> std::path::PathBuf {
        std::env::var_os("CAGEGEN_MESHES")
            .map_or_else(
                || {
                    std::path::PathBuf::from(concat!(
                        env!("CARGO_MANIFEST_DIR"),
                        "/../shared/meshes"
                    ))
                },
                std::path::PathBuf::from,
            )
            .join(name)
    }

    /// The plain resolution-14 cage of `mesh`: positions, triangles and its margin.
    fn voxel_cage(mesh: &crate::TriMesh) -> (Vec<DVec3>, Vec<[u32; 3]>, f64) {
        let c = crate::cage(mesh, &crate::CageOptions::default().with_resolution(14)).unwrap();
        let pos = c.mesh.positions.iter().map(|&p| DVec3::from(p)).collect();
        (pos, c.mesh.triangles, c.report.margin)
    }

    /// Asserts that the independent checker finds the cage valid around `mesh` at `margin`
    /// (which includes a gap of at least the margin).
    fn assert_valid(mesh: &crate::TriMesh, p: &[DVec3], t: Vec<[u32; 3]>, margin: f64) {
        let cage = crate::TriMesh {
            positions: p.iter().map(|p| p.to_array()).collect(),
            triangles: t,
        };
        let r = crate::check(
            mesh,
            &cage,
            &crate::CheckOptions::default().with_margin(margin),
        );
        assert!(r.valid, "{:?}", r.failures);
        assert!(r.enclosure.min_gap >= margin);
    }

    thread_local! {
        /// Refusals held without a try on this thread ([`State::audit_held`]).
        pub(super) static HELD: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    }

    /// A refusal held without a try (its deciding faces did not change) would be refused
    /// again: `audit_held` tries each one anyway and fails the test if the collapse passes.
    /// On a built torus from a voxel cage, and on the shared torus from its offset at 250
    /// vertices, where the reach grows past refusals held (a hold that forgot the reach let
    /// collapses through there, and this test failed on it).
    #[test]
    fn refusals_held_without_a_try_would_be_refused_again() {
        let mesh = torus(64, 24);
        let (pos, tris, margin) = voxel_cage(&mesh);
        let index = MeshIndex::new(&mesh);
        let st = State::new(&pos, &tris, &index, margin, FIRST_REACH * margin);
        let mut run = Collapses::new(st, None);
        HELD.with(|h| h.set(0));
        run.collapse_to(60, &|_| true).unwrap();
        let held = HELD.with(|h| h.get());
        assert!(held > 100, "{held} held for {:?}", run.stats);
        let (p, t) = run.st.compact();
        assert_valid(&mesh, &p, t, margin);
        let path = shared_mesh("torus.STL");
        let Ok(shared) = crate::io::read_mesh(&path) else {
            println!("skipped the torus: {} not readable", path.display());
            return;
        };
        HELD.with(|h| h.set(0));
        let opts = crate::CageOptions::default().with_target_vertices(250);
        let c = crate::cage(&shared, &opts).unwrap();
        assert_eq!(c.mesh.positions.len(), 250);
        assert!(HELD.with(|h| h.get()) > 100);
    }

    /// The refinement keeps the count exact and never ends farther from the mesh than it
    /// started; the independent check, at the same margin, finds its cage valid.
    #[test]
    fn the_refinement_keeps_the_count_and_never_loses_ground() {
        let mesh = torus(64, 24);
        let (pos, tris, margin) = voxel_cage(&mesh);
        let index = MeshIndex::new(&mesh);
        let st = State::new(&pos, &tris, &index, margin, FIRST_REACH * margin);
        let mut run = Collapses::new(st, None);
        let go = |_: usize| true;
        run.collapse_to(60, &go).unwrap();
        run.polish();
        let before = run.st.farthest();
        let (p, t) = run.refine(60, &go).unwrap();
        assert_eq!(p.len(), 60);
        let mut after = State::new(&p, &t, &index, margin, FIRST_REACH * margin);
        assert!(
            after.farthest() <= before,
            "{} > {before}",
            after.farthest()
        );
        assert_valid(&mesh, &p, t, margin);
    }

    /// The refinement's score: the farthest distance's ratio to the first cage's, times the
    /// ratio of the volumes between cage and mesh when the mesh's volume is known and both
    /// cages stand above it.
    #[test]
    fn the_refinement_weighs_the_farthest_point_against_the_volume_between() {
        let first = (2.0, 11.0);
        assert_eq!(refinement_score((1.5, 12.0), first, None), 0.75);
        // 25 % nearer, 100 % more volume between: worse than the first.
        assert_eq!(refinement_score((1.5, 12.0), first, Some(10.0)), 1.5);
        assert_eq!(refinement_score((1.5, 10.5), first, Some(10.0)), 0.375);
        assert_eq!(refinement_score(first, first, Some(10.0)), 1.0);
        // A mesh volume the first cage does not stand above says nothing; a later cage below
        // it has no volume between.
        assert_eq!(refinement_score((1.5, 12.0), first, Some(11.5)), 0.75);
        assert_eq!(refinement_score((1.5, 9.5), first, Some(10.0)), 0.0);
        // A first cage at the mesh leaves the distances themselves.
        assert_eq!(refinement_score((0.5, 12.0), (0.0, 11.0), None), 0.5);
    }

    /// On the torus's 40-vertex cage, the same rounds of refinement with and without the
    /// mesh's volume: without it the cage of the least farthest distance is kept; with it
    /// another, a little farther out and less roomy, whose score is lower than that one's and
    /// no higher than the first cage's.
    #[test]
    fn with_the_mesh_volume_the_refinement_keeps_the_best_trade() {
        let mesh = torus(64, 24);
        let (pos, tris, margin) = voxel_cage(&mesh);
        let index = MeshIndex::new(&mesh);
        let volume = mesh.signed_volume().abs();
        let go = |_: usize| true;
        let refined = |mesh_volume| {
            let st = State::new(&pos, &tris, &index, margin, FIRST_REACH * margin);
            let mut run = Collapses::new(st, mesh_volume);
            run.collapse_to(40, &go).unwrap();
            run.polish();
            let (p, t) = run.st.compact();
            let mut first = State::new(&p, &t, &index, margin, 1.0);
            let first = (first.farthest(), first.volume());
            let (p, t) = run.refine(40, &go).unwrap();
            let mut kept = State::new(&p, &t, &index, margin, 1.0);
            (first, (kept.farthest(), kept.volume()), p.len())
        };
        let (first, by_volume, n) = refined(Some(volume));
        let (first_again, by_distance, _) = refined(None);
        assert_eq!((first, n), (first_again, 40));
        let score = |c| refinement_score(c, first, Some(volume));
        assert!(score(by_volume) <= 1.0, "{by_volume:?} against {first:?}");
        assert!(
            score(by_volume) < score(by_distance),
            "{by_volume:?}, {by_distance:?}"
        );
        assert!(by_distance.0 < by_volume.0 && by_volume.1 < by_distance.1);
        assert!(by_distance.0 <= first.0);
    }

    /// The reshaping after the refinement, on the torus's 120-vertex cage: the count, the
    /// validity, the volume, the farthest point and both shape figures are no worse, and some
    /// shape figure is better (a round was kept, and it widened triangles).
    #[test]
    fn reshaping_leaves_the_cage_no_worse_and_better_shaped() {
        let mesh = torus(64, 24);
        let (pos, tris, margin) = voxel_cage(&mesh);
        let index = MeshIndex::new(&mesh);
        let reach = FIRST_REACH * margin;
        let mut run = Collapses::new(State::new(&pos, &tris, &index, margin, reach), None);
        let go = |_: usize| true;
        run.collapse_to(120, &go).unwrap();
        run.polish();
        let (p, t) = run.refine(120, &go).unwrap();
        let mut before = State::new(&p, &t, &index, margin, reach);
        let within = Within {
            margin,
            reach,
            mesh_volume: None,
        };
        let (p2, t2) = reshaped(p, t, &index, within);
        let mut after = State::new(&p2, &t2, &index, margin, reach);
        assert_eq!(p2.len(), 120);
        assert!(after.volume() <= before.volume());
        assert!(after.farthest() <= before.farthest());
        let (s0, s1) = (before.shape(), after.shape());
        assert!(
            s1.under_10_degrees <= s0.under_10_degrees,
            "{s0:?} -> {s1:?}"
        );
        assert!(
            s1.median_smallest_angle >= s0.median_smallest_angle,
            "{s0:?} -> {s1:?}"
        );
        assert!(
            s1.under_10_degrees < s0.under_10_degrees
                || s1.median_smallest_angle > s0.median_smallest_angle
                || s1.smallest_angle > s0.smallest_angle,
            "no shape figure better: {s0:?} -> {s1:?}"
        );
        assert_valid(&mesh, &p2, t2, margin);
    }
}
