//! Fitting a subdivision surface to a dense mesh: closest-point iterations over sparse normal
//! equations, progressive over the subdivision levels (Suzuki et al. 1999; Ma et al. 2004).
//!
//! With the mesh normalized to `[-1, 1]^3` (centred, its longest bounding-box side spanning 2),
//! each iteration takes the limit surface sampled at the vertices of level `l + s` (`l` the
//! control level being fitted, `s` = `sample_levels`), finds the nearest mesh point `q_i` of
//! every sample `a_i V` (`a_i` a row of the limit stencils) and the nearest surface point
//! `b_j V` of every mesh vertex `m_j` (`b_j` a barycentric mix of three sample rows), and solves
//!
//! `min (1/n_a) sum |a_i V - q_i|^2_M + (1/n_b) sum |b_j V - m_j|^2_M + smoothness (1/n_c) |L V|^2`
//!
//! for the `n_c` control points `V`. `|u|^2_M = u^T M u` with `M = alpha I + (1 - alpha) n n^T`,
//! `n` the unit direction of the correspondence (the gradient of the distance) and `alpha` =
//! `tangential_weight`: for small `alpha` a correspondence costs mostly its distance to the
//! tangent plane, so the surface can slide along the mesh, as in squared-distance minimization
//! (Pottmann and Leopoldseder, CAGD 20(6), 2003; Cheng, Wang et al., Pacific Graphics 2004),
//! which converges in far fewer iterations than the point-to-point distances of Suzuki et al.
//! (`alpha = 1`). `L` is the uniform (umbrella) Laplacian of the control mesh. The data terms
//! are mean squared distances and `L` has unit-free weights, so `smoothness` is a pure number,
//! independent of the mesh's size, scale and sampling density.
//!
//! The coupled `3 n_c x 3 n_c` normal equations are solved by conjugate gradients preconditioned
//! with the point-to-point normal matrix `P` (one `n_c x n_c` matrix for all three coordinates),
//! factored by faer's sparse Cholesky: `alpha P <= N <= P`, so the preconditioned condition
//! number is at most `1 / alpha`. `P` lives on one sparsity pattern per level (every pair of
//! control points that can share a surface triangle), so its symbolic factorization is done once
//! per level and only the numeric one each iteration.
//!
//! The error that matters for a fit is usually the max-norm one, which least squares do not
//! minimise: once they stop improving (or use up their iterations), each correspondence's
//! weight is multiplied by its distance over the weighted mean (Lawson's algorithm for minimax
//! approximation, mixed with uniform weights by `minimax`), so the fit moves toward the points
//! left farthest.
//!
//! Each iteration logs the two-sided max-norm (Hausdorff) and RMS distances between the sampled
//! surface and the mesh: samples to the mesh, and mesh vertices and face centroids to the
//! samples' triangulation. The final figures are measured the same way on a triangulation
//! `measure_levels` finer, so that they are not just the errors where the fit was made.

use super::sparse::{RowBuilder, SparseMatrix};
use super::topology::Topology;
use super::{ControlMesh, LimitStencils, SubdivError};
use crate::geom::bvh::Bvh;
use crate::geom::predicates::{closest_point_triangle, point_triangle_distance2, tri_aabb, Tri};
use crate::mesh::MeshIndex;
use crate::mesh::TriMesh;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Mat, Side};
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Options of [`fit`]. Build them from [`FitOptions::default`] with the `with_*` methods, or
/// deserialize them (every field is optional there; unknown fields are refused).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct FitOptions {
    /// Subdivision steps of the control mesh whose points are fitted: the returned control mesh
    /// is the input one refined `levels` times, its points fitted (the paper's "one
    /// subdivision", 693 -> 2766 vertices, is `levels = 1`). `0` fits the input's own points.
    /// Default value: 1.
    pub levels: usize,
    /// Further steps that give the surface samples: the limit positions of the vertices of
    /// level `levels + sample_levels`, which are also the vertices of the returned surface and
    /// the points the errors are measured on. At least 1. Default value: 2.
    pub sample_levels: usize,
    /// Further steps, beyond the sample level, of the surface the final errors are measured on
    /// and that [`FitResult::surface`] holds: finer than the fitting samples, so that the
    /// reported maximum is not just the maximum at the points that were fitted. Default value:
    /// 1.
    pub measure_levels: usize,
    /// Most closest-point iterations (solves) of least squares per level, and half as many of
    /// the max-norm reweighting after them (see [`FitOptions::minimax`]). Default value: 12.
    pub iterations: usize,
    /// Weight of the Laplacian term relative to the mean squared distances (a pure number; see
    /// the module documentation). Default value: 1e-3.
    pub smoothness: f64,
    /// A level stops when an iteration lowers neither the max-norm nor the RMS error by this
    /// fraction of its best value so far. Default value: 1e-3.
    pub tolerance: f64,
    /// Most mesh vertices that pull on the surface (an even subsample of them when the mesh has
    /// more; 0 turns the mesh-to-surface term off). Default value: 100000.
    pub mesh_samples: usize,
    /// Weight of the tangential part of each squared distance, in `[0, 1]`: 1 is the plain
    /// point-to-point distance of Suzuki et al., smaller values measure mostly along the
    /// distance gradient (towards the tangent plane, as in squared-distance minimization), which
    /// lets the surface slide along the mesh and converges in fewer iterations. Must be above
    /// 0. Default value: 0.02.
    pub tangential_weight: f64,
    /// Fit each coarser level in turn before refining (Suzuki et al.'s progressive fitting);
    /// when false, the input is refined `levels` times and only the finest level is fitted.
    /// Default value: true.
    pub coarse_first: bool,
    /// Share of the correspondences' weight that follows Lawson's update toward the smallest
    /// maximum distance, in `[0, 1)`; the rest stays uniform, for the RMS error. Each level
    /// starts with least squares (uniform weights) and, when they stop improving or after
    /// `iterations`, goes on with the update for up to `iterations / 2` more; 0 keeps least
    /// squares alone. Default value: 0.3 (one level from a 700-vertex cage, max-norm error
    /// against least squares alone: horse 7.4e-3 against 1.02e-2, armadillo 1.48e-2 against
    /// 1.91e-2, rocker arm 5.1e-3 against 5.5e-3).
    pub minimax: f64,
}

