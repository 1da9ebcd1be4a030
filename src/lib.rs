//! # cagegen
//!
//! Automatic coarse bounding cages for dense triangle meshes, after Xian, Lin and Gao,
//! "Automatic Generation of Coarse Bounding Cages from Dense Meshes" (SMI 2009), with every
//! stage made exact: the cage returned is checked to be a closed, outward, embedded 2-manifold
//! that holds every point of the mesh with at least the requested gap. `docs/METHOD.md` in the
//! repository says, stage by stage, where the code follows the paper and where it departs.
//!
//! ```no_run
//! use cagegen::{cage, io, CageOptions};
//! use std::path::Path;
//! let mesh = io::read_mesh(Path::new("data/elk.off"))?;
//! let opts = CageOptions::default().with_homeomorphic(true).with_target_vertices(250);
//! let c = cage(&mesh, &opts)?;
//! assert_eq!(c.mesh.positions.len(), 250);
//! io::write_mesh(Path::new("elk-cage.obj"), &c.mesh.positions, io::Faces::Triangles(&c.mesh.triangles))?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Checking a cage made elsewhere (here a box around a tetrahedron) against the contract:
//!
//! ```
//! use cagegen::{check, CheckOptions, TriMesh};
//! let tet = TriMesh::new(
//!     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
//!     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
//! );
//! let (lo, hi) = (-0.5, 1.5);
//! let corners: Vec<[f64; 3]> = (0..8)
//!     .map(|i| [i & 1, (i >> 1) & 1, (i >> 2) & 1].map(|b| if b == 0 { lo } else { hi }))
//!     .collect();
//! let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
//! let faces: Vec<[u32; 3]> = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
//! let report = check(&tet, &TriMesh::new(corners, faces), &CheckOptions::default().with_margin(0.1));
//! assert!(report.valid, "{:?}", report.failures);
//! assert_eq!(report.cage.genus, vec![Some(0)]);
//! ```
//!
//! Deforming a mesh through its cage with mean value coordinates (feature `coords`): weights
//! once, then any deformed copy of the cage moves the points.
//!
//! ```
//! # #[cfg(feature = "coords")] {
//! use cagegen::coords::{mean_value_weights, CoordsOptions};
//! use cagegen::{cage, CageOptions, TriMesh};
//! let mesh = TriMesh::new(
//!     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
//!     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
//! );
//! let c = cage(&mesh, &CageOptions::default().with_resolution(8)).unwrap();
//! let w = mean_value_weights(&c.mesh, &mesh.positions, &CoordsOptions::DEFAULT).unwrap();
//! // Moving the cage by a translation moves every point by it.
//! let moved: Vec<[f64; 3]> = c.mesh.positions.iter().map(|p| [p[0] + 2.0, p[1], p[2]]).collect();
//! let out = w.apply(&moved).unwrap();
//! for (p, q) in mesh.positions.iter().zip(&out) {
//!     assert!((q[0] - p[0] - 2.0).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9);
//! }
//! # }
//! ```
//!
//! Fitting a Loop subdivision surface to the mesh, starting from its cage (feature `fit`):
//!
//! ```
//! # #[cfg(feature = "fit")] {
//! use cagegen::subdiv::{fit, ControlMesh, FitOptions};
//! use cagegen::{cage, CageOptions, TriMesh};
//! let mesh = TriMesh::new(
//!     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
//!     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
//! );
//! let c = cage(&mesh, &CageOptions::default().with_resolution(6).with_target_vertices(30)).unwrap();
//! let control = ControlMesh::Triangles { positions: c.mesh.positions.clone(), triangles: c.mesh.triangles.clone() };
//! let result = fit(&mesh, &control, &FitOptions::default()).unwrap();
//! let last = result.iterations.last().unwrap();
//! assert!(last.max_error < result.iterations[0].max_error);
//! # }
//! ```
//!
//! The layers, each using only those above it in this list:
//! - the geometry kernel (private): boxes and a bounding volume hierarchy, exact predicates,
//!   closest points and distances, planes, solid angles and winding numbers;
//! - the mesh: [`TriMesh`], its [`facts`] (components, genus, boundary loops), and
//!   [`MeshIndex`], the mesh prepared for clearance and distance queries;
//! - the pipeline stages, public one by one in [`stages`]: frame (PCA box), voxel
//!   (voxelization and tri-value field), extract (outer voxel faces), repair (non-manifold
//!   edges and vertices), smooth (constrained curvature flow) and simplify (exact-count edge
//!   collapses); and [`check()`], the exact validity checker every cage passes;
//! - the pipeline: [`cage`] and [`cages`] with [`CageOptions`];
//! - the applications: [`io`] (mesh files), [`coords`] (mean value and Green coordinates),
//!   [`subdiv`] (subdivision fitting), [`render`] (pictures).
//!
//! Cargo features, all on by default: `formats` (PLY and STL files; OBJ and OFF are always
//! there), `coords`, `fit` (subdivision fitting, with faer), `render` (PNG pictures).
#![warn(missing_docs)]
// Index loops over corners and axes read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

