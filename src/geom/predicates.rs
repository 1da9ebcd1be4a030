//! Geometric predicates and distances on triangles, segments and points.
//!
//! Every yes/no answer that decides validity (does this segment meet that triangle, do two
//! triangles share a point) is computed from the signs of Shewchuk's adaptive orientation
//! determinants (`robust` crate), so it is exact for the floating-point coordinates given, in
//! every degenerate case: coplanar, collinear, touching at a vertex or along an edge. Distances
//! are ordinary floating point (closest-point formulas from Ericson, "Real-Time Collision
//! Detection", 2005, chapter 5); they are used only against margins many orders of magnitude
//! larger than their rounding error, and an intersection is never inferred from a distance alone.
//! The triangle/box overlap test is the separating-axis test of Akenine-Möller (2001).

use super::bvh::{Aabb, Bvh};
use glam::DVec3;
use rayon::prelude::*;
use robust::{Coord, Coord3D};

/// A triangle as three corner positions.
pub type Tri = [DVec3; 3];

#[inline]
fn c3(p: DVec3) -> Coord3D<f64> {
    Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// Exact orientation of `d` relative to the plane through `a`, `b`, `c`: positive, zero or
/// negative (positive when `d` lies below the plane, `a, b, c` counter-clockwise seen from
/// above, as in Shewchuk's convention). Only the sign is meaningful.
#[inline]
pub fn orient3d(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    robust::orient3d(c3(a), c3(b), c3(c), c3(d))
}

#[inline]
fn orient2d(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    robust::orient2d(
        Coord { x: a[0], y: a[1] },
        Coord { x: b[0], y: b[1] },
        Coord { x: c[0], y: c[1] },
    )
}

/// Drops coordinate `axis`; exact, so incidences in the plane are kept whenever the plane is not
/// parallel to that axis.
#[inline]
fn proj(p: DVec3, axis: usize) -> [f64; 2] {
    match axis {
        0 => [p.y, p.z],
        1 => [p.z, p.x],
        _ => [p.x, p.y],
    }
}

/// The axis whose projection keeps the triangle non-degenerate (exactly), or `None` when the
/// three points are collinear or coincide.
fn nondegenerate_axis(t: &Tri) -> Option<usize> {
    let n = (t[1] - t[0]).cross(t[2] - t[0]).abs();
    // Try the float-dominant axis first; the exact test decides.
    let mut axes = [0usize, 1, 2];
    axes.sort_by(|&i, &j| n[j].total_cmp(&n[i]));
    axes.into_iter()
        .find(|&k| orient2d(proj(t[0], k), proj(t[1], k), proj(t[2], k)) != 0.0)
}

/// Whether `p`, exactly in the plane of the non-degenerate triangle `t`, lies in the closed
/// triangle.
pub fn coplanar_point_in_triangle(p: DVec3, t: &Tri) -> bool {
    match nondegenerate_axis(t) {
        Some(k) => point_in_tri_2d(proj(p, k), proj(t[0], k), proj(t[1], k), proj(t[2], k)),
        None => false,
    }
}

/// Whether triangle `t` still faces the way of the normal `n0` (the cross product of an
/// earlier position) and is no sliver: twice its area exceeds `min_ratio` times its longest edge
/// squared (about the smallest angle, in radians). The moves of the smoothing and the
/// simplification keep it; a float test, since it only refuses moves.
pub fn not_flipped_nor_sliver(t: &Tri, n0: DVec3, min_ratio: f64) -> bool {
    let n = (t[1] - t[0]).cross(t[2] - t[0]);
    let longest = (t[1] - t[0])
        .length_squared()
        .max((t[2] - t[1]).length_squared())
        .max((t[0] - t[2]).length_squared());
    n.dot(n0) > 0.0 && n.length() > min_ratio * longest
}

/// The smallest interior angle of triangle `t`, in degrees (0 for a degenerate one): the
/// shape measure of the cage's triangles that the check reports and the polish keeps up.
pub fn smallest_angle(t: &Tri) -> f64 {
    let at = |p: DVec3, q: DVec3, r: DVec3| (q - p).angle_between(r - p);
    let a = at(t[0], t[1], t[2]).min(at(t[1], t[2], t[0]));
    let m = a.min(at(t[2], t[0], t[1])).to_degrees();
    if m.is_nan() {
        0.0
    } else {
        m
    }
}

/// Whether the three points are exactly collinear (or coincide).
pub fn is_degenerate(t: &Tri) -> bool {
    nondegenerate_axis(t).is_none()
}

#[inline]
fn same_side_or_on(a: f64, b: f64, c: f64) -> bool {
    (a >= 0.0 && b >= 0.0 && c >= 0.0) || (a <= 0.0 && b <= 0.0 && c <= 0.0)
}

/// Closed point-in-triangle test in 2D; the triangle must not be degenerate.
fn point_in_tri_2d(p: [f64; 2], a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> bool {
    same_side_or_on(orient2d(a, b, p), orient2d(b, c, p), orient2d(c, a, p))
}

#[inline]
fn in_box_2d(p: [f64; 2], q: [f64; 2], r: [f64; 2]) -> bool {
    r[0] >= p[0].min(q[0])
        && r[0] <= p[0].max(q[0])
        && r[1] >= p[1].min(q[1])
        && r[1] <= p[1].max(q[1])
}

/// Closed segment/segment intersection in 2D; segments may be points.
fn seg_seg_2d(p: [f64; 2], q: [f64; 2], r: [f64; 2], s: [f64; 2]) -> bool {
    let o1 = orient2d(p, q, r);
    let o2 = orient2d(p, q, s);
    let o3 = orient2d(r, s, p);
    let o4 = orient2d(r, s, q);
    if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
        && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
    {
        return true;
    }
    (o1 == 0.0 && in_box_2d(p, q, r))
        || (o2 == 0.0 && in_box_2d(p, q, s))
        || (o3 == 0.0 && in_box_2d(r, s, p))
        || (o4 == 0.0 && in_box_2d(r, s, q))
}

/// Closed segment/triangle intersection in 2D (non-degenerate triangle).
fn seg_tri_2d(p: [f64; 2], q: [f64; 2], t: [[f64; 2]; 3]) -> bool {
    point_in_tri_2d(p, t[0], t[1], t[2])
        || point_in_tri_2d(q, t[0], t[1], t[2])
        || (0..3).any(|i| seg_seg_2d(p, q, t[i], t[(i + 1) % 3]))
}

/// Whether the closed segment `pq` meets the closed triangle `t`, exactly. A degenerate `t` is
/// treated as the union of its edges.
pub fn seg_tri_intersect(p: DVec3, q: DVec3, t: &Tri) -> bool {
    let sp = orient3d(t[0], t[1], t[2], p);
    let sq = orient3d(t[0], t[1], t[2], q);
    // Strict signs on one side settle it, and prove the triangle is not degenerate (a
    // degenerate one gives zero for every point); most calls end here.
    if (sp > 0.0 && sq > 0.0) || (sp < 0.0 && sq < 0.0) {
        return false;
    }
    if sp == 0.0 && sq == 0.0 {
        return seg_tri_in_plane(p, q, t);
    }
    if nondegenerate_axis(t).is_none() {
        return (0..3).any(|i| seg_seg_intersect(p, q, t[i], t[(i + 1) % 3]));
    }
    // The segment meets the plane in one point; it lies in the triangle exactly when the line
    // pq passes through the closed triangle.
    same_side_or_on(
        orient3d(p, q, t[0], t[1]),
        orient3d(p, q, t[1], t[2]),
        orient3d(p, q, t[2], t[0]),
    )
}

/// [`seg_tri_intersect`] for a segment `pq` in the plane of `t` (both ends at zero
/// orientation): a test in the projection that keeps `t` a triangle, or of `t`'s edges when it
/// is degenerate.
fn seg_tri_in_plane(p: DVec3, q: DVec3, t: &Tri) -> bool {
    let Some(axis) = nondegenerate_axis(t) else {
        return (0..3).any(|i| seg_seg_intersect(p, q, t[i], t[(i + 1) % 3]));
    };
    let t2 = [proj(t[0], axis), proj(t[1], axis), proj(t[2], axis)];
    seg_tri_2d(proj(p, axis), proj(q, axis), t2)
}

/// Whether two closed segments in 3D share a point, exactly.
pub fn seg_seg_intersect(p: DVec3, q: DVec3, r: DVec3, s: DVec3) -> bool {
    if orient3d(p, q, r, s) != 0.0 {
        return false;
    }
    // Coplanar: they meet in 3D exactly when they meet in every axis projection, since at least
    // one projection is injective on their common plane (or line).
    (0..3).all(|k| seg_seg_2d(proj(p, k), proj(q, k), proj(r, k), proj(s, k)))
}

/// Whether two closed triangles share a point, exactly. Degenerate triangles count as the union
/// of their edges.
pub fn tri_tri_intersect(a: &Tri, b: &Tri) -> bool {
    // Plane tests first: strict signs prove the other triangle is not degenerate, and they
    // settle most pairs with six adaptive determinants.
    let sa = [0, 1, 2].map(|i| orient3d(b[0], b[1], b[2], a[i]));
    if sa.iter().all(|&s| s > 0.0) || sa.iter().all(|&s| s < 0.0) {
        return false;
    }
    let sb = [0, 1, 2].map(|i| orient3d(a[0], a[1], a[2], b[i]));
    if sb.iter().all(|&s| s > 0.0) || sb.iter().all(|&s| s < 0.0) {
        return false;
    }
    let (Some(ax), Some(_)) = (nondegenerate_axis(a), nondegenerate_axis(b)) else {
        if is_degenerate(a) {
            return (0..3).any(|i| seg_tri_intersect(a[i], a[(i + 1) % 3], b));
        }
        return (0..3).any(|i| seg_tri_intersect(b[i], b[(i + 1) % 3], a));
    };
    if sa.iter().all(|&s| s == 0.0) {
        let a2 = a.map(|p| proj(p, ax));
        let b2 = b.map(|p| proj(p, ax));
        return (0..3).any(|i| seg_tri_2d(a2[i], a2[(i + 1) % 3], b2))
            || point_in_tri_2d(b2[0], a2[0], a2[1], a2[2]);
    }
    // Two non-coplanar triangles meet exactly when an edge of one meets the other: the ends of
    // their common segment lie on edges.
    (0..3).any(|i| seg_tri_intersect(a[i], a[(i + 1) % 3], b))
        || (0..3).any(|i| seg_tri_intersect(b[i], b[(i + 1) % 3], a))
}

/// Whether two triangles that share exactly the vertex `a[0] == b[0]` (and no other) meet
/// anywhere else. They do exactly when the edge opposite the shared vertex in one meets the
/// other triangle: the rest of their intersection is a segment from the shared vertex whose far
/// end lies on such an edge.
pub fn tri_tri_intersect_shared_vertex(a: &Tri, b: &Tri) -> bool {
    // When the other two corners of one triangle lie strictly on one side of the other's
    // plane, that plane meets the first triangle only at the shared vertex: nothing else can
    // be common. This settles most neighbouring faces with two determinants.
    let sides = |p: &Tri, q: &Tri| {
        (
            orient3d(p[0], p[1], p[2], q[1]),
            orient3d(p[0], p[1], p[2], q[2]),
        )
    };
    let strictly_one_side = |(s1, s2): (f64, f64)| (s1 > 0.0 && s2 > 0.0) || (s1 < 0.0 && s2 < 0.0);
    let of_a = sides(b, a);
    if strictly_one_side(of_a) {
        return false;
    }
    // Coplanar faces (flat parts of a cage, where every one of these determinants is an exact
    // zero and the slowest to get): `a` lies in the plane `b` spans, so `b`'s corners are on
    // `a`'s plane too, and the tests below reduce to tests in that plane without the four
    // determinants they would compute again.
    if of_a == (0.0, 0.0) && nondegenerate_axis(b).is_some() {
        return seg_tri_in_plane(a[1], a[2], b) || seg_tri_in_plane(b[1], b[2], a);
    }
    if strictly_one_side(sides(a, b)) {
        return false;
    }
    seg_tri_intersect(a[1], a[2], b) || seg_tri_intersect(b[1], b[2], a)
}

/// Whether two non-degenerate triangles that share exactly the edge `(u, v)` overlap beyond it:
/// that happens only when they are coplanar with their third vertices `a` and `b` on the same
/// side of the edge (folded flat onto each other).
pub fn tri_tri_overlap_shared_edge(u: DVec3, v: DVec3, a: DVec3, b: DVec3) -> bool {
    if orient3d(u, v, a, b) != 0.0 {
        return false;
    }
    let Some(axis) = nondegenerate_axis(&[u, v, a]) else {
        return true;
    };
    let (u2, v2) = (proj(u, axis), proj(v, axis));
    let (sa, sb) = (
        orient2d(u2, v2, proj(a, axis)),
        orient2d(u2, v2, proj(b, axis)),
    );
    (sa > 0.0 && sb > 0.0) || (sa < 0.0 && sb < 0.0) || sb == 0.0
}

/// The point of triangle `t` nearest to `p` (Ericson 5.1.5); degenerate triangles fall back to
/// their edges.
#[inline]
pub fn closest_point_triangle(p: DVec3, t: &Tri) -> DVec3 {
    closest_point_triangle_bary(p, t).0
}

/// [`closest_point_triangle`] with the barycentric coordinates of the point (Ericson,
/// Real-Time Collision Detection, 5.1.5: Voronoi regions of the vertices, then the edges, then
/// the face).
pub fn closest_point_triangle_bary(p: DVec3, t: &Tri) -> (DVec3, [f64; 3]) {
    let [a, b, c] = *t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    // Regression (found by property tests): with two coincident corners the edge-region
    // formulas below divide zero by zero; such a triangle is its longest edge.
    if a == b || b == c || c == a {
        return closest_of_edges(p, t);
    }
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, [1.0 - v, v, 0.0]);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, [0.0, 1.0 - w, w]);
    }
    let denom = va + vb + vc;
    if denom.is_nan() || denom <= 0.0 || !denom.is_finite() {
        return closest_of_edges(p, t);
    }
    let (v, w) = (vb / denom, vc / denom);
    let q = a + ab * v + ac * w;
    if q.is_finite() {
        (q, [1.0 - v - w, v, w])
    } else {
        closest_of_edges(p, t)
    }
}