impl FitOptions {
    /// The default options.
    pub const DEFAULT: FitOptions = FitOptions {
        levels: 1,
        sample_levels: 2,
        measure_levels: 1,
        iterations: 12,
        smoothness: 1e-3,
        tolerance: 1e-3,
        mesh_samples: 100_000,
        tangential_weight: 0.02,
        coarse_first: true,
        minimax: 0.3,
    };

    /// With `levels` fitted subdivision steps.
    pub const fn with_levels(mut self, levels: usize) -> Self {
        self.levels = levels;
        self
    }

    /// With `sample_levels` further steps for the samples.
    pub const fn with_sample_levels(mut self, sample_levels: usize) -> Self {
        self.sample_levels = sample_levels;
        self
    }

    /// With `measure_levels` further steps for the final measurement.
    pub const fn with_measure_levels(mut self, measure_levels: usize) -> Self {
        self.measure_levels = measure_levels;
        self
    }

    /// With at most `iterations` solves per level.
    pub const fn with_iterations(mut self, iterations: usize) -> Self {
        self.iterations = iterations;
        self
    }

    /// With this Laplacian weight.
    pub const fn with_smoothness(mut self, smoothness: f64) -> Self {
        self.smoothness = smoothness;
        self
    }

    /// With this relative stopping tolerance.
    pub const fn with_tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }

    /// With at most `mesh_samples` mesh vertices pulling on the surface.
    pub const fn with_mesh_samples(mut self, mesh_samples: usize) -> Self {
        self.mesh_samples = mesh_samples;
        self
    }

    /// With this tangential weight.
    pub const fn with_tangential_weight(mut self, tangential_weight: f64) -> Self {
        self.tangential_weight = tangential_weight;
        self
    }

    /// Progressive (true) or finest-level-only (false) fitting.
    pub const fn with_coarse_first(mut self, coarse_first: bool) -> Self {
        self.coarse_first = coarse_first;
        self
    }

    /// With this share of Lawson weights ([`FitOptions::minimax`]).
    pub const fn with_minimax(mut self, minimax: f64) -> Self {
        self.minimax = minimax;
        self
    }
}

impl Default for FitOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The errors of one state of the surface, all in the normalized frame (the mesh scaled so that
/// its longest bounding-box side spans 2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FitIteration {
    /// Control level being fitted.
    pub level: usize,
    /// Solves done so far at this level (0: the surface before the first solve).
    pub iteration: usize,
    /// Two-sided Hausdorff distance on the samples: the larger of the two maxima below.
    pub max_error: f64,
    /// Root mean square of the distances of both sample sets together.
    pub rms_error: f64,
    /// Largest distance from a surface sample to the mesh.
    pub surface_to_mesh_max: f64,
    /// Largest distance from a mesh vertex or face centroid to the surface.
    pub mesh_to_surface_max: f64,
    /// Seconds since the fit started.
    pub seconds: f64,
}

/// Where the time went, in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct FitTimings {
    /// Stencils, sparsity patterns, symbolic factorizations and the fixed part of the normal
    /// matrices.
    pub setup: f64,
    /// Surface hierarchies and closest-point queries (including the error measurements).
    pub correspondences: f64,
    /// Assembly, numeric factorizations and solves.
    pub solve: f64,
    /// Everything.
    pub total: f64,
}

/// What [`fit`] returns. Positions are in the mesh's own units; errors are in the normalized
/// frame (multiply by `1 / scale` for mesh units).
#[derive(Clone, Debug, PartialEq)]
pub struct FitResult {
    /// The fitted control mesh: the input refined [`FitOptions::levels`] times, same scheme.
    pub control: ControlMesh,
    /// The fitted limit surface at the vertices of level `levels + sample_levels +
    /// measure_levels` of the input, triangulated (quads split): the surface the final errors
    /// are measured on.
    pub surface: TriMesh,
    /// Every state measured while fitting, level by level, in order (on the fitting samples).
    pub iterations: Vec<FitIteration>,
    /// Final two-sided max-norm error, measured on [`FitResult::surface`]: the larger of the two
    /// maxima below.
    pub max_error: f64,
    /// Final RMS error over both sample sets.
    pub rms_error: f64,
    /// Final largest distance from a vertex of `surface` to the mesh.
    pub surface_to_mesh_max: f64,
    /// Final largest distance from a mesh vertex or face centroid to `surface`.
    pub mesh_to_surface_max: f64,
    /// Normalized length per mesh unit (2 / the longest side of the mesh's bounding box).
    pub scale: f64,
    /// Time spent.
    pub seconds: FitTimings,
}

