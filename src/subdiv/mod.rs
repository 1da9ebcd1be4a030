//! Subdivision surfaces from a cage, and fitting them to the dense mesh the cage encloses.
//!
//! In: a control mesh ([`ControlMesh`]: triangles for Loop subdivision, quads for
//! Catmull-Clark), optionally the dense [`TriMesh`] to fit. Out: the subdivision and limit
//! operators as sparse matrices ([`loop_subdivision_matrix`], [`loop_limit_matrix`],
//! [`catmull_clark_matrix`], [`catmull_clark_limit_matrix`]: `new_points = S * points`) with the
//! refined connectivity, and, from [`fit`], control points moved so that the limit surface
//! approximates the mesh, with the two-sided max-norm and RMS errors of every iteration measured
//! with the mesh normalized to `[-1, 1]^3`; [`fit_own_cage`] builds the cage itself, at a few
//! sizes until one fit's error meets a goal. The schemes are Loop's (C. Loop, MS thesis, U. Utah,
//! 1987) and Catmull and Clark's (CAD 1978, doi:10.1016/0010-4485(78)90110-0), with the limit
//! masks of Hoppe et al. (SIGGRAPH 1994, doi:10.1145/192161.192233) and Halstead, Kass and DeRose
//! (SIGGRAPH 1993, doi:10.1145/166117.166121). The fitting is the closest-point iteration of
//! Suzuki, Kanai and Kimura, "Subdivision surface fitting to a range of points" (Pacific
//! Graphics 1999, pp. 158-167), progressive over levels as there, with the mesh-to-surface foot
//! points of Ma, Ma, Tso and Pan, "A direct approach for subdivision surface fitting from a
//! dense triangle mesh" (Computer-Aided Design 36, 2004, pp. 525-536), as used by Xian, Lin and
//! Gao (SMI 2009, section 5.2); the distances are measured towards the tangent planes
//! (squared-distance minimization) and the normal equations solved with faer's sparse Cholesky.
//! Control meshes must be edge- and vertex-manifold and consistently oriented; boundaries are
//! allowed and follow the cubic B-spline boundary rules.

mod fit;
mod own;
mod schemes;
mod sparse;
mod topology;

pub use fit::{fit, FitIteration, FitOptions, FitResult, FitTimings};
pub use own::{fit_own_cage, OwnCageError, OwnCageFit, OwnCageOptions, OwnCageTry};
pub use sparse::SparseMatrix;

use crate::extract::split_quads;
use crate::mesh::TriMesh;
use topology::Topology;

/// What can go wrong in subdivision and fitting. Indices refer to the input arrays.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SubdivError {
    /// The control mesh has no faces.
    #[error("the control mesh has no faces")]
    NoFaces,
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {vertex}, but there are only {count} vertices")]
    VertexOutOfRange {
        /// Face index.
        face: usize,
        /// The bad vertex index.
        vertex: u32,
        /// Number of vertices.
        count: usize,
    },
    /// A face repeats a vertex.
    #[error("face {face} repeats a vertex")]
    DegenerateFace {
        /// Face index.
        face: usize,
    },
    /// An edge is shared by more than two faces.
    #[error("edge ({a}, {b}) is shared by more than two faces: the control mesh is not manifold")]
    NonManifoldEdge {
        /// Smaller vertex index.
        a: u32,
        /// Larger vertex index.
        b: u32,
    },
    /// The faces around a vertex form several fans joined only at the vertex.
    #[error(
        "the faces around vertex {vertex} form several fans: the control mesh is not manifold"
    )]
    NonManifoldVertex {
        /// The vertex.
        vertex: u32,
    },
    /// Two faces run along an edge in the same direction.
    #[error("edge ({a}, {b}) is used twice in the same direction: the faces are not consistently oriented")]
    InconsistentOrientation {
        /// Smaller vertex index.
        a: u32,
        /// Larger vertex index.
        b: u32,
    },
    /// A control vertex belongs to no face.
    #[error("control vertex {vertex} belongs to no face")]
    UnreferencedVertex {
        /// The vertex.
        vertex: u32,
    },
    /// A control point has a coordinate that is NaN or infinite.
    #[error("control vertex {vertex} has a coordinate that is not finite")]
    NonFiniteControl {
        /// The vertex.
        vertex: usize,
    },
    /// The mesh to fit has no triangles.
    #[error("the mesh to fit has no triangles")]
    EmptyMesh,
    /// A triangle of the mesh to fit refers to a vertex that does not exist.
    #[error("mesh triangle {face} refers to vertex {vertex}, but there are only {count} vertices")]
    MeshVertexOutOfRange {
        /// Triangle index.
        face: usize,
        /// The bad vertex index.
        vertex: u32,
        /// Number of vertices.
        count: usize,
    },
    /// A vertex of the mesh to fit has a coordinate that is NaN or infinite.
    #[error("mesh vertex {vertex} has a coordinate that is not finite")]
    NonFiniteMesh {
        /// The vertex.
        vertex: usize,
    },
    /// The mesh to fit has no extent (all its triangles' corners coincide).
    #[error("the mesh to fit has zero extent")]
    FlatMesh,
    /// An option is out of its range.
    #[error("option {option} is out of range")]
    BadOption {
        /// The option's name, as a field of [`FitOptions`] (`sample_levels`, `smoothness`, ...).
        option: &'static str,
    },
    /// Subdivision would make more vertices or faces than `u32` indices can address.
    #[error("subdivision would make {count} vertices or faces, more than u32 indices can address")]
    TooLarge {
        /// The count, or `usize::MAX` when it overflows or when a [`SparseMatrix`] would need
        /// `2^31` rows or entries or more.
        count: usize,
    },
    /// The normal equations of a level are singular (possible only with `smoothness` 0).
    #[error("the normal equations of level {level} are singular; give the fit some smoothness")]
    Singular {
        /// Control level being fitted.
        level: usize,
    },
    /// An internal step failed that valid input cannot make fail (a symbolic factorization, or
    /// a level without a measured state): a bug; please report it.
    #[error("fitting level {level} failed (this is a bug, please report it)")]
    Bug {
        /// Control level being fitted.
        level: usize,
    },
}

