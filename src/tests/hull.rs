//! Tests of `cagegen::hull`: every output is checked against the definition of a convex hull
//! (closed, outward, 2-manifold, genus 0, every input point inside or on every face plane, every
//! vertex an extreme input point), and volumes and vertex sets are compared with two slow,
//! independent references: a floating-point brute force over all triples for sets in general
//! position, and an exact `i64` brute force (supporting planes, 2D hulls of the facets) for integer
//! sets full of coplanar, collinear, cospherical and repeated points. Also: exact symmetries, the
//! documented errors, and the hulls of the shared mesh corpus.

use cagegen::hull::{convex_hull, convex_hull_volume, HullError, MAX_COORDINATE};
use cagegen::TriMesh;
use robust::{orient2d, orient3d, Coord, Coord3D};
use std::collections::{BTreeSet, HashMap, HashSet};
use std::path::PathBuf;

use super::common;
use common::Rng;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// Random directions and shuffles for the tests here.
trait Draws {
    fn direction(&mut self) -> [f64; 3];
    fn shuffle<T>(&mut self, v: &mut [T]);
}

impl Draws for Rng {
    fn direction(&mut self) -> [f64; 3] {
        loop {
            let p = [
                2.0 * self.unit() - 1.0,
                2.0 * self.unit() - 1.0,
                2.0 * self.unit() - 1.0,
            ];
            let r2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
            if r2 > 1e-6 && r2 <= 1.0 {
                let r = r2.sqrt();
                return [p[0] / r, p[1] / r, p[2] / r];
            }
        }
    }

    fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            v.swap(i, self.below(i + 1));
        }
    }
}

fn c3(p: &[f64; 3]) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Exact: positive iff `d` is strictly above the counter-clockwise triangle `a, b, c`.
fn above(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    -orient3d(c3(a), c3(b), c3(c), c3(d))
}

fn key(p: &[f64; 3]) -> [u64; 3] {
    p.map(|c| if c == 0.0 { 0 } else { c.to_bits() })
}

fn signed_volume(m: &TriMesh) -> f64 {
    let o = m.positions[0];
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| {
                let p = m.positions[v as usize];
                [p[0] - o[0], p[1] - o[1], p[2] - o[2]]
            });
            a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0])
        })
        .sum::<f64>()
        / 6.0
}