/// Fits the limit surface of `control` to `mesh`. The scheme is the control mesh's (Loop for
/// triangles, Catmull-Clark for quads); a cage from [`crate::cage`] is a good start, being
/// close to the mesh and of its topology (a cage whose genus differs from the mesh's leaves
/// handles or bridges the surface cannot lose, and large errors there). Each fitted level
/// multiplies the work and memory by about 4: `levels` 2 on a cage of 1000 vertices fits
/// 16000 control points to about 250000 samples.
///
/// # Errors
/// [`SubdivError::EmptyMesh`], `MeshVertexOutOfRange`, `NonFiniteMesh`, `FlatMesh` for the mesh;
/// the control mesh errors of [`ControlMesh::validate`]; `BadOption` for a `sample_levels` of 0,
/// a `tangential_weight` outside `(0, 1]`, or a negative or non-finite `smoothness` or
/// `tolerance`; `TooLarge`; `Singular` (only with `smoothness` 0); `Bug`.
pub fn fit(
    mesh: &TriMesh,
    control: &ControlMesh,
    opts: &FitOptions,
) -> Result<FitResult, SubdivError> {
    let start = Instant::now();
    let mut seconds = FitTimings::default();
    check_options(opts)?;
    let (center, scale) = frame(mesh)?;
    control.validate()?;
    check_size(control, opts)?;
    let to_unit = |p: &[f64; 3]| ((DVec3::from(*p) - center) * scale).to_array();
    let unit_mesh = TriMesh::new(
        mesh.positions.iter().map(to_unit).collect(),
        mesh.triangles.clone(),
    );
    let mut current = control.clone();
    for p in current.positions_mut().iter_mut() {
        *p = to_unit(p);
    }
    let targets = Targets::new(&unit_mesh, opts.mesh_samples);
    seconds.setup += start.elapsed().as_secs_f64();

    let mut iterations = Vec::new();
    let best = fit_levels(
        &mut current,
        &targets,
        opts,
        start,
        &mut seconds,
        &mut iterations,
    )?;
    let t = Instant::now();
    let (unit_surface, errors) = final_surface(best, &current, &targets, opts)?;
    seconds.correspondences += t.elapsed().as_secs_f64();
    let to_world = |p: &[f64; 3]| (DVec3::from(*p) / scale + center).to_array();
    for p in current.positions_mut().iter_mut() {
        *p = to_world(p);
    }
    let surface = TriMesh::new(
        unit_surface.positions.iter().map(to_world).collect(),
        unit_surface.triangles,
    );
    seconds.total = start.elapsed().as_secs_f64();
    Ok(FitResult {
        control: current,
        surface,
        iterations,
        max_error: errors.max,
        rms_error: errors.rms,
        surface_to_mesh_max: errors.surface_to_mesh_max,
        mesh_to_surface_max: errors.mesh_to_surface_max,
        scale,
        seconds,
    })
}

/// Refuses before allocating what cannot be indexed: the finest triangulation has this many
/// faces.
fn check_size(control: &ControlMesh, opts: &FitOptions) -> Result<(), SubdivError> {
    let steps = opts.levels + opts.sample_levels + opts.measure_levels;
    let finest = u32::try_from(steps)
        .ok()
        .and_then(|k| 4usize.checked_pow(k))
        .and_then(|f| f.checked_mul(2 * control.face_count()))
        .filter(|&f| f < u32::MAX as usize);
    if finest.is_none() {
        return Err(SubdivError::TooLarge { count: usize::MAX });
    }
    Ok(())
}

/// Refines `current` level by level, fitting the levels the options ask for (every level, or
/// only the last); `current` ends as the fitted finest control mesh. The state of the last
/// fitted level.
fn fit_levels(
    current: &mut ControlMesh,
    targets: &Targets,
    opts: &FitOptions,
    start: Instant,
    seconds: &mut FitTimings,
    iterations: &mut Vec<FitIteration>,
) -> Result<State, SubdivError> {
    let mut final_state = None;
    for level in 0..=opts.levels {
        if level > 0 {
            *current = current.subdivide(1)?;
        }
        if level < opts.levels && !opts.coarse_first {
            continue;
        }
        let (state, fitted) = fit_level(current, level, targets, opts, start, seconds, iterations)?;
        *current.positions_mut() = fitted;
        final_state = Some(state);
    }
    final_state.ok_or(SubdivError::Bug { level: opts.levels })
}

/// The surface the final errors are measured on and those errors: the last level's samples,
/// or a finer triangulation of the fitted `current` when `measure_levels` asks for one.
fn final_surface(
    best: State,
    current: &ControlMesh,
    targets: &Targets,
    opts: &FitOptions,
) -> Result<(TriMesh, Errors), SubdivError> {
    Ok(if opts.measure_levels == 0 {
        (TriMesh::new(best.points, best.triangles), best.errors)
    } else {
        let fine = current.limit_surface(opts.sample_levels + opts.measure_levels)?;
        let points: Vec<DVec3> = fine.positions.iter().map(|&p| p.into()).collect();
        let index = SurfaceIndex::new(&points, fine.triangles.clone());
        let errors = correspond(&points, &index, targets, &mut Vec::new(), &mut Vec::new());
        (fine, errors)
    })
}

fn check_options(o: &FitOptions) -> Result<(), SubdivError> {
    if o.sample_levels == 0 {
        return Err(SubdivError::BadOption {
            option: "sample_levels",
        });
    }
    if !(o.smoothness >= 0.0 && o.smoothness.is_finite()) {
        return Err(SubdivError::BadOption {
            option: "smoothness",
        });
    }
    if !(o.tangential_weight > 0.0 && o.tangential_weight <= 1.0) {
        return Err(SubdivError::BadOption {
            option: "tangential_weight",
        });
    }
    if !(o.minimax >= 0.0 && o.minimax < 1.0) {
        return Err(SubdivError::BadOption { option: "minimax" });
    }
    if !(o.tolerance >= 0.0 && o.tolerance.is_finite()) {
        return Err(SubdivError::BadOption {
            option: "tolerance",
        });
    }
    Ok(())
}

/// Center and scale that map the mesh's bounding box into `[-1, 1]^3`, its longest side onto
/// `[-1, 1]`.
fn frame(mesh: &TriMesh) -> Result<(DVec3, f64), SubdivError> {
    if mesh.triangles.is_empty() {
        return Err(SubdivError::EmptyMesh);
    }
    let n = mesh.positions.len();
    for (f, t) in mesh.triangles.iter().enumerate() {
        if let Some(&v) = t.iter().find(|&&v| v as usize >= n) {
            return Err(SubdivError::MeshVertexOutOfRange {
                face: f,
                vertex: v,
                count: n,
            });
        }
    }
    let b = mesh.bounds();
    if let Some(i) = mesh
        .positions
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(SubdivError::NonFiniteMesh { vertex: i });
    }
    let side = (b.max - b.min).max_element();
    if !(side > 0.0 && side.is_finite()) {
        return Err(SubdivError::FlatMesh);
    }
    Ok((b.center(), 2.0 / side))
}