/// The subdivision scheme a control mesh is refined with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Scheme {
    /// Loop subdivision of triangles.
    Loop,
    /// Catmull-Clark subdivision of quads.
    CatmullClark,
}

impl Scheme {
    /// The scheme's name in reports and on the command line: `loop` or `catmull-clark`.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Loop => "loop",
            Scheme::CatmullClark => "catmull-clark",
        }
    }
}

/// A control mesh: positions and faces, all triangles (Loop) or all quads (Catmull-Clark). Faces
/// list vertex indices counter-clockwise seen from outside.
#[derive(Clone, Debug, PartialEq)]
pub enum ControlMesh {
    /// Triangles, refined by Loop subdivision.
    Triangles {
        /// Control points.
        positions: Vec<[f64; 3]>,
        /// Triangles as indices into `positions`.
        triangles: Vec<[u32; 3]>,
    },
    /// Quads, refined by Catmull-Clark subdivision.
    Quads {
        /// Control points.
        positions: Vec<[f64; 3]>,
        /// Quads as indices into `positions`, in boundary order.
        quads: Vec<[u32; 4]>,
    },
}

/// The result of refining a control mesh `levels` times: `new_points = matrix * points`, the new
/// faces (`N` = 3 for Loop, 4 for Catmull-Clark), and for each new face the control face it lies
/// in. At every step the old vertices keep their indices and new vertices follow (see
/// [`loop_subdivision_matrix`] and [`catmull_clark_matrix`] for the numbering).
#[derive(Clone, Debug, PartialEq)]
pub struct Refinement<const N: usize> {
    /// Refined points from control points: `rows` = refined vertices, `cols` = control vertices.
    pub matrix: SparseMatrix,
    /// Refined faces.
    pub faces: Vec<[u32; N]>,
    /// Index of the control face each refined face lies in.
    pub parents: Vec<u32>,
}

/// Loop subdivision of a triangle mesh, `levels` steps (0 gives the identity), as one sparse
/// matrix. At each step, vertex `i < n` is the moved old vertex `i` and vertex `n + e` is the
/// point of edge `e`, edges numbered in order of first appearance going through the triangles in
/// order and their sides `(0, 1)`, `(1, 2)`, `(2, 0)`; triangle `t = (a, b, c)` with edge points
/// `ab`, `bc`, `ca` becomes triangles `4t..4t+4`: `(a, ab, ca)`, `(b, bc, ab)`, `(c, ca, bc)`,
/// `(ab, bc, ca)`. `vertex_count` is the number of control points (every one must be used).
///
/// # Errors
/// [`SubdivError::NoFaces`], `VertexOutOfRange`, `DegenerateFace`, `NonManifoldEdge`,
/// `NonManifoldVertex`, `InconsistentOrientation`, `UnreferencedVertex`, `TooLarge`.
pub fn loop_subdivision_matrix(
    triangles: &[[u32; 3]],
    vertex_count: usize,
    levels: usize,
) -> Result<Refinement<3>, SubdivError> {
    refine(triangles, vertex_count, levels, schemes::loop_step)
}

