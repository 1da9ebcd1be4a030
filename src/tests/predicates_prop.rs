//! Property tests of the geometric predicates (`cagegen::geom::predicates`) and the winding
//! numbers (`cagegen::geom::winding::WindingIndex`) against slow references in exact integer
//! arithmetic.
//!
//! In: triangles, segments, boxes and points on small integer grids, where coplanar, collinear,
//! coincident and touching configurations are common, and are also made on purpose (a second
//! triangle in the plane of the first, sharing a vertex or an edge, with a corner on a vertex,
//! edge midpoint or centroid of the first, collinear, a point). They reach the library as `f64`
//! after an exact transformation (a translation by up to 2^20 and a scaling by 2^e), which no
//! exact predicate may notice. Out: agreement with the references, which are independent of the
//! library's method:
//! - intersection of two convex sets (triangles, segments, boxes; a degenerate triangle is the
//!   segment or point it spans) is decided by whether the origin lies in the convex hull of the
//!   pairwise differences of their corners (the Minkowski difference), which by Carathéodory's
//!   theorem holds exactly when it lies in a point, segment, triangle or tetrahedron spanned by
//!   at most four affinely independent differences, each tested with `i128` determinants;
//! - sharing a vertex, the triangles meet elsewhere exactly when their corner cones share a
//!   nonzero direction; sharing an edge, exactly when they are coplanar with their third corners
//!   on the same side;
//! - distances are exact rationals (vertex/triangle and edge/edge candidates, the interior cases
//!   decided exactly), compared with the floating-point result to rounding;
//! - winding numbers of closed polycubes (random voxel sets, several of them, either orientation)
//!   are the signed count of sets holding the point; of an icosphere with integer corners, star
//!   shaped about its centre, the exact cone-and-plane test; the direct sum of solid angles is
//!   recomputed with a different formula (spherical excess) than the library's; 130 nested
//!   icospheres make the fast (dipole) value err by more than half a unit, which only the exact
//!   fallback of `winding_integer` corrects.
//!
//! Two library bugs found here are pinned by ignored tests instead of being asserted in the
//! properties: `point_triangle_distance2` is NaN on a triangle with two coincident corners
//! (`tests/regressions.rs`), and `winding_integer` rounds wrong inside 200 nested layers (below).
//! Each property runs a bounded number of cases (a second or two in release mode); a failure is
//! saved in `src/tests/predicates_prop.proptest-regressions` and replayed first.

use super::common;

use cagegen::geom::predicates::{
    point_triangle_distance2, seg_seg_intersect, seg_tri_intersect, segment_segment_distance2,
    tri_box_overlap, tri_tri_distance, tri_tri_intersect, tri_tri_intersect_shared_vertex,
    tri_tri_overlap_shared_edge, tri_tri_separated,
};
use cagegen::geom::winding::{triangle_winding, WindingIndex};
use cagegen::TriMesh;
use glam::DVec3;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use std::collections::HashMap;

// ---------------------------------------------------------------------------------------------
// Exact integer geometry
// ---------------------------------------------------------------------------------------------

type I3 = [i128; 3];
const O: I3 = [0, 0, 0];

fn sub(a: I3, b: I3) -> I3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: I3, b: I3) -> I3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn mul(k: i128, a: I3) -> I3 {
    [k * a[0], k * a[1], k * a[2]]
}
fn cross(a: I3, b: I3) -> I3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: I3, b: I3) -> i128 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn det(a: I3, b: I3, c: I3) -> i128 {
    dot(a, cross(b, c))
}
fn orient(a: I3, b: I3, c: I3, d: I3) -> i128 {
    det(sub(b, a), sub(c, a), sub(d, a))
}

/// The origin on the closed segment `pq` (`p != q`).
fn origin_on_segment(p: I3, q: I3) -> bool {
    cross(p, q) == O && dot(p, q) <= 0
}

/// The origin in the closed triangle `pqr`, which must not be collinear (else `false`: its
/// segments are tested on their own).
fn origin_in_triangle(p: I3, q: I3, r: I3) -> bool {
    let n = cross(sub(q, p), sub(r, p));
    if n == O || det(p, q, r) != 0 {
        return false;
    }
    dot(n, cross(sub(q, p), sub(O, p))) >= 0
        && dot(n, cross(sub(r, q), sub(O, q))) >= 0
        && dot(n, cross(sub(p, r), sub(O, r))) >= 0
}

/// The origin in the closed tetrahedron `pqrs`, which must not be flat (else `false`).
fn origin_in_tetrahedron(p: I3, q: I3, r: I3, s: I3) -> bool {
    let d = orient(p, q, r, s);
    if d == 0 {
        return false;
    }
    // Barycentric coordinates of the origin, times d.
    [
        orient(O, q, r, s),
        orient(p, O, r, s),
        orient(p, q, O, s),
        orient(p, q, r, O),
    ]
    .iter()
    .all(|&x| x == 0 || (x > 0) == (d > 0))
}

/// Whether the origin lies in the convex hull of `points` (Carathéodory: in a simplex of at most
/// four of them).
fn origin_in_hull(points: &[I3]) -> bool {
    let mut p = points.to_vec();
    p.sort_unstable();
    p.dedup();
    if p.contains(&O) {
        return true;
    }
    let n = p.len();
    for i in 0..n {
        for j in i + 1..n {
            if origin_on_segment(p[i], p[j]) {
                return true;
            }
            for k in j + 1..n {
                if origin_in_triangle(p[i], p[j], p[k]) {
                    return true;
                }
                for l in k + 1..n {
                    if origin_in_tetrahedron(p[i], p[j], p[k], p[l]) {
                        return true;
                    }
                }
            }
        }
    }
    false
}

/// Whether the convex hulls of `a` and `b` share a point.
fn hulls_meet(a: &[I3], b: &[I3]) -> bool {
    let diffs: Vec<I3> = a
        .iter()
        .flat_map(|&p| b.iter().map(move |&q| sub(p, q)))
        .collect();
    origin_in_hull(&diffs)
}

fn collinear(t: &[I3; 3]) -> bool {
    cross(sub(t[1], t[0]), sub(t[2], t[0])) == O
}

