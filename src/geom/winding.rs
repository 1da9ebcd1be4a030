//! Generalized winding numbers of points with respect to a triangle mesh.
//!
//! In: a triangle mesh (normally a closed cage) and query points. Out: for each point the sum of
//! the signed solid angles of the triangles over `4 pi`: 1 inside a closed outward mesh, 0
//! outside, fractional near holes. The exact sum uses the formula of Van Oosterom and Strackee
//! (1983); far from the query, whole subtrees of the [`Bvh`] are replaced by their dipole term,
//! as in Barill, Dickson, Schmidt, Levin, Jacobson, "Fast winding numbers for soups and clouds"
//! (SIGGRAPH 2018, doi:10.1145/3197517.3201337). A subtree is expanded when the query is within
//! `BETA` times its radius, so everything near the query is summed exactly.
//!
//! For a closed, consistently oriented mesh (every edge used once each way, as in a valid
//! cage) the winding number is also the signed number of times a ray from the point crosses
//! the surface, and [`WindingIndex::inside`] counts those crossings with exact orientation
//! predicates: no rounding can flip the answer, and a query costs a walk down the hierarchy
//! instead of a pass over every face. A ray that meets an edge or a vertex exactly is retried
//! in another direction.

use super::bvh::{Aabb, Bvh};
use super::predicates::{coplanar_point_in_triangle, is_degenerate, orient3d, tri_aabb, Tri};
use crate::mesh::TriMesh;
use glam::DVec3;
use std::f64::consts::PI;

/// Meshes up to this many faces get exact winding numbers in [`WindingIndex::winding_integer`].
pub const EXACT_FACES: usize = 200_000;

/// Expansion threshold: subtrees farther than `BETA * radius` use their dipole term.
const BETA: f64 = 2.5;

/// Signed solid angle of triangle `t` seen from `q`, over `4 pi`.
#[inline]
pub fn triangle_winding(q: DVec3, t: &Tri) -> f64 {
    let v = t.map(|c| c - q);
    let r = v.map(|c| c.length());
    solid_angle(&v, &r, v[0].dot(v[1].cross(v[2]))) / (4.0 * PI)
}

/// Signed solid angle of a triangle seen from the origin, from the corner vectors `v`, their
/// lengths `r` and the determinant `det = v0 . (v1 x v2)`, computed as exactly as the caller
/// can (Van Oosterom and Strackee 1983). `atan2` keeps the full range `(-2 pi, 2 pi]` and the
/// accuracy near a face.
#[inline]
pub fn solid_angle(v: &[DVec3; 3], r: &[f64; 3], det: f64) -> f64 {
    let denom =
        r[0] * r[1] * r[2] + v[0].dot(v[1]) * r[2] + v[0].dot(v[2]) * r[1] + v[1].dot(v[2]) * r[0];
    2.0 * det.atan2(denom)
}

#[derive(Clone, Copy, Debug, Default)]
struct Dipole {
    /// Sum of area-weighted normals (half cross products).
    normal: DVec3,
    /// Area-weighted centre.
    center: DVec3,
    /// Area.
    area: f64,
    /// Radius of a ball about `center` holding every corner of the subtree.
    radius: f64,
}

/// A mesh prepared for many winding-number queries.
#[derive(Clone, Debug)]
pub struct WindingIndex {
    tris: Vec<Tri>,
    bvh: Bvh,
    dipoles: Vec<Dipole>,
    /// Every edge is used as often in one direction as in the other: the faces bound a
    /// region and ray crossings count its winding number.
    cycle: bool,
}

/// What a ray from a point meets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Crossings {
    /// The point lies on the surface.
    On,
    /// Signed number of crossings: the winding number.
    Count(i64),
}

/// Ray directions, none along a simple lattice direction, so that rays from points of a grid
/// rarely meet an edge exactly; the next one is tried when one does.
const DIRECTIONS: [[f64; 3]; 8] = [
    [0.823_549_21, 0.374_103_38, 0.426_317_95],
    [-0.291_735_54, 0.861_201_13, 0.416_274_42],
    [0.377_191_81, -0.524_781_17, 0.763_127_06],
    [-0.612_847_33, -0.433_516_39, -0.660_219_77],
    [0.154_823_19, 0.285_116_74, -0.945_910_63],
    [-0.911_375_25, 0.127_390_42, -0.391_203_51],
    [0.538_170_66, -0.799_642_41, -0.266_043_87],
    [-0.080_215_37, -0.971_532_28, 0.222_857_14],
];

