//! Voxelization and the tri-value field (paper sections 3.2 and 3.5).
//!
//! In: a mesh, its [`Frame`](crate::frame::Frame) and a resolution `n` (cubic voxels, `n` of them
//! across the mesh's longest extent). Out: a [`Field`] over a grid padded by one voxel on every
//! side, each voxel `Feature` (its box, dilated by the safety distance, meets a triangle), `Outer`
//! (reached from the grid corner through non-feature voxels, 6-connected) or `Inner` (the rest).
//! The overlap test is the separating-axis triangle/box test, which decides the same predicate as
//! the paper's max-norm distance `d_inf <= w/2`; the box is dilated by the safety distance plus a
//! rounding allowance, so a triangle that touches a voxel's face, or comes within the safety
//! distance of it, always marks it. Hence every point of an outer voxel's closed box is at least
//! the safety distance from the mesh, which is what the later stages build on.

use crate::frame::Frame;
use crate::geom::predicates::tri_box_overlap;
use crate::mesh::TriMesh;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};

/// Kind of a voxel in the tri-value field. `value()` gives the paper's +1 / 0 / -1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[repr(u8)]
pub enum Voxel {
    /// Outside the mesh, reached from the grid corner (+1).
    Outer = 0,
    /// Meets the (dilated) mesh surface (0).
    Feature = 1,
    /// Enclosed by feature voxels (-1).
    Inner = 2,
    /// Was outer, made solid by the non-manifold repair (0, like a feature voxel).
    Attached = 3,
}

impl Voxel {
    /// The tri-value: +1 outer, 0 feature or attached, -1 inner.
    pub fn value(self) -> i8 {
        match self {
            Voxel::Outer => 1,
            Voxel::Feature | Voxel::Attached => 0,
            Voxel::Inner => -1,
        }
    }
}

/// A regular grid of cubic voxels in a mesh frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Grid {
    /// The frame the grid is axis-aligned in.
    pub frame: Frame,
    /// Frame coordinates of the lower corner of voxel `(0, 0, 0)`.
    pub origin: [f64; 3],
    /// Voxel edge length `w`.
    pub voxel: f64,
    /// Voxels along each frame axis, padding included.
    pub dims: [usize; 3],
    /// Distance by which voxel boxes are dilated in the overlap test (absolute).
    pub dilation: f64,
}