/// Two non-degenerate triangles with `a[0] == b[0]` meet somewhere else exactly when their cones
/// at that vertex share a nonzero direction: `lambda p = mu q != 0` with non-negative weights,
/// i.e. the origin is in the hull of `p1, p2, -q1, -q2`.
fn ref_shared_vertex(a: &[I3; 3], b: &[I3; 3]) -> bool {
    let v = a[0];
    origin_in_hull(&[sub(a[1], v), sub(a[2], v), sub(v, b[1]), sub(v, b[2])])
}

/// Two non-degenerate triangles `(u, v, a)` and `(u, v, b)` overlap beyond their edge exactly
/// when they are coplanar with `a` and `b` on the same side of the edge.
fn ref_shared_edge(u: I3, v: I3, a: I3, b: I3) -> bool {
    let e = sub(v, u);
    let (na, nb) = (cross(e, sub(a, u)), cross(e, sub(b, u)));
    orient(u, v, a, b) == 0 && dot(na, nb) > 0
}

// ---------------------------------------------------------------------------------------------
// Exact rational distances
// ---------------------------------------------------------------------------------------------

/// A non-negative rational `num / den`, `den > 0`.
#[derive(Clone, Copy, Debug)]
struct Q {
    num: i128,
    den: i128,
}

impl Q {
    fn int(n: i128) -> Q {
        Q { num: n, den: 1 }
    }
    fn less(self, o: Q) -> bool {
        self.num * o.den < o.num * self.den
    }
    fn min(self, o: Q) -> Q {
        if o.less(self) {
            o
        } else {
            self
        }
    }
    fn to_f64(self) -> f64 {
        self.num as f64 / self.den as f64
    }
}

fn point_segment_d2(p: I3, a: I3, b: I3) -> Q {
    let (d, w) = (sub(b, a), sub(p, a));
    let (wd, dd) = (dot(w, d), dot(d, d));
    if dd == 0 || wd <= 0 {
        return Q::int(dot(w, w));
    }
    if wd >= dd {
        let x = sub(p, b);
        return Q::int(dot(x, x));
    }
    let c = cross(w, d);
    Q {
        num: dot(c, c),
        den: dd,
    }
}

fn point_triangle_d2(p: I3, t: &[I3; 3]) -> Q {
    let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
    let edges = point_segment_d2(p, t[0], t[1])
        .min(point_segment_d2(p, t[1], t[2]))
        .min(point_segment_d2(p, t[2], t[0]));
    if n == O {
        return edges;
    }
    let inside = (0..3).all(|i| {
        let (a, b) = (t[i], t[(i + 1) % 3]);
        dot(n, cross(sub(b, a), sub(p, a))) >= 0
    });
    if inside {
        let h = dot(n, sub(p, t[0]));
        Q {
            num: h * h,
            den: dot(n, n),
        }
    } else {
        edges
    }
}

fn segment_segment_d2(p1: I3, q1: I3, p2: I3, q2: I3) -> Q {
    let ends = point_segment_d2(p1, p2, q2)
        .min(point_segment_d2(q1, p2, q2))
        .min(point_segment_d2(p2, p1, q1))
        .min(point_segment_d2(q2, p1, q1));
    let (d1, d2, r) = (sub(q1, p1), sub(q2, p2), sub(p1, p2));
    let n = cross(d1, d2);
    if n == O {
        return ends;
    }
    let (a, e, b, c, f) = (
        dot(d1, d1),
        dot(d2, d2),
        dot(d1, d2),
        dot(d1, r),
        dot(d2, r),
    );
    let denom = a * e - b * b;
    let (s, t) = (b * f - c * e, a * f - b * c);
    if 0 < s && s < denom && 0 < t && t < denom {
        let h = dot(n, r);
        ends.min(Q {
            num: h * h,
            den: dot(n, n),
        })
    } else {
        ends
    }
}

fn triangle_triangle_d2(a: &[I3; 3], b: &[I3; 3]) -> Q {
    if hulls_meet(a, b) {
        return Q::int(0);
    }
    let mut d = point_triangle_d2(a[0], b);
    for i in 0..3 {
        d = d.min(point_triangle_d2(a[i], b));
        d = d.min(point_triangle_d2(b[i], a));
        for j in 0..3 {
            d = d.min(segment_segment_d2(
                a[i],
                a[(i + 1) % 3],
                b[j],
                b[(j + 1) % 3],
            ));
        }
    }
    d
}

// ---------------------------------------------------------------------------------------------
// Generators
// ---------------------------------------------------------------------------------------------

/// An exact map from the integer grid into `f64`: `(x + offset) * 2^exp`.
#[derive(Clone, Copy, Debug)]
struct Embed {
    offset: [i64; 3],
    exp: i32,
}

impl Embed {
    fn p(&self, x: I3) -> DVec3 {
        let s = 2f64.powi(self.exp);
        DVec3::new(
            (x[0] as i64 + self.offset[0]) as f64 * s,
            (x[1] as i64 + self.offset[1]) as f64 * s,
            (x[2] as i64 + self.offset[2]) as f64 * s,
        )
    }
    fn t(&self, t: &[I3; 3]) -> [DVec3; 3] {
        t.map(|x| self.p(x))
    }
    fn scale(&self) -> f64 {
        2f64.powi(self.exp)
    }
}

fn embed() -> impl Strategy<Value = Embed> {
    (
        prop_oneof![Just(0i64), -(1i64 << 20)..(1i64 << 20)],
        prop_oneof![Just(0i64), -(1i64 << 20)..(1i64 << 20)],
        prop_oneof![Just(0i64), -(1i64 << 20)..(1i64 << 20)],
        prop_oneof![Just(0i32), -60i32..60],
    )
        .prop_map(|(x, y, z, exp)| Embed {
            offset: [x, y, z],
            exp,
        })
}

fn grid_point(k: i64) -> impl Strategy<Value = I3> {
    [-k..=k, -k..=k, -k..=k].prop_map(|p| p.map(i128::from))
}

/// How the second triangle of a pair is made from the first.
#[derive(Clone, Copy, Debug)]
enum Mode {
    Free,
    Coplanar,
    SharedVertex,
    SharedEdge,
    Touching,
    Collinear,
    Point,
}

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![
        Just(Mode::Free),
        Just(Mode::Coplanar),
        Just(Mode::SharedVertex),
        Just(Mode::SharedEdge),
        Just(Mode::Touching),
        Just(Mode::Collinear),
        Just(Mode::Point),
    ]
}