/// The nearest point of the three edges of `t`, with its barycentric coordinates: the answer
/// for a degenerate triangle.
fn closest_of_edges(p: DVec3, t: &Tri) -> (DVec3, [f64; 3]) {
    let a = t[0];
    let on = |i: usize, j: usize| {
        let (q, s) = closest_on_segment(p, t[i], t[j]);
        let mut bary = [0.0; 3];
        bary[i] = 1.0 - s;
        bary[j] = s;
        (q, bary)
    };
    [on(0, 1), on(1, 2), on(2, 0)]
        .into_iter()
        .min_by(|x, y| x.0.distance_squared(p).total_cmp(&y.0.distance_squared(p)))
        .unwrap_or((a, [1.0, 0.0, 0.0]))
}

/// The nearest point of segment `ab` to `p` and its parameter along the segment.
fn closest_on_segment(p: DVec3, a: DVec3, b: DVec3) -> (DVec3, f64) {
    let ab = b - a;
    let l2 = ab.length_squared();
    if l2 > 0.0 {
        let s = ((p - a).dot(ab) / l2).clamp(0.0, 1.0);
        (a + ab * s, s)
    } else {
        (a, 0.0)
    }
}

/// Squared distance from `p` to triangle `t`.
#[inline]
pub fn point_triangle_distance2(p: DVec3, t: &Tri) -> f64 {
    closest_point_triangle(p, t).distance_squared(p)
}