/// The dense mesh prepared once: its index, the points measured against the surface (used
/// vertices and face centroids) and which of them pull on the surface.
struct Targets {
    index: MeshIndex,
    points: Vec<DVec3>,
    pulling: Vec<usize>,
}

impl Targets {
    fn new(mesh: &TriMesh, most: usize) -> Targets {
        let mut used = vec![false; mesh.positions.len()];
        for t in &mesh.triangles {
            for &v in t {
                used[v as usize] = true;
            }
        }
        let mut points: Vec<DVec3> = (0..mesh.positions.len())
            .filter(|&v| used[v])
            .map(|v| DVec3::from(mesh.positions[v]))
            .collect();
        let vertices = points.len();
        points.extend((0..mesh.triangles.len()).map(|t| {
            let [a, b, c] = mesh.tri(t);
            (a + b + c) / 3.0
        }));
        let pulling = if most == 0 {
            Vec::new()
        } else if vertices <= most {
            (0..vertices).collect()
        } else {
            // An even spread in file order: k * vertices / most for k < most.
            (0..most).map(|k| k * vertices / most).collect()
        };
        Targets {
            index: MeshIndex::new(mesh),
            points,
            pulling,
        }
    }
}

/// A measured surface state.
struct State {
    points: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    errors: Errors,
}

/// The nearest point of a triangle set to a query: triangle, point, the direction along which
/// the distance grows (unit), distance.
#[derive(Clone, Copy)]
struct Hit {
    tri: u32,
    point: DVec3,
    normal: DVec3,
    dist: f64,
}