/// `6 a0 + alpha (a1 - a0) + beta (a2 - a0)` for the first triangle scaled by 6: a point of its
/// plane whose barycentric coordinates are multiples of 1/6 (vertices, edge midpoints and the
/// centroid included).
fn in_plane(a: &[I3; 3], alpha: i128, beta: i128) -> I3 {
    add(
        mul(6, a[0]),
        add(mul(alpha, sub(a[1], a[0])), mul(beta, sub(a[2], a[0]))),
    )
}

/// A pair of triangles on the grid, with the second made from the first by `mode`; the first is
/// made collinear when `flat_a`.
fn build_pair(
    mode: Mode,
    flat_a: bool,
    a: [I3; 3],
    r: [I3; 3],
    w: [i128; 6],
) -> ([I3; 3], [I3; 3]) {
    let mut a = a;
    if flat_a {
        let d = sub(a[1], a[0]);
        a[2] = add(a[0], mul(w[0] % 3 - 1, d));
    }
    let big_a = a.map(|p| mul(6, p));
    let free = |i: usize| mul(3, r[i]);
    let b = match mode {
        Mode::Free => [free(0), free(1), free(2)],
        Mode::Coplanar => [
            in_plane(&a, w[0], w[1]),
            in_plane(&a, w[2], w[3]),
            in_plane(&a, w[4], w[5]),
        ],
        Mode::SharedVertex => [
            big_a[0],
            free(1),
            if w[0] % 2 == 0 {
                in_plane(&a, w[4], w[5])
            } else {
                free(2)
            },
        ],
        Mode::SharedEdge => [
            big_a[0],
            big_a[1],
            if w[0] % 2 == 0 {
                in_plane(&a, w[4], w[5])
            } else {
                free(2)
            },
        ],
        Mode::Touching => [in_plane(&a, w[0], w[1]), free(1), free(2)],
        Mode::Collinear => {
            let d = sub(free(1), free(0));
            [free(0), add(free(0), d), add(free(0), mul(w[2] % 3 - 1, d))]
        }
        Mode::Point => [free(0); 3],
    };
    (big_a, b)
}

fn pair() -> impl Strategy<Value = ([I3; 3], [I3; 3])> {
    (
        mode(),
        proptest::bool::weighted(0.15),
        [grid_point(4), grid_point(4), grid_point(4)],
        [grid_point(8), grid_point(8), grid_point(8)],
        [
            -6i128..=12,
            -6i128..=12,
            -6i128..=12,
            -6i128..=12,
            -6i128..=12,
            -6i128..=12,
        ],
    )
        .prop_map(|(m, flat, a, r, w)| build_pair(m, flat, a, r, w))
}

const PERMS: [[usize; 3]; 6] = [
    [0, 1, 2],
    [1, 2, 0],
    [2, 0, 1],
    [0, 2, 1],
    [2, 1, 0],
    [1, 0, 2],
];

fn permute(t: &[I3; 3], k: usize) -> [I3; 3] {
    PERMS[k % 6].map(|i| t[i])
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        // The shared-vertex and shared-edge tests drop degenerate pairs.
        max_global_rejects: 100_000,
        // Integration tests have no lib.rs for proptest to find: keep failures next to this file.
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..ProptestConfig::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Predicates
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config(4000))]

    /// Closed triangle/triangle intersection, in either order and any corner order, matches
    /// the Minkowski-difference reference.
    #[test]
    fn tri_tri_intersect_is_exact((a, b) in pair(), pa in 0usize..6, pb in 0usize..6, e in embed()) {
        let want = hulls_meet(&a, &b);
        let (a, b) = (permute(&a, pa), permute(&b, pb));
        prop_assert_eq!(tri_tri_intersect(&e.t(&a), &e.t(&b)), want, "a {:?} b {:?}", a, b);
        prop_assert_eq!(tri_tri_intersect(&e.t(&b), &e.t(&a)), want, "b {:?} a {:?}", b, a);
    }

    /// Closed segment/triangle and segment/segment intersection.
    #[test]
    fn seg_tri_and_seg_seg_intersect_are_exact((a, b) in pair(), pa in 0usize..6, e in embed()) {
        let a = permute(&a, pa);
        let (p, q) = (b[0], b[1]);
        let want = hulls_meet(&[p, q], &a);
        prop_assert_eq!(seg_tri_intersect(e.p(p), e.p(q), &e.t(&a)), want, "pq {:?} {:?} t {:?}", p, q, a);
        prop_assert_eq!(seg_tri_intersect(e.p(q), e.p(p), &e.t(&a)), want);
        let (r, s) = (a[0], a[1]);
        let want = hulls_meet(&[p, q], &[r, s]);
        prop_assert_eq!(seg_seg_intersect(e.p(p), e.p(q), e.p(r), e.p(s)), want, "{:?} {:?} / {:?} {:?}", p, q, r, s);
        prop_assert_eq!(seg_seg_intersect(e.p(s), e.p(r), e.p(q), e.p(p)), want);
    }

    /// Two non-degenerate triangles sharing the vertex `a[0] == b[0]`: do they meet elsewhere?
    #[test]
    fn shared_vertex_test_is_exact(
        (a, b) in pair(),
        swap_a: bool,
        swap_b: bool,
        e in embed(),
    ) {
        // Share a's first corner; keep b's other corners.
        let mut b = b;
        b[0] = a[0];
        prop_assume!(!collinear(&a) && !collinear(&b));
        let (mut a, mut b) = (a, b);
        if swap_a { a.swap(1, 2); }
        if swap_b { b.swap(1, 2); }
        let want = ref_shared_vertex(&a, &b);
        prop_assert_eq!(tri_tri_intersect_shared_vertex(&e.t(&a), &e.t(&b)), want, "a {:?} b {:?}", a, b);
        prop_assert_eq!(tri_tri_intersect_shared_vertex(&e.t(&b), &e.t(&a)), want);
        // Meeting elsewhere implies meeting.
        if want {
            prop_assert!(tri_tri_intersect(&e.t(&a), &e.t(&b)));
        }
    }

    /// Two non-degenerate triangles sharing the edge `(u, v)`: folded onto each other?
    #[test]
    fn shared_edge_test_is_exact(
        (a, b) in pair(),
        swap_uv: bool,
        e in embed(),
    ) {
        let (mut u, mut v) = (a[0], a[1]);
        if swap_uv { std::mem::swap(&mut u, &mut v); }
        let (x, y) = (a[2], b[2]);
        prop_assume!(!collinear(&[u, v, x]) && !collinear(&[u, v, y]));
        let want = ref_shared_edge(u, v, x, y);
        prop_assert_eq!(tri_tri_overlap_shared_edge(e.p(u), e.p(v), e.p(x), e.p(y)), want, "u {:?} v {:?} a {:?} b {:?}", u, v, x, y);
        prop_assert_eq!(tri_tri_overlap_shared_edge(e.p(v), e.p(u), e.p(y), e.p(x)), want);
    }
}