/// Checks everything that makes `hull` the convex hull of `points`, exactly where it matters:
/// - topology: every vertex used, no degenerate triangle, every directed edge once with its
///   reverse once (closed, consistently oriented), one fan per vertex (2-manifold), V - E + F = 2;
/// - geometry: every input point inside or on every triangle's plane (exact), positive volume;
/// - vertices: distinct, each one an input point bit for bit, each one a true corner (its
///   triangles lie in at least three distinct planes, so it is inside no facet or edge).
///
/// Together these pin the hull down: the mesh bounds a convex body with input points as corners
/// that contains every input point.
fn check_hull(points: &[[f64; 3]], hull: &TriMesh) {
    let nv = hull.positions.len();
    let inputs: HashSet<[u64; 3]> = points.iter().map(key).collect();
    let mut seen = HashSet::new();
    for p in &hull.positions {
        assert!(
            inputs.contains(&key(p)),
            "hull vertex {p:?} is not an input point"
        );
        assert!(seen.insert(key(p)), "hull vertex {p:?} appears twice");
    }
    let mut used = vec![false; nv];
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    for (t, tri) in hull.triangles.iter().enumerate() {
        for &v in tri {
            assert!((v as usize) < nv, "triangle {t} indexes past the vertices");
            used[v as usize] = true;
        }
        let [a, b, c] = tri.map(|v| hull.positions[v as usize]);
        // Collinear iff all three coordinate-plane projections are (exactly) collinear.
        let flat = |i: usize, j: usize| {
            orient2d(
                Coord { x: a[i], y: a[j] },
                Coord { x: b[i], y: b[j] },
                Coord { x: c[i], y: c[j] },
            ) == 0.0
        };
        assert!(
            !(flat(0, 1) && flat(1, 2) && flat(2, 0)),
            "triangle {t} is degenerate"
        );
        for i in 0..3 {
            let e = (tri[i], tri[(i + 1) % 3]);
            assert!(edges.insert(e, t).is_none(), "directed edge {e:?} twice");
        }
    }
    assert!(used.iter().all(|&u| u), "unused hull vertex");
    for &(u, v) in edges.keys() {
        assert!(edges.contains_key(&(v, u)), "edge {u}-{v} has no twin");
    }
    // One fan per vertex: following "next triangle around v" from any triangle visits all.
    let mut around: Vec<Vec<usize>> = vec![Vec::new(); nv];
    for (t, tri) in hull.triangles.iter().enumerate() {
        for &v in tri {
            around[v as usize].push(t);
        }
    }
    for (v, ts) in around.iter().enumerate() {
        let v = v as u32;
        let start = ts[0];
        let mut t = start;
        let mut steps = 0;
        loop {
            let tri = hull.triangles[t];
            let i = tri.iter().position(|&w| w == v).unwrap();
            // Edge v -> next leaves v; its twin next -> v belongs to the next triangle around v.
            let next = tri[(i + 1) % 3];
            t = edges[&(next, v)];
            steps += 1;
            if t == start {
                break;
            }
            assert!(steps <= ts.len(), "vertex {v} is not a single fan");
        }
        assert_eq!(steps, ts.len(), "vertex {v} has several fans");
    }
    let e = edges.len() / 2;
    assert_eq!(
        nv as i64 - e as i64 + hull.triangles.len() as i64,
        2,
        "Euler characteristic"
    );
    assert!(signed_volume(hull) > 0.0, "hull is not outward");
    for tri in &hull.triangles {
        let [a, b, c] = tri.map(|v| hull.positions[v as usize]);
        for (i, q) in points.iter().enumerate() {
            assert!(
                above(&a, &b, &c, q) <= 0.0,
                "input point {i} {q:?} is outside triangle {tri:?}"
            );
        }
    }
    for (v, ts) in around.iter().enumerate() {
        let mut planes: Vec<usize> = Vec::new();
        for &t in ts {
            let tri = hull.triangles[t];
            let coplanar_with = |s: usize| {
                let [a, b, c] = hull.triangles[s].map(|w| hull.positions[w as usize]);
                tri.iter()
                    .all(|&w| above(&a, &b, &c, &hull.positions[w as usize]) == 0.0)
            };
            if !planes.iter().any(|&s| coplanar_with(s)) {
                planes.push(t);
            }
        }
        assert!(
            planes.len() >= 3,
            "hull vertex {v} {:?} is not extreme: its triangles span {} plane(s)",
            hull.positions[v],
            planes.len()
        );
    }
}

fn hull_ok(points: &[[f64; 3]]) -> TriMesh {
    let hull = convex_hull(points).unwrap_or_else(|e| panic!("hull failed: {e}"));
    check_hull(points, &hull);
    hull
}

fn vertex_set(m: &TriMesh) -> BTreeSet<[u64; 3]> {
    m.positions.iter().map(key).collect()
}

// ---------------------------------------------------------------------------------------------
// Reference 1: floating-point brute force, for points in general position
// ---------------------------------------------------------------------------------------------

/// Hull of points in general position (no four coplanar): the triple `(i, j, k)` is a face iff
/// all other points are strictly on one side. Returns (vertex indices, face count, volume).
fn brute_force_general(points: &[[f64; 3]]) -> (BTreeSet<usize>, usize, f64) {
    let n = points.len();
    let mut centre = [0.0; 3];
    for p in points {
        for i in 0..3 {
            centre[i] += p[i] / n as f64;
        }
    }
    let mut verts = BTreeSet::new();
    let mut faces = 0;
    let mut six_v = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let (a, b, c) = (&points[i], &points[j], &points[k]);
                let mut pos = 0;
                let mut neg = 0;
                for (l, q) in points.iter().enumerate() {
                    if l == i || l == j || l == k {
                        continue;
                    }
                    let s = above(a, b, c, q);
                    assert!(s != 0.0, "test input not in general position");
                    if s > 0.0 {
                        pos += 1;
                    } else {
                        neg += 1;
                    }
                }
                if pos == 0 || neg == 0 {
                    faces += 1;
                    verts.extend([i, j, k]);
                    let d = |p: &[f64; 3]| [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
                    let (a, b, c) = (d(a), d(b), d(c));
                    six_v += (a[0] * (b[1] * c[2] - b[2] * c[1])
                        - a[1] * (b[0] * c[2] - b[2] * c[0])
                        + a[2] * (b[0] * c[1] - b[1] * c[0]))
                        .abs();
                }
            }
        }
    }
    (verts, faces, six_v / 6.0)
}