/// Nearest point of the indexed triangles to `p`. `hint` (a triangle near the last answer, or
/// `u32::MAX`) bounds the search from the start.
fn nearest(tris: &[Tri], bvh: &Bvh, p: DVec3, hint: u32) -> Hit {
    let d2 = |i: u32| point_triangle_distance2(p, &tris[i as usize]);
    let bound = if (hint as usize) < tris.len() {
        d2(hint)
    } else {
        f64::INFINITY
    };
    let tri = match bvh.nearest_within(p, bound, &mut |i| d2(i)) {
        Some((t, _)) => t,
        None if bound.is_finite() => hint,
        None => {
            return Hit {
                tri: 0,
                point: p,
                normal: DVec3::ZERO,
                dist: 0.0,
            }
        }
    };
    let t = &tris[tri as usize];
    let point = closest_point_triangle(p, t);
    let dist = point.distance(p);
    // The distance gradient is (p - point) / dist off the surface; on it, the face normal.
    let normal = if dist > 1e-12 {
        (p - point) / dist
    } else {
        (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero()
    };
    Hit {
        tri,
        point,
        normal,
        dist,
    }
}

/// Errors of one surface state.
#[derive(Clone, Copy)]
struct Errors {
    max: f64,
    rms: f64,
    surface_to_mesh_max: f64,
    mesh_to_surface_max: f64,
}

/// The current surface prepared for queries: its triangles and a hierarchy that is built once
/// per level and refitted as the points move (the connectivity does not change).
struct SurfaceIndex {
    triangles: Vec<[u32; 3]>,
    tris: Vec<Tri>,
    bvh: Bvh,
}

impl SurfaceIndex {
    fn new(points: &[DVec3], triangles: Vec<[u32; 3]>) -> SurfaceIndex {
        let mut s = SurfaceIndex {
            triangles,
            tris: Vec::new(),
            bvh: Bvh::default(),
        };
        s.update(points);
        s.bvh = Bvh::build(&s.tris.par_iter().map(tri_aabb).collect::<Vec<_>>());
        s
    }

    fn update(&mut self, points: &[DVec3]) {
        self.tris = self
            .triangles
            .par_iter()
            .map(|t| t.map(|i| points[i as usize]))
            .collect();
        if !self.bvh.is_empty() {
            self.bvh
                .refit(&self.tris.par_iter().map(tri_aabb).collect::<Vec<_>>());
        }
    }
}

/// Nearest mesh point of every surface sample and nearest surface point of every measured mesh
/// point, warm-started from the previous answers, and the two-sided errors.
fn correspond(
    points: &[DVec3],
    surface: &SurfaceIndex,
    targets: &Targets,
    on_mesh: &mut Vec<Hit>,
    on_surface: &mut Vec<Hit>,
) -> Errors {
    let hint = |h: &[Hit], i: usize| h.get(i).map_or(u32::MAX, |h| h.tri);
    let mesh = &targets.index;
    let s2m: Vec<Hit> = points
        .par_iter()
        .enumerate()
        .map(|(i, &p)| nearest(&mesh.tris, &mesh.bvh, p, hint(on_mesh, i)))
        .collect();
    let m2s: Vec<Hit> = targets
        .points
        .par_iter()
        .enumerate()
        .map(|(i, &m)| nearest(&surface.tris, &surface.bvh, m, hint(on_surface, i)))
        .collect();
    let max_of = |h: &[Hit]| h.iter().map(|x| x.dist).fold(0.0, f64::max);
    let sum2 = |h: &[Hit]| h.iter().map(|x| x.dist * x.dist).sum::<f64>();
    let (a, b) = (max_of(&s2m), max_of(&m2s));
    let errors = Errors {
        max: a.max(b),
        rms: ((sum2(&s2m) + sum2(&m2s)) / (s2m.len() + m2s.len()) as f64).sqrt(),
        surface_to_mesh_max: a,
        mesh_to_surface_max: b,
    };
    *on_mesh = s2m;
    *on_surface = m2s;
    errors
}

/// Fits the control points of one level; returns the best state and its control points.
fn fit_level(
    control: &ControlMesh,
    level: usize,
    targets: &Targets,
    opts: &FitOptions,
    start: Instant,
    seconds: &mut FitTimings,
    log: &mut Vec<FitIteration>,
) -> Result<(State, Vec<[f64; 3]>), SubdivError> {
    let t0 = Instant::now();
    let mut ls = LevelSystem::new(control, level, targets, opts)?;
    seconds.setup += t0.elapsed().as_secs_f64();

    let mut v: Vec<DVec3> = control.positions().iter().map(|&p| p.into()).collect();
    let mut best: Option<(State, Vec<DVec3>)> = None;
    let (mut best_max, mut best_rms) = (f64::INFINITY, f64::INFINITY);
    let (mut on_mesh, mut on_surface) = (Vec::new(), Vec::new());
    let mut row: Vec<(u32, f64)> = Vec::new();
    let mut surface: Option<SurfaceIndex> = None;
    let mut samples = Lawson::new(ls.stencils.matrix.rows());
    let mut pulling = Lawson::new(targets.pulling.len());
    let mut reweigh_from: Option<usize> = None;
    for iteration in 0.. {
        let t1 = Instant::now();
        let points = ls.stencils.matrix.apply_vec(&v);
        let index = match surface.as_mut() {
            Some(s) => {
                s.update(&points);
                s
            }
            None => surface.insert(SurfaceIndex::new(&points, ls.stencils.triangles.clone())),
        };
        let errors = correspond(&points, index, targets, &mut on_mesh, &mut on_surface);
        seconds.correspondences += t1.elapsed().as_secs_f64();
        log.push(FitIteration {
            level,
            iteration,
            max_error: errors.max,
            rms_error: errors.rms,
            surface_to_mesh_max: errors.surface_to_mesh_max,
            mesh_to_surface_max: errors.mesh_to_surface_max,
            seconds: start.elapsed().as_secs_f64(),
        });
        let improved = errors.max < best_max * (1.0 - opts.tolerance)
            || errors.rms < best_rms * (1.0 - opts.tolerance);
        if errors.max < best_max || best.is_none() {
            let state = State {
                points: points.iter().map(|p| p.to_array()).collect(),
                triangles: Vec::new(),
                errors,
            };
            best = Some((state, v.clone()));
        }
        best_max = best_max.min(errors.max);
        best_rms = best_rms.min(errors.rms);
        // Least squares first, while they make progress, for up to `iterations` solves (the
        // RMS error falls); then Lawson's weights for up to half as many more, while either
        // error still beats its best.
        let least_squares_done = !improved || iteration == opts.iterations;
        match reweigh_from {
            None if least_squares_done && opts.minimax > 0.0 => reweigh_from = Some(iteration),
            None if least_squares_done => break,
            Some(from) if !improved || iteration == from + opts.iterations / 2 => break,
            _ => {}
        }

        let t2 = Instant::now();
        if reweigh_from.is_some() {
            samples.update(|i| on_mesh[i].dist, opts.minimax);
            pulling.update(|k| on_surface[targets.pulling[k]].dist, opts.minimax);
        }
        let weights = [samples.weights.as_slice(), pulling.weights.as_slice()];
        v = ls.solve(index, &on_mesh, &on_surface, weights, &mut row, v)?;
        seconds.solve += t2.elapsed().as_secs_f64();
    }
    let (mut state, fitted) = best.ok_or(SubdivError::Bug { level })?;
    state.triangles = ls.stencils.triangles;
    Ok((state, fitted.iter().map(|p| p.to_array()).collect()))
}

/// Lawson's update toward the smallest largest distance (Lawson 1961; Rice and Usow, Math.
/// Comp. 22, 1968) for one set of correspondences: each one's weight is multiplied by its
/// distance over the weighted mean distance, so that weight gathers where the surface and the
/// mesh stay far apart. `weights` mixes these (a share `minimax`) with uniform ones, which keep
/// the RMS error low. Both have mean 1.
struct Lawson {
    lawson: Vec<f64>,
    weights: Vec<f64>,
}

impl Lawson {
    fn new(n: usize) -> Lawson {
        Lawson {
            lawson: vec![1.0; n],
            weights: vec![1.0; n],
        }
    }

    fn update(&mut self, dist: impl Fn(usize) -> f64, minimax: f64) {
        if minimax == 0.0 || self.lawson.is_empty() {
            return;
        }
        let total: f64 = (0..self.lawson.len())
            .map(|k| self.lawson[k] * dist(k))
            .sum();
        if !(total > 0.0 && total.is_finite()) {
            return;
        }
        let n = self.lawson.len() as f64;
        for (k, w) in self.lawson.iter_mut().enumerate() {
            *w *= n * dist(k) / total;
        }
        for (p, &w) in self.weights.iter_mut().zip(&self.lawson) {
            *p = (1.0 - minimax) + minimax * w;
        }
    }
}

/// What one level's fit keeps across its iterations: the sample stencils, the Laplacian, the
/// weights of the three terms and the normal matrix with its symbolic factorization.
struct LevelSystem<'a> {
    level: usize,
    targets: &'a Targets,
    stencils: LimitStencils,
    /// The transpose of `stencils.matrix`.
    at: SparseMatrix,
    /// Number of control points.
    nc: usize,
    laplacian: SparseMatrix,
    lt: SparseMatrix,
    /// Weights of the sample, mesh-point and smoothness terms.
    wa: f64,
    wb: f64,
    wl: f64,
    system: Normal,
    symbolic: SymbolicLlt<u32>,
    metric: Metric,
}