/// Squared distance between segments `p1q1` and `p2q2` (Ericson 5.1.9); either may be a point.
pub fn segment_segment_distance2(p1: DVec3, q1: DVec3, p2: DVec3, q2: DVec3) -> f64 {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.length_squared(), d2.length_squared(), d2.dot(r));
    let tiny = f64::MIN_POSITIVE;
    let (s, t);
    if a <= tiny && e <= tiny {
        return p1.distance_squared(p2);
    }
    if a <= tiny {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(r);
        if e <= tiny {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            } else {
                t = t0;
                s = s0;
            }
        }
    }
    (p1 + d1 * s).distance_squared(p2 + d2 * t)
}

/// Distance between two triangles, zero when they meet (exact test).
pub fn tri_tri_distance(a: &Tri, b: &Tri) -> f64 {
    // Disjoint boxes, or one triangle wholly on one side of the other's plane (with room for
    // rounding), prove the triangles apart without the exact test.
    let apart = !tri_aabb(a).overlaps(&tri_aabb(b))
        || plane_separates_strictly(a, b)
        || plane_separates_strictly(b, a);
    if !apart && tri_tri_intersect(a, b) {
        return 0.0;
    }
    disjoint_tri_tri_distance2(a, b).sqrt()
}

/// Whether every corner of `t` lies on one side of the plane of `p` by more than any rounding
/// of the computation could account for.
#[inline]
fn plane_separates_strictly(p: &Tri, t: &Tri) -> bool {
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    let scale = p
        .iter()
        .chain(t.iter())
        .map(|v| (*v - p[0]).abs().max_element())
        .fold(0.0, f64::max);
    // The error of the cross and dot products is a few ulps of scale^3 (cancellation can make
    // n itself small, but not its error); this bound is ten thousand times larger.
    let slack = 1e-12 * scale * scale * scale;
    let d = [0, 1, 2].map(|i| n.dot(t[i] - p[0]));
    (d[0] > slack && d[1] > slack && d[2] > slack)
        || (d[0] < -slack && d[1] < -slack && d[2] < -slack)
}

