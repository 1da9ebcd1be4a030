//! The plane of a triangle: the exact side of a point (with a static floating-point filter, for
//! the convex hull) and a lower bound on the distance to a box (for nearest-face searches).

use super::bvh::Aabb;
use super::predicates::orient3d;
use glam::DVec3;

/// The plane through three corners.
///
/// `side` computes `w . (u x v)` with `u = b - a`, `v = c - a`, `w = q - a`, with the operation
/// structure of the first stage of Shewchuk's `orient3d` (a Laplace expansion of a 3x3
/// determinant whose entries are rounded differences of inputs), whose error is below
/// `(7 + 56 eps) eps` times the permanent `sum_i |w_i| (|u_j v_k| + |u_k v_j|)`, `eps = 2^-53`
/// (Shewchuk, "Adaptive precision floating-point arithmetic and fast robust geometric
/// predicates", DCG 18(3), 1997, doi:10.1007/PL00009321). The filter bound replaces each `|w_i|`
/// by its largest value over a box holding every point that will be tested (rounding is
/// monotone) and the constant by `32 eps`, so whenever `|estimate| > bound` the estimate has the
/// sign of the exact determinant; otherwise `orient3d` itself is asked. Being static, the bound
/// is computed once per plane, not per query. The corners are stored with the plane so that
/// neither the test nor building neighbouring faces has to fetch points from a large, randomly
/// accessed input.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Plane {
    /// The corners `a`, `b`, `c`. Gaps are measured from `a`, since far from the origin
    /// `n . p - n . o` would cancel the gap away.
    pub corners: [[f64; 3]; 3],
    /// `(b - a) x (c - a)`, not normalized.
    pub n: [f64; 3],
    /// The filter bound of [`Plane::side`].
    pub bound: f64,
    /// Unit normal (zero for a degenerate triangle, which makes every gap zero) and its
    /// absolute values, for [`Plane::box_gap`].
    unit: DVec3,
    unit_abs: DVec3,
}

impl Plane {
    /// The plane of `a`, `b`, `c`; `lo`/`hi` bound every point that [`Plane::side`] will test.
    pub fn new(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], lo: &[f64; 3], hi: &[f64; 3]) -> Plane {
        let u = sub(b, a);
        let v = sub(c, a);
        let prods = [
            (u[1] * v[2], u[2] * v[1]),
            (u[2] * v[0], u[0] * v[2]),
            (u[0] * v[1], u[1] * v[0]),
        ];
        let n = prods.map(|(p, q)| p - q);
        let perm = (0..3)
            .map(|i| {
                // Rounding is monotone, so no |fl(q_i - a_i)| exceeds these.
                let w = (hi[i] - a[i]).abs().max((lo[i] - a[i]).abs());
                w * (prods[i].0.abs() + prods[i].1.abs())
            })
            .sum::<f64>();
        let unit = DVec3::from_array(n).normalize_or_zero();
        Plane {
            corners: [*a, *b, *c],
            n,
            bound: 16.0 * f64::EPSILON * perm,
            unit,
            unit_abs: unit.abs(),
        }
    }

    /// The plane of a triangle, for [`Plane::box_gap`] (its `side` filter covers only the
    /// triangle's own corners).
    pub fn of(t: &[DVec3; 3]) -> Plane {
        let [a, b, c] = t.map(|p| p.to_array());
        Plane::new(&a, &b, &c, &a, &a)
    }

    /// `(q - a) . n`, rounded.
    #[inline]
    pub fn estimate(&self, q: &[f64; 3]) -> f64 {
        dot(&sub(q, &self.corners[0]), &self.n)
    }

    /// A value with the exact sign of `orient3d`-style height of `q` over the plane (positive on
    /// the side `n` points to).
    #[inline]
    pub fn side(&self, q: &[f64; 3]) -> f64 {
        let h = self.estimate(q);
        if h > self.bound || -h > self.bound {
            h
        } else {
            let [a, b, c] = self.corners.map(DVec3::from_array);
            -orient3d(a, b, c, DVec3::from_array(*q))
        }
    }

    /// Signed distance of `p` from the plane (zero for a degenerate triangle).
    #[inline]
    pub fn signed_distance(&self, p: DVec3) -> f64 {
        self.unit.dot(p - DVec3::from_array(self.corners[0]))
    }

    /// Distance from the plane to the box when the box is on one side, else at most zero.
    #[inline]
    pub fn box_gap(&self, bx: &Aabb) -> f64 {
        let o = DVec3::from_array(self.corners[0]);
        let (lo, hi) = (bx.min - o, bx.max - o);
        let c = self.unit.dot((lo + hi) * 0.5);
        let r = self.unit_abs.dot((hi - lo) * 0.5);
        c.abs() - r
    }
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
