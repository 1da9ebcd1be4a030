//! Cage coordinates for deformation. In: a closed, outward-oriented triangle cage (`TriMesh`, the
//! caller triangulates quads) and query points inside it. Out: dense per-point weights that are
//! computed once and then map any deformed copy of the cage to deformed points. Two kinds are
//! offered: mean value coordinates for closed triangle meshes (Ju, Schaefer, Warren 2005, "Mean
//! value coordinates for closed triangular meshes", doi:10.1145/1073204.1073229), which reproduce
//! affine maps, and Green coordinates (Lipman, Levin, Cohen-Or 2008, "Green Coordinates",
//! doi:10.1145/1360612.1360677), one weight per cage vertex and one per cage face, which reproduce
//! similarities and deform quasi-conformally. Both are computed in closed form, in parallel over
//! the points, with formulas arranged to stay accurate for points arbitrarily close to the cage
//! (see [`mean_value_weights`] and [`green_weights`] for where they differ from the papers'
//! pseudocode). Inside/outside is decided by the generalized winding number (the sum of the
//! faces' signed solid angles over 4π). Weights can be saved to and loaded from numpy `.npy`
//! files, one `(points, columns)` array of little-endian f64 that `numpy.load` reads (layout in
//! [`MeanValueWeights::save`] and [`GreenWeights::save`]).

#![warn(missing_docs)]

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::predicates::closest_point_triangle_bary;
use crate::geom::winding::solid_angle;
use crate::mesh::TriMesh;

const FOUR_PI: f64 = 4.0 * std::f64::consts::PI;

/// A face whose plane passes closer to the point than `sqrt(THIN_FACE)` times the in-plane
/// distance from the point's foot to the face has a thin spherical triangle: its mean value
/// contribution is then evaluated in the cancellation-free form.
const THIN_FACE: f64 = 1e-4;

/// Options for computing coordinates. Build them from [`CoordsOptions::default`] with the
/// `with_*` methods, or deserialize them (every field is optional there; unknown fields are
/// refused).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct CoordsOptions {
    /// Distance, as a fraction of the cage's bounding-box diagonal, within which a point counts
    /// as lying on the cage (on a face, an edge or at a vertex). Must be finite and `>= 0`; cage
    /// faces with an altitude not above this distance (or `1e-14` of the diagonal, whichever is
    /// larger) are rejected as degenerate. Mean value coordinates of a point on the cage are the
    /// barycentric coordinates of its closest point on the closest face; Green coordinates refuse
    /// such a point ([`CoordsError::PointOnCage`]).
    ///
    /// Default value: `1e-12`.
    pub on_cage_tolerance: f64,
    /// Whether mean value coordinates may be computed for points outside the cage (winding number
    /// below 1/2). They are well defined there, but some may be negative. Green coordinates, as
    /// implemented here (without the paper's exterior extension), reproduce nothing outside the
    /// cage, so this option does not apply to them: a point outside is always an error.
    ///
    /// Default value: `false`.
    pub allow_outside: bool,
}

impl CoordsOptions {
    /// The default options.
    pub const DEFAULT: CoordsOptions = CoordsOptions {
        on_cage_tolerance: 1e-12,
        allow_outside: false,
    };

    /// Sets [`CoordsOptions::on_cage_tolerance`].
    pub const fn with_on_cage_tolerance(mut self, tolerance: f64) -> CoordsOptions {
        self.on_cage_tolerance = tolerance;
        self
    }

    /// Sets [`CoordsOptions::allow_outside`].
    pub const fn with_allow_outside(mut self, allow: bool) -> CoordsOptions {
        self.allow_outside = allow;
        self
    }
}

impl Default for CoordsOptions {
    fn default() -> CoordsOptions {
        CoordsOptions::DEFAULT
    }
}

/// Which coordinates a weights file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightsKind {
    /// Mean value coordinates.
    MeanValue,
    /// Green coordinates.
    Green,
}

impl std::fmt::Display for WeightsKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            WeightsKind::MeanValue => "mean value",
            WeightsKind::Green => "Green",
        })
    }
}

/// How a deformed or loaded cage differs from the cage the weights were computed for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mismatch {
    /// The vertex counts differ.
    VertexCount {
        /// Vertices of the cage the weights belong to.
        expected: usize,
        /// Vertices of the given cage.
        found: usize,
    },
    /// The face counts differ.
    FaceCount {
        /// Faces of the cage the weights belong to.
        expected: usize,
        /// Faces of the given cage.
        found: usize,
    },
    /// Face `face` has other vertex indices (in order) than in the cage the weights belong to.
    Face {
        /// The first differing face.
        face: usize,
    },
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Mismatch::VertexCount { expected, found } => {
                write!(f, "{found} vertices where {expected} were expected")
            }
            Mismatch::FaceCount { expected, found } => {
                write!(f, "{found} faces where {expected} were expected")
            }
            Mismatch::Face { face } => write!(f, "face {face} has other vertices"),
        }
    }
}

/// Errors of coordinate computation, deformation and weight files.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CoordsError {
    /// The cage has no faces.
    #[error("the cage has no faces")]
    EmptyCage,
    /// A cage face refers to a vertex that does not exist.
    #[error(
        "cage face {face} refers to vertex {vertex}, but the cage has {vertex_count} vertices"
    )]
    IndexOutOfRange {
        /// The face.
        face: usize,
        /// The bad index.
        vertex: u32,
        /// Number of cage vertices.
        vertex_count: usize,
    },
    /// A cage vertex has a NaN or infinite coordinate.
    #[error("cage vertex {vertex} has a non-finite coordinate")]
    NonFiniteVertex {
        /// The vertex.
        vertex: usize,
    },
    /// A cage face repeats a vertex or has an altitude below the degeneracy threshold (see
    /// [`CoordsOptions::on_cage_tolerance`]).
    #[error("cage face {face} is degenerate (repeated vertex or near-zero altitude)")]
    DegenerateFace {
        /// The face.
        face: usize,
    },
    /// The cage is not a closed, consistently oriented 2-manifold: the directed edge
    /// `from -> to` of `face` is used by another face too, or its reverse by no face.
    #[error(
        "the cage is not closed and consistently oriented at edge {from}->{to} of face {face}"
    )]
    NotClosed {
        /// A face using the edge.
        face: usize,
        /// Edge start vertex.
        from: u32,
        /// Edge end vertex.
        to: u32,
    },
    /// The cage's signed volume is not positive: its faces point inward.
    #[error("the cage is not outward oriented (signed volume {volume:e})")]
    NotOutward {
        /// The signed volume found.
        volume: f64,
    },
    /// An option is out of range.
    #[error("invalid option: {reason}")]
    BadOption {
        /// What is wrong.
        reason: &'static str,
    },
    /// A query point has a NaN or infinite coordinate.
    #[error("query point {index} has a non-finite coordinate")]
    NonFinitePoint {
        /// The point.
        index: usize,
    },
    /// A query point is outside the cage (winding number below 1/2) and outside points are not
    /// allowed.
    #[error("query point {index} is outside the cage")]
    PointOutside {
        /// The point.
        index: usize,
    },
    /// A query point lies on the cage (within the tolerance), where Green coordinates jump.
    #[error("query point {index} lies on the cage surface, where Green coordinates are undefined")]
    PointOnCage {
        /// The point.
        index: usize,
    },
    /// A deformed (or loaded) cage does not have the connectivity of the rest cage.
    #[error("the cage does not match the weights: {mismatch}")]
    ConnectivityMismatch {
        /// What differs.
        mismatch: Mismatch,
    },
    /// A deformed cage vertex has a NaN or infinite coordinate.
    #[error("deformed cage vertex {vertex} has a non-finite coordinate")]
    NonFiniteDeformedVertex {
        /// The vertex.
        vertex: usize,
    },
    /// A deformed cage face has zero area, so it has no normal (Green coordinates need one).
    #[error("deformed cage face {face} is degenerate, so it has no normal")]
    DegenerateDeformedFace {
        /// The face.
        face: usize,
    },
    /// Reading or writing a file failed.
    #[error("I/O error on {}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error kind.
        kind: std::io::ErrorKind,
        /// The system's message.
        message: String,
    },
    /// A file is not a valid weights file: not an `.npy` file, not a 2-D little-endian f64
    /// array in C order, truncated or with extra bytes, a NaN or infinite weight, or rows of
    /// vertex weights that do not sum to one.
    #[error("{} is not a valid cage weights file: {reason}", path.display())]
    CorruptFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: &'static str,
    },
    /// A weights file has an `.npy` format version this build cannot read.
    #[error("{} has .npy format version {version}; this build reads versions 1, 2 and 3", path.display())]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// Major version found.
        version: u32,
    },
    /// A weights file's number of columns fits neither kind of coordinates of the given cage:
    /// it was computed for another cage.
    #[error(
        "{} holds {found} weights per point, but {kind} coordinates of the given cage \
         ({vertices} vertices, {faces} faces) have {expected}: the weights belong to another cage",
        path.display()
    )]
    ShapeMismatch {
        /// The file.
        path: PathBuf,
        /// Kind asked for.
        kind: WeightsKind,
        /// Columns in the file.
        found: usize,
        /// Columns the given cage needs.
        expected: usize,
        /// Vertices of the given cage.
        vertices: usize,
        /// Faces of the given cage.
        faces: usize,
    },
    /// A weights file holds the other kind of coordinates (told by its number of columns).
    #[error("{} holds {found} coordinates, not {expected} coordinates", path.display())]
    WrongKind {
        /// The file.
        path: PathBuf,
        /// Kind asked for.
        expected: WeightsKind,
        /// Kind in the file.
        found: WeightsKind,
    },
    /// A numerical failure that valid input should never cause: this is a bug, please report.
    #[error("internal error (a bug, please report): {what} at query point {index}")]
    Bug {
        /// The point.
        index: usize,
        /// What went wrong.
        what: &'static str,
    },
}