impl WindingIndex {
    /// Prepares `mesh`.
    pub fn new(mesh: &TriMesh) -> WindingIndex {
        let tris: Vec<Tri> = (0..mesh.triangles.len()).map(|t| mesh.tri(t)).collect();
        let boxes: Vec<Aabb> = tris.iter().map(tri_aabb).collect();
        let bvh = Bvh::build(&boxes);
        let n = bvh.node_count();
        let mut dipoles = vec![Dipole::default(); n];
        // Children come after parents in heap order, so a reverse sweep sees children first.
        for k in (0..n).rev() {
            let d = if bvh.is_leaf(k) {
                let items = bvh.leaf_items(k);
                let (mut nrm, mut cen, mut area) = (DVec3::ZERO, DVec3::ZERO, 0.0);
                for &i in items {
                    let t = &tris[i as usize];
                    let cr = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]);
                    let ar = cr.length();
                    nrm += cr;
                    cen += ar * (t[0] + t[1] + t[2]) / 3.0;
                    area += ar;
                }
                let center = if area > 0.0 {
                    cen / area
                } else {
                    bvh.node_box(k).center()
                };
                let radius = items
                    .iter()
                    .flat_map(|&i| tris[i as usize])
                    .map(|p| p.distance(center))
                    .fold(0.0, f64::max);
                Dipole {
                    normal: nrm,
                    center,
                    area,
                    radius,
                }
            } else {
                let (a, b) = (dipoles[2 * k + 1], dipoles[2 * k + 2]);
                let area = a.area + b.area;
                let center = if area > 0.0 {
                    (a.center * a.area + b.center * b.area) / area
                } else {
                    bvh.node_box(k).center()
                };
                let radius = (a.center.distance(center) + a.radius)
                    .max(b.center.distance(center) + b.radius);
                Dipole {
                    normal: a.normal + b.normal,
                    center,
                    area,
                    radius,
                }
            };
            dipoles[k] = d;
        }
        let cycle = !tris.is_empty()
            && crate::mesh::edges(mesh)
                .iter()
                .all(|e| 2 * e.forward == e.faces);
        WindingIndex {
            tris,
            bvh,
            dipoles,
            cycle,
        }
    }

    /// The signed crossings of the segment from `q` to a point past the mesh's box in one of
    /// the [`DIRECTIONS`]; `None` when every direction meets an edge or vertex exactly.
    fn crossings(&self, q: DVec3) -> Option<Crossings> {
        let bounds = self.bvh.root_box();
        let reach = (bounds.max - bounds.min).length() + q.distance(bounds.center());
        'direction: for dir in DIRECTIONS {
            let dir = DVec3::from(dir);
            let mut far = q + dir * (2.0 * reach + 1.0);
            while bounds.contains(far) {
                far = q + (far - q) * 2.0;
            }
            let (mut count, mut degenerate, mut on) = (0i64, false, false);
            self.bvh.visit(
                |b| segment_may_meet_box(q, far, b),
                |i| {
                    let [a, b, c] = self.tris[i as usize];
                    let (sq, sf) = (orient3d(a, b, c, q), orient3d(a, b, c, far));
                    if sf == 0.0 {
                        // A zero-area face bounds nothing; any other face in the plane of
                        // the segment's far end needs another direction.
                        if sq == 0.0 && is_degenerate(&[a, b, c]) {
                            return true;
                        }
                        degenerate = true;
                        return false;
                    }
                    if sq == 0.0 {
                        if coplanar_point_in_triangle(q, &[a, b, c]) {
                            on = true;
                            return false;
                        }
                        return true;
                    }
                    if (sq > 0.0) == (sf > 0.0) {
                        return true;
                    }
                    let o = [
                        orient3d(q, far, a, b),
                        orient3d(q, far, b, c),
                        orient3d(q, far, c, a),
                    ];
                    let pos = o.iter().filter(|&&x| x > 0.0).count();
                    let neg = o.iter().filter(|&&x| x < 0.0).count();
                    if pos == 3 || neg == 3 {
                        // Positive means `q` is behind the outward face: the ray leaves.
                        count += if sq > 0.0 { 1 } else { -1 };
                    } else if pos == 0 || neg == 0 {
                        // Through an edge or a vertex.
                        degenerate = true;
                        return false;
                    }
                    true
                },
            );
            if on {
                return Some(Crossings::On);
            }
            if degenerate {
                continue 'direction;
            }
            return Some(Crossings::Count(count));
        }
        None
    }

    /// Winding number at `q`, exact near `q` and approximated by dipoles far from it.
    pub fn winding(&self, q: DVec3) -> f64 {
        if self.bvh.is_empty() {
            return 0.0;
        }
        let mut sum = 0.0;
        let mut stack = [0usize; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let k = stack[top];
            let d = &self.dipoles[k];
            let r = d.center - q;
            let dist = r.length();
            if dist > BETA * d.radius {
                sum += d.normal.dot(r) / (4.0 * PI * dist * dist * dist);
            } else if self.bvh.is_leaf(k) {
                for &i in self.bvh.leaf_items(k) {
                    sum += triangle_winding(q, &self.tris[i as usize]);
                }
            } else {
                stack[top] = 2 * k + 1;
                stack[top + 1] = 2 * k + 2;
                top += 2;
            }
        }
        sum
    }

    /// Winding number at `q` summed over every triangle, with no approximation.
    pub fn winding_exact(&self, q: DVec3) -> f64 {
        self.tris.iter().map(|t| triangle_winding(q, t)).sum()
    }

    /// The winding number as an integer. For a closed, consistently oriented mesh it is the
    /// exact count of ray crossings, and 0 for a point on the surface. Otherwise (or when every
    /// ray direction meets an edge exactly) it is the solid-angle sum rounded: summed over every
    /// face up to `EXACT_FACES` faces, and above that the fast value when within 0.1 of an
    /// integer, the full sum when not.
    pub fn winding_integer(&self, q: DVec3) -> i64 {
        if self.cycle {
            match self.crossings(q) {
                Some(Crossings::Count(w)) => return w,
                Some(Crossings::On) => return 0,
                None => {}
            }
        }
        if self.tris.len() <= EXACT_FACES {
            return self.winding_exact(q).round() as i64;
        }
        let w = self.winding(q);
        if (w - w.round()).abs() < 0.1 {
            return w.round() as i64;
        }
        self.winding_exact(q).round() as i64
    }

    /// Whether `q` has winding number 1 (inside a closed outward surface) and is not on the
    /// surface. Exact for a closed, consistently oriented mesh.
    pub fn inside(&self, q: DVec3) -> bool {
        // A point on the surface counts 0.
        self.winding_integer(q) == 1
    }

    /// Integer winding numbers of many points, in parallel.
    #[cfg(test)]
    pub fn winding_integers(&self, points: &[DVec3]) -> Vec<i64> {
        use rayon::prelude::*;
        points
            .par_iter()
            .map(|&q| self.winding_integer(q))
            .collect()
    }
}

