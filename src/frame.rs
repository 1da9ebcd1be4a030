//! The box frame the voxel grid is laid in (paper section 3.1).
//!
//! In: a triangle mesh. Out: an orthonormal, right-handed frame (origin and axes) and the mesh's
//! extent along each axis. The paper takes the principal axes of the vertex positions, which
//! follow the tessellation (a densely meshed ear pulls the axes toward it); here the covariance
//! is the exact second moment of the surface, each triangle weighted by its area, so the frame
//! depends on the shape only. Where two principal moments are equal up to rounding (a part with
//! a square or round cross-section), the axes in their plane are decided by rounding alone; there
//! the frame turns to the directions the faces' normals favour four-fold, which lines a machined
//! part's grid up with its sides. `FrameKind::Axis` keeps the world axes.

use crate::mesh::TriMesh;
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How the grid is oriented.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum FrameKind {
    /// Principal axes of the area-weighted surface covariance.
    #[default]
    Pca,
    /// The world axes.
    Axis,
}

/// An orthonormal right-handed frame and the mesh's box in it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Frame {
    /// World position of the frame's origin.
    pub origin: [f64; 3],
    /// Unit axes in world coordinates, longest extent first; `axes[0] x axes[1] = axes[2]`.
    pub axes: [[f64; 3]; 3],
    /// Box of the mesh in frame coordinates: lower corner.
    pub min: [f64; 3],
    /// Box of the mesh in frame coordinates: upper corner.
    pub max: [f64; 3],
}

impl Frame {
    fn rot(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::from(self.axes[0]),
            DVec3::from(self.axes[1]),
            DVec3::from(self.axes[2]),
        )
    }

    /// World point to frame coordinates.
    #[inline]
    pub fn to_local(&self, p: DVec3) -> DVec3 {
        self.rot().transpose() * (p - DVec3::from(self.origin))
    }

    /// Frame coordinates to a world point.
    #[inline]
    pub fn to_world(&self, q: DVec3) -> DVec3 {
        self.rot() * q + DVec3::from(self.origin)
    }

    /// Extent of the box along each frame axis.
    pub fn extent(&self) -> DVec3 {
        DVec3::from(self.max) - DVec3::from(self.min)
    }
}

/// Triangles per partial sum of the moments.
const CHUNK: usize = 8192;

/// The frame of `mesh`. Fails only when no face has positive area (`None`).
pub fn frame(mesh: &TriMesh, kind: FrameKind) -> Option<Frame> {
    // Moments about a point near the mesh keep the sums well conditioned far from the origin.
    let c0 = mesh.bounds().center();
    let (area, first, second) = surface_moments(mesh, c0);
    if area.is_nan() || area <= 0.0 {
        return None;
    }
    let mean = first / area;
    let axes = match kind {
        FrameKind::Axis => DMat3::IDENTITY,
        FrameKind::Pca => {
            let cov = second * (1.0 / area) - outer(mean);
            settle_equal_moments(mesh, cov, principal_axes(cov))
        }
    };
    let origin = c0 + mean;
    let mut f = Frame {
        origin: origin.into(),
        axes: [axes.x_axis.into(), axes.y_axis.into(), axes.z_axis.into()],
        min: [0.0; 3],
        max: [0.0; 3],
    };
    let (lo, hi) = local_box(mesh, &f);
    sort_axes(&mut f, lo, hi);
    Some(f)
}

/// The area, first and second moments of the surface of `mesh` about `c0`, skipping faces
/// without a positive finite area.
fn surface_moments(mesh: &TriMesh, c0: DVec3) -> (f64, DVec3, DMat3) {
    // Sums over fixed chunks, added in chunk order: the same result on any number of threads.
    let partial: Vec<(f64, DVec3, DMat3)> = mesh
        .triangles
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(k, chunk)| {
            let (mut area, mut first, mut second) = (0.0, DVec3::ZERO, DMat3::ZERO);
            for t in k * CHUNK..k * CHUNK + chunk.len() {
                let [a, b, c] = mesh.tri(t).map(|p| p - c0);
                let ar = 0.5 * (b - a).cross(c - a).length();
                if ar.is_nan() || ar <= 0.0 || !ar.is_finite() {
                    continue;
                }
                let s = a + b + c;
                area += ar;
                first += ar * s / 3.0;
                // Exact second moment of a triangle: A/12 (sum v v^T + s s^T).
                second += (outer(a) + outer(b) + outer(c) + outer(s)) * (ar / 12.0);
            }
            (area, first, second)
        })
        .collect();
    let (mut area, mut first, mut second) = (0.0, DVec3::ZERO, DMat3::ZERO);
    for (a, f, s) in partial {
        area += a;
        first += f;
        second += s;
    }
    (area, first, second)
}