// ---------------------------------------------------------------------------------------------
// The precomputed cage.

/// Everything about the rest cage that the per-point loops read, built once.
struct Cage {
    pos: Vec<DVec3>,
    tris: Vec<[usize; 3]>,
    /// Unique undirected edges.
    edges: Vec<[usize; 2]>,
    /// Lengths of `edges`.
    edge_len: Vec<f64>,
    /// Unit directions of `edges`, from `edges[e][0]` to `edges[e][1]`.
    edge_dir: Vec<DVec3>,
    /// Per face, the edge opposite local vertex `l` (from corner `l+1` to corner `l+2`).
    face_edges: Vec<[usize; 3]>,
    face: Vec<FaceGeom>,
    /// Absolute on-cage tolerance.
    tol: f64,
}

/// Per-face constants. Edge `l` runs from corner `l+1` to corner `l+2`, opposite corner `l`.
struct FaceGeom {
    /// Unit outward normal.
    n: DVec3,
    /// Twice the area, `|(b-a) x (c-a)|`.
    twice_area: f64,
    /// Unit edge directions.
    e: [DVec3; 3],
    /// Unit in-plane outward edge normals (`e_l x n`).
    m: [DVec3; 3],
    /// Edge lengths.
    len: [f64; 3],
    /// `mm[l][k]` = in-plane gradient of the hat function of corner `l` dotted with `m[k]`.
    mm: [[f64; 3]; 3],
}

/// The cage's faces with `usize` corners, after checking the option, that there are faces,
/// that the vertices are finite and that every face has three distinct, existing corners.
fn checked_faces(mesh: &TriMesh, opts: &CoordsOptions) -> Result<Vec<[usize; 3]>, CoordsError> {
    if !(opts.on_cage_tolerance.is_finite() && opts.on_cage_tolerance >= 0.0) {
        return Err(CoordsError::BadOption {
            reason: "on_cage_tolerance must be finite and >= 0",
        });
    }
    if mesh.triangles.is_empty() {
        return Err(CoordsError::EmptyCage);
    }
    let nv = mesh.positions.len();
    for (vertex, p) in mesh.positions.iter().enumerate() {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(CoordsError::NonFiniteVertex { vertex });
        }
    }
    let mut tris = Vec::with_capacity(mesh.triangles.len());
    for (face, t) in mesh.triangles.iter().enumerate() {
        for &vertex in t {
            if vertex as usize >= nv {
                return Err(CoordsError::IndexOutOfRange {
                    face,
                    vertex,
                    vertex_count: nv,
                });
            }
        }
        if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
            return Err(CoordsError::DegenerateFace { face });
        }
        tris.push(t.map(|i| i as usize));
    }
    Ok(tris)
}

/// A cage's unique edges, and per face the edge opposite each corner.
type EdgeLists = (Vec<[usize; 2]>, Vec<[usize; 3]>);

/// The unique undirected edges of `tris`, numbered in order of first appearance, and per face
/// the edge opposite each corner; an error unless the faces are closed and consistently
/// oriented (every directed edge once, and its reverse once).
fn unique_edges(tris: &[[usize; 3]]) -> Result<EdgeLists, CoordsError> {
    let mut directed: HashMap<(usize, usize), usize> = HashMap::with_capacity(3 * tris.len());
    for (f, t) in tris.iter().enumerate() {
        for l in 0..3 {
            let (a, b) = (t[(l + 1) % 3], t[(l + 2) % 3]);
            if directed.insert((a, b), f).is_some() {
                return Err(CoordsError::NotClosed {
                    face: f,
                    from: a as u32,
                    to: b as u32,
                });
            }
        }
    }
    let mut edge_index: HashMap<(usize, usize), usize> = HashMap::with_capacity(directed.len());
    let mut edges = Vec::with_capacity(directed.len() / 2);
    let mut face_edges = Vec::with_capacity(tris.len());
    for (f, t) in tris.iter().enumerate() {
        let mut fe = [0usize; 3];
        for (l, slot) in fe.iter_mut().enumerate() {
            let (a, b) = (t[(l + 1) % 3], t[(l + 2) % 3]);
            if !directed.contains_key(&(b, a)) {
                return Err(CoordsError::NotClosed {
                    face: f,
                    from: a as u32,
                    to: b as u32,
                });
            }
            let key = (a.min(b), a.max(b));
            *slot = *edge_index.entry(key).or_insert_with(|| {
                edges.push([key.0, key.1]);
                edges.len() - 1
            });
        }
        face_edges.push(fe);
    }
    Ok((edges, face_edges))
}

impl FaceGeom {
    /// The constants of the face with corners `p`; `None` when it is degenerate (an altitude
    /// not above `min_altitude`).
    fn new(p: [DVec3; 3], min_altitude: f64) -> Option<FaceGeom> {
        let nvec = (p[1] - p[0]).cross(p[2] - p[0]);
        let twice_area = nvec.length();
        let len = [0, 1, 2].map(|l| (p[(l + 2) % 3] - p[(l + 1) % 3]).length());
        let max_len = len[0].max(len[1]).max(len[2]);
        // The smallest altitude is the one onto the longest edge.
        if !(twice_area > 0.0 && twice_area / max_len > min_altitude) {
            return None;
        }
        let n = nvec / twice_area;
        let e = [0, 1, 2].map(|l| (p[(l + 2) % 3] - p[(l + 1) % 3]) / len[l]);
        let m = [0, 1, 2].map(|l| e[l].cross(n));
        // The hat function of corner l grows from its opposite edge towards the corner:
        // gradient = -m[l] * len[l] / (2 area).
        let mut mm = [[0.0; 3]; 3];
        for l in 0..3 {
            for k in 0..3 {
                mm[l][k] = -(len[l] / twice_area) * m[l].dot(m[k]);
            }
        }
        Some(FaceGeom {
            n,
            twice_area,
            e,
            m,
            len,
            mm,
        })
    }
}

impl Cage {
    fn new(mesh: &TriMesh, opts: &CoordsOptions) -> Result<Cage, CoordsError> {
        let tris = checked_faces(mesh, opts)?;
        let pos: Vec<DVec3> = mesh.positions.iter().map(|&p| DVec3::from(p)).collect();
        let (edges, face_edges) = unique_edges(&tris)?;

        // Only vertices used by faces count for the extent.
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for t in &tris {
            for &i in t {
                lo = lo.min(pos[i]);
                hi = hi.max(pos[i]);
            }
        }
        let diag = (hi - lo).length();
        let tol = opts.on_cage_tolerance * diag;
        let min_altitude = tol.max(1e-14 * diag);
        let center = 0.5 * (lo + hi);

        let mut face = Vec::with_capacity(tris.len());
        let mut volume = 0.0;
        for (f, t) in tris.iter().enumerate() {
            let p = [pos[t[0]], pos[t[1]], pos[t[2]]];
            volume += (p[0] - center).dot((p[1] - center).cross(p[2] - center)) / 6.0;
            face.push(
                FaceGeom::new(p, min_altitude).ok_or(CoordsError::DegenerateFace { face: f })?,
            );
        }
        // Zero volume also rejects a cage of two coinciding sheets.
        if !(volume.is_finite() && volume > 0.0) {
            return Err(CoordsError::NotOutward { volume });
        }
        let edge_len: Vec<f64> = edges
            .iter()
            .map(|&[a, b]| (pos[b] - pos[a]).length())
            .collect();
        let edge_dir = edges
            .iter()
            .zip(&edge_len)
            .map(|(&[a, b], &l)| (pos[b] - pos[a]) / l)
            .collect();
        Ok(Cage {
            pos,
            tris,
            edges,
            edge_len,
            edge_dir,
            face_edges,
            face,
            tol,
        })
    }

    /// The face closest to `x` among those within the tolerance, with the barycentric
    /// coordinates of the closest point on it.
    fn on_cage(&self, x: DVec3) -> Option<(usize, [f64; 3])> {
        let mut best: Option<(f64, usize, [f64; 3])> = None;
        for (f, t) in self.tris.iter().enumerate() {
            // The plane distance bounds the distance to the triangle from below: a cheap filter.
            let h = self.face[f].n.dot(self.pos[t[0]] - x);
            if h.abs() > self.tol {
                continue;
            }
            let (cp, bary) = closest_point_triangle_bary(x, &t.map(|i| self.pos[i]));
            let dist = (cp - x).length();
            if dist <= self.tol && best.is_none_or(|(d, _, _)| dist < d) {
                best = Some((dist, f, bary));
            }
        }
        best.map(|(_, f, b)| (f, b))
    }
}

