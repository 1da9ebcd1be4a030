//! Constrained mean-curvature smoothing of a valid cage (paper section 3.4, made exact).
//!
//! In: a valid cage (closed, outward, embedded, at least the margin from the mesh, every part of
//! the mesh inside) and the mesh's [`MeshIndex`]. Out: the same cage with vertices moved by a
//! curvature flow, still valid. Each iteration proposes for every vertex a step along the
//! cotangent Laplacian (the discrete mean-curvature normal of Desbrun et al. 1999, normalised by
//! its weights so the step is scale-free) and hands all of them to the guarded cage
//! (`guard.rs`) as one joint move: the faces they change are tested together, the steps of
//! vertices at failing faces are halved and after a few halvings dropped, until every changed
//! face passes the exact tests. This replaces the paper's tri-value gradient bending (eq. 6),
//! which only watches the vertices.

use crate::guard::{GuardedCage, Tolerances};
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

/// Smooths the cage in place; `positions` and `triangles` are the cage (world coordinates).
pub fn smooth(
    positions: &mut [DVec3],
    triangles: &[[u32; 3]],
    index: &MeshIndex,
    opts: &SmoothOptions,
) -> SmoothStats {
    let tol = Tolerances::new(opts.margin, opts.clearance_cap);
    let mut cage = GuardedCage::new(positions, triangles, index, tol);
    let mut stats = SmoothStats::default();
    for _ in 0..opts.iterations {
        let (target, moving) = propose(&cage, opts);
        let proposed = moving.iter().filter(|&&m| m).count();
        if proposed == 0 {
            break;
        }
        let done = cage.move_jointly(&target, &moving);
        stats.iterations += 1;
        stats.proposed += proposed;
        stats.halved += done.halved;
        stats.dropped += done.dropped;
        stats.last_max_move = done.max_move;
        if done.max_move <= opts.tolerance {
            break;
        }
    }
    positions.copy_from_slice(cage.positions());
    stats
}

/// Where the Laplacian step takes every vertex, and which of the steps are worth taking.
fn propose(cage: &GuardedCage, opts: &SmoothOptions) -> (Vec<DVec3>, Vec<bool>) {
    let p = cage.positions();
    let step: Vec<DVec3> = (0..p.len())
        .into_par_iter()
        .map(|v| laplacian(p, cage.triangles(), cage.faces_at(v), v as u32) * opts.step)
        .collect();
    let target = p.iter().zip(&step).map(|(p, s)| *p + *s).collect();
    let moving = step
        .iter()
        .map(|s| s.length() > opts.tolerance.max(0.0) && s.length() > 0.0)
        .collect();
    (target, moving)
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