// The kernel's own tests name it through the crate's name, as an outside user would.
#[cfg(test)]
extern crate self as cagegen;

mod extract;
mod frame;
mod genus;
mod geom;
mod guard;
mod hull;
mod mesh;
mod offset;
mod pipeline;
mod repair;
mod simplify;
mod smooth;
mod tunnels;
mod voxel;

#[cfg(test)]
mod tests;

pub mod check;
#[cfg(feature = "coords")]
pub mod coords;
pub mod io;
#[cfg(feature = "render")]
pub mod render;
#[cfg(feature = "fit")]
pub mod subdiv;

pub use check::{check, CheckOptions, CheckReport, Failure};
pub use frame::FrameKind;
pub use genus::{ClosedTunnels, ComponentTopology, GenusSource, Limit, TunnelReport};
pub use mesh::{facts, ComponentFacts, MeshFacts, MeshIndex, PolyMesh, TriMesh};
pub use pipeline::{
    cage, cages, validate_mesh, Cage, CageOptions, CageReport, Error, LocalRefinement,
    NestingReport, OffsetStart, Progress, ProgressFn, Resolution, SimplifyReport, Stage, Target,
    Timings, DEFAULT_MARGIN, DEFAULT_MAX_RESOLUTION, DEFAULT_MIN_TUNNEL, DEFAULT_RESOLUTION,
    MAX_VOXELS, OFFSET_MARGIN,
};
pub use tunnels::LocatedTunnel;

/// The pipeline's stages, to be run one by one (the order [`cage`] runs them in), with their
/// options and outputs. Each stage's module documentation in the source says what goes in, what
/// comes out, and which section of the paper it implements.
///
/// ```
/// use cagegen::stages::*;
/// use cagegen::{FrameKind, MeshIndex, TriMesh};
/// let mesh = TriMesh::new(
///     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
///     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
/// );
/// let fr = frame(&mesh, FrameKind::Pca).expect("the mesh has area");
/// let grid = Grid::new(&fr, 8, 0.1);
/// let mut field = mark_features(&mesh, &grid);
/// field.flood_fill();
/// attach_nonmanifold_edges(&mut field);
/// let mut surface = extract(&field);
/// split_nonmanifold_vertices(&mut surface, 0.025 * grid.voxel);
/// let mut positions: Vec<_> = surface.positions.iter().map(|&q| fr.to_world(q)).collect();
/// let triangles = surface.triangles();
/// let index = MeshIndex::new(&mesh);
/// let opts = SmoothOptions::for_voxel(grid.voxel, 0.05);
/// smooth(&mut positions, &triangles, &index, &opts);
/// let cage = TriMesh::new(positions.iter().map(|p| p.to_array()).collect(), triangles);
/// let report = cagegen::check(&mesh, &cage, &cagegen::CheckOptions::default().with_margin(opts.margin));
/// assert!(report.valid, "{:?}", report.failures);
/// ```
pub mod stages {
    pub use crate::extract::{extract, split_quads, QuadSurface};
    pub use crate::frame::{frame, Frame, FrameKind};
    pub use crate::repair::{attach_nonmanifold_edges, split_nonmanifold_vertices};
    pub use crate::simplify::{simplify, SimplifyError, SimplifySeconds, SimplifyStats};
    pub use crate::smooth::{smooth, SmoothOptions, SmoothStats};
    pub use crate::voxel::{
        mark_features, resolution_from_sparse_factor, voxelize, Field, Grid, Slab, Voxel,
        VoxelCounts,
    };
}