/// Problems with one query point, turned into errors with the point's index afterwards so the
/// error reported is always that of the lowest index, whatever the thread schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
enum PointIssue {
    NonFinite,
    Outside,
    OnCage,
    Bug(&'static str),
}

impl PointIssue {
    fn into_error(self, index: usize) -> CoordsError {
        match self {
            PointIssue::NonFinite => CoordsError::NonFinitePoint { index },
            PointIssue::Outside => CoordsError::PointOutside { index },
            PointIssue::OnCage => CoordsError::PointOnCage { index },
            PointIssue::Bug(what) => CoordsError::Bug { index, what },
        }
    }
}

fn first_issue(issues: Vec<Option<PointIssue>>) -> Result<(), CoordsError> {
    match issues
        .into_iter()
        .enumerate()
        .find_map(|(i, s)| s.map(|s| (i, s)))
    {
        Some((i, s)) => Err(s.into_error(i)),
        None => Ok(()),
    }
}

// ---------------------------------------------------------------------------------------------
// Mean value coordinates.

/// Mean value coordinates of a set of points with respect to a cage: a dense row-major
/// `n_points x n_vertices` matrix whose rows sum to one.
#[derive(Clone, Debug, PartialEq)]
pub struct MeanValueWeights {
    n_points: usize,
    rest: TriMesh,
    weights: Vec<f64>,
}

struct MvcScratch {
    v: Vec<DVec3>,
    d: Vec<f64>,
    /// Per edge: the angle it subtends at the point, its sine, and the point's distance to the
    /// edge's line.
    theta: Vec<f64>,
    sin_theta: Vec<f64>,
    r0: Vec<f64>,
}

/// Computes mean value coordinates of `points` with respect to the closed, outward-oriented
/// triangle cage `cage` (Ju, Schaefer, Warren 2005, doi:10.1145/1073204.1073229): the weight of
/// vertex `i` at `x` is proportional to `∫ Γ_i(p(u)) / |p(u) - x| du` over the unit sphere of
/// directions `u`, `p(u)` the cage point seen in direction `u` and `Γ_i` the hat function of
/// vertex `i`; rows are normalized to sum to one.
///
/// Per point: a point within `opts.on_cage_tolerance * diagonal` of a cage vertex gets that
/// vertex's indicator; one within that distance of a face gets the barycentric coordinates of
/// its closest point on the closest such face (so on an edge or at a vertex only two or one
/// weights are non-zero). Faces whose plane passes within the tolerance of the point contribute
/// nothing (their spherical triangle is empty), as in the paper. Otherwise each face adds its
/// part in closed form, by one of two equal expressions:
/// - where the point's foot on the face plane lies on the face (the spherical triangle is never
///   thin then), the paper's: arcs `θ_l = atan2(|u×u'|, u·u')` (accurate up to π),
///   `c_l = 2 sin h sin(h-θ_l) / (sin θ_{l+1} sin θ_{l-1}) - 1` and the weight
///   `(θ_l - c_{l+1} θ_{l-1} - c_{l-1} θ_{l+1}) / (d_l sin θ_{l+1} s_{l-1})`, except that the
///   paper's `s_l = sign(det) sqrt(1 - c_l²)`, which loses all precision near a face (`c_l → -1`
///   to second order in the distance there), is replaced by the identical
///   `s_l = det[u_0,u_1,u_2] / (sin θ_{l+1} sin θ_{l-1})` with the determinant taken from the
///   plane distance;
/// - where the foot is off the face, the spherical triangle can be arbitrarily thin and the
///   paper's expression cancels catastrophically (errors of 1e-6 for points 1e-12 of the
///   diagonal off the face plane); there the face integral `h ∫ Γ_i / r⁴ dσ` is expanded about
///   the foot, reduced to edge terms by the divergence theorem in the plane, and its vanishing
///   part (the signed sum of the angles the edges subtend, 0 in the plane) is evaluated as a sum
///   of angle differences that are each `O(h²)` by construction. This is derived here, not in
///   the paper; the tests check both branches against quadrature of the integral.
///
/// A point with generalized winding number below 1/2 is outside: an error unless
/// `opts.allow_outside`.
///
/// Memory: `8 * points.len() * cage.positions.len()` bytes. Work: O(points x faces), spread over
/// rayon's threads; the result does not depend on the thread count.
pub fn mean_value_weights(
    cage: &TriMesh,
    points: &[[f64; 3]],
    opts: &CoordsOptions,
) -> Result<MeanValueWeights, CoordsError> {
    let c = Cage::new(cage, opts)?;
    let nv = c.pos.len();
    let ne = c.edges.len();
    let mut weights = vec![0.0; points.len() * nv];
    // `Cage::new` guarantees at least one face, so `nv >= 3` and the chunks are not empty.
    let issues: Vec<Option<PointIssue>> = weights
        .par_chunks_mut(nv)
        .zip(points.par_iter())
        .map_init(
            || MvcScratch {
                v: vec![DVec3::ZERO; nv],
                d: vec![0.0; nv],
                theta: vec![0.0; ne],
                sin_theta: vec![0.0; ne],
                r0: vec![0.0; ne],
            },
            |s, (row, p)| mvc_row(&c, DVec3::from(*p), opts.allow_outside, s, row).err(),
        )
        .collect();
    first_issue(issues)?;
    Ok(MeanValueWeights {
        n_points: points.len(),
        rest: cage.clone(),
        weights,
    })
}

fn mvc_row(
    c: &Cage,
    x: DVec3,
    allow_outside: bool,
    s: &mut MvcScratch,
    row: &mut [f64],
) -> Result<(), PointIssue> {
    if !x.is_finite() {
        return Err(PointIssue::NonFinite);
    }
    if s.snap_to_cage(c, x, row) {
        return Ok(());
    }
    s.edge_terms(c);
    row.fill(0.0);
    let mut omega = 0.0;
    for f in 0..c.tris.len() {
        if let Some(om) = s.add_face(c, f, x, row) {
            omega += om;
        }
    }
    normalize_mvc_row(omega, allow_outside, row)
}

/// Checks the winding number `omega / 4π` of the point and scales its raw weights `row` to
/// sum to one.
fn normalize_mvc_row(omega: f64, allow_outside: bool, row: &mut [f64]) -> Result<(), PointIssue> {
    let winding = omega / FOUR_PI;
    if !winding.is_finite() {
        return Err(PointIssue::Bug("non-finite winding number"));
    }
    if winding < 0.5 && !allow_outside {
        return Err(PointIssue::Outside);
    }
    // Along any ray from the point the cage is crossed alternately outward and inward, the
    // nearest crossing dominating: the raw weights sum to a positive number inside and to a
    // negative one outside, never to zero.
    let total: f64 = row.iter().sum();
    if !(total.is_finite() && (total > 0.0) == (winding >= 0.5) && total != 0.0) {
        return Err(PointIssue::Bug(
            "mean value weights sum to zero or to the wrong sign",
        ));
    }
    let inv = 1.0 / total;
    for w in row.iter_mut() {
        *w *= inv;
    }
    Ok(())
}

impl MvcScratch {
    /// Keeps the vectors from `x` to the cage vertices and their lengths; when `x` is within
    /// the tolerance of the cage, writes its weights (a vertex's indicator or the barycentric
    /// coordinates on the nearest face) to `row` and says so.
    fn snap_to_cage(&mut self, c: &Cage, x: DVec3, row: &mut [f64]) -> bool {
        for (i, p) in c.pos.iter().enumerate() {
            let v = *p - x;
            let d = v.length();
            if d <= c.tol {
                row.fill(0.0);
                row[i] = 1.0;
                return true;
            }
            self.v[i] = v;
            self.d[i] = d;
        }
        if let Some((f, bary)) = c.on_cage(x) {
            row.fill(0.0);
            for l in 0..3 {
                row[c.tris[f][l]] += bary[l];
            }
            return true;
        }
        false
    }

    /// The per-edge terms, computed once for the two faces that share each edge.
    fn edge_terms(&mut self, c: &Cage) {
        for (e, &[a, b]) in c.edges.iter().enumerate() {
            let cr = self.v[a].cross(self.v[b]).length();
            self.theta[e] = cr.atan2(self.v[a].dot(self.v[b]));
            self.sin_theta[e] = cr / (self.d[a] * self.d[b]);
            self.r0[e] = cr / c.edge_len[e];
        }
    }