/// A box on the grid (`lo <= hi`, degenerate when `flat`) and a triangle whose corners often lie
/// on the box's planes, corners, edges and faces.
fn box_and_triangle(flat: bool) -> impl Strategy<Value = (I3, I3, [I3; 3])> {
    (
        grid_point(4),
        [0i128..=4, 0i128..=4, 0i128..=4],
        [0usize..3, 0usize..3, 0usize..3],
        [
            0u8..4,
            0u8..4,
            0u8..4,
            0u8..4,
            0u8..4,
            0u8..4,
            0u8..4,
            0u8..4,
            0u8..4,
        ],
        [grid_point(7), grid_point(7), grid_point(7)],
    )
        .prop_map(move |(lo, size, zero, pick, free)| {
            let mut size = size;
            if flat {
                size[zero[0]] = 0;
            } else {
                size = size.map(|s| s.max(1));
            }
            let hi = add(lo, size);
            let mut t = free;
            for (i, p) in t.iter_mut().enumerate() {
                for k in 0..3 {
                    match pick[3 * i + k] {
                        0 => p[k] = lo[k],
                        1 => p[k] = hi[k],
                        _ => {}
                    }
                }
            }
            (lo, hi, t)
        })
}

fn box_corners(lo: I3, hi: I3) -> Vec<I3> {
    (0..8)
        .map(|i| [0, 1, 2].map(|k| if i >> k & 1 == 1 { hi[k] } else { lo[k] }))
        .collect()
}

fn check_box(lo: I3, hi: I3, t: [I3; 3], exp: i32) -> Result<(), TestCaseError> {
    // Twice the coordinates keep the centre on the grid; the f64 values are exact.
    let corners: Vec<I3> = box_corners(lo, hi).into_iter().map(|c| mul(2, c)).collect();
    let t2 = t.map(|p| mul(2, p));
    let want = hulls_meet(&corners, &t2);
    let s = 2f64.powi(exp);
    let f = |x: i128| x as f64 * s;
    let center = DVec3::new(
        f(lo[0] + hi[0]) / 2.0,
        f(lo[1] + hi[1]) / 2.0,
        f(lo[2] + hi[2]) / 2.0,
    );
    let half = DVec3::new(
        f(hi[0] - lo[0]) / 2.0,
        f(hi[1] - lo[1]) / 2.0,
        f(hi[2] - lo[2]) / 2.0,
    );
    let tf = t.map(|p| DVec3::new(f(p[0]), f(p[1]), f(p[2])));
    prop_assert_eq!(
        tri_box_overlap(center, half, &tf),
        want,
        "box {:?}..{:?} triangle {:?}",
        lo,
        hi,
        t
    );
    Ok(())
}

proptest! {
    #![proptest_config(config(1500))]

    /// Separating-axis triangle/box test against the Minkowski reference, boxes of positive
    /// size (the voxels), triangles of any shape, degenerate ones included.
    #[test]
    fn tri_box_overlap_is_exact_on_the_grid(
        (lo, hi, t) in box_and_triangle(false),
        perm in 0usize..6,
        exp in -40i32..40,
    ) {
        check_box(lo, hi, permute(&t, perm), exp)?;
    }

    /// Distances: zero exactly when the triangles meet, otherwise the exact rational distance to
    /// rounding; the vertex/triangle and edge/edge parts on their own; and the margin test.
    #[test]
    fn distances_match_exact_rationals(
        (a, b) in pair(),
        pa in 0usize..6,
        e in embed(),
        margin_num in 1i128..40,
    ) {
        let a = permute(&a, pa);
        let (fa, fb) = (e.t(&a), e.t(&b));
        let s = e.scale();
        // Rounding of the closed forms is relative to the coordinates' size, not the distance's.
        let size = a.iter().chain(&b).flat_map(|p| p.iter()).map(|c| c.abs()).max().unwrap_or(0) as f64
            + e.offset.iter().map(|o| o.unsigned_abs()).max().unwrap_or(0) as f64;
        let tol = 1e-12 * (1.0 + size) * s;
        let want = triangle_triangle_d2(&a, &b);
        let d = tri_tri_distance(&fa, &fb);
        if want.num == 0 {
            prop_assert_eq!(d, 0.0, "meeting triangles at distance {}", d);
        } else {
            let w = want.to_f64().sqrt() * s;
            prop_assert!(d > 0.0, "disjoint triangles at distance 0: {:?} {:?}", a, b);
            prop_assert!((d - w).abs() <= tol, "distance {} vs exact {} for {:?} {:?}", d, w, a, b);
        }
        for i in 0..3 {
            // Triangles with two coincident corners give NaN: the known bug pinned by
            // `tests/regressions.rs::closest_point_is_nan_on_a_triangle_with_coincident_corners`.
            if !(a[0] == a[1] || a[1] == a[2] || a[2] == a[0]) {
                let w = point_triangle_d2(b[i], &a).to_f64().sqrt() * s;
                let d = point_triangle_distance2(fb[i], &fa).sqrt();
                prop_assert!((d - w).abs() <= tol, "point {:?} to {:?}: {} vs {}", b[i], a, d, w);
            }
            let j = (i + 1) % 3;
            let w = segment_segment_d2(a[i], a[j], b[i], b[j]).to_f64().sqrt() * s;
            let d = segment_segment_distance2(fa[i], fa[j], fb[i], fb[j]).sqrt();
            prop_assert!((d - w).abs() <= tol, "segments {:?}{:?} {:?}{:?}: {} vs {}", a[i], a[j], b[i], b[j], d, w);
        }
        // The margin test: decided exactly away from a thin band around the margin.
        let margin = margin_num as f64 / 4.0 * s;
        let exact = want.to_f64().sqrt() * s;
        if exact > margin + tol {
            prop_assert!(tri_tri_separated(&fa, &fb, margin), "{:?} {:?} are {} apart, margin {}", a, b, exact, margin);
        } else if exact < margin - tol {
            prop_assert!(!tri_tri_separated(&fa, &fb, margin), "{:?} {:?} are {} apart, margin {}", a, b, exact, margin);
        }
    }
}