/// The box, in the coordinates of frame `f`, of the vertices used by the faces of `mesh`.
fn local_box(mesh: &TriMesh, f: &Frame) -> (DVec3, DVec3) {
    mesh.triangles
        .par_iter()
        .fold(
            || (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), t| {
                t.iter().fold((lo, hi), |(lo, hi), &i| {
                    let q = f.to_local(mesh.pos(i));
                    (lo.min(q), hi.max(q))
                })
            },
        )
        .reduce(
            || (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        )
}

/// Reorders the axes of `f` longest extent first, keeping the frame right-handed, and sets its
/// box from `lo` and `hi` (in the old axes' coordinates).
fn sort_axes(f: &mut Frame, lo: DVec3, hi: DVec3) {
    let ext = hi - lo;
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| ext[j].total_cmp(&ext[i]).then(i.cmp(&j)));
    let ax = [0, 1, 2].map(|k| DVec3::from(f.axes[order[k]]));
    let z = ax[0].cross(ax[1]);
    f.axes = [ax[0].into(), ax[1].into(), z.into()];
    let sign2 = if z.dot(ax[2]) < 0.0 { -1.0 } else { 1.0 };
    let (mut mn, mut mx) = ([0.0; 3], [0.0; 3]);
    for k in 0..3 {
        let (l, h) = (lo[order[k]], hi[order[k]]);
        if k == 2 && sign2 < 0.0 {
            (mn[k], mx[k]) = (-h, -l);
        } else {
            (mn[k], mx[k]) = (l, h);
        }
    }
    f.min = mn;
    f.max = mx;
}

/// Principal moments closer than this, relative to the largest, are equal up to the rounding
/// of the sums (a 400 x 400 x 100 block turned at random: 6e-16; the shared torus, round but
/// tessellated: 1.3e-8, left as it is).
const EQUAL_MOMENTS: f64 = 1e-10;

/// Below this fraction of the faces' in-plane area, the four-fold sum of
/// [`settle_equal_moments`] favours no sides (round parts, evenly spread handles).
const FOUR_FOLD: f64 = 0.05;

/// `axes` (principal axes of `cov`, as columns), with two whose moments are equal
/// ([`EQUAL_MOMENTS`]) turned within their plane to the directions the faces' normals favour
/// four-fold (a machined part's sides): the angle of the sum over faces of `w e^{4 i phi}`, where
/// `phi` is the angle of a face's area vector in that plane and `w` its length there. When that
/// sum is small beside the sum of the `w` ([`FOUR_FOLD`]: no such sides), the axes stay.
fn settle_equal_moments(mesh: &TriMesh, cov: DMat3, axes: DMat3) -> DMat3 {
    let e = [axes.x_axis, axes.y_axis, axes.z_axis];
    let moment = e.map(|v| v.dot(cov * v));
    let top = moment.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
    let Some((i, j)) = [(0, 1), (0, 2), (1, 2)]
        .into_iter()
        .find(|&(i, j)| (moment[i] - moment[j]).abs() <= EQUAL_MOMENTS * top)
    else {
        return axes;
    };
    let (u, v, n) = (e[i], e[j], e[3 - i - j]);
    let (mut re, mut im, mut total) = (0.0, 0.0, 0.0);
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.tri(t);
        let area = (b - a).cross(c - a);
        let (x, y) = (area.dot(u), area.dot(v));
        let w = x.hypot(y);
        if !(w > 0.0 && w.is_finite()) {
            continue;
        }
        // cos 4 phi and sin 4 phi from the unit direction (x, y) / w.
        let (c1, s1) = (x / w, y / w);
        let (c2, s2) = (c1 * c1 - s1 * s1, 2.0 * c1 * s1);
        re += w * (c2 * c2 - s2 * s2);
        im += w * (2.0 * c2 * s2);
        total += w;
    }
    if re.hypot(im) <= FOUR_FOLD * total {
        return axes;
    }
    let theta = 0.25 * im.atan2(re);
    let side = (u * theta.cos() + v * theta.sin()).normalize();
    DMat3::from_cols(side, n.cross(side), n)
}

