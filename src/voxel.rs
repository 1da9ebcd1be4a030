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
//!
//! Not in the paper: a grid may be refined in slabs ([`Grid::refined`]), its cells no longer all
//! cubes but still a tensor product of per-axis boundaries, so that the homeomorphic search can
//! open a small tunnel without making the whole grid finer (the pipeline's local refinement).
//! The overlap test and the guarantee above are the same, cell box by cell box.

use crate::frame::Frame;
use crate::geom::predicates::tri_box_overlap;
use crate::mesh::TriMesh;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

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

/// A grid of voxels in a mesh frame: cubic, or refined along some slabs ([`Grid::refined`]).
///
/// A grid from [`Grid::new`] has cubes of edge `voxel`. A refined one keeps the same outer
/// planes and splits the cells of chosen slabs along one axis at a time, so that it stays a
/// tensor-product grid: every stage that works on voxel indices (fill, repair, extraction,
/// topology) is unchanged, and only the positions of the cell boundaries differ.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Grid {
    /// The frame the grid is axis-aligned in.
    pub frame: Frame,
    /// Frame coordinates of the lower corner of voxel `(0, 0, 0)`.
    pub origin: [f64; 3],
    /// The finest voxel edge `w` (every edge, on a grid from [`Grid::new`]).
    pub voxel: f64,
    /// Voxels along each frame axis, padding included.
    pub dims: [usize; 3],
    /// Distance by which voxel boxes are dilated in the overlap test (absolute).
    pub dilation: f64,
    /// The cell boundaries along each axis, as offsets from `origin` (`dims[k] + 1` of them,
    /// increasing from 0), when refined; `None` when they are `i * voxel`.
    #[serde(skip)]
    pub(crate) planes: Option<Arc<[Vec<f64>; 3]>>,
}