proptest! {
    #![proptest_config(config(1500))]

    /// The same test on boxes with a zero extent (a rectangle). The callers pass voxel boxes,
    /// which always have positive size; this documents the test's behaviour beyond that.
    #[test]
    fn tri_box_overlap_is_exact_for_flat_boxes(
        (lo, hi, t) in box_and_triangle(true),
        perm in 0usize..6,
    ) {
        check_box(lo, hi, permute(&t, perm), 0)?;
    }
}

// ---------------------------------------------------------------------------------------------
// Winding numbers
// ---------------------------------------------------------------------------------------------

/// Signed solid angle over 4 pi by the spherical excess `A + B + C - pi` of the triangle's image
/// on the unit sphere around `q` (a different formula from the library's), or `None` when `q`
/// is a corner.
fn solid_angle_excess(q: DVec3, t: &[DVec3; 3]) -> Option<f64> {
    let v = t.map(|p| p - q);
    if v.iter().any(|x| x.length_squared() == 0.0) {
        return None;
    }
    let vol = v[0].dot(v[1].cross(v[2]));
    if vol == 0.0 {
        return Some(0.0);
    }
    let angle = |a: DVec3, b: DVec3, c: DVec3| {
        // Angle at a between the great circles toward b and c.
        let (n1, n2) = (a.cross(b), a.cross(c));
        n1.cross(n2).length().atan2(n1.dot(n2))
    };
    let excess = angle(v[0], v[1], v[2]) + angle(v[1], v[2], v[0]) + angle(v[2], v[0], v[1])
        - std::f64::consts::PI;
    Some(excess.max(0.0) * vol.signum() / (4.0 * std::f64::consts::PI))
}

fn direct_sum(mesh: &TriMesh, q: DVec3) -> Option<f64> {
    (0..mesh.triangles.len())
        .map(|t| solid_angle_excess(q, &mesh.tri(t)))
        .sum()
}

/// Boundary of a voxel set in an `n^3` grid (bit `x + n y + n^2 z` of `mask`), as outward
/// triangles (inward when `flip`), corners welded.
fn polycube(mask: u64, n: i64, flip: bool, offset: [i64; 3], mesh: &mut TriMesh) {
    let inside = |p: [i64; 3]| {
        p.iter().all(|&c| (0..n).contains(&c)) && mask >> (p[0] + n * p[1] + n * n * p[2]) & 1 == 1
    };
    let mut ids: HashMap<[i64; 3], u32> = HashMap::new();
    let mut id = |c: [i64; 3], m: &mut TriMesh| {
        *ids.entry(c).or_insert_with(|| {
            m.positions.push(c.map(|x| x as f64));
            (m.positions.len() - 1) as u32
        })
    };
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let p = [x, y, z];
                if !inside(p) {
                    continue;
                }
                for k in 0..3 {
                    let (u, v) = ((k + 1) % 3, (k + 2) % 3);
                    for dir in [1i64, -1] {
                        let mut nb = p;
                        nb[k] += dir;
                        if inside(nb) {
                            continue;
                        }
                        let mut c0 = [p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]];
                        if dir == 1 {
                            c0[k] += 1;
                        }
                        let step = |c: [i64; 3], a: usize| {
                            let mut c = c;
                            c[a] += 1;
                            c
                        };
                        let q = [c0, step(c0, u), step(step(c0, u), v), step(c0, v)];
                        // e_u x e_v = e_k: this order faces +k.
                        let mut quad = q.map(|c| id(c, mesh));
                        if (dir == -1) != flip {
                            quad.reverse();
                        }
                        mesh.triangles.push([quad[0], quad[1], quad[2]]);
                        mesh.triangles.push([quad[0], quad[2], quad[3]]);
                    }
                }
            }
        }
    }
}

/// Fractions of a voxel that keep a query point off every face plane (which are at integers).
const FRACTIONS: [f64; 5] = [0.5, 1.0 / 64.0, 63.0 / 64.0, 0.25, 0.875];

proptest! {
    #![proptest_config(config(96))]

    /// Closed polycubes (two voxel sets, either orientation, possibly overlapping, with
    /// non-manifold contacts): the winding number is the signed count of the sets holding the
    /// point, whatever the scale and offset.
    #[test]
    fn polycube_winding_counts_the_sets(
        m1 in any::<u64>(),
        m2 in any::<u64>(),
        flip1: bool,
        flip2: bool,
        shift in [0i64..2, 0i64..2, 0i64..2],
        queries in proptest::collection::vec(([-1i64..6, -1i64..6, -1i64..6], [0usize..5, 0usize..5, 0usize..5]), 24),
        exp in -20i32..20,
        offset in prop_oneof![Just(0.0f64), Just(1e6), Just(-3.5e4)],
    ) {
        let mut mesh = TriMesh::default();
        polycube(m1, 4, flip1, [0, 0, 0], &mut mesh);
        polycube(m2, 4, flip2, shift, &mut mesh);
        let s = 2f64.powi(exp);
        let mesh = TriMesh::new(
            mesh.positions.iter().map(|p| p.map(|c| c * s + offset)).collect(),
            mesh.triangles.clone(),
        );
        let w = WindingIndex::new(&mesh);
        let held = |mask: u64, sh: [i64; 3], c: [i64; 3]| {
            let p = [c[0] - sh[0], c[1] - sh[1], c[2] - sh[2]];
            p.iter().all(|&x| (0..4).contains(&x)) && mask >> (p[0] + 4 * p[1] + 16 * p[2]) & 1 == 1
        };
        let mut points = Vec::new();
        let mut wants = Vec::new();
        for (cell, frac) in &queries {
            let want = [(m1, [0, 0, 0], flip1), (m2, shift, flip2)]
                .iter()
                .map(|&(mask, sh, flip)| if held(mask, sh, *cell) { if flip { -1 } else { 1 } } else { 0 })
                .sum::<i64>();
            let q = DVec3::new(
                (cell[0] as f64 + FRACTIONS[frac[0]]) * s + offset,
                (cell[1] as f64 + FRACTIONS[frac[1]]) * s + offset,
                (cell[2] as f64 + FRACTIONS[frac[2]]) * s + offset,
            );
            prop_assert_eq!(w.winding_integer(q), want, "point {:?}+{:?}", cell, frac);
            let exact = w.winding_exact(q);
            prop_assert!((exact - want as f64).abs() < 1e-6, "exact sum {} for {}", exact, want);
            if let Some(d) = direct_sum(&mesh, q) {
                prop_assert!((d - want as f64).abs() < 1e-6, "spherical excess sum {} for {}", d, want);
            }
            let fast = w.winding(q);
            prop_assert!((fast - want as f64).abs() < 0.1, "fast {} for {}", fast, want);
            points.push(q);
            wants.push(want);
        }
        prop_assert_eq!(w.winding_integers(&points), wants);
    }
}