fn outer(v: DVec3) -> DMat3 {
    DMat3::from_cols(v * v.x, v * v.y, v * v.z)
}

/// Orthonormal eigenvectors of a symmetric 3x3 matrix (cyclic Jacobi), as matrix columns.
fn principal_axes(m: DMat3) -> DMat3 {
    let mut a = [
        [m.x_axis.x, m.y_axis.x, m.z_axis.x],
        [m.x_axis.y, m.y_axis.y, m.z_axis.y],
        [m.x_axis.z, m.y_axis.z, m.z_axis.z],
    ];
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let diag = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let cols = [0, 1, 2].map(|k| DVec3::new(v[0][k], v[1][k], v[2][k]).normalize());
    DMat3::from_cols(cols[0], cols[1], cols[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn box_mesh(e: DVec3, rot: DMat3, shift: DVec3) -> TriMesh {
        // A box with one face finely split: vertex PCA would tilt toward it, area PCA must not.
        let mut m = TriMesh::default();
        let corners = |i: u32| {
            DVec3::new(
                if i & 1 != 0 { e.x } else { -e.x },
                if i & 2 != 0 { e.y } else { -e.y },
                if i & 4 != 0 { e.z } else { -e.z },
            )
        };
        for i in 0..8 {
            m.positions.push((rot * corners(i) + shift).into());
        }
        for q in [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ] {
            m.triangles.push([q[0], q[1], q[2]]);
            m.triangles.push([q[0], q[2], q[3]]);
        }
        m
    }

    #[test]
    fn pca_recovers_box_axes() {
        let rot = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
        let m = box_mesh(DVec3::new(3.0, 2.0, 1.0), rot, DVec3::new(1e3, -5.0, 2.0));
        let f = frame(&m, FrameKind::Pca).unwrap();
        let ext = f.extent();
        assert!(
            (ext - DVec3::new(6.0, 4.0, 2.0)).abs().max_element() < 1e-9,
            "{ext}"
        );
        assert!((DVec3::from(f.axes[0]).dot(rot.x_axis).abs() - 1.0).abs() < 1e-9);
        let z = DVec3::from(f.axes[0]).cross(DVec3::from(f.axes[1]));
        assert!((z - DVec3::from(f.axes[2])).length() < 1e-12);
        // Round trip.
        let p = DVec3::new(1.0, 2.0, 3.0);
        assert!((f.to_world(f.to_local(p)) - p).length() < 1e-9);
    }

    /// A box with a square cross-section has two equal principal moments, so any axes in
    /// that plane are principal: the frame takes the box's own sides.
    #[test]
    fn equal_moments_take_the_sides_of_a_part() {
        for (k, angle) in [0.3f64, 0.7, 1.1, 2.0].into_iter().enumerate() {
            let axis = DVec3::new(1.0, 2.0 + k as f64, 3.0).normalize();
            let rot = DMat3::from_axis_angle(axis, angle);
            let m = box_mesh(DVec3::new(2.0, 2.0, 0.5), rot, DVec3::new(1e3, -5.0, 2.0));
            let f = frame(&m, FrameKind::Pca).unwrap();
            let ext = f.extent();
            assert!(
                (ext - DVec3::new(4.0, 4.0, 1.0)).abs().max_element() < 1e-9,
                "{angle}: {ext}"
            );
            for a in f.axes {
                let a = DVec3::from(a);
                let along = [rot.x_axis, rot.y_axis, rot.z_axis].map(|e| e.dot(a).abs());
                assert!(along.iter().any(|&d| (d - 1.0).abs() < 1e-9), "{along:?}");
            }
        }
    }

    #[test]
    fn degenerate_mesh_has_no_frame() {
        let m = TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            vec![[0, 1, 2]],
        );
        assert!(frame(&m, FrameKind::Pca).is_none());
    }
}