/// A refinement of a grid: along `axis`, every cell that overlaps `[lo, hi]` (frame
/// coordinates) and is longer than `cell` is split into equal parts no longer than `cell`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slab {
    /// The frame axis the cells are split along (0, 1 or 2).
    pub axis: usize,
    /// Lower end of the slab, frame coordinates.
    pub lo: f64,
    /// Upper end of the slab, frame coordinates.
    pub hi: f64,
    /// The longest cell edge wanted in it, positive.
    pub cell: f64,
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
        let w = lmax / (n - 2.0 * dilation_frac - SIZING_ROOM).max(0.5);
        let w = if w > 0.0 { w } else { 1.0 };
        let dil = dilation_frac * w;
        let dims = Grid::dims_spanning(ext, w, dil);
        let center = (DVec3::from(frame.min) + DVec3::from(frame.max)) * 0.5;
        let half = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) * (0.5 * w);
        Grid {
            frame: *frame,
            origin: (center - half).into(),
            voxel: w,
            dims,
            dilation: dil,
            planes: None,
        }
    }

    /// The voxels along each axis of [`Grid::new`]'s grid of edge `w` and dilation `dil` (both
    /// absolute) over a box of extent `ext`: the extent and the dilation on both sides, and
    /// the padding layer.
    pub(crate) fn dims_spanning(ext: DVec3, w: f64, dil: f64) -> [usize; 3] {
        [0, 1, 2].map(|k| (((ext[k] + 2.0 * dil) / w) * (1.0 + 1e-12)).ceil().max(1.0) as usize + 2)
    }

    /// The resolution, before rounding, at which [`Grid::new`] makes `cells` voxels span the
    /// frame's longest extent with a dilation of `dilation_frac` voxels: the inverse of its
    /// sizing, for the searches that ask which resolution gives an edge.
    pub(crate) fn resolution_spanning(cells: f64, dilation_frac: f64) -> f64 {
        cells + 2.0 * dilation_frac + SIZING_ROOM
    }

    /// This grid with the cells of `slabs` split, never into parts shorter than `finest`, its
    /// dilation scaled with its finest edge (the dilation stays the same fraction of the finest
    /// voxel, so the margin kept by every cell is the finest cells' one). The outer planes, and
    /// so the padding, do not move.
    pub fn refined(&self, slabs: &[Slab], finest: f64) -> Grid {
        let planes: [Vec<f64>; 3] = [0, 1, 2].map(|k| {
            let mut out = vec![0.0];
            for i in 0..self.dims[k] {
                let (a, b) = (self.plane(k, i), self.plane(k, i + 1));
                let (lo, hi) = (self.origin[k] + a, self.origin[k] + b);
                let cell = slabs
                    .iter()
                    .filter(|s| s.axis == k && s.lo <= hi && s.hi >= lo && s.cell > 0.0)
                    .map(|s| s.cell)
                    .fold(f64::INFINITY, f64::min);
                // (The rounding of `b - a` must not add a part when the cell divides it.)
                let parts = if cell < b - a {
                    let most = ((b - a) / finest * (1.0 + 1e-9)).floor().max(1.0);
                    ((b - a) / cell * (1.0 - 1e-9)).ceil().min(most) as usize
                } else {
                    1
                };
                out.extend((1..parts).map(|p| a + (b - a) * p as f64 / parts as f64));
                out.push(b);
            }
            out
        });
        let dims = [0, 1, 2].map(|k| planes[k].len() - 1);
        let finest = edges(&planes).fold(f64::INFINITY, f64::min);
        Grid {
            frame: self.frame,
            origin: self.origin,
            voxel: finest,
            dims,
            dilation: self.dilation * finest / self.voxel,
            planes: Some(Arc::new(planes)),
        }
    }

    /// Whether the grid was refined (its cells are not all cubes of edge `voxel`).
    pub fn is_refined(&self) -> bool {
        self.planes.is_some()
    }

    /// The longest voxel edge.
    pub fn coarsest(&self) -> f64 {
        match &self.planes {
            None => self.voxel,
            Some(p) => edges(p).fold(0.0, f64::max),
        }
    }

    /// The longest edge along `axis` of the cells that overlap `[lo, hi]` (frame coordinates).
    pub fn longest_cell(&self, axis: usize, lo: f64, hi: f64) -> f64 {
        let o = self.origin[axis];
        let (a, b) = (self.cell_at(axis, lo - o), self.cell_at(axis, hi - o));
        (a..=b)
            .map(|i| self.plane(axis, i + 1) - self.plane(axis, i))
            .fold(0.0, f64::max)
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

    /// The `i`-th cell boundary along axis `k`, as an offset from the origin.
    #[inline]
    fn plane(&self, k: usize, i: usize) -> f64 {
        match &self.planes {
            None => i as f64 * self.voxel,
            Some(p) => p[k][i],
        }
    }

    /// Frame coordinates of grid corner `(i, j, k)`. (On a uniform grid this and
    /// [`Grid::cell_box`] keep the formulas, and so the rounding, of the grid before refinement
    /// existed: its cages are byte-identical.)
    #[inline]
    pub fn corner_local(&self, c: [usize; 3]) -> DVec3 {
        match &self.planes {
            None => {
                DVec3::from(self.origin)
                    + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * self.voxel
            }
            Some(_) => {
                DVec3::from(self.origin)
                    + DVec3::new(
                        self.plane(0, c[0]),
                        self.plane(1, c[1]),
                        self.plane(2, c[2]),
                    )
            }
        }
    }

    /// The centre of voxel `c` and its half edges, frame coordinates.
    #[inline]
    pub fn cell_box(&self, c: [usize; 3]) -> (DVec3, DVec3) {
        let o = DVec3::from(self.origin);
        match &self.planes {
            None => (
                o + DVec3::new(c[0] as f64 + 0.5, c[1] as f64 + 0.5, c[2] as f64 + 0.5)
                    * self.voxel,
                DVec3::splat(0.5 * self.voxel),
            ),
            Some(_) => {
                let lo = DVec3::new(
                    self.plane(0, c[0]),
                    self.plane(1, c[1]),
                    self.plane(2, c[2]),
                );
                let hi = DVec3::new(
                    self.plane(0, c[0] + 1),
                    self.plane(1, c[1] + 1),
                    self.plane(2, c[2] + 1),
                );
                (o + (lo + hi) * 0.5, (hi - lo) * 0.5)
            }
        }
    }

    /// The cell along axis `k` holding offset `r` from the origin, clamped into the grid.
    #[inline]
    fn cell_at(&self, k: usize, r: f64) -> usize {
        let last = self.dims[k] - 1;
        match &self.planes {
            None => ((r / self.voxel).floor().max(0.0) as usize).min(last),
            Some(p) => p[k]
                .partition_point(|&x| x <= r)
                .saturating_sub(1)
                .min(last),
        }
    }

    /// The voxel holding a frame-coordinate point, clamped into the grid.
    pub fn voxel_of_local(&self, q: DVec3) -> [usize; 3] {
        let r = q - DVec3::from(self.origin);
        [0, 1, 2].map(|k| self.cell_at(k, r[k]))
    }
}