/// An icosahedron subdivided `levels` times, pushed to the sphere of radius `2^20` and rounded
/// to integers, outward; every face is checked to face away from the centre (star-shaped).
fn integer_icosphere(levels: usize) -> (Vec<I3>, Vec<[u32; 3]>) {
    let sphere = common::icosphere(levels as u32, 1.0, [0.0; 3]);
    let r = (1u64 << 20) as f64;
    let vi: Vec<I3> = sphere
        .positions
        .iter()
        .map(|p| p.map(|c| (c * r).round() as i128))
        .collect();
    for t in &sphere.triangles {
        let [a, b, c] = t.map(|i| vi[i as usize]);
        assert!(det(a, b, c) > 0, "the icosphere is not star-shaped outward");
    }
    (vi, sphere.triangles)
}

/// Exact inside test for a mesh star-shaped about the origin with outward faces: the face whose
/// cone holds `q` decides; `None` when `q` lies on the surface.
fn star_inside(v: &[I3], f: &[[u32; 3]], q: I3) -> Option<bool> {
    if q == O {
        return Some(true);
    }
    for t in f {
        let [a, b, c] = t.map(|i| v[i as usize]);
        if det(a, b, q) >= 0 && det(b, c, q) >= 0 && det(c, a, q) >= 0 {
            let side = orient(a, b, c, q);
            return match side.signum() {
                0 => None,
                // Shewchuk's sign convention is not used here: positive means q is on the
                // side the face normal points to, i.e. outside.
                s => Some(s < 0),
            };
        }
    }
    unreachable!("the cones of a star-shaped surface cover every direction")
}

fn i3_to_unit(p: I3, shift: I3) -> DVec3 {
    let s = 1.0 / (1u64 << 20) as f64;
    DVec3::new(
        (p[0] + shift[0]) as f64 * s,
        (p[1] + shift[1]) as f64 * s,
        (p[2] + shift[2]) as f64 * s,
    )
}

proptest! {
    #![proptest_config(config(48))]

    /// Two overlapping integer icospheres, either orientation: the integer winding number is the
    /// signed count of the spheres holding the point, exactly, for points anywhere off the
    /// surfaces (random ones and ones within 1e-3 of a face); the fast value is near the direct
    /// sum.
    #[test]
    fn icosphere_winding_is_exact(
        shift in [-(1i128 << 20)..(1i128 << 20), -(1i128 << 19)..(1i128 << 19), 0i128..1],
        flip: bool,
        random in proptest::collection::vec(grid_point(1_400_000), 16),
        near in proptest::collection::vec((0usize..320, prop_oneof![Just(999i128), Just(1001), Just(990), Just(1010)]), 16),
    ) {
        let (v, f) = integer_icosphere(2);
        let mut mesh = TriMesh::default();
        let n = v.len() as u32;
        for s in [O, shift] {
            mesh.positions.extend(v.iter().map(|&p| i3_to_unit(p, s).to_array()));
        }
        for t in &f {
            mesh.triangles.push(*t);
            let t2 = t.map(|i| i + n);
            mesh.triangles.push(if flip { [t2[0], t2[2], t2[1]] } else { t2 });
        }
        let w = WindingIndex::new(&mesh);
        let mut queries: Vec<I3> = random.clone();
        for &(face, k) in &near {
            // k/1000 of the centroid of a face of the first sphere: just inside or outside it.
            let c = f[face].iter().fold(O, |acc, &i| add(acc, v[i as usize]));
            queries.push(c.map(|x| x * k / 3000));
        }
        for q in queries {
            let (Some(in1), Some(in2)) = (star_inside(&v, &f, q), star_inside(&v, &f, sub(q, shift))) else {
                continue;
            };
            let want = i64::from(in1) + if flip { -i64::from(in2) } else { i64::from(in2) };
            let p = i3_to_unit(q, O);
            prop_assert_eq!(w.winding_integer(p), want, "q {:?}", q);
            let exact = w.winding_exact(p);
            prop_assert!((exact - want as f64).abs() < 1e-6, "exact sum {} for {}", exact, want);
            let fast = w.winding(p);
            prop_assert!((fast - exact).abs() < 0.1, "fast {} vs exact {} at {:?}", fast, exact, q);
        }
    }

    /// A parametric torus: integer answers well inside and well outside the tube, and the fast,
    /// library-exact and spherical-excess sums agree everywhere off the surface.
    #[test]
    fn torus_winding_is_exact_off_the_surface(
        points in proptest::collection::vec([-3.2f64..3.2, -3.2f64..3.2, -1.2f64..1.2], 32),
        flip: bool,
    ) {
        let (big, small) = (2.0, 0.7);
        let mut mesh = common::torus(big, small, 32, 16);
        if flip {
            for t in &mut mesh.triangles { t.swap(1, 2); }
        }
        let sign = if flip { -1 } else { 1 };
        let w = WindingIndex::new(&mesh);
        for p in points {
            let q = DVec3::from(p);
            let rho = ((q.x.hypot(q.y) - big).powi(2) + q.z * q.z).sqrt();
            let exact = w.winding_exact(q);
            if (rho - small).abs() > 0.05 {
                let d = direct_sum(&mesh, q).unwrap_or(f64::NAN);
                prop_assert!((d - exact).abs() < 1e-9, "excess {} vs exact {} at {}", d, exact, q);
                prop_assert!((w.winding(q) - exact).abs() < 0.1, "fast {} vs exact {} at {}", w.winding(q), exact, q);
            }
            if rho < 0.5 * small {
                prop_assert_eq!(w.winding_integer(q), sign, "inside the tube at {}", q);
            } else if rho > 1.5 * small {
                prop_assert_eq!(w.winding_integer(q), 0, "outside the tube at {}", q);
            }
        }
    }

    /// The library's per-triangle solid angle matches the spherical excess for random triangles
    /// and points not too close to them.
    #[test]
    fn triangle_winding_matches_spherical_excess(
        t in [
            [-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0],
            [-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0],
            [-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0],
        ],
        q in [-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0],
    ) {
        let t = t.map(DVec3::from);
        let q = DVec3::from(q);
        let near = point_triangle_distance2(q, &t).sqrt();
        prop_assume!(near > 1e-3);
        let d = solid_angle_excess(q, &t).unwrap_or(f64::NAN);
        let lib = triangle_winding(q, &t);
        prop_assert!((d - lib).abs() < 1e-9, "{} vs {} for {:?} at {}", d, lib, t, q);
    }
}