impl<'a> LevelSystem<'a> {
    /// The matrices of `control`'s level and the symbolic factorization of its normal matrix.
    fn new(
        control: &ControlMesh,
        level: usize,
        targets: &'a Targets,
        opts: &FitOptions,
    ) -> Result<LevelSystem<'a>, SubdivError> {
        let stencils = control.limit_stencils(opts.sample_levels)?;
        let a = &stencils.matrix;
        let at = a.transpose();
        let nc = control.positions().len();
        let laplacian = uniform_laplacian(control)?;
        let lt = laplacian.transpose();
        let wa = 1.0 / a.rows() as f64;
        let wb = if targets.pulling.is_empty() {
            0.0
        } else {
            1.0 / targets.pulling.len() as f64
        };
        let wl = opts.smoothness / nc as f64;
        let mut system = Normal::new(nc, a, &stencils.triangles, &stencils.parents, &laplacian);
        system.set_fixed(a, wa, &laplacian, wl);
        let symbolic = SymbolicLlt::try_new(system.symbolic(), Side::Lower)
            .map_err(|_| SubdivError::Bug { level })?;
        Ok(LevelSystem {
            level,
            targets,
            stencils,
            at,
            nc,
            laplacian,
            lt,
            wa,
            wb,
            wl,
            system,
            symbolic,
            metric: Metric(opts.tangential_weight),
        })
    }

    /// One solve: the control points that best fit the correspondences `on_mesh` (of the
    /// samples) and `on_surface` (of the mesh points, on the surface `index`), from `v`.
    fn solve(
        &mut self,
        index: &SurfaceIndex,
        on_mesh: &[Hit],
        on_surface: &[Hit],
        [sample_weights, pull]: [&[f64]; 2],
        row: &mut Vec<(u32, f64)>,
        v: Vec<DVec3>,
    ) -> Result<Vec<DVec3>, SubdivError> {
        let (b, foot_normals) = self.pull_feet(index, on_surface, [sample_weights, pull], row)?;
        let (a, targets, metric, wa, wb) = (
            &self.stencils.matrix,
            self.targets,
            self.metric,
            self.wa,
            self.wb,
        );
        let bt = b.transpose();
        let sample_targets: Vec<DVec3> = on_mesh
            .iter()
            .zip(sample_weights)
            .map(|(h, &w)| metric.apply(h.normal, h.point) * (wa * w))
            .collect();
        let mesh_targets: Vec<DVec3> = targets
            .pulling
            .iter()
            .zip(&foot_normals)
            .zip(pull)
            .map(|((&k, &n), &w)| metric.apply(n, targets.points[k]) * (wb * w))
            .collect();
        let rhs: Vec<DVec3> = self
            .at
            .apply_vec(&sample_targets)
            .into_iter()
            .zip(bt.apply_vec(&mesh_targets))
            .map(|(x, y)| x + y)
            .collect();
        let level = self.level;
        let llt =
            Llt::try_new_with_symbolic(self.symbolic.clone(), self.system.matrix(), Side::Lower)
                .map_err(|_| SubdivError::Singular { level })?;
        let sample_normals: Vec<DVec3> = on_mesh.iter().map(|h| h.normal).collect();
        let op = Coupled {
            a,
            at: &self.at,
            wa,
            sample_normals: &sample_normals,
            sample_weights,
            b: &b,
            bt: &bt,
            wb,
            foot_normals: &foot_normals,
            pull,
            l: &self.laplacian,
            lt: &self.lt,
            wl: self.wl,
            metric,
        };
        let v = pcg(&op, &llt, &rhs, v);
        if v.iter().any(|p| !p.is_finite()) {
            return Err(SubdivError::Singular { level });
        }
        Ok(v)
    }

    /// The mesh points' foot stencils `B` (rows of the stencils at their nearest surface
    /// points) and the surface normals there; adds their outer products, weighted by `pull`,
    /// to the normal matrix, reset to its fixed part first (uniform sample weights), and the
    /// samples' for their weights other than 1.
    fn pull_feet(
        &mut self,
        index: &SurfaceIndex,
        on_surface: &[Hit],
        [sample_weights, pull]: [&[f64]; 2],
        row: &mut Vec<(u32, f64)>,
    ) -> Result<(SparseMatrix, Vec<DVec3>), SubdivError> {
        let a = &self.stencils.matrix;
        let pulling = &self.targets.pulling;
        let mut feet = RowBuilder::new(self.nc);
        let mut foot_normals = Vec::with_capacity(pulling.len());
        self.system.reset_to_fixed();
        for (i, &w) in sample_weights.iter().enumerate() {
            if w != 1.0 {
                let (c, x) = a.row(i);
                row.clear();
                row.extend(c.iter().copied().zip(x.iter().copied()));
                self.system.add_outer(row, self.wa * (w - 1.0));
            }
        }
        for (&k, &w) in pulling.iter().zip(pull) {
            let hit = &on_surface[k];
            let tri = &self.stencils.triangles[hit.tri as usize];
            combine(
                a,
                tri,
                barycentric(hit.point, &index.tris[hit.tri as usize]),
                row,
            );
            self.system.add_outer(row, self.wb * w);
            feet.push_row(row);
            foot_normals.push(hit.normal);
        }
        Ok((feet.finish()?, foot_normals))
    }
}

/// The squared-distance metric `alpha I + (1 - alpha) n n^T` of one correspondence.
#[derive(Clone, Copy)]
struct Metric(f64);

impl Metric {
    fn apply(self, n: DVec3, u: DVec3) -> DVec3 {
        u * self.0 + n * ((1.0 - self.0) * n.dot(u))
    }
}

/// The coupled normal operator `wa A^T M_a A + wb B^T M_b B + wl L^T L`, each row's 3x3 metric
/// acting on its point.
struct Coupled<'a> {
    a: &'a SparseMatrix,
    at: &'a SparseMatrix,
    wa: f64,
    sample_normals: &'a [DVec3],
    /// Each sample's weight, relative to `wa`.
    sample_weights: &'a [f64],
    b: &'a SparseMatrix,
    bt: &'a SparseMatrix,
    wb: f64,
    foot_normals: &'a [DVec3],
    /// Each mesh point's weight, relative to `wb`.
    pull: &'a [f64],
    l: &'a SparseMatrix,
    lt: &'a SparseMatrix,
    wl: f64,
    metric: Metric,
}