    /// Adds face `f`'s part of the raw weights of `x` to `row`; its solid angle, or `None`
    /// when `x` is in the face's plane (no solid angle, no weight).
    fn add_face(&self, c: &Cage, f: usize, x: DVec3, row: &mut [f64]) -> Option<f64> {
        let t = c.tris[f];
        let g = &c.face[f];
        let v = [self.v[t[0]], self.v[t[1]], self.v[t[2]]];
        let d = [self.d[t[0]], self.d[t[1]], self.d[t[2]]];
        let h = g.n.dot(v[0]);
        if h.abs() <= c.tol {
            // In the face's plane but off the face: no solid angle, no weight.
            return None;
        }
        let om = solid_angle(&v, &d, h * g.twice_area);
        let fe = c.face_edges[f];
        let th = [self.theta[fe[0]], self.theta[fe[1]], self.theta[fe[2]]];
        // Signed in-plane distances from the foot of x to the edge lines, positive inside.
        let pe = [0, 1, 2].map(|l| v[(l + 1) % 3].dot(g.m[l]));
        let sight = MvcFace {
            t,
            g,
            fe,
            v,
            d,
            h,
            th,
            pe,
        };
        if pe.iter().all(|&p| p >= 0.0) {
            sight.add_foot_on_face(self, row);
        } else {
            sight.add_foot_off_face(self, c, x, row);
        }
        Some(om)
    }
}

/// One cage face seen from the query point: what both expressions of its weights read.
struct MvcFace<'a> {
    /// Corners.
    t: [usize; 3],
    g: &'a FaceGeom,
    /// Edges opposite the corners.
    fe: [usize; 3],
    /// Vectors from the point to the corners, and their lengths.
    v: [DVec3; 3],
    d: [f64; 3],
    /// Signed distance of the face plane from the point.
    h: f64,
    /// Angles the edges subtend at the point.
    th: [f64; 3],
    /// Signed in-plane distances from the point's foot to the edge lines, positive inside.
    pe: [f64; 3],
}

impl MvcFace<'_> {
    /// The paper's expression, for a point whose foot lies on the face.
    fn add_foot_on_face(&self, s: &MvcScratch, row: &mut [f64]) {
        let (t, g, fe, d, h, th) = (self.t, self.g, self.fe, self.d, self.h, self.th);
        // The paper's expression, halved to the integral's normalization (its weights are
        // twice `∫ Γ_i / |p - x| du`; only the ratio matters, but the two branches must agree).
        let sn = [s.sin_theta[fe[0]], s.sin_theta[fe[1]], s.sin_theta[fe[2]]];
        let det = h * g.twice_area / (d[0] * d[1] * d[2]);
        let half = 0.5 * (th[0] + th[1] + th[2]);
        let sh = half.sin();
        let mut cc = [0.0; 3];
        for l in 0..3 {
            cc[l] = 2.0 * sh * (half - th[l]).sin() / (sn[(l + 1) % 3] * sn[(l + 2) % 3]) - 1.0;
        }
        for l in 0..3 {
            let (l1, l2) = ((l + 1) % 3, (l + 2) % 3);
            let num = th[l] - cc[l1] * th[l2] - cc[l2] * th[l1];
            row[t[l]] += 0.5 * num * sn[l] / (d[l] * det);
        }
    }

    /// The expansion about the foot, for a point whose foot lies off the face (where the
    /// spherical triangle can be arbitrarily thin and the paper's expression cancels).
    fn add_foot_off_face(&self, s: &MvcScratch, c: &Cage, x: DVec3, row: &mut [f64]) {
        let (t, g, fe, h, th, pe) = (self.t, self.g, self.fe, self.h, self.th, self.pe);
        // h ∫ Γ_i / r⁴ = Γ_i(foot) S / (2h) - h/2 Σ_e (∇Γ_i · m_e) θ_e / R0_e, where
        // S = Σ_e (P_e / R0_e) θ_e. Off the face the planar angles sign(P_e) θ⁰_e sum to
        // zero, so S = Σ_e sign(P_e) (θ_e - θ⁰_e) - h² Σ_e sign(P_e) θ_e / (R0 (R0 + |P|)),
        // each term O(h²) and formed without cancellation.
        let r0 = [s.r0[fe[0]], s.r0[fe[1]], s.r0[fe[2]]];
        let h2 = h * h;
        let big_s = if !self.is_thin(c, x) {
            // Not thin: |S| is at least ~THIN_FACE times its terms, so the direct sum loses
            // at most ~1e-12 of this face's part. (Near the face's boundary the split
            // below would be ill-conditioned instead: the planar angles jump there.)
            pe[0] / r0[0] * th[0] + pe[1] / r0[1] * th[1] + pe[2] / r0[2] * th[2]
        } else {
            self.thin_sum(r0, h2)
        };
        let k = [0, 1, 2].map(|l| th[l] / r0[l]);
        for l in 0..3 {
            let bary = pe[l] * g.len[l] / g.twice_area;
            let mm = g.mm[l];
            row[t[l]] +=
                bary * big_s / (2.0 * h) - 0.5 * h * (mm[0] * k[0] + mm[1] * k[1] + mm[2] * k[2]);
        }
    }

    /// Whether the face is thin as seen from `x`: `h²` below `THIN_FACE` times the squared
    /// in-plane distance from the foot to the face.
    fn is_thin(&self, c: &Cage, x: DVec3) -> bool {
        let (d, pe) = (self.d, self.pe);
        let h2 = self.h * self.h;
        // In-plane distance ρ from the foot to the face, bracketed cheaply: at least the
        // largest edge-line violation, at most the distance to the nearest corner; the
        // exact value only when the bracket straddles the threshold.
        let lo = (-pe[0]).max(-pe[1]).max(-pe[2]);
        let hi2 = (d[0] * d[0]).min(d[1] * d[1]).min(d[2] * d[2]) - h2;
        if h2 < THIN_FACE * lo * lo {
            true
        } else if h2 >= THIN_FACE * hi2 {
            false
        } else {
            let (cp, _) = closest_point_triangle_bary(x, &self.t.map(|i| c.pos[i]));
            h2 < THIN_FACE * ((cp - x).length_squared() - h2)
        }
    }

    /// S of a thin face, as the sum of the edges' `O(h²)` angle differences.
    fn thin_sum(&self, r0: [f64; 3], h2: f64) -> f64 {
        let (g, v, th, pe) = (self.g, self.v, self.th, self.pe);
        let mut acc = 0.0;
        for l in 0..3 {
            if pe[l] == 0.0 {
                continue;
            }
            let (l1, l2) = ((l + 1) % 3, (l + 2) % 3);
            let ap = pe[l].abs();
            let len = g.len[l];
            // Dot product of the edge ends seen from the foot, in the plane; then the
            // difference of the angles the edge subtends at x and at the foot, by the
            // tangent subtraction formula with its O(h²) numerator factored out.
            let d0 = v[l1].dot(v[l2]) - h2;
            let dtheta = (len * h2 * (d0 / (r0[l] + ap) - ap))
                .atan2((d0 + h2) * d0 + len * len * r0[l] * ap);
            acc += pe[l].signum() * (dtheta - h2 * th[l] / (r0[l] * (r0[l] + ap)));
        }
        acc
    }
}

impl MeanValueWeights {
    /// Number of query points (rows).
    pub fn n_points(&self) -> usize {
        self.n_points
    }

    /// Number of cage vertices (columns).
    pub fn n_vertices(&self) -> usize {
        self.rest.positions.len()
    }

    /// The rest cage the weights were computed for.
    pub fn rest_cage(&self) -> &TriMesh {
        &self.rest
    }

    /// The weights, row-major `n_points x n_vertices`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The weights of point `p` (one per cage vertex), or `None` past the end.
    pub fn row(&self, p: usize) -> Option<&[f64]> {
        let nv = self.n_vertices();
        self.weights.get(p * nv..(p + 1) * nv)
    }

    /// Deformed points `x'_p = sum_i w_pi v'_i` for the deformed cage vertex positions
    /// `deformed` (same count and order as the rest cage). Parallel over points.
    pub fn apply(&self, deformed: &[[f64; 3]]) -> Result<Vec<[f64; 3]>, CoordsError> {
        let nv = self.n_vertices();
        if deformed.len() != nv {
            return Err(CoordsError::ConnectivityMismatch {
                mismatch: Mismatch::VertexCount {
                    expected: nv,
                    found: deformed.len(),
                },
            });
        }
        check_finite_deformed(deformed)?;
        let v: Vec<DVec3> = deformed.iter().map(|&p| DVec3::from(p)).collect();
        Ok(self
            .weights
            .par_chunks(nv)
            .map(|row| {
                let mut acc = DVec3::ZERO;
                for (w, p) in row.iter().zip(&v) {
                    acc += *w * *p;
                }
                acc.to_array()
            })
            .collect())
    }

    /// Writes the weights to `path` as a numpy `.npy` file (format version 1.0): one array of
    /// shape `(n_points, n_vertices)`, dtype `'<f8'` (little-endian f64), C order, so that
    /// `numpy.load(path)[p, i]` is the weight of cage vertex `i` for point `p`. The file holds
    /// the weights only, not the cage. It is written through [`crate::io::write_atomic`]: a
    /// reader sees the old file or the whole new one.
    ///
    /// ```
    /// # use cagegen::coords::{mean_value_weights, CoordsOptions, MeanValueWeights};
    /// # use cagegen::TriMesh;
    /// let cage = TriMesh::new(
    ///     vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
    ///     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    /// );
    /// let w = mean_value_weights(&cage, &[[0.1, 0.2, 0.3]], &CoordsOptions::DEFAULT).unwrap();
    /// let path = std::env::temp_dir().join(format!("cagegen-doc-{}.npy", std::process::id()));
    /// w.save(&path).unwrap();
    /// let bytes = std::fs::read(&path).unwrap();
    /// assert!(bytes.starts_with(b"\x93NUMPY\x01\x00"));
    /// // The header padded to a multiple of 64 bytes, then 1 x 4 little-endian f64.
    /// assert_eq!(bytes.len(), 128 + 8 * 4);
    /// assert_eq!(bytes[128..136], w.weights()[0].to_le_bytes());
    /// assert_eq!(MeanValueWeights::load(&path, &cage).unwrap(), w);
    /// std::fs::remove_file(&path).unwrap();
    /// ```
    pub fn save(&self, path: &Path) -> Result<(), CoordsError> {
        let nv = self.rest.positions.len();
        write_npy(path, self.n_points, &[(&self.weights, nv)])
    }