/// Squared distance between two triangles known not to meet: the minimum is reached at a vertex
/// of one against the other, or between two edges.
fn disjoint_tri_tri_distance2(a: &Tri, b: &Tri) -> f64 {
    let mut d = f64::INFINITY;
    for i in 0..3 {
        d = d.min(point_triangle_distance2(a[i], b));
        d = d.min(point_triangle_distance2(b[i], a));
        for j in 0..3 {
            d = d.min(segment_segment_distance2(
                a[i],
                a[(i + 1) % 3],
                b[j],
                b[(j + 1) % 3],
            ));
        }
    }
    d
}

/// The box of a triangle.
#[inline]
pub fn tri_aabb(t: &Tri) -> Aabb {
    Aabb {
        min: t[0].min(t[1]).min(t[2]),
        max: t[0].max(t[1]).max(t[2]),
    }
}

/// True when the triangles are disjoint (exactly) and at least `margin` apart. Cheap rejections
/// come first: boxes, then a separating plane of either triangle with room to spare.
pub fn tri_tri_separated(a: &Tri, b: &Tri, margin: f64) -> bool {
    if !tri_aabb(a).dilate(margin).overlaps(&tri_aabb(b)) {
        return true;
    }
    if plane_separates(b, a, margin) || plane_separates(a, b, margin) {
        return true;
    }
    let d2 = disjoint_tri_tri_distance2(a, b);
    if d2 < margin * margin {
        return false;
    }
    !tri_tri_intersect(a, b)
}