// ---------------------------------------------------------------------------------------------
// Reference 2: exact integer brute force, for degenerate sets
// ---------------------------------------------------------------------------------------------

type P3 = [i64; 3];

fn isub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn icross(a: P3, b: P3) -> P3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn idot(a: P3, b: P3) -> i64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Exact hull of integer points (small coordinates): every distinct supporting plane through
/// three points, the 2D convex hull of the points on it (strict corners only), and the volume as
/// the sum of the cones from an input point over the facets. `None` if the set spans no volume.
/// Returns (corner positions, number of triangles of any triangulation = sum of (corners - 2),
/// volume).
fn brute_force_integer(input: &[P3]) -> Option<(BTreeSet<P3>, usize, f64)> {
    let pts: Vec<P3> = input
        .iter()
        .copied()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let n = pts.len();
    let mut facets: HashMap<Vec<usize>, P3> = HashMap::new();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let nrm = icross(isub(pts[j], pts[i]), isub(pts[k], pts[i]));
                if nrm == [0, 0, 0] {
                    continue;
                }
                let s: Vec<i64> = pts.iter().map(|&q| idot(nrm, isub(q, pts[i]))).collect();
                let outward = if s.iter().all(|&x| x <= 0) {
                    nrm
                } else if s.iter().all(|&x| x >= 0) {
                    nrm.map(|c| -c)
                } else {
                    continue;
                };
                let on: Vec<usize> = (0..n).filter(|&l| s[l] == 0).collect();
                facets.entry(on).or_insert(outward);
            }
        }
    }
    // A full-dimensional set has no supporting plane holding every point.
    if facets.is_empty() || facets.keys().any(|on| on.len() == n) {
        return None;
    }
    let origin = pts[0];
    let mut corners = BTreeSet::new();
    let mut triangles = 0;
    let mut six_v = 0.0;
    for (on, nrm) in &facets {
        let k = (0..3).max_by_key(|&i| nrm[i].abs()).unwrap();
        let (x, y) = ((k + 1) % 3, (k + 2) % 3);
        let mut q: Vec<(i64, i64, usize)> = on.iter().map(|&l| (pts[l][x], pts[l][y], l)).collect();
        q.sort_unstable();
        let turn = |o: &(i64, i64, usize), a: &(i64, i64, usize), b: &(i64, i64, usize)| {
            (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
        };
        // Andrew's monotone chain, popping collinear points so only corners remain.
        let mut hull: Vec<(i64, i64, usize)> = Vec::new();
        for pass in 0..2 {
            let start = hull.len();
            let iter: Box<dyn Iterator<Item = &(i64, i64, usize)>> = if pass == 0 {
                Box::new(q.iter())
            } else {
                Box::new(q.iter().rev())
            };
            for p in iter {
                while hull.len() >= start + 2
                    && turn(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0
                {
                    hull.pop();
                }
                hull.push(*p);
            }
            hull.pop();
        }
        assert!(
            hull.len() >= 3,
            "a facet of a full-dimensional set has 3 corners"
        );
        let mut area2 = 0i64;
        for i in 0..hull.len() {
            let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
            area2 += a.0 * b.1 - a.1 * b.0;
        }
        corners.extend(hull.iter().map(|c| pts[c.2]));
        triangles += hull.len() - 2;
        let h = idot(*nrm, isub(pts[on[0]], origin));
        six_v += (area2.abs() as f64) * (h as f64) / (nrm[k].abs() as f64);
    }
    Some((corners, triangles, six_v / 6.0))
}

fn to_f64(p: &[P3]) -> Vec<[f64; 3]> {
    p.iter().map(|q| q.map(|c| c as f64)).collect()
}

fn check_against_integer_reference(points: &[P3]) {
    let fpts = to_f64(points);
    match brute_force_integer(points) {
        None => assert!(
            matches!(convex_hull(&fpts), Err(HullError::Degenerate { .. })),
            "flat set not reported as degenerate: {points:?}"
        ),
        Some((corners, triangles, volume)) => {
            let hull = hull_ok(&fpts);
            let got: BTreeSet<P3> = hull.positions.iter().map(|p| p.map(|c| c as i64)).collect();
            assert_eq!(got, corners, "corners differ for {points:?}");
            assert_eq!(hull.triangles.len(), triangles);
            let v = convex_hull_volume(&fpts).unwrap();
            assert!(
                (v - volume).abs() <= 1e-12 * volume.max(1.0),
                "volume {v} vs reference {volume} for {points:?}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Known answers
// ---------------------------------------------------------------------------------------------

fn cube_corners() -> Vec<[f64; 3]> {
    (0..8)
        .map(|k| [0, 1, 2].map(|i| ((k >> i) & 1) as f64))
        .collect()
}

#[test]
fn cube_corners_with_interior_points() {
    let mut rng = Rng(1);
    let mut pts = cube_corners();
    // Strictly interior points cannot be corners, whatever the order.
    pts.extend((0..5000).map(|_| [0, 1, 2].map(|_| 0.001 + 0.998 * rng.unit())));
    rng.shuffle(&mut pts);
    let hull = hull_ok(&pts);
    assert_eq!(hull.positions.len(), 8);
    // Six square facets, two triangles each.
    assert_eq!(hull.triangles.len(), 12);
    assert_eq!(vertex_set(&hull), cube_corners().iter().map(key).collect());
    let v = convex_hull_volume(&pts).unwrap();
    assert!((v - 1.0).abs() <= 1e-12, "volume {v}");
}

#[test]
fn cube_corners_repeated_with_points_on_faces_and_edges() {
    let mut rng = Rng(2);
    let mut pts = Vec::new();
    for _ in 0..500 {
        pts.extend(cube_corners());
    }
    // Points exactly on the faces and edges of the unit cube (one or two coordinates 0 or 1).
    for _ in 0..3000 {
        let mut p = [rng.unit(), rng.unit(), rng.unit()];
        let fixed = 1 + rng.below(2);
        for _ in 0..fixed {
            p[rng.below(3)] = rng.below(2) as f64;
        }
        pts.push(p);
    }
    rng.shuffle(&mut pts);
    let hull = hull_ok(&pts);
    assert_eq!(hull.positions.len(), 8);
    assert_eq!(hull.triangles.len(), 12);
    assert!((convex_hull_volume(&pts).unwrap() - 1.0).abs() <= 1e-12);
}

#[test]
fn grid_points_give_the_box() {
    // 11^3 lattice points of [0, 10]^3: every facet and edge is crowded with lattice points.
    let pts: Vec<[f64; 3]> = (0..11 * 11 * 11)
        .map(|k| [(k % 11) as f64, (k / 11 % 11) as f64, (k / 121) as f64])
        .collect();
    let hull = hull_ok(&pts);
    assert_eq!(hull.positions.len(), 8);
    assert_eq!(hull.triangles.len(), 12);
    assert!((convex_hull_volume(&pts).unwrap() - 1000.0).abs() <= 1e-9);
}

#[test]
fn sheared_lattice_gives_a_parallelepiped() {
    // Integer combinations s*e1 + t*e2 + u*e3: facets lie in oblique planes, none of them
    // normal to one of the 26 seed directions.
    let (e1, e2, e3) = ([3i64, 1, 0], [-1i64, 2, 1], [1i64, -1, 4]);
    let det = idot(e1, icross(e2, e3)).abs() as f64;
    let mut pts = Vec::new();
    for s in 0..7 {
        for t in 0..6 {
            for u in 0..5 {
                pts.push([0, 1, 2].map(|i| (s * e1[i] + t * e2[i] + u * e3[i]) as f64));
            }
        }
    }
    let hull = hull_ok(&pts);
    assert_eq!(hull.positions.len(), 8);
    assert_eq!(hull.triangles.len(), 12);
    let v = convex_hull_volume(&pts).unwrap();
    let expected = det * 6.0 * 5.0 * 4.0;
    assert!(
        (v - expected).abs() <= 1e-12 * expected,
        "{v} vs {expected}"
    );
}

#[test]
fn rotated_grids_stay_valid() {
    // A lattice under a rounded rotation: its facets become clouds of points within an ulp of a
    // plane, the hardest case for a floating-point hull. The output must still be the exact hull
    // of the rounded points, whatever the rotation and scale.
    let mut rng = Rng(10);
    for case in 0..12 {
        let (a, b, c) = (
            rng.unit() * std::f64::consts::TAU,
            rng.unit() * std::f64::consts::PI,
            rng.unit() * std::f64::consts::TAU,
        );
        let r = |v: [f64; 3]| {
            let (x, y, z) = (v[0], v[1], v[2]);
            let (x, y) = (x * a.cos() - y * a.sin(), x * a.sin() + y * a.cos());
            let (y, z) = (y * b.cos() - z * b.sin(), y * b.sin() + z * b.cos());
            let (x, y) = (x * c.cos() - y * c.sin(), x * c.sin() + y * c.cos());
            [x, y, z]
        };
        let scale = 10f64.powi(case % 7 - 3);
        let mut pts = Vec::new();
        for i in 0..7 {
            for j in 0..7 {
                for k in 0..7 {
                    pts.push(r([i as f64, j as f64, k as f64]).map(|x| scale * x + 0.5));
                }
            }
        }
        let hull = hull_ok(&pts);
        assert!(hull.positions.len() >= 8, "case {case}");
        let v = convex_hull_volume(&pts).unwrap();
        let cube = 216.0 * scale.powi(3);
        assert!(
            (v - cube).abs() <= 1e-9 * cube,
            "case {case}: {v} vs {cube}"
        );
    }
}

#[test]
fn octahedron_with_points_on_its_faces() {
    let mut rng = Rng(3);
    let mut pts: Vec<[f64; 3]> = vec![
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    // Dyadic barycentric combinations are exact, so these lie exactly on the faces.
    for _ in 0..2000 {
        let a = rng.below(64) as f64 / 64.0;
        let b = rng.below(64) as f64 / 64.0 * (1.0 - a);
        let c = 1.0 - a - b;
        let s = [0, 1, 2].map(|_| if rng.below(2) == 0 { 1.0 } else { -1.0 });
        pts.push([s[0] * a, s[1] * b, s[2] * c]);
    }
    rng.shuffle(&mut pts);
    let hull = hull_ok(&pts);
    assert_eq!(hull.positions.len(), 6);
    assert_eq!(hull.triangles.len(), 8);
    let v = convex_hull_volume(&pts).unwrap();
    assert!((v - 4.0 / 3.0).abs() <= 1e-12, "{v}");
}

#[test]
fn flat_slab_with_a_point_just_above_its_middle() {
    // The 26 seed directions all see only the slab (the apex is extreme along the slab normal
    // (1, 2, 3) alone), so the hull must find the apex without the seed.
    let (e1, e2) = ([2.0, -1.0, 0.0], [3.0, 0.0, -1.0]);
    let eps = 2f64.powi(-20);
    let mut pts = Vec::new();
    for s in -10..=10 {
        for t in -10..=10 {
            let (s, t) = (s as f64, t as f64);
            pts.push([0, 1, 2].map(|i| s * e1[i] + t * e2[i]));
        }
    }
    pts.push([eps, 2.0 * eps, 3.0 * eps]);
    let hull = hull_ok(&pts);
    // Square pyramid: 4 base corners and the apex; base split in two, four sides.
    assert_eq!(hull.positions.len(), 5);
    assert_eq!(hull.triangles.len(), 6);
    // Base area |e1 x e2| * 20 * 20 with e1 x e2 = (1, 2, 3); height eps * |(1, 2, 3)|.
    let expected = 400.0 * 14.0 * eps / 3.0;
    let v = convex_hull_volume(&pts).unwrap();
    assert!((v - expected).abs() <= 1e-9 * expected, "{v} vs {expected}");
}

// ---------------------------------------------------------------------------------------------
// Random sets
// ---------------------------------------------------------------------------------------------

#[test]
fn random_sets_are_valid_hulls() {
    let mut rng = Rng(4);
    let cube: Vec<[f64; 3]> = (0..3000)
        .map(|_| [rng.unit(), rng.unit(), rng.unit()])
        .collect();
    let ball: Vec<[f64; 3]> = (0..3000)
        .map(|_| {
            let d = rng.direction();
            let r = rng.unit().cbrt();
            d.map(|c| c * r)
        })
        .collect();
    let sphere: Vec<[f64; 3]> = (0..2000).map(|_| rng.direction()).collect();
    // A thin needle and a flat pancake: extreme aspect ratios for the filters.
    let needle: Vec<[f64; 3]> = (0..2000)
        .map(|_| [1e3 * rng.unit(), 1e-3 * rng.unit(), 1e-3 * rng.unit()])
        .collect();
    let pancake: Vec<[f64; 3]> = (0..2000)
        .map(|_| [rng.unit() - 0.5, rng.unit() - 0.5, 1e-9 * rng.unit()])
        .collect();
    // Far from the origin: large common offset, small extent.
    let offset: Vec<[f64; 3]> = (0..2000)
        .map(|_| [1e6 + rng.unit(), -3e6 + rng.unit(), 7e5 + rng.unit()])
        .collect();
    for (name, pts) in [
        ("cube", &cube),
        ("ball", &ball),
        ("sphere", &sphere),
        ("needle", &needle),
        ("pancake", &pancake),
        ("offset", &offset),
    ] {
        let hull = hull_ok(pts);
        assert!(hull.positions.len() >= 4, "{name}");
        assert_eq!(hull.triangles.len(), 2 * hull.positions.len() - 4, "{name}");
    }
}

#[test]
fn small_random_sets_match_brute_force() {
    let mut rng = Rng(5);
    for case in 0..300 {
        let n = 4 + (case % 37);
        let pts: Vec<[f64; 3]> = (0..n)
            .map(|_| {
                if case % 2 == 0 {
                    [rng.unit(), rng.unit(), rng.unit()]
                } else {
                    rng.direction()
                }
            })
            .collect();
        let (verts, faces, volume) = brute_force_general(&pts);
        let hull = hull_ok(&pts);
        let expected: BTreeSet<[u64; 3]> = verts.iter().map(|&i| key(&pts[i])).collect();
        assert_eq!(vertex_set(&hull), expected, "case {case}");
        assert_eq!(hull.triangles.len(), faces, "case {case}");
        let v = convex_hull_volume(&pts).unwrap();
        assert!(
            (v - volume).abs() <= 1e-12 * volume,
            "case {case}: {v} vs {volume}"
        );
    }
}

#[test]
fn random_integer_sets_match_exact_reference() {
    // Small integer boxes: many duplicates and exactly coplanar and collinear subsets.
    let mut rng = Rng(6);
    for case in 0..400 {
        let side = 2 + case % 4;
        let n = 4 + rng.below(30);
        let pts: Vec<P3> = (0..n)
            .map(|_| [0, 1, 2].map(|_| rng.below(side) as i64))
            .collect();
        check_against_integer_reference(&pts);
    }
}

#[test]
fn integer_points_on_a_sphere_match_exact_reference() {
    // All lattice points with x^2 + y^2 + z^2 = r^2: cospherical, and with many coplanar
    // quadruples (the lattice symmetries map each facet onto others).
    for r2 in [3, 9, 25, 50, 75, 101] {
        let r = (r2 as f64).sqrt().ceil() as i64;
        let mut pts = Vec::new();
        for x in -r..=r {
            for y in -r..=r {
                for z in -r..=r {
                    if x * x + y * y + z * z == r2 {
                        pts.push([x, y, z]);
                    }
                }
            }
        }
        check_against_integer_reference(&pts);
    }
}

#[test]
fn sphere_volume_approaches_the_ball() {
    // Fibonacci points on the unit sphere; the inscribed polytope's volume deficit shrinks
    // roughly like 1/n.
    let ball = 4.0 / 3.0 * std::f64::consts::PI;
    let mut previous = 0.0;
    for n in [100usize, 1000, 10_000, 100_000] {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let pts: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let z = 1.0 - (2 * i + 1) as f64 / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                [r * phi.cos(), r * phi.sin(), z]
            })
            .collect();
        let v = convex_hull_volume(&pts).unwrap();
        let deficit = (ball - v) / ball;
        assert!(v > previous, "volume must grow with n");
        assert!(deficit > 0.0, "inscribed polytope larger than the ball");
        assert!(
            deficit < 10.0 / n as f64,
            "n = {n}: relative deficit {deficit}"
        );
        previous = v;
        if n <= 1000 {
            // The points are on the sphere only up to rounding, so how many are extreme is not
            // known in advance; the definition of the hull is checked instead.
            hull_ok(&pts);
        }
    }
}

#[test]
fn exact_symmetries_permute_the_hull() {
    // Coordinate permutations, sign flips and power-of-two scalings are exact in floating point,
    // so the hull of the image must be the image of the hull, vertex for vertex.
    let mut rng = Rng(7);
    let sets: Vec<Vec<[f64; 3]>> = vec![
        (0..2000).map(|_| rng.direction()).collect(),
        (0..2000)
            .map(|_| [0, 1, 2].map(|_| (rng.below(5) as f64) * 0.25))
            .collect(),
        (0..2000)
            .map(|_| [rng.unit(), rng.unit(), rng.unit()])
            .collect(),
    ];
    for pts in &sets {
        let base = convex_hull(pts).unwrap();
        let v0 = convex_hull_volume(pts).unwrap();
        for perm in [
            [0, 1, 2],
            [1, 2, 0],
            [2, 0, 1],
            [1, 0, 2],
            [0, 2, 1],
            [2, 1, 0],
        ] {
            for signs in 0..8 {
                let scale = 2f64.powi(signs * 7 - 20);
                let map = |p: &[f64; 3]| {
                    [0, 1, 2].map(|i| {
                        let s = if signs >> i & 1 == 1 { -1.0 } else { 1.0 };
                        s * scale * p[perm[i]]
                    })
                };
                let image: Vec<[f64; 3]> = pts.iter().map(map).collect();
                let hull = convex_hull(&image).unwrap();
                let expected: BTreeSet<[u64; 3]> =
                    base.positions.iter().map(|p| key(&map(p))).collect();
                assert_eq!(vertex_set(&hull), expected);
                assert_eq!(hull.triangles.len(), base.triangles.len());
                let v = convex_hull_volume(&image).unwrap();
                let want = v0 * scale.powi(3);
                assert!((v - want).abs() <= 1e-12 * want);
            }
        }
    }
}

#[test]
fn input_order_does_not_change_the_vertex_set() {
    let mut rng = Rng(8);
    let mut pts: Vec<[f64; 3]> = (0..3000)
        .map(|_| [0, 1, 2].map(|_| (rng.below(9) as f64) - 4.0))
        .collect();
    pts.extend((0..3000).map(|_| rng.direction().map(|c| 4.0 * c)));
    let reference = vertex_set(&hull_ok(&pts));
    for _ in 0..5 {
        rng.shuffle(&mut pts);
        assert_eq!(vertex_set(&convex_hull(&pts).unwrap()), reference);
    }
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

#[test]
fn documented_errors() {
    assert_eq!(convex_hull(&[]), Err(HullError::Empty));
    assert_eq!(convex_hull_volume(&[]), Err(HullError::Empty));
    let three = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    assert_eq!(
        convex_hull(&three),
        Err(HullError::TooFewPoints { count: 3 })
    );
    let mut pts = cube_corners();
    pts[5][1] = f64::NAN;
    pts[6][2] = f64::INFINITY;
    assert_eq!(convex_hull(&pts), Err(HullError::NonFinite { index: 5 }));
    // Non-finite is reported before the count.
    assert_eq!(
        convex_hull(&[[0.0, f64::NEG_INFINITY, 0.0]]),
        Err(HullError::NonFinite { index: 0 })
    );
    let mut pts = cube_corners();
    pts[3][0] = 2.0 * MAX_COORDINATE;
    assert_eq!(convex_hull(&pts), Err(HullError::OutOfRange { index: 3 }));
    let mut pts = cube_corners();
    pts[2][2] = MAX_COORDINATE;
    assert!(convex_hull(&pts).is_ok());
}

#[test]
fn degenerate_sets_are_reported_with_their_dimension() {
    let same = vec![[0.25, -3.0, 7.5]; 1000];
    assert_eq!(
        convex_hull(&same),
        Err(HullError::Degenerate { dimension: 0 })
    );
    // Exactly collinear: integer multiples of an integer direction, plus repeats.
    let line: Vec<[f64; 3]> = (0..1000)
        .map(|i| {
            let t = ((i * 7919) % 301) as f64 - 150.0;
            [3.0 * t + 1.0, -2.0 * t, 5.0 * t - 4.0]
        })
        .collect();
    assert_eq!(
        convex_hull(&line),
        Err(HullError::Degenerate { dimension: 1 })
    );
    // Exactly coplanar in an oblique plane: x + 2y + 3z = 6 with integer points.
    let mut rng = Rng(9);
    let plane: Vec<[f64; 3]> = (0..5000)
        .map(|_| {
            let (s, t) = (rng.below(200) as f64 - 100.0, rng.below(200) as f64 - 100.0);
            [6.0 + 2.0 * s + 3.0 * t, -s, -t]
        })
        .collect();
    assert_eq!(
        convex_hull(&plane),
        Err(HullError::Degenerate { dimension: 2 })
    );
    // Axis-aligned plane.
    let flat: Vec<[f64; 3]> = (0..5000).map(|_| [rng.unit(), rng.unit(), 0.5]).collect();
    assert_eq!(
        convex_hull(&flat),
        Err(HullError::Degenerate { dimension: 2 })
    );
    // Four points: coplanar square, then a proper tetrahedron.
    let square = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    assert_eq!(
        convex_hull(&square),
        Err(HullError::Degenerate { dimension: 2 })
    );
    let tet = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let hull = hull_ok(&tet);
    assert_eq!(hull.triangles.len(), 4);
    assert!((convex_hull_volume(&tet).unwrap() - 1.0 / 6.0).abs() <= 1e-15);
}

#[test]
fn lowest_index_wins_among_duplicates_and_vertices_keep_input_order() {
    let mut pts = vec![[5.0, 5.0, 5.0]; 3];
    pts.extend(cube_corners());
    pts.extend(cube_corners());
    pts.push([0.5, 0.5, 0.5]);
    let hull = convex_hull(&pts).unwrap();
    // The point (5,5,5) and the seven corners other than (1,1,1); compare in input order.
    let mut expected: Vec<[f64; 3]> = vec![[5.0, 5.0, 5.0]];
    expected.extend(cube_corners().into_iter().filter(|c| *c != [1.0, 1.0, 1.0]));
    assert_eq!(hull.positions, expected);
}

// ---------------------------------------------------------------------------------------------
// The shared mesh corpus
// ---------------------------------------------------------------------------------------------

fn meshes_dir() -> PathBuf {
    std::env::var_os("CAGEGEN_MESHES").map_or_else(
        || PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/meshes")),
        PathBuf::from,
    )
}

/// Vertex records (`v x y z`) of an OBJ or OFF file, enough for a hull.
fn read_vertices(path: &std::path::Path) -> Option<Vec<[f64; 3]>> {
    let text = std::fs::read_to_string(path).ok()?;
    let parse = |s: &str| -> Option<[f64; 3]> {
        let mut it = s.split_whitespace().map(|w| w.parse::<f64>());
        Some([it.next()?.ok()?, it.next()?.ok()?, it.next()?.ok()?])
    };
    if path.extension()? == "obj" {
        text.lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(parse)
            .collect()
    } else {
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'));
        let header = lines.next()?;
        let counts = if header == "OFF" {
            lines.next()?
        } else {
            header.strip_prefix("OFF")?
        };
        let nv: usize = counts.split_whitespace().next()?.parse().ok()?;
        lines.take(nv).map(parse).collect()
    }
}

#[test]
fn shared_meshes_have_valid_hulls() {
    let dir = meshes_dir();
    let names = [
        "fandisk.obj",
        "elephant.obj",
        "rocker-arm.obj",
        "Kitten.off",
        "elk.off",
        "bones.off",
        "fertility.off",
    ];
    let mut checked = 0;
    for name in names {
        let Some(pts) = read_vertices(&dir.join(name)) else {
            println!(
                "skipped {name}: not found in {} (set CAGEGEN_MESHES)",
                dir.display()
            );
            continue;
        };
        assert!(pts.len() > 1000, "{name}: read {} vertices", pts.len());
        let hull = hull_ok(&pts);
        assert!(hull.positions.len() < pts.len());
        checked += 1;
    }
    println!("checked {checked} meshes");
}