    /// Reads weights from an `.npy` file written by [`MeanValueWeights::save`] (or by numpy:
    /// a 2-D `'<f8'` C-order array, `.npy` format version 1, 2 or 3) for use with `cage`, which
    /// becomes the rest cage. The array must have one column per cage vertex: a file of
    /// `n_vertices + n_faces` columns is [`CoordsError::WrongKind`] (Green weights), any other
    /// count [`CoordsError::ShapeMismatch`]. The file does not store the cage, so weights of a
    /// cage with the same counts but moved vertices or other faces cannot be told apart:
    /// recompute them when the cage changes. Never panics on a damaged file: a bad magic or
    /// header, truncation, extra bytes, a NaN or infinite weight, or a row that does not sum to
    /// one are [`CoordsError::CorruptFile`].
    pub fn load(path: &Path, cage: &TriMesh) -> Result<MeanValueWeights, CoordsError> {
        let a = read_npy(path)?;
        check_weights_shape(path, &a, WeightsKind::MeanValue, cage)?;
        check_rows_sum_to_one(path, &a, cage.positions.len())?;
        Ok(MeanValueWeights {
            n_points: a.rows,
            rest: cage.clone(),
            weights: a.data,
        })
    }
}

fn check_finite_deformed(deformed: &[[f64; 3]]) -> Result<(), CoordsError> {
    match deformed
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        Some(vertex) => Err(CoordsError::NonFiniteDeformedVertex { vertex }),
        None => Ok(()),
    }
}

// ---------------------------------------------------------------------------------------------
// Green coordinates.

/// Green coordinates of a set of points with respect to a cage: `phi`, a dense row-major
/// `n_points x n_vertices` matrix (rows sum to one), and `psi`, a dense row-major
/// `n_points x n_faces` matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct GreenWeights {
    n_points: usize,
    rest: TriMesh,
    phi: Vec<f64>,
    psi: Vec<f64>,
}

struct GreenScratch {
    v: Vec<DVec3>,
    r: Vec<f64>,
    /// Per edge `(a, b)` (as stored in `Cage::edges`): the potential `∫_e 1/|ξ-x| ds` of the
    /// edge as a unit-density segment, `v_a x v_b`, `q = r_a r_b + v_a.v_b`, `q / (r_a r_b)` and
    /// `w = r_a v_b + r_b v_a`, the last three free of cancellation.
    pot: Vec<f64>,
    cross: Vec<DVec3>,
    q: Vec<f64>,
    q_rel: Vec<f64>,
    w: Vec<DVec3>,
}

/// Computes Green coordinates (Lipman, Levin, Cohen-Or 2008, doi:10.1145/1360612.1360677) of
/// `points` with respect to the closed, outward-oriented triangle cage `cage`:
/// `phi_i(x) = ∫ Γ_i(ξ) ∂G/∂n(ξ, x) dσ` (hat function `Γ_i` of vertex `i`) and
/// `psi_j(x) = -∫_{t_j} G(ξ, x) dσ` with `G(ξ, x) = -1/(4π|ξ-x|)` and outward normals `n`, so
/// that `x = Σ phi_i v_i + Σ psi_j n_j` for every `x` inside.
///
/// The integrals are evaluated in closed form, by formulas derived here rather than the paper's
/// GCTriInt (whose result they equal; the tests check them against quadrature). With `p` the
/// projection of `x` on face `t`, `h` the distance of `x` below the face plane, and for each edge
/// `e` of `t` the in-plane signed distance `P_e` from `p` to the edge line, the edge end
/// abscissae `l⁻, l⁺`, end distances `R⁻, R⁺` and `L_e = ∫_e 1/|ξ-x| ds`:
/// - `psi_t = 1/(4π) Σ_e [P_e L_e - |h| (atan(P_e l⁺ / (P_e² + h² + |h| R⁺)) - (same at l⁻))]`;
/// - `phi` gets `Γ_i(p) Ω_t/(4π) - h/(4π) Σ_e (∇Γ_i · m_e) L_e` from face `t` (`Ω_t` its solid
///   angle, `m_e` the outward in-plane edge normal), obtained by writing the linear `Γ_i` about
///   `p` and applying the divergence theorem in the face plane.
///
/// Unlike the paper's projection onto the planes through `x` and the edges, which cancels
/// catastrophically as `x` nears a face, these stay accurate up to the cage. Near an edge the
/// solid angles of its two faces are individually ill-conditioned (they depend on where `x`
/// sits around the edge) while their sum is not; they are therefore computed from edge
/// quantities shared by both faces (Van Oosterom and Strackee's formula written around the
/// edge, with its vanishing terms in cancellation-free form), so their rounding cancels and
/// `Σ phi = 1` holds to rounding even 1e-11 of the diagonal from an edge. Points outside the
/// cage (winding number below 1/2) are [`CoordsError::PointOutside`] and points within the
/// tolerance of the cage are [`CoordsError::PointOnCage`], whatever `opts.allow_outside` says.
///
/// Memory: `8 * points.len() * (cage.positions.len() + cage.triangles.len())` bytes. Work:
/// O(points x faces), spread over rayon's threads; the result does not depend on the thread
/// count.
pub fn green_weights(
    cage: &TriMesh,
    points: &[[f64; 3]],
    opts: &CoordsOptions,
) -> Result<GreenWeights, CoordsError> {
    let c = Cage::new(cage, opts)?;
    let nv = c.pos.len();
    let nf = c.tris.len();
    let mut phi = vec![0.0; points.len() * nv];
    let mut psi = vec![0.0; points.len() * nf];
    let issues: Vec<Option<PointIssue>> = phi
        .par_chunks_mut(nv)
        .zip(psi.par_chunks_mut(nf))
        .zip(points.par_iter())
        .map_init(
            || GreenScratch {
                v: vec![DVec3::ZERO; nv],
                r: vec![0.0; nv],
                pot: vec![0.0; c.edges.len()],
                cross: vec![DVec3::ZERO; c.edges.len()],
                q: vec![0.0; c.edges.len()],
                q_rel: vec![0.0; c.edges.len()],
                w: vec![DVec3::ZERO; c.edges.len()],
            },
            |s, ((phi_row, psi_row), p)| green_row(&c, DVec3::from(*p), s, phi_row, psi_row).err(),
        )
        .collect();
    first_issue(issues)?;
    Ok(GreenWeights {
        n_points: points.len(),
        rest: cage.clone(),
        phi,
        psi,
    })
}

fn green_row(
    c: &Cage,
    x: DVec3,
    s: &mut GreenScratch,
    phi: &mut [f64],
    psi: &mut [f64],
) -> Result<(), PointIssue> {
    if !x.is_finite() {
        return Err(PointIssue::NonFinite);
    }
    s.corner_vectors(c, x)?;
    for (e, &[a, b]) in c.edges.iter().enumerate() {
        s.edge_terms(c, e, a, b);
    }
    phi.fill(0.0);
    let mut omega = 0.0;
    for f in 0..c.tris.len() {
        omega += s.add_face(c, f, phi, psi);
    }
    let winding = omega / FOUR_PI;
    if !winding.is_finite() {
        return Err(PointIssue::Bug("non-finite winding number"));
    }
    if winding < 0.5 {
        return Err(PointIssue::Outside);
    }
    if !(phi.iter().all(|w| w.is_finite()) && psi.iter().all(|w| w.is_finite())) {
        return Err(PointIssue::Bug("non-finite Green coordinate"));
    }
    Ok(())
}

impl GreenScratch {
    /// Keeps the vectors from `x` to the cage vertices and their lengths; an error when `x` is
    /// within the tolerance of the cage, where Green coordinates are singular.
    fn corner_vectors(&mut self, c: &Cage, x: DVec3) -> Result<(), PointIssue> {
        for (i, p) in c.pos.iter().enumerate() {
            let v = *p - x;
            let r = v.length();
            if r <= c.tol {
                return Err(PointIssue::OnCage);
            }
            self.v[i] = v;
            self.r[i] = r;
        }
        if c.on_cage(x).is_some() {
            return Err(PointIssue::OnCage);
        }
        Ok(())
    }