/// Whether all corners of `t` lie farther than `margin` on one side of the plane of `p`.
#[inline]
fn plane_separates(p: &Tri, t: &Tri, margin: f64) -> bool {
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    let len = n.length();
    if len.is_nan() || len <= 0.0 {
        return false;
    }
    let m = margin * len;
    let d = [0, 1, 2].map(|i| n.dot(t[i] - p[0]));
    (d[0] > m && d[1] > m && d[2] > m) || (d[0] < -m && d[1] < -m && d[2] < -m)
}

/// Separating-axis overlap test of a triangle and the closed box `center ± half`
/// (Akenine-Möller 2001). Callers that need a conservative answer pass a slightly enlarged
/// `half`.
pub fn tri_box_overlap(center: DVec3, half: DVec3, t: &Tri) -> bool {
    let v = [t[0] - center, t[1] - center, t[2] - center];
    // Box face normals.
    for k in 0..3 {
        let (lo, hi) = (
            v[0][k].min(v[1][k]).min(v[2][k]),
            v[0][k].max(v[1][k]).max(v[2][k]),
        );
        if lo > half[k] || hi < -half[k] {
            return false;
        }
    }
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    // Rounding of the products below is a few ulps of (axis length) x (coordinate size); each
    // axis may separate only by more than a generous bound on it, so the test errs toward
    // overlap and never misses a touching triangle. This matters for needles, whose normal is
    // rounding noise: their plane axis then never separates.
    let size = v
        .iter()
        .map(|x| x.abs().max_element())
        .fold(half.max_element(), f64::max);
    const REL: f64 = 1e-12;
    // The triangle's plane goes first among the 10 remaining axes: the callers' boxes are mostly
    // near a face, not across it, and one axis is cheaper than nine.
    let n = e[0].cross(e[1]);
    let r = half.x * n.x.abs()
        + half.y * n.y.abs()
        + half.z * n.z.abs()
        + REL * 3.0 * e[0].abs().element_sum() * e[1].abs().element_sum() * size;
    if n.dot(v[0]).abs() > r {
        return false;
    }
    // The nine edge/axis cross products.
    for ei in e {
        for k in 0..3 {
            let axis = match k {
                0 => DVec3::new(0.0, -ei.z, ei.y),
                1 => DVec3::new(ei.z, 0.0, -ei.x),
                _ => DVec3::new(-ei.y, ei.x, 0.0),
            };
            let p = [axis.dot(v[0]), axis.dot(v[1]), axis.dot(v[2])];
            let r = half.x * axis.x.abs()
                + half.y * axis.y.abs()
                + half.z * axis.z.abs()
                + REL * axis.abs().element_sum() * size;
            if p[0].min(p[1]).min(p[2]) > r || p[0].max(p[1]).max(p[2]) < -r {
                return false;
            }
        }
    }
    true
}