/// Whether the segment `p`-`q` may meet the box: a slab test on the box grown by far more than
/// the rounding of the test, so it never misses (the exact tests decide).
fn segment_may_meet_box(p: DVec3, q: DVec3, b: &Aabb) -> bool {
    let scale = b
        .min
        .abs()
        .max(b.max.abs())
        .max(p.abs())
        .max(q.abs())
        .max_element();
    let pad = DVec3::splat(1e-9 * scale + f64::MIN_POSITIVE);
    let (lo, hi) = (b.min - pad, b.max + pad);
    let d = q - p;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k] == 0.0 {
            if p[k] < lo[k] || p[k] > hi[k] {
                return false;
            }
            continue;
        }
        let (a, c) = ((lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]);
        let (a, c) = if a <= c { (a, c) } else { (c, a) };
        // Widened a little more, for the rounding of the division.
        t0 = t0.max(a - 1e-9 * a.abs());
        t1 = t1.min(c + 1e-9 * c.abs());
        if t0 > t1 {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(n: usize) -> TriMesh {
        // A UV sphere, outward.
        let mut m = TriMesh::default();
        m.positions.push([0.0, 0.0, 1.0]);
        for i in 1..n {
            let th = PI * i as f64 / n as f64;
            for j in 0..2 * n {
                let ph = PI * j as f64 / n as f64;
                m.positions
                    .push([th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()]);
            }
        }
        m.positions.push([0.0, 0.0, -1.0]);
        let ring = |i: usize, j: usize| (1 + (i - 1) * 2 * n + j % (2 * n)) as u32;
        let last = (m.positions.len() - 1) as u32;
        for j in 0..2 * n {
            m.triangles.push([0, ring(1, j), ring(1, j + 1)]);
            m.triangles.push([last, ring(n - 1, j + 1), ring(n - 1, j)]);
        }
        for i in 1..n - 1 {
            for j in 0..2 * n {
                let (a, b, c, d) = (
                    ring(i, j),
                    ring(i, j + 1),
                    ring(i + 1, j),
                    ring(i + 1, j + 1),
                );
                m.triangles.push([a, c, d]);
                m.triangles.push([a, d, b]);
            }
        }
        m
    }

    #[test]
    fn inside_outside_and_agreement_with_exact() {
        let m = sphere(24);
        assert!(m.signed_volume() > 0.0);
        let w = WindingIndex::new(&m);
        for i in 0..200 {
            let f = i as f64;
            let q = DVec3::new((f * 0.37).sin(), (f * 0.71).cos(), (f * 0.13).sin()) * 1.6;
            let exact = w.winding_exact(q);
            let fast = w.winding(q);
            assert!((exact - fast).abs() < 0.02, "{q}: {exact} vs {fast}");
            let r = q.length();
            if r < 0.95 {
                assert_eq!(w.winding_integer(q), 1);
            } else if r > 1.05 {
                assert_eq!(w.winding_integer(q), 0);
            }
        }
    }

    fn flipped(m: &TriMesh) -> TriMesh {
        TriMesh {
            positions: m.positions.clone(),
            triangles: m.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect(),
        }
    }

    fn scaled(m: &TriMesh, s: f64) -> TriMesh {
        TriMesh {
            positions: m.positions.iter().map(|p| p.map(|x| x * s)).collect(),
            triangles: m.triangles.clone(),
        }
    }

    fn concat(a: &TriMesh, b: &TriMesh) -> TriMesh {
        let n = a.positions.len() as u32;
        let mut m = a.clone();
        m.positions.extend_from_slice(&b.positions);
        m.triangles
            .extend(b.triangles.iter().map(|t| t.map(|i| i + n)));
        m
    }

    #[test]
    fn crossings_agree_with_the_solid_angle_sum() {
        // One sphere, two nested spheres (winding 2 in the middle), and a sphere inside an
        // inward one (winding 0 in the middle, -1 between them).
        let s = sphere(16);
        let cases = [
            s.clone(),
            concat(&s, &scaled(&s, 0.5)),
            concat(&flipped(&s), &scaled(&s, 0.5)),
        ];
        for m in &cases {
            let w = WindingIndex::new(m);
            assert!(w.cycle);
            for i in 0..300 {
                let f = i as f64;
                let q = DVec3::new((f * 0.37).sin(), (f * 0.71).cos(), (f * 0.13).sin()) * 1.4;
                let r = q.length();
                // Away from both surfaces the float sum rounds safely.
                if (r - 1.0).abs() < 0.05 || (r - 0.5).abs() < 0.05 {
                    continue;
                }
                let exact = w.winding_exact(q).round() as i64;
                assert_eq!(w.crossings(q), Some(Crossings::Count(exact)), "{q}");
                assert_eq!(w.inside(q), exact == 1);
            }
        }
    }

    #[test]
    fn points_on_the_surface_are_not_inside() {
        let m = sphere(12);
        let w = WindingIndex::new(&m);
        for (k, p) in m.positions.iter().enumerate().step_by(7) {
            assert_eq!(
                w.crossings(DVec3::from(*p)),
                Some(Crossings::On),
                "vertex {k}"
            );
            assert!(!w.inside(DVec3::from(*p)));
        }
    }

    #[test]
    fn open_meshes_fall_back_to_the_solid_angle_sum() {
        let mut m = sphere(12);
        m.triangles.pop();
        let w = WindingIndex::new(&m);
        assert!(!w.cycle);
        assert!(w.inside(DVec3::ZERO));
        assert!(!w.inside(DVec3::splat(3.0)));
    }

    #[test]
    fn large_cages_are_exact_too() {
        // Above EXACT_FACES the crossings still decide.
        let m = sphere(240);
        assert!(m.triangles.len() > EXACT_FACES);
        let w = WindingIndex::new(&m);
        for i in 0..50 {
            let f = i as f64 / 50.0;
            assert!(w.inside(DVec3::new(0.9 * f, -0.3 * f, 0.2)));
            assert!(!w.inside(DVec3::new(1.01 + f, 0.02, -0.3 * f)));
        }
    }
}