/// The references on hand-worked cases, so that a wrong reference cannot pass for a right one.
#[test]
fn references_agree_with_hand_worked_cases() {
    let t = |p: [[i128; 3]; 3]| p;
    let a = t([[0, 0, 0], [6, 0, 0], [0, 6, 0]]);
    // Pierces a's interior.
    assert!(hulls_meet(&a, &t([[1, 1, -6], [1, 1, 6], [2, 1, 6]])));
    // Stops short of it.
    assert!(!hulls_meet(&a, &t([[1, 1, 1], [1, 1, 6], [2, 1, 6]])));
    // A corner on a's interior, on its edge, on its vertex.
    assert!(hulls_meet(&a, &t([[1, 1, 0], [1, 1, 6], [2, 1, 6]])));
    assert!(hulls_meet(&a, &t([[3, 0, 0], [1, 1, 6], [2, 1, 6]])));
    assert!(hulls_meet(&a, &t([[6, 0, 0], [7, 1, 6], [8, 1, 6]])));
    // Coplanar: overlapping, apart, touching along an edge.
    assert!(hulls_meet(&a, &t([[1, 1, 0], [12, 1, 0], [1, 12, 0]])));
    assert!(!hulls_meet(&a, &t([[4, 4, 0], [9, 4, 0], [4, 9, 0]])));
    assert!(hulls_meet(&a, &t([[0, 6, 0], [6, 0, 0], [6, 6, 0]])));
    // Degenerate second triangles: a needle through a, a point on it, a point just above it.
    assert!(hulls_meet(&a, &t([[1, 1, -3], [1, 1, 3], [1, 1, 1]])));
    assert!(hulls_meet(&a, &t([[1, 1, 0]; 3])));
    assert!(!hulls_meet(&a, &t([[1, 1, 1]; 3])));
    // Shared vertex: going up, folding through, overlapping sectors in the plane.
    assert!(!ref_shared_vertex(
        &a,
        &t([[0, 0, 0], [0, 0, 6], [6, 6, 6]])
    ));
    assert!(ref_shared_vertex(
        &a,
        &t([[0, 0, 0], [3, 3, -6], [3, 3, 6]])
    ));
    assert!(ref_shared_vertex(
        &a,
        &t([[0, 0, 0], [6, 6, 0], [-6, 12, 0]])
    ));
    assert!(!ref_shared_vertex(
        &a,
        &t([[0, 0, 0], [-6, 0, 0], [0, -6, 0]])
    ));
    // Shared edge: folded on the same side, the other side, not coplanar.
    let (u, v) = ([0, 0, 0], [6, 0, 0]);
    assert!(ref_shared_edge(u, v, [0, 6, 0], [2, 3, 0]));
    assert!(!ref_shared_edge(u, v, [0, 6, 0], [2, -3, 0]));
    assert!(!ref_shared_edge(u, v, [0, 6, 0], [2, 3, 1]));
    // Distances: vertex over the interior, edge against edge, vertex past an edge end.
    let d = triangle_triangle_d2(&a, &t([[1, 1, 3], [1, 1, 9], [2, 1, 9]]));
    assert_eq!(d.num, 9 * d.den);
    let s = segment_segment_d2([0, 0, 0], [2, 0, 0], [1, -1, 2], [1, 1, 2]);
    assert_eq!(s.num, 4 * s.den);
    let p = point_segment_d2([5, 1, 0], [0, 0, 0], [3, 0, 0]);
    assert_eq!(p.num, 5 * p.den);
    let p = point_segment_d2([1, 1, 0], [0, 0, 0], [3, 0, 0]);
    assert_eq!(p.num, p.den);
}

/// The generators do make the degenerate and touching configurations the predicates must get
/// right, and both answers: counted over a fixed sample.
#[test]
fn generators_cover_the_degenerate_cases() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strategy = pair();
    let (mut meet, mut coplanar, mut degenerate, mut corner_on, mut shared) = (0, 0, 0, 0, 0);
    let n = 4000;
    for _ in 0..n {
        let (a, b) = strategy.new_tree(&mut runner).expect("a value").current();
        let m = hulls_meet(&a, &b);
        meet += usize::from(m);
        if !collinear(&a) && b.iter().all(|&p| orient(a[0], a[1], a[2], p) == 0) {
            coplanar += 1;
        }
        degenerate += usize::from(collinear(&a) || collinear(&b));
        if b.iter().any(|&p| hulls_meet(&[p], &a)) {
            corner_on += 1;
        }
        shared += usize::from(b.iter().any(|p| a.contains(p)));
    }
    let share = |k: usize| k as f64 / n as f64;
    println!(
        "pairs: {:.2} meet, {:.2} coplanar, {:.2} degenerate, {:.2} with a corner on the other, {:.2} sharing a corner",
        share(meet),
        share(coplanar),
        share(degenerate),
        share(corner_on),
        share(shared)
    );
    assert!(share(meet) > 0.2 && share(meet) < 0.8);
    assert!(share(coplanar) > 0.1);
    assert!(share(degenerate) > 0.1);
    assert!(share(corner_on) > 0.2);
    assert!(share(shared) > 0.15);
}