/// Whether two faces of one mesh meet other than along what they share: `ft`/`fu` are the
/// vertex indices of the faces with corners `a`/`b` (shared indices mean a shared edge or
/// vertex, which may touch).
pub fn faces_meet_with(ft: [u32; 3], a: &Tri, fu: [u32; 3], b: &Tri) -> bool {
    let mut shared = [(0usize, 0usize); 3];
    let mut n = 0;
    for i in 0..3 {
        for j in 0..3 {
            if ft[i] == fu[j] && n < 3 {
                shared[n] = (i, j);
                n += 1;
            }
        }
    }
    match n {
        0 => tri_tri_intersect(a, b),
        1 => {
            let (i, j) = shared[0];
            let ra = [a[i], a[(i + 1) % 3], a[(i + 2) % 3]];
            let rb = [b[j], b[(j + 1) % 3], b[(j + 2) % 3]];
            tri_tri_intersect_shared_vertex(&ra, &rb)
        }
        2 => {
            let ((i0, j0), (i1, j1)) = (shared[0], shared[1]);
            tri_tri_overlap_shared_edge(a[i0], a[i1], a[3 - i0 - i1], b[3 - j0 - j1])
        }
        _ => true,
    }
}

/// The pairs of entries of `tris` that meet other than along what they share
/// ([`faces_meet_with`]; `ids(k)` is entry `k`'s vertex indices), each pair once, in entry
/// order. `bvh` is a hierarchy whose items are the entries of `tris`.
pub fn meeting_pairs(
    bvh: &Bvh,
    tris: &[Tri],
    ids: impl Fn(usize) -> [u32; 3] + Sync,
) -> Vec<[u32; 2]> {
    (0..tris.len())
        .into_par_iter()
        .flat_map_iter(|t| {
            let mut hits = Vec::new();
            bvh.visit_overlapping(&tri_aabb(&tris[t]), |u| {
                let u = u as usize;
                if u > t && faces_meet_with(ids(t), &tris[t], ids(u), &tris[u]) {
                    hits.push([t as u32, u as u32]);
                }
                true
            });
            hits
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> Tri {
        [DVec3::from(a), DVec3::from(b), DVec3::from(c)]
    }

    #[test]
    fn smallest_angles_of_known_triangles() {
        let h = 3f64.sqrt() / 2.0;
        let equilateral = t([0., 0., 0.], [1., 0., 0.], [0.5, h, 0.]);
        assert!((smallest_angle(&equilateral) - 60.0).abs() < 1e-9);
        let right = t([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]);
        assert!((smallest_angle(&right) - 45.0).abs() < 1e-9);
        // Opposite a side of 0.1 against two of about 1: atan(0.1) = 5.71 degrees.
        let thin = t([0., 0., 0.], [1., 0., 0.], [1., 0.1, 0.]);
        assert!((smallest_angle(&thin) - 0.1f64.atan().to_degrees()).abs() < 1e-9);
        assert_eq!(
            smallest_angle(&t([0., 0., 0.], [1., 0., 0.], [2., 0., 0.])),
            0.0
        );
        assert_eq!(
            smallest_angle(&t([0., 0., 0.], [0., 0., 0.], [2., 0., 0.])),
            0.0
        );
    }

    #[test]
    fn piercing_and_separate() {
        let a = t([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]);
        let b = t([0.2, 0.2, -1.], [0.2, 0.2, 1.], [0.3, 0.25, 1.]);
        assert!(tri_tri_intersect(&a, &b));
        let c = t([0.2, 0.2, 0.1], [0.2, 0.2, 1.], [0.3, 0.25, 1.]);
        assert!(!tri_tri_intersect(&a, &c));
        assert!((tri_tri_distance(&a, &c) - 0.1).abs() < 1e-15);
        assert!(tri_tri_separated(&a, &c, 0.05));
        assert!(!tri_tri_separated(&a, &c, 0.2));
    }

    #[test]
    fn touching_counts() {
        let a = t([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]);
        // Touches a's interior with a vertex.
        let b = t([0.25, 0.25, 0.], [0.2, 0.2, 1.], [0.3, 0.25, 1.]);
        assert!(tri_tri_intersect(&a, &b));
        // Coplanar, overlapping.
        let c = t([0.1, 0.1, 0.], [2., 0.1, 0.], [0.1, 2., 0.]);
        assert!(tri_tri_intersect(&a, &c));
        // Coplanar, apart.
        let d = t([2., 2., 0.], [3., 2., 0.], [2., 3., 0.]);
        assert!(!tri_tri_intersect(&a, &d));
        // Edge on edge, crossing.
        let e = t([0.5, -1., 0.], [0.5, 0.5, 0.], [0.5, -1., 1.]);
        assert!(tri_tri_intersect(&a, &e));
    }

    #[test]
    fn shared_vertex_and_edge() {
        let a = t([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]);
        // Shares only the origin, goes up: fine.
        let b = t([0., 0., 0.], [0., 0., 1.], [1., 1., 1.]);
        assert!(!tri_tri_intersect_shared_vertex(&a, &b));
        // Shares the origin and folds through a's interior.
        let c = t([0., 0., 0.], [0.5, 0.5, -1.], [0.5, 0.5, 1.]);
        assert!(tri_tri_intersect_shared_vertex(&a, &c));
        // Coplanar sectors overlapping.
        let d = t([0., 0., 0.], [1., 1., 0.], [-1., 2., 0.]);
        assert!(tri_tri_intersect_shared_vertex(&a, &d));
        // Edge (0,0,0)-(1,0,0) shared, folded flat on the same side.
        let u = DVec3::ZERO;
        let v = DVec3::X;
        assert!(tri_tri_overlap_shared_edge(
            u,
            v,
            DVec3::Y,
            DVec3::new(0.3, 0.4, 0.)
        ));
        assert!(!tri_tri_overlap_shared_edge(
            u,
            v,
            DVec3::Y,
            DVec3::new(0.3, -0.4, 0.)
        ));
        assert!(!tri_tri_overlap_shared_edge(
            u,
            v,
            DVec3::Y,
            DVec3::new(0.3, 0.4, 1e-300)
        ));
    }

    /// The shared-vertex test as it was before its coplanar shortcut: every determinant.
    fn shared_vertex_without_shortcut(a: &Tri, b: &Tri) -> bool {
        let strictly_one_side = |p: &Tri, q: &Tri| {
            let (s1, s2) = (
                orient3d(p[0], p[1], p[2], q[1]),
                orient3d(p[0], p[1], p[2], q[2]),
            );
            (s1 > 0.0 && s2 > 0.0) || (s1 < 0.0 && s2 < 0.0)
        };
        if strictly_one_side(b, a) || strictly_one_side(a, b) {
            return false;
        }
        seg_tri_intersect(a[1], a[2], b) || seg_tri_intersect(b[1], b[2], a)
    }

    #[test]
    fn the_coplanar_shortcut_agrees_with_every_determinant() {
        // Pairs sharing the origin with corners on a small lattice of a tilted plane (z = x + 2y,
        // exact in floats) and off it: collinear edges, degenerate triangles, touching and
        // overlapping sectors all come up.
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |n: i64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % (2 * n as u64 + 1)) as i64 - n
        };
        let (mut coplanar, mut meeting) = (0, 0);
        for _ in 0..20_000 {
            let mut corner = || {
                let (x, y) = (next(3) as f64, next(3) as f64);
                let off = if next(4) == 0 { next(1) as f64 } else { 0.0 };
                DVec3::new(x, y, x + 2.0 * y + off)
            };
            let (a1, a2, b1, b2) = (corner(), corner(), corner(), corner());
            let (a, b) = ([DVec3::ZERO, a1, a2], [DVec3::ZERO, b1, b2]);
            if [a1, a2].iter().any(|p| [DVec3::ZERO, b1, b2].contains(p)) {
                continue;
            }
            let now = tri_tri_intersect_shared_vertex(&a, &b);
            assert_eq!(now, shared_vertex_without_shortcut(&a, &b), "{a:?} {b:?}");
            coplanar += usize::from(orient3d(b[0], b[1], b[2], a1) == 0.0);
            meeting += usize::from(now);
        }
        assert!(coplanar > 5_000 && meeting > 1_000, "{coplanar} {meeting}");
    }

    #[test]
    fn degenerate_triangles_are_their_edges() {
        let a = t([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]);
        let needle = t([0.2, 0.2, -1.], [0.2, 0.2, 1.], [0.2, 0.2, 0.5]);
        assert!(is_degenerate(&needle));
        assert!(tri_tri_intersect(&a, &needle));
        assert!(tri_tri_intersect(&needle, &a));
        let point = t([0.2, 0.2, 0.], [0.2, 0.2, 0.], [0.2, 0.2, 0.]);
        assert!(tri_tri_intersect(&a, &point));
        let point_off = t([0.2, 0.2, 1e-200], [0.2, 0.2, 1e-200], [0.2, 0.2, 1e-200]);
        assert!(!tri_tri_intersect(&a, &point_off));
    }

    #[test]
    fn distances_against_sampling() {
        // Brute-force the distance by dense sampling; the closed forms must never be larger
        // and must be within the sampling resolution.
        let a = t([0., 0., 0.], [1., 0.2, 0.], [0.1, 1., 0.3]);
        let b = t([0.5, 0.5, 0.8], [1.5, 0.7, 0.5], [0.6, 1.4, 1.2]);
        let n = 60;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let p = a[0] + (a[1] - a[0]) * u + (a[2] - a[0]) * v;
                best = best.min(point_triangle_distance2(p, &b).sqrt());
            }
        }
        let d = tri_tri_distance(&a, &b);
        assert!(d <= best + 1e-12 && d > best - 0.03, "{d} vs {best}");
    }

    #[test]
    fn box_overlap_finds_every_box_a_rotated_needle_crosses() {
        // Regression (found by fuzzing): a collinear face in inexact, rotated coordinates has a
        // normal made of rounding noise, which used to separate it from boxes it passes through.
        let r = glam::DMat3::from_axis_angle(DVec3::new(0.3, 0.5, 0.8).normalize(), 0.77);
        let (a, b) = (r * DVec3::ZERO, r * DVec3::new(0.0, 6.625, 0.0));
        let needle = [a, r * DVec3::new(0.0, 2.0, 0.0), b];
        for i in 0..2000 {
            let c = a + (b - a) * (i as f64 / 1999.0);
            assert!(
                tri_box_overlap(c, DVec3::splat(0.01), &needle),
                "box {i} missed"
            );
        }
    }

    #[test]
    fn box_overlap_is_closed() {
        let tri = t([1., 0., 0.], [1., 1., 0.], [1., 0., 1.]);
        // Touches the box face x = 1 from outside.
        assert!(tri_box_overlap(DVec3::splat(0.5), DVec3::splat(0.5), &tri));
        assert!(!tri_box_overlap(
            DVec3::splat(0.5),
            DVec3::splat(0.49),
            &tri
        ));
        let diag = t([2., -1., 0.5], [-1., 2., 0.5], [-1., 2., 0.6]);
        assert!(tri_box_overlap(DVec3::splat(0.5), DVec3::splat(0.5), &diag));
        let miss = t([2., 0.1, 0.5], [0.1, 2., 0.5], [0.1, 2., 0.6]);
        assert!(!tri_box_overlap(
            DVec3::splat(0.5),
            DVec3::splat(0.5),
            &miss
        ));
    }
}