impl Coupled<'_> {
    fn apply(&self, x: &[DVec3]) -> Vec<DVec3> {
        // `M^T (w M_n (M x))` for one set of correspondences: rows, their normals and weights.
        let term = |m: &SparseMatrix, mt: &SparseMatrix, normals: &[DVec3], w: &[f64], scale| {
            let y: Vec<DVec3> = m
                .apply_vec(x)
                .into_iter()
                .zip(normals)
                .zip(w)
                .map(|((u, &n), &k)| self.metric.apply(n, u) * (scale * k))
                .collect();
            mt.apply_vec(&y)
        };
        let ya = term(
            self.a,
            self.at,
            self.sample_normals,
            self.sample_weights,
            self.wa,
        );
        let yb = term(self.b, self.bt, self.foot_normals, self.pull, self.wb);
        let yl = self.lt.apply_vec(&self.l.apply_vec(x));
        (0..x.len())
            .map(|i| ya[i] + yb[i] + yl[i] * self.wl)
            .collect()
    }
}

/// Most conjugate-gradient steps per solve; the preconditioned system's condition number is at
/// most `1 / tangential_weight`, so this is never reached in practice.
const PCG_STEPS: usize = 500;

/// The conjugate gradients stop when the residual has fallen by this factor from the start
/// (the previous iterate, so the residual is what the new correspondences ask for).
const PCG_REDUCTION: f64 = 1e-4;

/// Solves `op x = rhs` by conjugate gradients from `x`, preconditioned with the point-to-point
/// normal matrix `P` (factored in `llt`): `alpha P <= op <= P` for the metric's `alpha`, which
/// bounds the condition number by `1 / alpha`.
fn pcg(op: &Coupled, llt: &Llt<u32, f64>, rhs: &[DVec3], mut x: Vec<DVec3>) -> Vec<DVec3> {
    let n = x.len();
    let precondition = |r: &[DVec3]| -> Vec<DVec3> {
        let mut m = Mat::<f64>::from_fn(n, 3, |i, j| r[i][j]);
        llt.solve_in_place(m.as_mut());
        (0..n)
            .map(|i| DVec3::new(m[(i, 0)], m[(i, 1)], m[(i, 2)]))
            .collect()
    };
    let dot = |u: &[DVec3], w: &[DVec3]| u.iter().zip(w).map(|(p, q)| p.dot(*q)).sum::<f64>();
    let ax = op.apply(&x);
    let mut r: Vec<DVec3> = rhs.iter().zip(&ax).map(|(b, y)| *b - *y).collect();
    let goal = (PCG_REDUCTION * dot(&r, &r).sqrt()).max(1e-15 * dot(rhs, rhs).sqrt());
    let mut z = precondition(&r);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    for _ in 0..PCG_STEPS {
        if dot(&r, &r).sqrt() <= goal || rz <= 0.0 {
            break;
        }
        let q = op.apply(&p);
        let step = rz / dot(&p, &q);
        if !step.is_finite() {
            break;
        }
        for i in 0..n {
            x[i] += p[i] * step;
            r[i] -= q[i] * step;
        }
        z = precondition(&r);
        let rz_next = dot(&r, &z);
        let beta = rz_next / rz;
        rz = rz_next;
        for i in 0..n {
            p[i] = z[i] + p[i] * beta;
        }
    }
    x
}