/// `layers` concentric copies of the level-1 integer icosphere, scaled by 100, 101, ...
fn nested_icospheres(layers: i128) -> (Vec<I3>, Vec<[u32; 3]>, TriMesh) {
    let (v, f) = integer_icosphere(1);
    let mut mesh = TriMesh::default();
    for s in 100..100 + layers {
        let base = mesh.positions.len() as u32;
        mesh.positions
            .extend(v.iter().map(|&p| i3_to_unit(mul(s, p), O).to_array()));
        mesh.triangles.extend(f.iter().map(|t| t.map(|i| i + base)));
    }
    (v, f, mesh)
}

/// How many of the layers `100..100 + layers` hold `q`, exactly: the face whose cone holds `q`
/// is the same for every scaled copy, and `q` is inside copy `s` when
/// `det(b - a, c - a, q) < s det(b - a, c - a, a)`.
fn nested_count(v: &[I3], f: &[[u32; 3]], layers: i128, q: I3) -> i64 {
    for t in f {
        let [a, b, c] = t.map(|i| v[i as usize]);
        if det(a, b, q) >= 0 && det(b, c, q) >= 0 && det(c, a, q) >= 0 {
            let (e1, e2) = (sub(b, a), sub(c, a));
            let (hq, ha) = (det(e1, e2, q), det(e1, e2, a));
            return (100..100 + layers).filter(|&s| hq < s * ha).count() as i64;
        }
    }
    unreachable!("the cones of a star-shaped surface cover every direction")
}

/// A query just inside (`k = 995`) or outside (`k = 1005`) the centroid of `face` of `layer`.
fn near_face(v: &[I3], f: &[[u32; 3]], layer: i128, face: usize, k: i128) -> I3 {
    let c = f[face]
        .iter()
        .fold(O, |acc, &i| add(acc, mul(100 + layer, v[i as usize])));
    c.map(|x| x * k / 3000)
}

/// 130 nested integer icospheres: inside them the dipole terms of many layers add up to errors
/// of more than half a unit, so `winding_integer` must fall back to the exact sum (a version
/// without the fallback rounds some of these points wrong); the answer is still the number of
/// layers holding the point, at every point just inside or outside a face of every 13th layer.
#[test]
fn nested_icospheres_need_the_exact_fallback() {
    let layers = 130;
    let (v, f, mesh) = nested_icospheres(layers);
    let w = WindingIndex::new(&mesh);
    let mut far_off = 0;
    for layer in (0..layers).step_by(13) {
        for face in 0..f.len() {
            for k in [995, 1005] {
                let q = near_face(&v, &f, layer, face, k);
                let want = nested_count(&v, &f, layers, q);
                let p = i3_to_unit(q, O);
                let fast = w.winding(p);
                far_off += usize::from((fast - want as f64).abs() > 0.5);
                assert_eq!(
                    w.winding_integer(p),
                    want,
                    "fast {fast} at layer {layer} face {face} k {k}"
                );
            }
        }
    }
    assert!(
        far_off > 0,
        "the fast values were all within 0.5: no fallback exercised"
    );
}

/// Bug: `WindingIndex::winding_integer` trusts the fast (dipole) value whenever it is within 0.1
/// of an integer, but inside 200 nested icospheres the fast value errs by more than 0.9: at a
/// point just outside layer 7 the exact winding number is 192, the fast one 193.097, and 193 is
/// returned. The doc promises "the winding number rounded to the nearest integer". Cages are
/// rarely nested that deep, so the checker's verdicts are not known to be affected, but
/// `cagegen check` accepts any cage file. A fix: bound the approximation error (it is the sum
/// of the expanded nodes' truncation terms) and fall back when the bound exceeds the distance to
/// the nearest integer.
#[test]
fn winding_integer_is_wrong_inside_200_nested_layers() {
    let layers = 200;
    let (v, f, mesh) = nested_icospheres(layers);
    let w = WindingIndex::new(&mesh);
    let q = near_face(&v, &f, 7, 59, 1005);
    let want = nested_count(&v, &f, layers, q);
    assert_eq!(want, 192);
    let p = i3_to_unit(q, O);
    assert!((w.winding_exact(p) - 192.0).abs() < 1e-6);
    assert_eq!(w.winding_integer(p), want, "fast value {}", w.winding(p));
}

proptest! {
    #![proptest_config(config(2000))]

    /// Off the grid (rotated, inexact coordinates, as in the PCA frame): a box centred on a point
    /// of a well-shaped triangle overlaps it. Needles are left to the ignored regression test
    /// `tests/regressions.rs::tri_box_overlap_finds_boxes_centred_on_a_rotated_needle`.
    #[test]
    fn tri_box_overlap_holds_boxes_centred_on_the_triangle(
        t in [
            [-4.0f64..4.0, -4.0f64..4.0, -4.0f64..4.0],
            [-4.0f64..4.0, -4.0f64..4.0, -4.0f64..4.0],
            [-4.0f64..4.0, -4.0f64..4.0, -4.0f64..4.0],
        ],
        (u, v) in (0.0f64..1.0, 0.0f64..1.0),
        angles in [0.0f64..6.3, 0.0f64..6.3, 0.0f64..6.3],
        half in [1e-3f64..1.0, 1e-3f64..1.0, 1e-3f64..1.0],
    ) {
        let rot = glam::DMat3::from_euler(glam::EulerRot::XYZ, angles[0], angles[1], angles[2]);
        let t = t.map(|p| rot * DVec3::from(p));
        let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
        let longest = e1.length().max(e2.length()).max((t[2] - t[1]).length());
        // Well shaped: the smallest height at least a hundredth of the longest edge.
        prop_assume!(e1.cross(e2).length() > 1e-2 * longest * longest);
        let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
        let centre = t[0] + e1 * u + e2 * v;
        prop_assert!(tri_box_overlap(centre, DVec3::from(half), &t), "{:?} centre {}", t, centre);
    }
}