    /// The terms of edge `e` from corner `a` to corner `b`, shared by its two faces.
    fn edge_terms(&mut self, c: &Cage, e: usize, a: usize, b: usize) {
        let (va, vb, ra, rb) = (self.v[a], self.v[b], self.r[a], self.r[b]);
        let len = c.edge_len[e];
        // Everything about the edge is derived from one split of the corner vectors into
        // abscissae α, β along the edge and a common perpendicular part v⊥ (taken from the
        // shorter corner vector, where the subtraction loses least), so that the two faces
        // sharing the edge see exactly the same edge: the rounding of v⊥, which is large
        // relative to v⊥ when x nears the edge, then cancels between their solid angles.
        let dir = c.edge_dir[e];
        let (alpha, beta) = (va.dot(dir), vb.dot(dir));
        let perp = if alpha.abs() <= beta.abs() {
            va - alpha * dir
        } else {
            vb - beta * dir
        };
        // A second projection: after the first, v⊥ keeps a component along the edge of the
        // order of the rounding of α, which is large relative to a short v⊥ and would enter w
        // with the same sign for both faces.
        let perp = perp - perp.dot(dir) * dir;
        let rho2 = perp.length_squared();
        let ab = alpha * beta + rho2;
        // q = ra rb + va.vb vanishes as x nears the edge: there q = |va x vb|² / (ra rb - va.vb)
        // with |va x vb| = L |v⊥|.
        let q = if ab >= 0.0 {
            ra * rb + ab
        } else {
            len * len * rho2 / (ra * rb - ab)
        };
        let sum = ra + rb + len;
        self.pot[e] = (sum * sum / (2.0 * q)).ln();
        // w = ra vb + rb va = (ra β + rb α) ê + (ra + rb) v⊥; the first coefficient cancels when
        // the foot of x is inside the edge, and equals ρ² (β² - α²) / (ra β - rb α) there.
        let coef = if alpha < 0.0 && beta > 0.0 {
            rho2 * (beta * beta - alpha * alpha) / (ra * beta - rb * alpha)
        } else {
            ra * beta + rb * alpha
        };
        self.cross[e] = len * perp.cross(dir);
        self.q[e] = q;
        self.q_rel[e] = q / (ra * rb);
        self.w[e] = coef * dir + (ra + rb) * perp;
    }

    /// Adds face `f`'s part to the vertex coordinates `phi` and writes its face coordinate to
    /// `psi`; the face's solid angle.
    fn add_face(&self, c: &Cage, f: usize, phi: &mut [f64], psi: &mut [f64]) -> f64 {
        let t = c.tris[f];
        let g = &c.face[f];
        let v = [self.v[t[0]], self.v[t[1]], self.v[t[2]]];
        let r = [self.r[t[0]], self.r[t[1]], self.r[t[2]]];
        let fe = c.face_edges[f];
        let pot = [self.pot[fe[0]], self.pot[fe[1]], self.pot[fe[2]]];
        let (om, det) = self.face_solid_angle(c, t, fe, v, r);
        let h = det / g.twice_area;
        let ha = h.abs();
        let mut psi_f = 0.0;
        let mut bary = [0.0; 3];
        for l in 0..3 {
            let (l1, l2) = ((l + 1) % 3, (l + 2) % 3);
            let pe = v[l1].dot(g.m[l]);
            let lm = v[l1].dot(g.e[l]);
            let lp = v[l2].dot(g.e[l]);
            let r0sq = pe * pe + h * h;
            // atan(y1/x1) - atan(y2/x2) with x1, x2 > 0, as one atan2 (the difference is in
            // (-π, π)).
            let (x1, y1) = (r0sq + ha * r[l2], pe * lp);
            let (x2, y2) = (r0sq + ha * r[l1], pe * lm);
            psi_f += pe * pot[l] - ha * (y1 * x2 - x1 * y2).atan2(x1 * x2 + y1 * y2);
            bary[l] = pe * g.len[l] / g.twice_area;
        }
        psi[f] = psi_f / FOUR_PI;
        for l in 0..3 {
            let mm = g.mm[l];
            let grad_term = mm[0] * pot[0] + mm[1] * pot[1] + mm[2] * pot[2];
            phi[t[l]] += (bary[l] * om - h * grad_term) / FOUR_PI;
        }
        om
    }

    /// The solid angle of the face with corners `t`, edges `fe`, corner vectors `v` and their
    /// lengths `r`, and the determinant `[v_0, v_1, v_2]` it was formed from.
    fn face_solid_angle(
        &self,
        c: &Cage,
        t: [usize; 3],
        fe: [usize; 3],
        v: [DVec3; 3],
        r: [f64; 3],
    ) -> (f64, f64) {
        // The solid angle (Van Oosterom and Strackee) written around the edge k the point sees
        // most nearly end-on-opposite (smallest 1 + cos): det = (v_{k+1} x v_{k+2}) . v_k and
        // denominator r_k q_k + v_k . w_k, from the edge quantities shared with the neighbour
        // across edge k. Near an edge both faces then see the same rounded edge, so the errors
        // of their solid angles cancel in the sum, which is what the coordinates need.
        let mut k = 0;
        for l in 1..3 {
            if self.q_rel[fe[l]] < self.q_rel[fe[k]] {
                k = l;
            }
        }
        let e = fe[k];
        let sign = if t[(k + 1) % 3] == c.edges[e][0] {
            1.0
        } else {
            -1.0
        };
        let det = sign * self.cross[e].dot(v[k]);
        let om = 2.0 * det.atan2(r[k] * self.q[e] + v[k].dot(self.w[e]));
        (om, det)
    }
}

/// Stretch factors of Green coordinates for each face of `deformed` relative to `rest` (same
/// connectivity): `s = sqrt(|u'|²|v|² - 2 (u'.v')(u.v) + |v'|²|u|²) / (sqrt(8) area)` with `u, v`
/// the edge vectors from the first corner of the rest face, `u', v'` those of the deformed face
/// and `area` the rest area (Lipman, Levin, Cohen-Or 2008, section 4.2). This is the RMS of the
/// two singular values of the linear map taking the rest face onto the deformed one, so a
/// similarity of scale `σ` gives `σ` on every face.
pub fn green_stretch_factors(rest: &TriMesh, deformed: &TriMesh) -> Result<Vec<f64>, CoordsError> {
    check_same_connectivity(rest, deformed)?;
    check_finite_deformed(&deformed.positions)?;
    let mut out = Vec::with_capacity(rest.triangles.len());
    for (face, t) in rest.triangles.iter().enumerate() {
        let get = |m: &TriMesh, k: usize| -> Result<DVec3, CoordsError> {
            m.positions
                .get(t[k] as usize)
                .map(|&p| DVec3::from(p))
                .ok_or(CoordsError::IndexOutOfRange {
                    face,
                    vertex: t[k],
                    vertex_count: m.positions.len(),
                })
        };
        let (a, b, cc) = (get(rest, 0)?, get(rest, 1)?, get(rest, 2)?);
        let (a2, b2, c2) = (get(deformed, 0)?, get(deformed, 1)?, get(deformed, 2)?);
        let (u, v) = (b - a, cc - a);
        let (u2, v2) = (b2 - a2, c2 - a2);
        let twice_area = u.cross(v).length();
        if !(twice_area.is_finite() && twice_area > 0.0) {
            return Err(CoordsError::DegenerateFace { face });
        }
        let num = u2.length_squared() * v.length_squared() - 2.0 * u2.dot(v2) * u.dot(v)
            + v2.length_squared() * u.length_squared();
        // `num` is twice the squared Frobenius norm times (2 area)², so it is >= 0 up to
        // rounding; clamp the rounding away.
        out.push(num.max(0.0).sqrt() / (2.0f64.sqrt() * twice_area));
    }
    Ok(out)
}

fn check_same_connectivity(rest: &TriMesh, other: &TriMesh) -> Result<(), CoordsError> {
    if other.positions.len() != rest.positions.len() {
        return Err(CoordsError::ConnectivityMismatch {
            mismatch: Mismatch::VertexCount {
                expected: rest.positions.len(),
                found: other.positions.len(),
            },
        });
    }
    if other.triangles.len() != rest.triangles.len() {
        return Err(CoordsError::ConnectivityMismatch {
            mismatch: Mismatch::FaceCount {
                expected: rest.triangles.len(),
                found: other.triangles.len(),
            },
        });
    }
    if let Some(face) = rest
        .triangles
        .iter()
        .zip(&other.triangles)
        .position(|(a, b)| a != b)
    {
        return Err(CoordsError::ConnectivityMismatch {
            mismatch: Mismatch::Face { face },
        });
    }
    Ok(())
}

impl GreenWeights {
    /// Number of query points (rows).
    pub fn n_points(&self) -> usize {
        self.n_points
    }

    /// Number of cage vertices (columns of `phi`).
    pub fn n_vertices(&self) -> usize {
        self.rest.positions.len()
    }

    /// Number of cage faces (columns of `psi`).
    pub fn n_faces(&self) -> usize {
        self.rest.triangles.len()
    }

    /// The rest cage the weights were computed for.
    pub fn rest_cage(&self) -> &TriMesh {
        &self.rest
    }

    /// Vertex coordinates, row-major `n_points x n_vertices`.
    pub fn phi(&self) -> &[f64] {
        &self.phi
    }

    /// Face coordinates, row-major `n_points x n_faces`.
    pub fn psi(&self) -> &[f64] {
        &self.psi
    }

    /// `phi` of point `p` (one per cage vertex), or `None` past the end.
    pub fn phi_row(&self, p: usize) -> Option<&[f64]> {
        let nv = self.n_vertices();
        self.phi.get(p * nv..(p + 1) * nv)
    }