/// Loop limit positions of the vertices of a triangle mesh: an `n x n` matrix whose row `i` is
/// the limit mask of vertex `i`.
///
/// # Errors
/// As [`loop_subdivision_matrix`].
pub fn loop_limit_matrix(
    triangles: &[[u32; 3]],
    vertex_count: usize,
) -> Result<SparseMatrix, SubdivError> {
    schemes::loop_limit(&Topology::new(triangles, vertex_count)?)
}

/// Catmull-Clark subdivision of a quad mesh, `levels` steps, as one sparse matrix. At each step,
/// vertex `i < n` is the moved old vertex `i`, vertex `n + e` the point of edge `e` (numbered in
/// order of first appearance, quads in order, sides `(0, 1)` .. `(3, 0)`) and vertex `n + E + f`
/// the point of face `f`; quad `f = (v0, v1, v2, v3)` becomes quads `4f..4f+4`, child `i` being
/// `(v_i, edge(i, i + 1), face, edge(i - 1, i))`.
///
/// # Errors
/// As [`loop_subdivision_matrix`].
pub fn catmull_clark_matrix(
    quads: &[[u32; 4]],
    vertex_count: usize,
    levels: usize,
) -> Result<Refinement<4>, SubdivError> {
    refine(quads, vertex_count, levels, schemes::catmull_clark_step)
}

/// Catmull-Clark limit positions of the vertices of a quad mesh: an `n x n` matrix whose row `i`
/// is the limit mask of vertex `i`.
///
/// # Errors
/// As [`loop_subdivision_matrix`].
pub fn catmull_clark_limit_matrix(
    quads: &[[u32; 4]],
    vertex_count: usize,
) -> Result<SparseMatrix, SubdivError> {
    schemes::catmull_clark_limit(&Topology::new(quads, vertex_count)?, quads)
}

type StepFn<const N: usize> = fn(&Topology, &[[u32; N]]) -> Result<schemes::Step<N>, SubdivError>;

fn refine<const N: usize>(
    faces: &[[u32; N]],
    vertex_count: usize,
    levels: usize,
    step: StepFn<N>,
) -> Result<Refinement<N>, SubdivError> {
    let mut r = Refinement {
        matrix: SparseMatrix::try_identity(vertex_count)?,
        faces: faces.to_vec(),
        parents: (0..faces.len() as u32).collect(),
    };
    let mut n = vertex_count;
    for level in 0..levels {
        let topo = Topology::new(&r.faces, n)?;
        let s = step(&topo, &r.faces)?;
        n = s.matrix.rows();
        r.matrix = if level == 0 {
            s.matrix
        } else {
            s.matrix.try_mul(&r.matrix)?
        };
        r.parents = s.parents.iter().map(|&p| r.parents[p as usize]).collect();
        r.faces = s.faces;
    }
    if levels == 0 {
        Topology::new(faces, vertex_count)?;
    }
    Ok(r)
}

/// The limit surface of a control mesh sampled at the vertices of a refined level, as sparse
/// stencils over the control points.
#[derive(Clone, Debug, PartialEq)]
pub struct LimitStencils {
    /// Limit positions of the refined vertices from the control points.
    pub matrix: SparseMatrix,
    /// Triangles over the refined vertices (quads split into `(0, 1, 2)` and `(0, 2, 3)`).
    pub triangles: Vec<[u32; 3]>,
    /// Index of the control face each triangle lies in.
    pub parents: Vec<u32>,
}

impl ControlMesh {
    /// The control points.
    pub fn positions(&self) -> &[[f64; 3]] {
        match self {
            Self::Triangles { positions, .. } | Self::Quads { positions, .. } => positions,
        }
    }

    /// Mutable control points.
    pub fn positions_mut(&mut self) -> &mut Vec<[f64; 3]> {
        match self {
            Self::Triangles { positions, .. } | Self::Quads { positions, .. } => positions,
        }
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        match self {
            Self::Triangles { triangles, .. } => triangles.len(),
            Self::Quads { quads, .. } => quads.len(),
        }
    }

    /// The scheme that refines this mesh.
    pub fn scheme(&self) -> Scheme {
        match self {
            Self::Triangles { .. } => Scheme::Loop,
            Self::Quads { .. } => Scheme::CatmullClark,
        }
    }