/// Barycentric weights of a point `x` of triangle `t`, clamped to the triangle.
fn barycentric(x: DVec3, t: &[DVec3; 3]) -> [f64; 3] {
    let (e1, e2, d) = (t[1] - t[0], t[2] - t[0], x - t[0]);
    let (a11, a12, a22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let det = a11 * a22 - a12 * a12;
    if det.is_nan() || det <= 1e-14 * a11 * a22 {
        // A sliver: the nearest corner carries the point.
        let k = (0..3)
            .min_by(|&i, &j| {
                t[i].distance_squared(x)
                    .total_cmp(&t[j].distance_squared(x))
            })
            .unwrap_or(0);
        let mut w = [0.0; 3];
        w[k] = 1.0;
        return w;
    }
    let (b1, b2) = (e1.dot(d), e2.dot(d));
    let v = ((a22 * b1 - a12 * b2) / det).clamp(0.0, 1.0);
    let w = ((a11 * b2 - a12 * b1) / det).clamp(0.0, 1.0 - v);
    [1.0 - v - w, v, w]
}

/// The stencil of a point of a surface triangle: the weighted sum of its corners' rows, sorted
/// by column.
fn combine(a: &SparseMatrix, tri: &[u32; 3], bary: [f64; 3], out: &mut Vec<(u32, f64)>) {
    out.clear();
    for (k, &s) in tri.iter().enumerate() {
        if bary[k] == 0.0 {
            continue;
        }
        let (cols, vals) = a.row(s as usize);
        out.extend(cols.iter().zip(vals).map(|(&c, &w)| (c, w * bary[k])));
    }
    out.sort_unstable_by_key(|e| e.0);
    let mut k = 0;
    for r in 0..out.len() {
        if k > 0 && out[k - 1].0 == out[r].0 {
            out[k - 1].1 += out[r].1;
        } else {
            out[k] = out[r];
            k += 1;
        }
    }
    out.truncate(k);
}

/// The uniform Laplacian `(L V)_i = V_i - mean of the neighbours of i` of the control mesh.
fn uniform_laplacian(control: &ControlMesh) -> Result<SparseMatrix, SubdivError> {
    let n = control.positions().len();
    let topo = match control {
        ControlMesh::Triangles { triangles, .. } => Topology::new(triangles, n)?,
        ControlMesh::Quads { quads, .. } => Topology::new(quads, n)?,
    };
    let rows = (0..n)
        .map(|v| {
            let nb = topo.neighbours(v);
            let w = 1.0 / nb.len() as f64;
            std::iter::once((v as u32, 1.0))
                .chain(nb.iter().map(|&u| (u, -w)))
                .collect()
        })
        .collect();
    SparseMatrix::from_rows(n, rows)
}

/// The lower triangle of the point-to-point normal matrix `P = wa A^T A + wb B^T B + wl L^T L`
/// on a fixed pattern, in compressed-column form, with the part that does not change between
/// iterations kept aside.
struct Normal {
    n: usize,
    col_ptr: Vec<u32>,
    row_idx: Vec<u32>,
    fixed: Vec<f64>,
    values: Vec<f64>,
}

impl Normal {
    /// The pattern: every pair of control points in the support of one control face's samples
    /// (which holds the stencil of every point of a surface triangle of that face), and the
    /// pairs of the Laplacian's `L^T L`.
    fn new(
        n: usize,
        a: &SparseMatrix,
        triangles: &[[u32; 3]],
        parents: &[u32],
        laplacian: &SparseMatrix,
    ) -> Normal {
        let mut face_samples: Vec<(u32, u32)> = triangles
            .iter()
            .zip(parents)
            .flat_map(|(t, &f)| t.iter().map(move |&s| (f, s)))
            .collect();
        face_samples.sort_unstable();
        face_samples.dedup();
        let mut cols: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut support: Vec<u32> = Vec::new();
        let add_group = |support: &mut Vec<u32>, cols: &mut Vec<Vec<u32>>| {
            support.sort_unstable();
            support.dedup();
            for (k, &q) in support.iter().enumerate() {
                cols[q as usize].extend_from_slice(&support[k..]);
            }
            support.clear();
        };
        let mut i = 0;
        while i < face_samples.len() {
            let f = face_samples[i].0;
            while i < face_samples.len() && face_samples[i].0 == f {
                support.extend_from_slice(a.row(face_samples[i].1 as usize).0);
                i += 1;
            }
            add_group(&mut support, &mut cols);
        }
        for r in 0..laplacian.rows() {
            support.extend_from_slice(laplacian.row(r).0);
            add_group(&mut support, &mut cols);
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0u32);
        for mut c in cols {
            c.sort_unstable();
            c.dedup();
            row_idx.extend_from_slice(&c);
            col_ptr.push(row_idx.len() as u32);
        }
        let nnz = row_idx.len();
        Normal {
            n,
            col_ptr,
            row_idx,
            fixed: vec![0.0; nnz],
            values: vec![0.0; nnz],
        }
    }

    /// Adds `w * row^T row` (row sorted by column) to the values.
    fn add_outer(&mut self, row: &[(u32, f64)], w: f64) {
        for (k, &(c, wc)) in row.iter().enumerate() {
            let (lo, hi) = (
                self.col_ptr[c as usize] as usize,
                self.col_ptr[c as usize + 1] as usize,
            );
            let rows = &self.row_idx[lo..hi];
            for &(r, wr) in &row[k..] {
                if let Ok(j) = rows.binary_search(&r) {
                    self.values[lo + j] += w * wc * wr;
                }
            }
        }
    }

    /// Sets the fixed part `wa A^T A + wl L^T L`.
    fn set_fixed(&mut self, a: &SparseMatrix, wa: f64, l: &SparseMatrix, wl: f64) {
        self.values.iter_mut().for_each(|x| *x = 0.0);
        let mut row = Vec::new();
        for (m, w) in [(a, wa), (l, wl)] {
            if w == 0.0 {
                continue;
            }
            for i in 0..m.rows() {
                let (c, v) = m.row(i);
                row.clear();
                row.extend(c.iter().copied().zip(v.iter().copied()));
                self.add_outer(&row, w);
            }
        }
        self.fixed.clone_from(&self.values);
    }

    fn reset_to_fixed(&mut self) {
        self.values.clone_from(&self.fixed);
    }

    fn symbolic(&self) -> SymbolicSparseColMatRef<'_, u32> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }

    fn matrix(&self) -> SparseColMatRef<'_, u32, f64> {
        SparseColMatRef::new(self.symbolic(), &self.values)
    }
}

#[cfg(test)]
mod tests {
    use super::{FitOptions, Lawson};

    #[test]
    fn lawson_weights_gather_where_the_distance_is_largest() {
        let d = [1.0, 2.0, 4.0, 1.0];
        let mut uniform = Lawson::new(4);
        uniform.update(|k| d[k], 0.0);
        assert_eq!(uniform.weights, vec![1.0; 4]);
        let mut w = Lawson::new(4);
        for round in 1..=3 {
            w.update(|k| d[k], 0.5);
            let mean = w.weights.iter().sum::<f64>() / 4.0;
            assert!((mean - 1.0).abs() < 1e-12, "round {round}: mean {mean}");
            // The weights order like the distances, the farthest gaining each round.
            assert!(w.weights[2] > w.weights[1] && w.weights[1] > w.weights[0]);
            assert_eq!(w.weights[0], w.weights[3]);
            assert!(w.weights.iter().all(|&x| x >= 0.5));
        }
        // After three rounds the Lawson part is d^3 / mean(d^3): 64 / 18.5 for the farthest.
        assert!((w.lawson[2] - 64.0 / 18.5).abs() < 1e-12, "{}", w.lawson[2]);
        // A set without distance (all zero) keeps its weights.
        let before = w.weights.clone();
        w.update(|_| 0.0, 0.5);
        assert_eq!(w.weights, before);
    }

    #[test]
    fn options_deserialize_over_the_defaults_and_refuse_unknown_fields() {
        let o: FitOptions = serde_json::from_str(r#"{"smoothness": 0.5}"#).unwrap();
        assert_eq!(o, FitOptions::default().with_smoothness(0.5));
        let e = serde_json::from_str::<FitOptions>(r#"{"smoothnes": 0.5}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `smoothnes`"), "{e}");
    }
}