impl Grid {
    /// A grid with `resolution` voxels across the longest extent of the frame's box, dilated
    /// overlap tests by `dilation_frac * w`, and one voxel of padding on every side.
    pub fn new(frame: &Frame, resolution: usize, dilation_frac: f64) -> Grid {
        let n = resolution.max(1) as f64;
        let ext = frame.extent();
        let lmax = ext.max_element();
        // Size w so that n voxels span the extent plus the dilation on both sides, with a
        // little room, so the padding layer never meets the mesh.
        let w = lmax / (n - 2.0 * dilation_frac - 0.01).max(0.5);
        let w = if w > 0.0 { w } else { 1.0 };
        let dil = dilation_frac * w;
        let core = [0, 1, 2].map(|k| (((ext[k] + 2.0 * dil) / w) * (1.0 + 1e-12)).ceil().max(1.0));
        let dims = core.map(|c| c as usize + 2);
        let center = (DVec3::from(frame.min) + DVec3::from(frame.max)) * 0.5;
        let half = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) * (0.5 * w);
        Grid {
            frame: *frame,
            origin: (center - half).into(),
            voxel: w,
            dims,
            dilation: dil,
        }
    }

    /// Total voxels.
    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Whether the grid has no voxels (never, for a grid from [`Grid::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Linear index of voxel `(i, j, k)`, x fastest.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// `(i, j, k)` of a linear index.
    #[inline]
    pub fn coords(&self, idx: usize) -> [usize; 3] {
        let i = idx % self.dims[0];
        let r = idx / self.dims[0];
        [i, r % self.dims[1], r / self.dims[1]]
    }

    /// Frame coordinates of grid corner `(i, j, k)`.
    #[inline]
    pub fn corner_local(&self, c: [usize; 3]) -> DVec3 {
        DVec3::from(self.origin) + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * self.voxel
    }

    /// The voxel holding a frame-coordinate point, clamped into the grid.
    pub fn voxel_of_local(&self, q: DVec3) -> [usize; 3] {
        let r = (q - DVec3::from(self.origin)) / self.voxel;
        [0, 1, 2].map(|k| (r[k].floor().max(0.0) as usize).min(self.dims[k] - 1))
    }
}

/// The tri-value field over a grid.
#[derive(Clone, Debug)]
pub struct Field {
    /// The grid.
    pub grid: Grid,
    /// One kind per voxel, indexed by [`Grid::index`].
    pub kinds: Vec<Voxel>,
}

/// Voxel counts by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[non_exhaustive]
pub struct VoxelCounts {
    /// Outer voxels.
    pub outer: usize,
    /// Feature voxels.
    pub feature: usize,
    /// Inner voxels.
    pub inner: usize,
    /// Voxels attached by the repair.
    pub attached: usize,
}

impl Field {
    /// Counts by kind.
    pub fn counts(&self) -> VoxelCounts {
        let mut c = VoxelCounts::default();
        for v in &self.kinds {
            match v {
                Voxel::Outer => c.outer += 1,
                Voxel::Feature => c.feature += 1,
                Voxel::Inner => c.inner += 1,
                Voxel::Attached => c.attached += 1,
            }
        }
        c
    }

    /// The tri-value of voxel `(i, j, k)`.
    pub fn value(&self, c: [usize; 3]) -> i8 {
        self.kinds[self.grid.index(c[0], c[1], c[2])].value()
    }

    /// Whether voxel `idx` is solid (not outer).
    #[inline]
    pub fn solid(&self, idx: usize) -> bool {
        self.kinds[idx] != Voxel::Outer
    }

    /// Recomputes `Outer` and `Inner` from the solid voxels (`Feature`, `Attached`) by a
    /// 6-connected flood fill from voxel `(0, 0, 0)`.
    pub fn flood_fill(&mut self) {
        let g = self.grid;
        for v in self.kinds.iter_mut() {
            if *v == Voxel::Outer {
                *v = Voxel::Inner;
            }
        }
        if self.kinds[0] != Voxel::Inner {
            return;
        }
        let [nx, ny, nz] = g.dims;
        let mut stack = vec![0usize];
        self.kinds[0] = Voxel::Outer;
        while let Some(idx) = stack.pop() {
            let [i, j, k] = g.coords(idx);
            let mut push = |n: usize, kinds: &mut Vec<Voxel>| {
                if kinds[n] == Voxel::Inner {
                    kinds[n] = Voxel::Outer;
                    stack.push(n);
                }
            };
            if i > 0 {
                push(idx - 1, &mut self.kinds);
            }
            if i + 1 < nx {
                push(idx + 1, &mut self.kinds);
            }
            if j > 0 {
                push(idx - nx, &mut self.kinds);
            }
            if j + 1 < ny {
                push(idx + nx, &mut self.kinds);
            }
            if k > 0 {
                push(idx - nx * ny, &mut self.kinds);
            }
            if k + 1 < nz {
                push(idx + nx * ny, &mut self.kinds);
            }
        }
    }
}

/// Marks the feature voxels of `mesh` (world coordinates) on `grid` and flood-fills the rest.
pub fn voxelize(mesh: &TriMesh, grid: &Grid) -> Field {
    let mut field = mark_features(mesh, grid);
    field.flood_fill();
    field
}

/// Marks the feature voxels of `mesh` on `grid`; every other voxel is left `Outer` until
/// [`Field::flood_fill`] runs. Work is split over triangles; each triangle visits only the voxels
/// its dilated box covers.
pub fn mark_features(mesh: &TriMesh, grid: &Grid) -> Field {
    let local: Vec<DVec3> = mesh
        .positions
        .par_iter()
        .map(|&p| grid.frame.to_local(DVec3::from(p)))
        .collect();
    let marks: Vec<AtomicBool> = (0..grid.len()).map(|_| AtomicBool::new(false)).collect();
    let w = grid.voxel;
    // The rounding allowance: far above the error of the frame transform and of the
    // separating-axis sums, far below any distance that matters.
    let d = grid.dilation + 1e-9 * w;
    let half = DVec3::splat(0.5 * w + d);
    let origin = DVec3::from(grid.origin);
    let dims = grid.dims;
    mesh.triangles.par_chunks(4096).for_each(|chunk| {
        for t in chunk {
            let tri = t.map(|i| local[i as usize]);
            if !tri.iter().all(|p| p.is_finite()) {
                continue;
            }
            let lo_p = tri[0].min(tri[1]).min(tri[2]) - origin - DVec3::splat(d);
            let hi_p = tri[0].max(tri[1]).max(tri[2]) - origin + DVec3::splat(d);
            let lo = [0, 1, 2].map(|k| ((lo_p[k] / w).floor().max(0.0) as usize).min(dims[k] - 1));
            let hi = [0, 1, 2].map(|k| ((hi_p[k] / w).floor().max(0.0) as usize).min(dims[k] - 1));
            let single = lo == hi;
            for k in lo[2]..=hi[2] {
                for j in lo[1]..=hi[1] {
                    for i in lo[0]..=hi[0] {
                        let idx = grid.index(i, j, k);
                        if marks[idx].load(Ordering::Relaxed) {
                            continue;
                        }
                        let c =
                            origin + DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * w;
                        // A triangle whose dilated box fits in one voxel lies inside it.
                        if single || tri_box_overlap(c, half, &tri) {
                            marks[idx].store(true, Ordering::Relaxed);
                        }
                    }
                }
            }
        }
    });
    let kinds = marks
        .into_iter()
        .map(|m| {
            if m.into_inner() {
                Voxel::Feature
            } else {
                Voxel::Outer
            }
        })
        .collect();
    Field { grid: *grid, kinds }
}

/// The paper's resolution from a sparse factor: `n ~ sqrt(V_d * sF / 6)`, at least 2.
pub fn resolution_from_sparse_factor(vertices: usize, sparse_factor: f64) -> usize {
    ((vertices as f64 * sparse_factor / 6.0).sqrt().round() as usize).max(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{frame, FrameKind};

    #[test]
    fn single_triangle_marks_a_closed_neighbourhood() {
        let m = TriMesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        );
        let f = frame(&m, FrameKind::Axis).unwrap();
        let g = Grid::new(&f, 4, 0.1);
        let field = voxelize(&m, &g);
        // The padding shell is outer, a flat triangle has no inside.
        let c = field.counts();
        assert!(c.feature > 0 && c.inner == 0);
        for k in [0, g.dims[2] - 1] {
            for j in 0..g.dims[1] {
                for i in 0..g.dims[0] {
                    assert_eq!(field.kinds[g.index(i, j, k)], Voxel::Outer);
                }
            }
        }
        // Brute force: a voxel is feature iff its dilated box meets the triangle.
        let tri = m.tri(0).map(|p| f.to_local(p));
        for idx in 0..g.len() {
            let [i, j, k] = g.coords(idx);
            let c = DVec3::from(g.origin)
                + DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * g.voxel;
            let want = tri_box_overlap(
                c,
                DVec3::splat(0.5 * g.voxel + g.dilation + 1e-9 * g.voxel),
                &tri,
            );
            assert_eq!(
                field.kinds[idx] == Voxel::Feature,
                want,
                "voxel {i} {j} {k}"
            );
        }
    }
}