    /// The faces as triangles (quads split into `(0, 1, 2)` and `(0, 2, 3)`), with the positions.
    pub fn to_tri_mesh(&self) -> TriMesh {
        TriMesh::new(self.positions().to_vec(), self.triangles())
    }

    /// The faces as triangles (quads split into `(0, 1, 2)` and `(0, 2, 3)`).
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        match self {
            Self::Triangles { triangles, .. } => triangles.clone(),
            Self::Quads { quads, .. } => split_quads(quads),
        }
    }

    /// Checks the connectivity (see [`SubdivError`]) and that every coordinate is finite.
    ///
    /// # Errors
    /// As [`loop_subdivision_matrix`], and [`SubdivError::NonFiniteControl`].
    pub fn validate(&self) -> Result<(), SubdivError> {
        let p = self.positions();
        if let Some(i) = p.iter().position(|q| q.iter().any(|c| !c.is_finite())) {
            return Err(SubdivError::NonFiniteControl { vertex: i });
        }
        match self {
            Self::Triangles { triangles, .. } => Topology::new(triangles, p.len()).map(|_| ()),
            Self::Quads { quads, .. } => Topology::new(quads, p.len()).map(|_| ()),
        }
    }

    /// The control mesh refined `levels` times, same scheme (one step at a time, so memory
    /// stays proportional to the output).
    ///
    /// # Errors
    /// As [`loop_subdivision_matrix`].
    pub fn subdivide(&self, levels: usize) -> Result<ControlMesh, SubdivError> {
        let mut m = self.clone();
        for _ in 0..levels {
            m = match &m {
                Self::Triangles {
                    positions,
                    triangles,
                } => {
                    let s =
                        schemes::loop_step(&Topology::new(triangles, positions.len())?, triangles)?;
                    Self::Triangles {
                        positions: s.matrix.apply(positions),
                        triangles: s.faces,
                    }
                }
                Self::Quads { positions, quads } => {
                    let s = schemes::catmull_clark_step(
                        &Topology::new(quads, positions.len())?,
                        quads,
                    )?;
                    Self::Quads {
                        positions: s.matrix.apply(positions),
                        quads: s.faces,
                    }
                }
            };
        }
        if levels == 0 {
            self.validate()?;
        }
        Ok(m)
    }

    /// Limit positions of the control mesh's own vertices.
    ///
    /// # Errors
    /// As [`loop_subdivision_matrix`].
    pub fn limit_positions(&self) -> Result<Vec<[f64; 3]>, SubdivError> {
        let p = self.positions();
        Ok(match self {
            Self::Triangles { triangles, .. } => loop_limit_matrix(triangles, p.len())?.apply(p),
            Self::Quads { quads, .. } => catmull_clark_limit_matrix(quads, p.len())?.apply(p),
        })
    }

    /// Stencils of the limit positions of the level-`levels` vertices over the control points,
    /// with the level-`levels` faces as triangles.
    ///
    /// # Errors
    /// As [`loop_subdivision_matrix`].
    pub fn limit_stencils(&self, levels: usize) -> Result<LimitStencils, SubdivError> {
        let n = self.positions().len();
        Ok(match self {
            Self::Triangles { triangles, .. } => {
                let r = loop_subdivision_matrix(triangles, n, levels)?;
                let limit = loop_limit_matrix(&r.faces, r.matrix.rows())?;
                LimitStencils {
                    matrix: limit.try_mul(&r.matrix)?,
                    triangles: r.faces,
                    parents: r.parents,
                }
            }
            Self::Quads { quads, .. } => {
                let r = catmull_clark_matrix(quads, n, levels)?;
                let limit = catmull_clark_limit_matrix(&r.faces, r.matrix.rows())?;
                LimitStencils {
                    matrix: limit.try_mul(&r.matrix)?,
                    triangles: split_quads(&r.faces),
                    parents: r.parents.iter().flat_map(|&p| [p, p]).collect(),
                }
            }
        })
    }

    /// The limit surface, sampled at the vertices of level `levels` and triangulated there
    /// (quads split into `(0, 1, 2)` and `(0, 2, 3)`).
    ///
    /// # Errors
    /// As [`loop_subdivision_matrix`].
    pub fn limit_surface(&self, levels: usize) -> Result<TriMesh, SubdivError> {
        let fine = self.subdivide(levels)?;
        let positions = fine.limit_positions()?;
        Ok(TriMesh::new(positions, fine.triangles()))
    }
}