    /// `psi` of point `p` (one per cage face), or `None` past the end.
    pub fn psi_row(&self, p: usize) -> Option<&[f64]> {
        let nf = self.n_faces();
        self.psi.get(p * nf..(p + 1) * nf)
    }

    /// Deformed points `x'_p = Σ_i phi_pi v'_i + Σ_j psi_pj s_j n'_j`, with `n'_j` the unit
    /// outward normal of face `j` of `deformed` and `s_j` its stretch factor
    /// ([`green_stretch_factors`]). `deformed` must have the rest cage's vertex count and faces
    /// ([`CoordsError::ConnectivityMismatch`]) and no zero-area face. Parallel over points.
    pub fn apply(&self, deformed: &TriMesh) -> Result<Vec<[f64; 3]>, CoordsError> {
        let stretch = green_stretch_factors(&self.rest, deformed)?;
        let mut sn = Vec::with_capacity(stretch.len());
        for (face, t) in deformed.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|i| DVec3::from(deformed.positions[i as usize]));
            let nvec = (b - a).cross(c - a);
            let len = nvec.length();
            if !(len.is_finite() && len > 0.0) {
                return Err(CoordsError::DegenerateDeformedFace { face });
            }
            sn.push(stretch[face] / len * nvec);
        }
        let v: Vec<DVec3> = deformed.positions.iter().map(|&p| DVec3::from(p)).collect();
        let (nv, nf) = (self.n_vertices(), self.n_faces());
        Ok((0..self.n_points)
            .into_par_iter()
            .map(|p| {
                let mut acc = DVec3::ZERO;
                for (w, q) in self.phi[p * nv..(p + 1) * nv].iter().zip(&v) {
                    acc += *w * *q;
                }
                for (w, q) in self.psi[p * nf..(p + 1) * nf].iter().zip(&sn) {
                    acc += *w * *q;
                }
                acc.to_array()
            })
            .collect())
    }

    /// Writes the weights to `path` as one numpy `.npy` array of shape
    /// `(n_points, n_vertices + n_faces)`, `'<f8'`, C order: row `p` is `phi_row(p)` followed by
    /// `psi_row(p)`, so in numpy `phi = a[:, :n_vertices]` and `psi = a[:, n_vertices:]`. As
    /// [`MeanValueWeights::save`] otherwise.
    pub fn save(&self, path: &Path) -> Result<(), CoordsError> {
        let (nv, nf) = (self.n_vertices(), self.n_faces());
        write_npy(path, self.n_points, &[(&self.phi, nv), (&self.psi, nf)])
    }

    /// Reads weights written by [`GreenWeights::save`] for use with `cage`, splitting each row
    /// after the cage's vertex count; the checks are those of [`MeanValueWeights::load`], with
    /// `n_vertices + n_faces` columns expected (`n_vertices` columns is
    /// [`CoordsError::WrongKind`]: mean value weights).
    pub fn load(path: &Path, cage: &TriMesh) -> Result<GreenWeights, CoordsError> {
        let a = read_npy(path)?;
        check_weights_shape(path, &a, WeightsKind::Green, cage)?;
        let nv = cage.positions.len();
        check_rows_sum_to_one(path, &a, nv)?;
        let nf = a.cols - nv;
        let mut phi = Vec::with_capacity(a.rows * nv);
        let mut psi = Vec::with_capacity(a.rows * nf);
        for row in a.data.chunks_exact(a.cols) {
            phi.extend_from_slice(&row[..nv]);
            psi.extend_from_slice(&row[nv..]);
        }
        Ok(GreenWeights {
            n_points: a.rows,
            rest: cage.clone(),
            phi,
            psi,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Weights files: numpy's .npy format, version 1.0 ("NEP 1", numpy/lib/format.py): the bytes
// `\x93NUMPY`, the version (1, 0), the header length (u16, little-endian), then the header, a
// Python dict literal `{'descr': '<f8', 'fortran_order': False, 'shape': (rows, cols), }` padded
// with spaces and ended by a newline so that the data starts at a multiple of 64 bytes, then the
// data: little-endian f64, C order (a row after the other).

const NPY_MAGIC: [u8; 6] = *b"\x93NUMPY";
/// The data starts at a multiple of this, as numpy writes it.
const NPY_ALIGN: usize = 64;
/// Longest header read (numpy itself refuses more than 10000 bytes by default).
const NPY_MAX_HEADER: u64 = 1 << 16;
/// f64 values converted per read.
const NPY_CHUNK: usize = 1 << 13;

fn io_error(path: &Path, e: std::io::Error) -> CoordsError {
    CoordsError::Io {
        path: path.to_path_buf(),
        kind: e.kind(),
        message: e.to_string(),
    }
}

/// The preamble and padded header of an `(rows, cols)` little-endian f64 array in C order.
fn npy_header(rows: usize, cols: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    let unpadded = NPY_MAGIC.len() + 4 + dict.len() + 1;
    let pad = (NPY_ALIGN - unpadded % NPY_ALIGN) % NPY_ALIGN;
    let header_len = (dict.len() + pad + 1) as u16;
    let mut out = Vec::with_capacity(unpadded + pad);
    out.extend_from_slice(&NPY_MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&header_len.to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(out.len() + pad, b' ');
    out.push(b'\n');
    out
}

/// Writes an `n_points x sum(widths)` array whose row `p` is row `p` of each block in turn
/// (`blocks[k]` is row-major with `widths[k]` columns), through [`crate::io::write_atomic`].
fn write_npy(path: &Path, n_points: usize, blocks: &[(&[f64], usize)]) -> Result<(), CoordsError> {
    let cols = blocks.iter().map(|b| b.1).sum();
    crate::io::write_atomic(path, |w| {
        w.write_all(&npy_header(n_points, cols))?;
        let mut row = Vec::with_capacity(8 * cols);
        for p in 0..n_points {
            row.clear();
            for &(block, width) in blocks {
                for x in &block[p * width..(p + 1) * width] {
                    row.extend_from_slice(&x.to_le_bytes());
                }
            }
            w.write_all(&row)?;
        }
        Ok(())
    })
    .map_err(|e| {
        let kind = match e.kind {
            crate::io::IoErrorKind::Write { kind } => kind,
            _ => std::io::ErrorKind::Other,
        };
        CoordsError::Io {
            path: path.to_path_buf(),
            kind,
            message: e.kind.to_string(),
        }
    })
}

/// A 2-D little-endian f64 array read from an `.npy` file.
struct NpyArray {
    rows: usize,
    cols: usize,
    /// Row-major.
    data: Vec<f64>,
}

/// Reads an `.npy` file of a 2-D `'<f8'` C-order array (format version 1, 2 or 3). The header's
/// shape is checked against the file length before anything is allocated for the data.
fn read_npy(path: &Path) -> Result<NpyArray, CoordsError> {
    let corrupt = |reason: &'static str| CoordsError::CorruptFile {
        path: path.to_path_buf(),
        reason,
    };
    let file = File::open(path).map_err(|e| io_error(path, e))?;
    let file_len = file.metadata().map_err(|e| io_error(path, e))?.len();
    let mut r = BufReader::with_capacity(1 << 16, file);
    // The length was checked, so a short read means the file changed under us.
    let read_err = |e: std::io::Error| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            corrupt("the file is truncated")
        } else {
            io_error(path, e)
        }
    };
    let (data_start, header) = read_npy_header(path, &mut r, file_len).map_err(|e| match e {
        NpyHeaderError::Io(e) => read_err(e),
        NpyHeaderError::Coords(e) => e,
    })?;
    let (rows, cols) = parse_npy_header(&header).map_err(corrupt)?;
    let need = rows
        .checked_mul(cols)
        .and_then(|n| n.checked_mul(8))
        .and_then(|n| n.checked_add(data_start));
    match need {
        None => return Err(corrupt("the shape is absurdly large")),
        Some(n) if n > file_len => {
            return Err(corrupt(
                "the file is shorter than its shape needs (truncated)",
            ))
        }
        Some(n) if n < file_len => {
            return Err(corrupt(
                "the file has bytes after the array its header describes (damaged)",
            ))
        }
        Some(_) => {}
    }
    let (rows, cols) = (rows as usize, cols as usize);
    let mut data = Vec::with_capacity(rows * cols);
    read_f64s(&mut r, rows * cols, &mut data).map_err(read_err)?;
    if data.iter().any(|x| !x.is_finite()) {
        return Err(corrupt("a weight is NaN or infinite (damaged)"));
    }
    Ok(NpyArray { rows, cols, data })
}

enum NpyHeaderError {
    Io(std::io::Error),
    Coords(CoordsError),
}

impl From<std::io::Error> for NpyHeaderError {
    fn from(e: std::io::Error) -> Self {
        NpyHeaderError::Io(e)
    }
}

/// The magic, version and header text; returns the offset of the data and the header.
fn read_npy_header(
    path: &Path,
    r: &mut impl Read,
    file_len: u64,
) -> Result<(u64, String), NpyHeaderError> {
    let corrupt = |reason: &'static str| {
        NpyHeaderError::Coords(CoordsError::CorruptFile {
            path: path.to_path_buf(),
            reason,
        })
    };
    if file_len < 10 {
        return Err(corrupt("the file is too short for an .npy header"));
    }
    let mut pre = [0u8; 8];
    r.read_exact(&mut pre)?;
    if pre[..6] != NPY_MAGIC {
        return Err(corrupt("bad magic (not a numpy .npy file)"));
    }
    if pre[7] != 0 {
        return Err(corrupt(
            "unknown .npy format version (the minor version is not 0)",
        ));
    }
    let (header_len, pre_len) = match pre[6] {
        1 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)?;
            (u64::from(u16::from_le_bytes(b)), 10)
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b)?;
            (u64::from(u32::from_le_bytes(b)), 12)
        }
        version => {
            return Err(NpyHeaderError::Coords(CoordsError::UnsupportedVersion {
                path: path.to_path_buf(),
                version: u32::from(version),
            }))
        }
    };
    if header_len > NPY_MAX_HEADER || pre_len + header_len > file_len {
        return Err(corrupt(
            "the header length runs past the end of the file (truncated or damaged)",
        ));
    }
    let mut header = vec![0u8; header_len as usize];
    r.read_exact(&mut header)?;
    let header = String::from_utf8(header).map_err(|_| corrupt("the header is not text"))?;
    Ok((pre_len + header_len, header))
}