/// The room, in voxels, [`Grid::new`] leaves beyond the extent and the dilations, so that the
/// padding layer never meets the mesh.
const SIZING_ROOM: f64 = 0.01;

/// Every cell edge of a refined grid's `planes`, along all three axes.
fn edges(planes: &[Vec<f64>; 3]) -> impl Iterator<Item = f64> + '_ {
    planes
        .iter()
        .flat_map(|p| p.windows(2).map(|w| w[1] - w[0]))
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
        let g = &self.grid;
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
    // The rounding allowance: far above the error of the frame transform and of the
    // separating-axis sums, far below any distance that matters.
    let d = grid.dilation + 1e-9 * grid.voxel;
    let origin = DVec3::from(grid.origin);
    mesh.triangles.par_chunks(4096).for_each(|chunk| {
        for t in chunk {
            let tri = t.map(|i| local[i as usize]);
            if !tri.iter().all(|p| p.is_finite()) {
                continue;
            }
            let lo_p = tri[0].min(tri[1]).min(tri[2]) - origin - DVec3::splat(d);
            let hi_p = tri[0].max(tri[1]).max(tri[2]) - origin + DVec3::splat(d);
            let lo = [0, 1, 2].map(|k| grid.cell_at(k, lo_p[k]));
            let hi = [0, 1, 2].map(|k| grid.cell_at(k, hi_p[k]));
            let single = lo == hi;
            for k in lo[2]..=hi[2] {
                for j in lo[1]..=hi[1] {
                    for i in lo[0]..=hi[0] {
                        let idx = grid.index(i, j, k);
                        if marks[idx].load(Ordering::Relaxed) {
                            continue;
                        }
                        let (c, half) = grid.cell_box([i, j, k]);
                        // A triangle whose dilated box fits in one voxel lies inside it.
                        if single || tri_box_overlap(c, half + DVec3::splat(d), &tri) {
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
    Field {
        grid: grid.clone(),
        kinds,
    }
}

/// The paper's resolution from a sparse factor: `n ~ sqrt(V_d * sF / 6)`, at least 2.
pub fn resolution_from_sparse_factor(vertices: usize, sparse_factor: f64) -> usize {
    ((vertices as f64 * sparse_factor / 6.0).sqrt().round() as usize).max(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{frame, Frame, FrameKind};

    /// One triangle reaching `x` along the first axis, and its axis frame.
    fn triangle_frame(x: f64) -> (TriMesh, Frame) {
        let m = TriMesh::new(
            vec![[0.0, 0.0, 0.0], [x, 0.2, 0.1], [0.3, 1.0, 0.7]],
            vec![[0, 1, 2]],
        );
        let f = frame(&m, FrameKind::Axis).unwrap();
        (m, f)
    }

    #[test]
    fn resolution_spanning_inverts_the_grid_sizing() {
        let (_, f) = triangle_frame(3.0);
        let lmax = f.extent().max_element();
        for n in [2, 7, 16, 74, 295, 1024, 4096] {
            for d in [0.0, 0.1, 0.25] {
                let g = Grid::new(&f, n, d);
                let back = Grid::resolution_spanning(lmax / g.voxel, g.dilation / g.voxel);
                assert!((back - n as f64).abs() < 1e-9, "{n} {d}: {back}");
            }
        }
    }

    #[test]
    fn a_refined_grid_splits_only_its_slabs_and_marks_what_its_boxes_meet() {
        let (m, f) = triangle_frame(1.0);
        let g0 = Grid::new(&f, 6, 0.1);
        let w = g0.voxel;
        let slabs = [
            Slab {
                axis: 0,
                lo: 0.2,
                hi: 0.5,
                cell: w / 3.0,
            },
            Slab {
                axis: 2,
                lo: 0.3,
                hi: 0.35,
                cell: w / 4.0,
            },
        ];
        let g = g0.refined(&slabs, 0.0);
        assert!(g.is_refined() && !g0.is_refined());
        assert!(g.dims[0] > g0.dims[0] && g.dims[1] == g0.dims[1] && g.dims[2] > g0.dims[2]);
        // The outer planes stay; the finest edge is the one asked for, and the dilation the
        // same fraction of it.
        assert_eq!(g.corner_local([0; 3]), g0.corner_local([0; 3]));
        let (far, far0) = (g.corner_local(g.dims), g0.corner_local(g0.dims));
        assert!((far - far0).abs().max_element() < 1e-12, "{far} {far0}");
        assert!((g.voxel - w / 4.0).abs() < 1e-12 && (g.coarsest() - w).abs() < 1e-12);
        assert!((g.dilation / g.voxel - g0.dilation / w).abs() < 1e-12);
        // A floor on the edge wins over what a slab asks.
        let floored = g0.refined(&slabs, 0.4 * w);
        assert!(floored.voxel >= 0.4 * w * (1.0 - 1e-9) && floored.voxel < 0.5 * w + 1e-12);
        // Cells meeting a slab are no longer than it asks, and none is much finer.
        for k in [0, 2] {
            for i in 0..g.dims[k] {
                let mut c = [0; 3];
                c[k] = i;
                let (centre, half) = g.cell_box(c);
                let (lo, hi) = (centre[k] - half[k], centre[k] + half[k]);
                let asked = slabs
                    .iter()
                    .filter(|s| s.axis == k && s.lo <= hi && s.hi >= lo)
                    .map(|s| s.cell)
                    .fold(w, f64::min);
                assert!(2.0 * half[k] <= asked * (1.0 + 1e-9), "axis {k} cell {i}");
                // (A cell split for a slab may lie just outside it.)
                let finest = slabs.iter().filter(|s| s.axis == k).map(|s| s.cell);
                let finest = finest.fold(w, f64::min);
                assert!(2.0 * half[k] > 0.5 * finest, "axis {k} cell {i}");
                assert_eq!(g.voxel_of_local(centre)[k], i);
            }
        }
        // Brute force: a voxel is feature iff its dilated box meets the triangle.
        let field = voxelize(&m, &g);
        let tri = m.tri(0).map(|p| f.to_local(p));
        let d = g.dilation + 1e-9 * g.voxel;
        let mut marked = 0;
        for idx in 0..g.len() {
            let (c, half) = g.cell_box(g.coords(idx));
            let want = tri_box_overlap(c, half + DVec3::splat(d), &tri);
            assert_eq!(field.kinds[idx] == Voxel::Feature, want, "voxel {idx}");
            marked += want as usize;
        }
        assert!(marked > g0.dims[0], "{marked}");
    }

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