/// The shape of a header that describes a 2-D little-endian f64 array in C order.
fn parse_npy_header(header: &str) -> Result<(u64, u64), &'static str> {
    let mut p = HeaderParser {
        s: header.as_bytes(),
        i: 0,
    };
    let entries = p.dict().ok_or("the header is not a Python dict literal")?;
    let get = |key: &str| entries.iter().find(|(k, _)| k == key).map(|(_, v)| v);
    let keys_ok = entries.len() == 3
        && ["descr", "fortran_order", "shape"]
            .iter()
            .all(|k| get(k).is_some());
    if !keys_ok {
        return Err("the header does not hold exactly 'descr', 'fortran_order' and 'shape'");
    }
    if !matches!(get("descr"), Some(HeaderValue::Str(d)) if d == "<f8") {
        return Err("the array is not little-endian float64 ('<f8')");
    }
    match get("fortran_order") {
        Some(HeaderValue::Bool(false)) => {}
        Some(HeaderValue::Bool(true)) => return Err("the array is in Fortran order, not C order"),
        _ => return Err("'fortran_order' is not True or False"),
    }
    match get("shape") {
        Some(HeaderValue::Tuple(dims)) if dims.len() == 2 => Ok((dims[0], dims[1])),
        Some(HeaderValue::Tuple(_)) => Err("the array is not 2-dimensional (points x weights)"),
        _ => Err("'shape' is not a tuple of integers"),
    }
}

/// A value of an .npy header: only what the format uses.
enum HeaderValue {
    Str(String),
    Bool(bool),
    Tuple(Vec<u64>),
}

/// Parser of the Python literal subset of .npy headers; `None` on anything else.
struct HeaderParser<'a> {
    s: &'a [u8],
    i: usize,
}

impl HeaderParser<'_> {
    fn skip_ws(&mut self) {
        while self.s.get(self.i).is_some_and(u8::is_ascii_whitespace) {
            self.i += 1;
        }
    }

    /// Skips whitespace, then consumes `c` if it is next.
    fn eat(&mut self, c: u8) -> bool {
        self.skip_ws();
        let hit = self.s.get(self.i) == Some(&c);
        self.i += usize::from(hit);
        hit
    }

    /// `{key: value, ...}` with an optional trailing comma, and nothing but whitespace after.
    fn dict(&mut self) -> Option<Vec<(String, HeaderValue)>> {
        let mut entries = Vec::new();
        if !self.eat(b'{') {
            return None;
        }
        while !self.eat(b'}') {
            let key = self.string()?;
            if !self.eat(b':') {
                return None;
            }
            entries.push((key, self.value()?));
            if !self.eat(b',') && !self.eat(b'}') {
                return None;
            } else if self.s[self.i - 1] == b'}' {
                break;
            }
        }
        self.skip_ws();
        (self.i == self.s.len()).then_some(entries)
    }

    fn value(&mut self) -> Option<HeaderValue> {
        self.skip_ws();
        let rest = &self.s[self.i..];
        for (word, v) in [(&b"True"[..], true), (&b"False"[..], false)] {
            if rest.starts_with(word) {
                self.i += word.len();
                return Some(HeaderValue::Bool(v));
            }
        }
        match rest.first()? {
            b'(' => self.tuple().map(HeaderValue::Tuple),
            _ => self.string().map(HeaderValue::Str),
        }
    }

    /// A quoted string without escapes (the format's keys and type strings have none).
    fn string(&mut self) -> Option<String> {
        self.skip_ws();
        let quote = *self.s.get(self.i).filter(|&&q| q == b'\'' || q == b'"')?;
        let start = self.i + 1;
        let len = self.s[start..]
            .iter()
            .position(|&c| c == quote || c == b'\\')?;
        if self.s[start + len] != quote {
            return None;
        }
        self.i = start + len + 1;
        String::from_utf8(self.s[start..start + len].to_vec()).ok()
    }

    /// `(a, b, ...)` of non-negative integers: `()`, `(n,)` and a trailing comma included.
    fn tuple(&mut self) -> Option<Vec<u64>> {
        let mut dims = Vec::new();
        if !self.eat(b'(') {
            return None;
        }
        while !self.eat(b')') {
            self.skip_ws();
            let digits = self.s[self.i..]
                .iter()
                .take_while(|c| c.is_ascii_digit())
                .count();
            let text = std::str::from_utf8(&self.s[self.i..self.i + digits]).ok()?;
            dims.push(text.parse().ok()?);
            self.i += digits;
            if !self.eat(b',') && !self.eat(b')') {
                return None;
            } else if self.s[self.i - 1] == b')' {
                break;
            }
        }
        Some(dims)
    }
}

/// Reads `count` little-endian f64 into `out`.
fn read_f64s(r: &mut impl Read, count: usize, out: &mut Vec<f64>) -> std::io::Result<()> {
    let mut buf = vec![0u8; 8 * NPY_CHUNK.min(count)];
    let mut left = count;
    while left > 0 {
        let n = left.min(NPY_CHUNK);
        let bytes = &mut buf[..8 * n];
        r.read_exact(bytes)?;
        out.extend(
            bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])),
        );
        left -= n;
    }
    Ok(())
}

/// Checks a loaded array against the cage it is to be used with (which must have faces, with
/// indices in range, so that there is at least one column). `kind` decides the columns: the cage's vertices (mean value) or vertices then faces (Green).
fn check_weights_shape(
    path: &Path,
    a: &NpyArray,
    kind: WeightsKind,
    cage: &TriMesh,
) -> Result<(), CoordsError> {
    let (nv, nf) = (cage.positions.len(), cage.triangles.len());
    if nf == 0 {
        return Err(CoordsError::EmptyCage);
    }
    for (face, t) in cage.triangles.iter().enumerate() {
        if let Some(&vertex) = t.iter().find(|&&i| i as usize >= nv) {
            return Err(CoordsError::IndexOutOfRange {
                face,
                vertex,
                vertex_count: nv,
            });
        }
    }
    let (expected, other) = match kind {
        WeightsKind::MeanValue => (nv, (nv + nf, WeightsKind::Green)),
        WeightsKind::Green => (nv + nf, (nv, WeightsKind::MeanValue)),
    };
    if a.cols == expected {
        return Ok(());
    }
    if a.cols == other.0 {
        return Err(CoordsError::WrongKind {
            path: path.to_path_buf(),
            expected: kind,
            found: other.1,
        });
    }
    Err(CoordsError::ShapeMismatch {
        path: path.to_path_buf(),
        kind,
        found: a.cols,
        expected,
        vertices: nv,
        faces: nf,
    })
}

/// Rows of vertex weights (the first `nv` columns of each row) must sum to one; a damaged file
/// rarely keeps that. The bound is relative to the row's absolute sum, so large weights of
/// opposite sign (points outside the cage) pass.
fn check_rows_sum_to_one(path: &Path, a: &NpyArray, nv: usize) -> Result<(), CoordsError> {
    let bad = a.data.par_chunks(a.cols.max(1)).any(|row| {
        let vertex = &row[..nv.min(row.len())];
        let sum: f64 = vertex.iter().sum();
        let scale: f64 = vertex.iter().map(|w| w.abs()).sum();
        (sum - 1.0).abs() > 1e-6 * scale.max(1.0)
    });
    if bad {
        return Err(CoordsError::CorruptFile {
            path: path.to_path_buf(),
            reason: "a row of vertex weights does not sum to 1 (damaged, or not cage weights)",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::CoordsOptions;

    #[test]
    fn options_deserialize_over_the_defaults_and_refuse_unknown_fields() {
        let o: CoordsOptions = serde_json::from_str(r#"{"allow_outside": true}"#).unwrap();
        assert_eq!(o, CoordsOptions::default().with_allow_outside(true));
        let e = serde_json::from_str::<CoordsOptions>(r#"{"outside": true}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `outside`"), "{e}");
    }
}
