//! Tests of `cagegen::coords`: mean value and Green coordinates on closed cages built here (an
//! icosphere, an irregular perturbed sphere, a torus and a box with flat subdivided sides), checked
//! against the maps they must reproduce and against slow independent quadratures of the integrals
//! that define them. Worst errors are printed (`cargo test --release -- --nocapture`).

mod common;
use common::Rng;
use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::PathBuf;

use cagegen::coords::{
    green_stretch_factors, green_weights, mean_value_weights, CoordsError, CoordsOptions,
    GreenWeights, MeanValueWeights, Mismatch, WeightsKind,
};
use cagegen::TriMesh;

// ---------------------------------------------------------------------------------------------
// Small vector helpers and a deterministic random source.

type V = [f64; 3];

fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: V) -> f64 {
    dot(a, a).sqrt()
}
fn mat_vec(m: &[[f64; 3]; 3], v: V) -> V {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// Random rotations for the tests here.
trait Rotations {
    fn rotation(&mut self) -> [[f64; 3]; 3];
}

impl Rotations for Rng {
    fn rotation(&mut self) -> [[f64; 3]; 3] {
        let q = loop {
            let q = [0; 4].map(|_| self.range(-1.0, 1.0));
            let n2: f64 = q.iter().map(|c| c * c).sum();
            if n2 > 0.01 && n2 < 1.0 {
                let n = n2.sqrt();
                break q.map(|c| c / n);
            }
        };
        let [w, x, y, z] = q;
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]
    }
}

// ---------------------------------------------------------------------------------------------
// Cages.

fn signed_volume(m: &TriMesh) -> f64 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            dot(a, cross(b, c)) / 6.0
        })
        .sum()
}

/// Flips every face if the mesh is inside out, so builders need not get orientation right.
fn outward(mut m: TriMesh) -> TriMesh {
    if signed_volume(&m) < 0.0 {
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
    }
    m
}

/// The shared test icosphere (unit sphere, outward) with `level` subdivisions.
fn icosphere(level: usize) -> TriMesh {
    outward(common::icosphere(level as u32, 1.0, [0.0; 3]))
}

/// A star-shaped sphere with random radii, sheared and moved, so nothing is symmetric.
fn perturbed_sphere(level: usize, seed: u64) -> TriMesh {
    let mut m = icosphere(level);
    let mut rng = Rng(seed);
    let shear = [[1.3, 0.2, -0.1], [0.05, 0.8, 0.15], [-0.2, 0.1, 1.1]];
    for p in &mut m.positions {
        let r = 1.0 + rng.range(-0.12, 0.12);
        *p = add(mat_vec(&shear, scale(*p, r)), [0.31, -0.17, 0.52]);
    }
    outward(m)
}

fn torus(n_major: usize, n_minor: usize, big_r: f64, small_r: f64) -> TriMesh {
    let mut pos = Vec::new();
    for i in 0..n_major {
        let u = 2.0 * PI * i as f64 / n_major as f64;
        for j in 0..n_minor {
            let v = 2.0 * PI * j as f64 / n_minor as f64;
            let rr = big_r + small_r * v.cos();
            pos.push([rr * u.cos(), rr * u.sin(), small_r * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % n_major) * n_minor + (j % n_minor)) as u32;
    let mut tris = Vec::new();
    for i in 0..n_major {
        for j in 0..n_minor {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    outward(TriMesh {
        positions: pos,
        triangles: tris,
    })
}

/// An axis-aligned box whose sides are `k x k` grids: many exactly coplanar faces.
fn grid_box(k: i64, size: V) -> TriMesh {
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut pos = Vec::new();
    let mut tris = Vec::new();
    let mut vid = |p: [i64; 3], pos: &mut Vec<V>| -> u32 {
        *index.entry(p).or_insert_with(|| {
            pos.push([0, 1, 2].map(|a| (p[a] as f64 / k as f64 - 0.5) * size[a]));
            (pos.len() - 1) as u32
        })
    };
    for a in 0..3 {
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        for side in [0, k] {
            for i in 0..k {
                for j in 0..k {
                    let corner = |di: i64, dj: i64| {
                        let mut p = [0i64; 3];
                        p[a] = side;
                        p[b] = i + di;
                        p[c] = j + dj;
                        p
                    };
                    let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)]
                        .map(|p| vid(p, &mut pos));
                    if side == k {
                        tris.push([q[0], q[1], q[2]]);
                        tris.push([q[0], q[2], q[3]]);
                    } else {
                        tris.push([q[0], q[2], q[1]]);
                        tris.push([q[0], q[3], q[2]]);
                    }
                }
            }
        }
    }
    TriMesh {
        positions: pos,
        triangles: tris,
    }
}

fn cages() -> Vec<(&'static str, TriMesh)> {
    vec![
        ("icosphere", icosphere(2)),
        ("perturbed sphere", perturbed_sphere(2, 7)),
        ("torus", torus(24, 12, 1.0, 0.4)),
        ("box", grid_box(6, [2.0, 1.4, 2.6])),
    ]
}

fn diagonal(m: &TriMesh) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &m.positions {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    norm(sub(hi, lo))
}

fn bounds(m: &TriMesh) -> (V, V) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &m.positions {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (lo, hi)
}

fn face_normal(m: &TriMesh, f: usize) -> V {
    let [a, b, c] = m.triangles[f].map(|i| m.positions[i as usize]);
    let n = cross(sub(b, a), sub(c, a));
    scale(n, 1.0 / norm(n))
}

/// Generalized winding number, written independently of the library (sum of signed solid
/// angles by the half-angle formula of Van Oosterom and Strackee).
fn winding(m: &TriMesh, x: V) -> f64 {
    let mut total = 0.0;
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| sub(m.positions[i as usize], x));
        let (la, lb, lc) = (norm(a), norm(b), norm(c));
        let num = dot(a, cross(b, c));
        let den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
        total += 2.0 * num.atan2(den);
    }
    total / (4.0 * PI)
}

fn seg_dist(x: V, a: V, b: V) -> f64 {
    let ab = sub(b, a);
    let t = (dot(sub(x, a), ab) / dot(ab, ab)).clamp(0.0, 1.0);
    norm(sub(x, add(a, scale(ab, t))))
}

/// Distance from `x` to triangle `abc`: the plane distance if the projection falls inside,
/// else the nearest edge.
fn tri_dist(x: V, a: V, b: V, c: V) -> f64 {
    let n = cross(sub(b, a), sub(c, a));
    let nn = norm(n);
    let n = scale(n, 1.0 / nn);
    let h = dot(sub(x, a), n);
    let p = sub(x, scale(n, h));
    let inside = [(a, b), (b, c), (c, a)]
        .iter()
        .all(|&(u, v)| dot(cross(sub(v, u), sub(p, u)), n) >= 0.0);
    if inside {
        h.abs()
    } else {
        seg_dist(x, a, b)
            .min(seg_dist(x, b, c))
            .min(seg_dist(x, c, a))
    }
}

fn cage_dist(m: &TriMesh, x: V) -> f64 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            tri_dist(x, a, b, c)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Random points strictly inside `m`, at least `margin` (absolute) from its surface.
fn interior_points(m: &TriMesh, n: usize, margin: f64, rng: &mut Rng) -> Vec<V> {
    let (lo, hi) = bounds(m);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let x = [0, 1, 2].map(|a| rng.range(lo[a], hi[a]));
        if winding(m, x) > 0.5 && (margin == 0.0 || cage_dist(m, x) > margin) {
            out.push(x);
        }
    }
    out
}

/// Points at distance `delta` (absolute) inside from random face points kept away from the
/// face's edges, so they are inside the cage and nearest to that face.
fn near_face_points(m: &TriMesh, n: usize, delta: f64, rng: &mut Rng) -> Vec<V> {
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let f = rng.below(m.triangles.len());
        let p = face_point(m, f, rng);
        let x = sub(p, scale(face_normal(m, f), delta));
        if winding(m, x) > 0.5 {
            out.push(x);
        }
    }
    out
}

/// Points at distance about `delta` (absolute) inside from random edge points (moved against
/// the sum of the two face normals, which points into the cage at convex and reflex edges
/// alike) and from random vertices (against the sum of the incident face normals).
fn near_edge_and_vertex_points(m: &TriMesh, n: usize, delta: f64, rng: &mut Rng) -> Vec<V> {
    let mut edge_normal: HashMap<(u32, u32), V> = HashMap::new();
    let mut vertex_normal = vec![[0.0; 3]; m.positions.len()];
    for (f, t) in m.triangles.iter().enumerate() {
        let nf = face_normal(m, f);
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let e = edge_normal.entry((a.min(b), a.max(b))).or_insert([0.0; 3]);
            *e = add(*e, nf);
            vertex_normal[a as usize] = add(vertex_normal[a as usize], nf);
        }
    }
    let mut edges: Vec<((u32, u32), V)> = edge_normal.into_iter().collect();
    edges.sort_by_key(|e| e.0);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let (p, nrm) = if out.len() % 2 == 0 {
            let ((a, b), nrm) = edges[rng.below(edges.len())];
            let s = rng.range(0.1, 0.9);
            let p = add(
                scale(m.positions[a as usize], 1.0 - s),
                scale(m.positions[b as usize], s),
            );
            (p, nrm)
        } else {
            let v = rng.below(m.positions.len());
            (m.positions[v], vertex_normal[v])
        };
        let x = sub(p, scale(nrm, delta / norm(nrm)));
        if winding(m, x) > 0.5 {
            out.push(x);
        }
    }
    out
}

fn random_bary(rng: &mut Rng) -> [f64; 3] {
    loop {
        let (u, v) = (rng.range(0.05, 0.9), rng.range(0.05, 0.9));
        if u + v < 0.95 {
            return [1.0 - u - v, u, v];
        }
    }
}

fn face_point(m: &TriMesh, f: usize, rng: &mut Rng) -> V {
    let b = random_bary(rng);
    let [p0, p1, p2] = m.triangles[f].map(|i| m.positions[i as usize]);
    add(add(scale(p0, b[0]), scale(p1, b[1])), scale(p2, b[2]))
}

fn combine(w: &[f64], v: &[V]) -> V {
    let mut acc = [0.0; 3];
    for (wi, vi) in w.iter().zip(v) {
        acc = add(acc, scale(*vi, *wi));
    }
    acc
}

/// A random affine map, well away from singular.
fn random_affine(rng: &mut Rng) -> ([[f64; 3]; 3], V) {
    let mut a = [[0.0; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = rng.range(-0.5, 0.5) + if i == j { 1.0 } else { 0.0 };
        }
    }
    (a, [0, 1, 2].map(|_| rng.range(-2.0, 2.0)))
}

// ---------------------------------------------------------------------------------------------
// Slow references: adaptive quadrature of the defining integrals over each face.

/// Gauss-Legendre nodes and weights on [0, 1], by Newton's method on the Legendre polynomial.
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        out.push((0.5 * (1.0 - x), 1.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

/// Integrates `f(ξ, bary(ξ))` (four components) over triangle `abc` for a field singular at
/// `x`: triangles larger than `ratio` times their distance to `x` are split in four, the others
/// get the collapsed (Duffy) tensor Gauss-Legendre rule. `bary` are the barycentric coordinates
/// of `ξ` in the original face.
#[allow(clippy::too_many_arguments)]
fn quad_tri(
    x: V,
    p: [V; 3],
    b: [[f64; 3]; 3],
    ratio: f64,
    gl: &[(f64, f64)],
    f: &dyn Fn(V, [f64; 3]) -> [f64; 4],
    depth: usize,
    acc: &mut [f64; 4],
) {
    let longest = norm(sub(p[1], p[0]))
        .max(norm(sub(p[2], p[1])))
        .max(norm(sub(p[0], p[2])));
    let dist = tri_dist(x, p[0], p[1], p[2]);
    if longest > ratio * dist && depth < 30 {
        let mid = |i: usize, j: usize| (scale(add(p[i], p[j]), 0.5), scale(add(b[i], b[j]), 0.5));
        let (m01, b01) = mid(0, 1);
        let (m12, b12) = mid(1, 2);
        let (m20, b20) = mid(2, 0);
        for (q, bq) in [
            ([p[0], m01, m20], [b[0], b01, b20]),
            ([m01, p[1], m12], [b01, b[1], b12]),
            ([m20, m12, p[2]], [b20, b12, b[2]]),
            ([m01, m12, m20], [b01, b12, b20]),
        ] {
            quad_tri(x, q, bq, ratio, gl, f, depth + 1, acc);
        }
        return;
    }
    let twice_area = norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
    for &(s, ws) in gl {
        for &(t, wt) in gl {
            // ξ = p0 + s (p1 - p0) + s t (p2 - p1), Jacobian 2 area s.
            let xi = add(
                p[0],
                add(scale(sub(p[1], p[0]), s), scale(sub(p[2], p[1]), s * t)),
            );
            let bb = add(
                b[0],
                add(scale(sub(b[1], b[0]), s), scale(sub(b[2], b[1]), s * t)),
            );
            let w = ws * wt * s * twice_area;
            let v = f(xi, bb);
            for k in 0..4 {
                acc[k] += w * v[k];
            }
        }
    }
}

const UNIT_BARY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Green coordinates by quadrature: `phi_i = Σ_t ∫_t Γ_i ∂G/∂n` with `∂G/∂n(ξ, x) = n.(ξ-x) /
/// (4π|ξ-x|³)`, and `psi_t = -∫_t G = ∫_t 1/(4π|ξ-x|)`.
fn green_by_quadrature(m: &TriMesh, x: V, ratio: f64, gl: &[(f64, f64)]) -> (Vec<f64>, Vec<f64>) {
    let mut phi = vec![0.0; m.positions.len()];
    let mut psi = vec![0.0; m.triangles.len()];
    for (fi, t) in m.triangles.iter().enumerate() {
        let p = t.map(|i| m.positions[i as usize]);
        let n = face_normal(m, fi);
        let f = |xi: V, b: [f64; 3]| {
            let d = sub(xi, x);
            let r = norm(d);
            let dgdn = dot(n, d) / (4.0 * PI * r * r * r);
            [b[0] * dgdn, b[1] * dgdn, b[2] * dgdn, 1.0 / (4.0 * PI * r)]
        };
        let mut acc = [0.0; 4];
        quad_tri(x, p, UNIT_BARY, ratio, gl, &f, 0, &mut acc);
        for k in 0..3 {
            phi[t[k] as usize] += acc[k];
        }
        psi[fi] = acc[3];
    }
    (phi, psi)
}

/// Mean value coordinates by quadrature: `w_i = ∫_{S²} Γ_i(p(u)) / |p(u) - x| du`, written over
/// the faces with `du = n.(ξ-x) / |ξ-x|³ dσ`, then normalized.
fn mvc_by_quadrature(m: &TriMesh, x: V, ratio: f64, gl: &[(f64, f64)]) -> Vec<f64> {
    let mut w = vec![0.0; m.positions.len()];
    for (fi, t) in m.triangles.iter().enumerate() {
        let p = t.map(|i| m.positions[i as usize]);
        let n = face_normal(m, fi);
        let f = |xi: V, b: [f64; 3]| {
            let d = sub(xi, x);
            let r2 = dot(d, d);
            let k = dot(n, d) / (r2 * r2);
            [b[0] * k, b[1] * k, b[2] * k, 0.0]
        };
        let mut acc = [0.0; 4];
        quad_tri(x, p, UNIT_BARY, ratio, gl, &f, 0, &mut acc);
        for k in 0..3 {
            w[t[k] as usize] += acc[k];
        }
    }
    let total: f64 = w.iter().sum();
    w.iter().map(|v| v / total).collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------------
// Mean value coordinates.

/// Checks partition of unity, linear precision and reproduction of a random affine map for
/// every point; returns the worst reproduction error relative to the diagonal.
fn check_mvc_affine(m: &TriMesh, points: &[V], opts: &CoordsOptions, rng: &mut Rng) -> f64 {
    let diag = diagonal(m);
    let w = mean_value_weights(m, points, opts).expect("mean value weights");
    assert_eq!(w.n_points(), points.len());
    assert_eq!(w.n_vertices(), m.positions.len());
    let (a, b) = random_affine(rng);
    let moved: Vec<V> = m
        .positions
        .iter()
        .map(|&p| add(mat_vec(&a, p), b))
        .collect();
    let out = w.apply(&moved).expect("apply");
    let mut worst: f64 = 0.0;
    for (k, x) in points.iter().enumerate() {
        let row = w.row(k).expect("row");
        let sum: f64 = row.iter().sum();
        assert!(
            (sum - 1.0).abs() < 1e-13,
            "weights of point {k} sum to {sum}"
        );
        let lin = norm(sub(combine(row, &m.positions), *x)) / diag;
        let aff = norm(sub(out[k], add(mat_vec(&a, *x), b))) / diag;
        worst = worst.max(lin).max(aff);
        assert!(
            lin < 1e-10 && aff < 1e-10,
            "point {k} {x:?}: linear {lin:e}, affine {aff:e}"
        );
    }
    worst
}

#[test]
fn mvc_reproduce_affine_maps_at_random_interior_points() {
    let mut rng = Rng(1);
    for (name, m) in cages() {
        let points = interior_points(&m, 1000, 0.0, &mut rng);
        let worst = check_mvc_affine(&m, &points, &CoordsOptions::DEFAULT, &mut rng);
        eprintln!("mvc random interior, {name}: worst affine error {worst:.2e} x diagonal");
    }
}

#[test]
fn mvc_reproduce_affine_maps_near_and_on_the_cage() {
    let mut rng = Rng(2);
    for (name, m) in cages() {
        let diag = diagonal(&m);
        for rel in [1e-6, 1e-9, 1e-11] {
            let points = near_face_points(&m, 300, rel * diag, &mut rng);
            let worst = check_mvc_affine(&m, &points, &CoordsOptions::DEFAULT, &mut rng);
            eprintln!("mvc {rel:e} x diagonal inside a face, {name}: worst {worst:.2e}");
            let points = near_edge_and_vertex_points(&m, 300, rel * diag, &mut rng);
            let worst = check_mvc_affine(&m, &points, &CoordsOptions::DEFAULT, &mut rng);
            eprintln!(
                "mvc {rel:e} x diagonal inside from edges and vertices, {name}: worst {worst:.2e}"
            );
        }
        // Exactly on faces, on edges and at vertices (up to the rounding of the combination).
        let mut points = Vec::new();
        for _ in 0..200 {
            points.push(face_point(&m, rng.below(m.triangles.len()), &mut rng));
            let t = m.triangles[rng.below(m.triangles.len())];
            let s = rng.unit();
            let (a, b) = (m.positions[t[0] as usize], m.positions[t[1] as usize]);
            points.push(add(scale(a, 1.0 - s), scale(b, s)));
            points.push(m.positions[rng.below(m.positions.len())]);
        }
        let worst = check_mvc_affine(&m, &points, &CoordsOptions::DEFAULT, &mut rng);
        eprintln!("mvc on faces, edges, vertices, {name}: worst {worst:.2e}");
    }
}

#[test]
fn mvc_on_the_cage_are_barycentric_coordinates() {
    let mut rng = Rng(3);
    let m = perturbed_sphere(1, 11);
    for _ in 0..100 {
        let f = rng.below(m.triangles.len());
        let bary = random_bary(&mut rng);
        let [p0, p1, p2] = m.triangles[f].map(|i| m.positions[i as usize]);
        let x = add(
            add(scale(p0, bary[0]), scale(p1, bary[1])),
            scale(p2, bary[2]),
        );
        let w = mean_value_weights(&m, &[x], &CoordsOptions::DEFAULT).expect("weights");
        let row = w.row(0).expect("row");
        let mut expect = vec![0.0; m.positions.len()];
        for k in 0..3 {
            expect[m.triangles[f][k] as usize] = bary[k];
        }
        assert!(max_abs_diff(row, &expect) < 1e-12, "face {f}");
    }
    // On an edge: linear interpolation of its two ends.
    for _ in 0..50 {
        let t = m.triangles[rng.below(m.triangles.len())];
        let sv = rng.range(0.05, 0.95);
        let (a, b) = (t[0] as usize, t[1] as usize);
        let x = add(scale(m.positions[a], 1.0 - sv), scale(m.positions[b], sv));
        let w = mean_value_weights(&m, &[x], &CoordsOptions::DEFAULT).expect("weights");
        let mut expect = vec![0.0; m.positions.len()];
        expect[a] = 1.0 - sv;
        expect[b] = sv;
        assert!(max_abs_diff(w.row(0).expect("row"), &expect) < 1e-12);
    }
    // At a vertex: that vertex's indicator.
    let w = mean_value_weights(&m, &[m.positions[5]], &CoordsOptions::DEFAULT).expect("weights");
    let row = w.row(0).expect("row");
    assert_eq!(row[5], 1.0);
    assert_eq!(row.iter().filter(|&&v| v != 0.0).count(), 1);
}

/// The closed form against quadrature, at random interior points and at points close to the
/// plane of a face but off it (where the per-face formula has a 0/0 and the paper skips the
/// face); the reference is the integral definition, independent of the paper's formulas.
#[test]
fn mvc_match_quadrature_of_the_integral_definition() {
    let mut rng = Rng(4);
    let gl = gauss_legendre(10);
    let mut worst_all: f64 = 0.0;
    for (name, m) in cages() {
        let diag = diagonal(&m);
        let mut points = interior_points(&m, 4, 0.05 * diag, &mut rng);
        points.extend(near_face_points(&m, 1, 1e-2 * diag, &mut rng));
        points.extend(near_face_points(&m, 1, 1e-3 * diag, &mut rng));
        // Points near the plane of a face, off it, inside and away from the cage.
        let mut tries = 0;
        let mut planar = 0;
        while planar < 3 && tries < 20000 {
            tries += 1;
            let f = rng.below(m.triangles.len());
            let n = face_normal(&m, f);
            let c = face_point(&m, f, &mut rng);
            let dir = [0, 1, 2].map(|_| rng.range(-1.0, 1.0));
            let inplane = sub(dir, scale(n, dot(dir, n)));
            let x = add(
                c,
                scale(inplane, rng.range(0.2, 0.6) * diag / norm(inplane)),
            );
            if winding(&m, x) > 0.5 && cage_dist(&m, x) > 0.05 * diag {
                // Offsets on both sides of the switch between the two off-face forms (at a plane
                // distance of 1e-2 of the distance to the edge lines).
                for off in [0.0, 1e-12, 1e-9, 1e-6, 1e-3, 3e-3, 1e-2, 3e-2] {
                    points.push(add(x, scale(n, off * diag)));
                }
                planar += 1;
            }
        }
        let w = mean_value_weights(&m, &points, &CoordsOptions::DEFAULT).expect("weights");
        let mut worst: f64 = 0.0;
        let mut quad_err: f64 = 0.0;
        for (k, x) in points.iter().enumerate() {
            let fine = mvc_by_quadrature(&m, *x, 0.25, &gl);
            let coarse = mvc_by_quadrature(&m, *x, 0.5, &gl);
            quad_err = quad_err.max(max_abs_diff(&fine, &coarse));
            let e = max_abs_diff(w.row(k).expect("row"), &fine);
            worst = worst.max(e);
        }
        eprintln!(
            "mvc vs quadrature, {name} ({} points, {planar} near face planes): max |dw| {worst:.2e}, quadrature self-difference {quad_err:.2e}",
            points.len()
        );
        assert!(quad_err < 1e-13, "quadrature not converged: {quad_err:e}");
        worst_all = worst_all.max(worst);
        assert!(worst < 1e-13, "{name}: {worst:e}");
    }
    eprintln!("mvc vs quadrature: worst {worst_all:.2e}");
}

#[test]
fn mvc_outside_points_are_errors_unless_allowed() {
    let mut rng = Rng(5);
    let m = torus(16, 8, 1.0, 0.35);
    let inside = interior_points(&m, 3, 0.0, &mut rng);
    // The centre of the hole and a far point are outside.
    let mut points = inside.clone();
    points.insert(2, [0.0, 0.0, 0.0]);
    points.push([5.0, 1.0, -2.0]);
    let err = mean_value_weights(&m, &points, &CoordsOptions::DEFAULT).unwrap_err();
    assert_eq!(err, CoordsError::PointOutside { index: 2 });
    // Allowed, they still reproduce affine maps (the weights are then partly negative).
    let opts = CoordsOptions::DEFAULT.with_allow_outside(true);
    let worst = check_mvc_affine(&m, &points, &opts, &mut rng);
    eprintln!("mvc outside points allowed: worst affine error {worst:.2e}");
    let w = mean_value_weights(&m, &points, &opts).expect("weights");
    assert!(w.row(2).expect("row").iter().any(|&v| v < 0.0));
    // A non-finite point is named.
    let err = mean_value_weights(&m, &[inside[0], [f64::NAN, 0.0, 0.0]], &opts).unwrap_err();
    assert_eq!(err, CoordsError::NonFinitePoint { index: 1 });
}

#[test]
fn mvc_deformed_cage_of_another_size_is_a_mismatch() {
    let mut rng = Rng(6);
    let m = icosphere(1);
    let points = interior_points(&m, 5, 0.0, &mut rng);
    let w = mean_value_weights(&m, &points, &CoordsOptions::DEFAULT).expect("weights");
    let mut moved = m.positions.clone();
    moved.pop();
    assert_eq!(
        w.apply(&moved).unwrap_err(),
        CoordsError::ConnectivityMismatch {
            mismatch: Mismatch::VertexCount {
                expected: m.positions.len(),
                found: m.positions.len() - 1
            }
        }
    );
    let mut moved = m.positions.clone();
    moved[3][1] = f64::INFINITY;
    assert_eq!(
        w.apply(&moved).unwrap_err(),
        CoordsError::NonFiniteDeformedVertex { vertex: 3 }
    );
}

// ---------------------------------------------------------------------------------------------
// Green coordinates.

/// Checks `Σ phi = 1`, `Σ phi_i v_i + Σ psi_j n_j = x`, and the reproduction of a random
/// similarity through `apply`; returns the worst error relative to the (scaled) diagonal.
fn check_green(m: &TriMesh, points: &[V], rng: &mut Rng) -> (f64, f64) {
    let diag = diagonal(m);
    let g = green_weights(m, points, &CoordsOptions::DEFAULT).expect("green weights");
    assert_eq!(
        (g.n_points(), g.n_vertices(), g.n_faces()),
        (points.len(), m.positions.len(), m.triangles.len())
    );
    let normals: Vec<V> = (0..m.triangles.len()).map(|f| face_normal(m, f)).collect();
    let rot = rng.rotation();
    let sigma = rng.range(0.5, 2.0);
    let shift = [0, 1, 2].map(|_| rng.range(-3.0, 3.0));
    let sim = |p: V| add(scale(mat_vec(&rot, p), sigma), shift);
    let moved = TriMesh {
        positions: m.positions.iter().map(|&p| sim(p)).collect(),
        triangles: m.triangles.clone(),
    };
    let out = g.apply(&moved).expect("apply");
    let (mut worst_sum, mut worst_map): (f64, f64) = (0.0, 0.0);
    for (k, x) in points.iter().enumerate() {
        let phi = g.phi_row(k).expect("phi");
        let psi = g.psi_row(k).expect("psi");
        let sum: f64 = phi.iter().sum();
        let id = add(combine(phi, &m.positions), combine(psi, &normals));
        let e_id = norm(sub(id, *x)) / diag;
        let e_sim = norm(sub(out[k], sim(*x))) / (sigma * diag);
        worst_sum = worst_sum.max((sum - 1.0).abs());
        worst_map = worst_map.max(e_id).max(e_sim);
        assert!((sum - 1.0).abs() < 1e-10, "point {k}: phi sums to {sum}");
        assert!(
            e_id < 1e-10 && e_sim < 1e-10,
            "point {k} {x:?}: identity {e_id:e}, similarity {e_sim:e}"
        );
    }
    (worst_sum, worst_map)
}

#[test]
fn green_reproduce_identity_and_similarities_at_random_interior_points() {
    let mut rng = Rng(11);
    for (name, m) in cages() {
        let points = interior_points(&m, 1000, 0.0, &mut rng);
        let (s, e) = check_green(&m, &points, &mut rng);
        eprintln!("green random interior, {name}: |sum phi - 1| <= {s:.2e}, map error <= {e:.2e} x diagonal");
    }
}

#[test]
fn green_reproduce_identity_and_similarities_near_the_cage() {
    let mut rng = Rng(12);
    for (name, m) in cages() {
        let diag = diagonal(&m);
        for rel in [1e-6, 1e-9, 1e-11] {
            let points = near_face_points(&m, 300, rel * diag, &mut rng);
            let (s, e) = check_green(&m, &points, &mut rng);
            eprintln!("green {rel:e} x diagonal inside a face, {name}: |sum phi - 1| <= {s:.2e}, map error <= {e:.2e}");
            let points = near_edge_and_vertex_points(&m, 300, rel * diag, &mut rng);
            let (s, e) = check_green(&m, &points, &mut rng);
            eprintln!("green {rel:e} x diagonal inside from edges and vertices, {name}: |sum phi - 1| <= {s:.2e}, map error <= {e:.2e}");
        }
    }
}

#[test]
fn green_match_quadrature_of_the_boundary_integrals() {
    let mut rng = Rng(13);
    let gl = gauss_legendre(10);
    let mut worst_all: f64 = 0.0;
    for (name, m) in cages() {
        let diag = diagonal(&m);
        let mut points = interior_points(&m, 4, 0.05 * diag, &mut rng);
        points.extend(near_face_points(&m, 1, 1e-2 * diag, &mut rng));
        points.extend(near_face_points(&m, 1, 1e-3 * diag, &mut rng));
        let g = green_weights(&m, &points, &CoordsOptions::DEFAULT).expect("green weights");
        let (mut worst, mut quad_err): (f64, f64) = (0.0, 0.0);
        for (k, x) in points.iter().enumerate() {
            let (phi, psi) = green_by_quadrature(&m, *x, 0.25, &gl);
            let (phi_c, psi_c) = green_by_quadrature(&m, *x, 0.5, &gl);
            quad_err = quad_err
                .max(max_abs_diff(&phi, &phi_c))
                .max(max_abs_diff(&psi, &psi_c));
            worst = worst
                .max(max_abs_diff(g.phi_row(k).expect("phi"), &phi))
                .max(max_abs_diff(g.psi_row(k).expect("psi"), &psi));
        }
        eprintln!("green vs quadrature, {name}: max |d phi|, |d psi| {worst:.2e}, quadrature self-difference {quad_err:.2e}");
        assert!(quad_err < 1e-13, "quadrature not converged: {quad_err:e}");
        assert!(worst < 1e-13, "{name}: {worst:e}");
        worst_all = worst_all.max(worst);
    }
    eprintln!("green vs quadrature: worst {worst_all:.2e}");
}

/// The stretch factor formula against the RMS of the singular values of the map between the
/// faces, computed from a 2x2 matrix in orthonormal frames of the two faces.
#[test]
fn green_stretch_factors_are_rms_singular_values() {
    let mut rng = Rng(14);
    let m = perturbed_sphere(1, 3);
    let (a, b) = random_affine(&mut rng);
    let moved = TriMesh {
        positions: m
            .positions
            .iter()
            .map(|&p| {
                let q = add(mat_vec(&a, p), b);
                add(q, [0, 1, 2].map(|_| rng.range(-0.05, 0.05)))
            })
            .collect(),
        triangles: m.triangles.clone(),
    };
    let s = green_stretch_factors(&m, &moved).expect("stretch");
    for (f, t) in m.triangles.iter().enumerate() {
        let frame = |mesh: &TriMesh| {
            let [p0, p1, p2] = t.map(|i| mesh.positions[i as usize]);
            let (u, v) = (sub(p1, p0), sub(p2, p0));
            let e1 = scale(u, 1.0 / norm(u));
            let n = cross(u, v);
            let e2 = cross(scale(n, 1.0 / norm(n)), e1);
            // Columns: u and v in the face's own frame.
            [[dot(u, e1), dot(v, e1)], [dot(u, e2), dot(v, e2)]]
        };
        let r = frame(&m);
        let d = frame(&moved);
        // T = D R^-1 maps the rest edge vectors to the deformed ones (in local frames).
        let det = r[0][0] * r[1][1] - r[0][1] * r[1][0];
        let inv = [
            [r[1][1] / det, -r[0][1] / det],
            [-r[1][0] / det, r[0][0] / det],
        ];
        let mut tm = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                tm[i][j] = d[i][0] * inv[0][j] + d[i][1] * inv[1][j];
            }
        }
        // Singular values of a 2x2 matrix from its invariants.
        let fro2 = tm.iter().flatten().map(|x| x * x).sum::<f64>();
        let dt = tm[0][0] * tm[1][1] - tm[0][1] * tm[1][0];
        let disc = (fro2 * fro2 - 4.0 * dt * dt).max(0.0).sqrt();
        let (s1, s2) = (
            ((fro2 + disc) / 2.0).sqrt(),
            ((fro2 - disc) / 2.0).max(0.0).sqrt(),
        );
        let expect = ((s1 * s1 + s2 * s2) / 2.0).sqrt();
        assert!(
            (s[f] - expect).abs() < 1e-12 * expect,
            "face {f}: {} vs {expect}",
            s[f]
        );
    }
    // A similarity stretches every face by its scale.
    let rot = rng.rotation();
    let sim = TriMesh {
        positions: m
            .positions
            .iter()
            .map(|&p| scale(mat_vec(&rot, p), 1.7))
            .collect(),
        triangles: m.triangles.clone(),
    };
    for v in green_stretch_factors(&m, &sim).expect("stretch") {
        assert!((v - 1.7).abs() < 1e-13);
    }
}

#[test]
fn green_points_outside_or_on_the_cage_are_errors() {
    let mut rng = Rng(15);
    let m = torus(16, 8, 1.0, 0.35);
    let mut points = interior_points(&m, 3, 0.0, &mut rng);
    points.push([0.0, 0.0, 0.0]);
    let opts = CoordsOptions::DEFAULT.with_allow_outside(true);
    assert_eq!(
        green_weights(&m, &points, &opts).unwrap_err(),
        CoordsError::PointOutside { index: 3 }
    );
    let on_face = face_point(&m, 7, &mut rng);
    assert_eq!(
        green_weights(&m, &[points[0], on_face], &opts).unwrap_err(),
        CoordsError::PointOnCage { index: 1 }
    );
    assert_eq!(
        green_weights(&m, &[m.positions[4]], &opts).unwrap_err(),
        CoordsError::PointOnCage { index: 0 }
    );
}

#[test]
fn green_deformed_cage_with_other_connectivity_is_a_mismatch() {
    let mut rng = Rng(16);
    let m = icosphere(1);
    let points = interior_points(&m, 4, 0.0, &mut rng);
    let g = green_weights(&m, &points, &CoordsOptions::DEFAULT).expect("weights");
    let mut other = m.clone();
    other.triangles.swap(0, 1);
    assert_eq!(
        g.apply(&other).unwrap_err(),
        CoordsError::ConnectivityMismatch {
            mismatch: Mismatch::Face { face: 0 }
        }
    );
    let mut other = m.clone();
    other.triangles.pop();
    assert!(matches!(
        g.apply(&other).unwrap_err(),
        CoordsError::ConnectivityMismatch {
            mismatch: Mismatch::FaceCount { .. }
        }
    ));
    let mut other = m.clone();
    other.positions.push([0.0; 3]);
    assert!(matches!(
        g.apply(&other).unwrap_err(),
        CoordsError::ConnectivityMismatch {
            mismatch: Mismatch::VertexCount { .. }
        }
    ));
    // A deformed face collapsed to a point has no normal.
    let mut other = m.clone();
    let t = other.triangles[5];
    let p = other.positions[t[0] as usize];
    other.positions[t[1] as usize] = p;
    other.positions[t[2] as usize] = p;
    assert!(matches!(
        g.apply(&other).unwrap_err(),
        CoordsError::DegenerateFace { .. } | CoordsError::DegenerateDeformedFace { .. }
    ));
}

/// Moving cage and points by a similarity leaves mean value coordinates and `phi` unchanged and
/// scales `psi` by the scale, at scales far from 1 too (a precision check: nothing in the
/// formulas may depend on absolute lengths or positions).
#[test]
fn coordinates_are_invariant_under_similarities() {
    let mut rng = Rng(17);
    let m = perturbed_sphere(1, 9);
    let mut points = interior_points(&m, 50, 0.0, &mut rng);
    points.extend(near_face_points(&m, 20, 1e-9 * diagonal(&m), &mut rng));
    let opts = CoordsOptions::DEFAULT;
    let w = mean_value_weights(&m, &points, &opts).expect("mvc");
    let g = green_weights(&m, &points, &opts).expect("green");
    for sigma in [1e-3, 0.7, 1e3] {
        let rot = rng.rotation();
        let shift = [0, 1, 2].map(|_| rng.range(-5.0, 5.0) * sigma);
        let sim = |p: V| add(scale(mat_vec(&rot, p), sigma), shift);
        let m2 = TriMesh {
            positions: m.positions.iter().map(|&p| sim(p)).collect(),
            triangles: m.triangles.clone(),
        };
        let p2: Vec<V> = points.iter().map(|&p| sim(p)).collect();
        let w2 = mean_value_weights(&m2, &p2, &opts).expect("mvc");
        let g2 = green_weights(&m2, &p2, &opts).expect("green");
        let e_w = max_abs_diff(w.weights(), w2.weights());
        let e_phi = max_abs_diff(g.phi(), g2.phi());
        let psi2: Vec<f64> = g2.psi().iter().map(|v| v / sigma).collect();
        let e_psi = max_abs_diff(g.psi(), &psi2);
        eprintln!(
            "similarity of scale {sigma:e}: mvc {e_w:.2e}, phi {e_phi:.2e}, psi/scale {e_psi:.2e}"
        );
        assert!(e_w < 1e-11 && e_phi < 1e-11 && e_psi < 1e-11);
    }
}

// ---------------------------------------------------------------------------------------------
// Cage validation, determinism, files.

#[test]
fn bad_cages_are_named_errors() {
    let m = icosphere(0);
    let x = [[0.0, 0.0, 0.0]];
    let opts = CoordsOptions::DEFAULT;
    let mut open = m.clone();
    open.triangles.pop();
    assert!(matches!(
        mean_value_weights(&open, &x, &opts).unwrap_err(),
        CoordsError::NotClosed { .. }
    ));
    let mut inward = m.clone();
    for t in &mut inward.triangles {
        t.swap(1, 2);
    }
    assert!(matches!(
        green_weights(&inward, &x, &opts).unwrap_err(),
        CoordsError::NotOutward { .. }
    ));
    let mut bad = m.clone();
    bad.triangles[3][1] = 99;
    assert_eq!(
        mean_value_weights(&bad, &x, &opts).unwrap_err(),
        CoordsError::IndexOutOfRange {
            face: 3,
            vertex: 99,
            vertex_count: 12
        }
    );
    // Face 0 squashed flat: move its first corner onto the middle of the opposite edge.
    let mut flat = m.clone();
    let t = flat.triangles[0];
    let (b, c) = (flat.positions[t[1] as usize], flat.positions[t[2] as usize]);
    flat.positions[t[0] as usize] = scale(add(b, c), 0.5);
    assert_eq!(
        mean_value_weights(&flat, &x, &opts).unwrap_err(),
        CoordsError::DegenerateFace { face: 0 }
    );
    let mut nan = m.clone();
    nan.positions[2][0] = f64::NAN;
    assert_eq!(
        green_weights(&nan, &x, &opts).unwrap_err(),
        CoordsError::NonFiniteVertex { vertex: 2 }
    );
    assert_eq!(
        mean_value_weights(&TriMesh::default(), &x, &opts).unwrap_err(),
        CoordsError::EmptyCage
    );
    assert!(matches!(
        mean_value_weights(&m, &x, &opts.with_on_cage_tolerance(-1.0)).unwrap_err(),
        CoordsError::BadOption { .. }
    ));
}

#[test]
fn degenerate_face_is_named() {
    // Flatten a face none of whose corners an earlier face uses, so it is the first degenerate
    // face: its first corner moves onto the middle of its opposite edge.
    let mut m = grid_box(2, [1.0, 1.0, 1.0]);
    let f = (1..m.triangles.len())
        .find(|&f| {
            let v = m.triangles[f][0];
            m.triangles[..f].iter().all(|s| !s.contains(&v))
        })
        .expect("some face has a corner no earlier face uses");
    assert!(f > 0);
    let t = m.triangles[f];
    let (b, c) = (m.positions[t[1] as usize], m.positions[t[2] as usize]);
    m.positions[t[0] as usize] = scale(add(b, c), 0.5);
    let err = mean_value_weights(&m, &[[0.0; 3]], &CoordsOptions::DEFAULT).unwrap_err();
    assert_eq!(err, CoordsError::DegenerateFace { face: f });
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let mut rng = Rng(21);
    let m = perturbed_sphere(1, 5);
    let points = interior_points(&m, 200, 0.0, &mut rng);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool");
    let opts = CoordsOptions::DEFAULT;
    let (w1, g1) = one.install(|| {
        (
            mean_value_weights(&m, &points, &opts).expect("mvc"),
            green_weights(&m, &points, &opts).expect("green"),
        )
    });
    let (w2, g2) = two.install(|| {
        (
            mean_value_weights(&m, &points, &opts).expect("mvc"),
            green_weights(&m, &points, &opts).expect("green"),
        )
    });
    assert!(w1
        .weights()
        .iter()
        .zip(w2.weights())
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(g1
        .phi()
        .iter()
        .zip(g2.phi())
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(g1
        .psi()
        .iter()
        .zip(g2.psi())
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

fn temp_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cagegen-coords-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The header text of an .npy file and the offset of its data, read by the spec (NEP 1):
/// magic, version 1.0, u16 little-endian header length.
fn npy_parts(bytes: &[u8]) -> (String, usize) {
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00", "magic and version 1.0");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = String::from_utf8(bytes[10..10 + len].to_vec()).expect("ASCII header");
    (header, 10 + len)
}

/// An .npy version 1.0 file with this header dict (padded as numpy pads it) and these f64.
fn npy_file(dict: &str, data: &[f64]) -> Vec<u8> {
    let pad = (64 - (10 + dict.len() + 1) % 64) % 64;
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&((dict.len() + pad + 1) as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(out.len() + pad, b' ');
    out.push(b'\n');
    for x in data {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}

#[test]
fn files_round_trip_bit_exact() {
    let mut rng = Rng(31);
    let m = torus(10, 7, 1.0, 0.4);
    let (nv, nf) = (m.positions.len(), m.triangles.len());
    let points = interior_points(&m, 17, 0.0, &mut rng);
    let opts = CoordsOptions::DEFAULT;
    let w = mean_value_weights(&m, &points, &opts).expect("mvc");
    let g = green_weights(&m, &points, &opts).expect("green");
    let pw = temp_path("rt-mvc.npy");
    let pg = temp_path("rt-green.npy");
    w.save(&pw).expect("save mvc");
    g.save(&pg).expect("save green");
    let w2 = MeanValueWeights::load(&pw, &m).expect("load mvc");
    let g2 = GreenWeights::load(&pg, &m).expect("load green");
    assert!(same_bits(w.weights(), w2.weights()));
    assert_eq!(w, w2);
    assert!(same_bits(g.phi(), g2.phi()));
    assert!(same_bits(g.psi(), g2.psi()));
    assert_eq!(g, g2);

    // The layout, read by the spec rather than by our reader: a dict header, the data at a
    // multiple of 64, then row p = phi row p followed by psi row p, little-endian f64.
    let bytes = std::fs::read(&pg).expect("read");
    let (header, start) = npy_parts(&bytes);
    assert_eq!(start % 64, 0, "data alignment");
    assert!(header.ends_with('\n'));
    assert_eq!(
        header.trim_end(),
        format!(
            "{{'descr': '<f8', 'fortran_order': False, 'shape': (17, {}), }}",
            nv + nf
        )
    );
    assert_eq!(bytes.len(), start + 8 * 17 * (nv + nf));
    let at = |p: usize, c: usize| {
        let o = start + 8 * (p * (nv + nf) + c);
        f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap())
    };
    for p in [0, 9, 16] {
        assert_eq!(at(p, 3).to_bits(), g.phi_row(p).unwrap()[3].to_bits());
        assert_eq!(at(p, nv + 5).to_bits(), g.psi_row(p).unwrap()[5].to_bits());
    }
    let mvc_bytes = std::fs::read(&pw).expect("read");
    let (header, start) = npy_parts(&mvc_bytes);
    assert!(header.contains(&format!("'shape': (17, {nv})")), "{header}");
    assert_eq!(mvc_bytes.len(), start + 8 * 17 * nv);

    // Kinds are not interchangeable: the column count tells them apart.
    assert!(matches!(
        GreenWeights::load(&pw, &m).unwrap_err(),
        CoordsError::WrongKind {
            expected: WeightsKind::Green,
            found: WeightsKind::MeanValue,
            ..
        }
    ));
    assert!(matches!(
        MeanValueWeights::load(&pg, &m).unwrap_err(),
        CoordsError::WrongKind {
            expected: WeightsKind::MeanValue,
            found: WeightsKind::Green,
            ..
        }
    ));
    // Saving again replaces the file whole, leaving no temporary file.
    w.save(&pw).expect("save again");
    assert_eq!(std::fs::read(&pw).expect("read"), mvc_bytes);
    let dir = pw.parent().unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    for p in [&pw, &pg] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn loaded_file_must_fit_the_cage() {
    let mut rng = Rng(32);
    let m = icosphere(1);
    let points = interior_points(&m, 3, 0.0, &mut rng);
    let w = mean_value_weights(&m, &points, &CoordsOptions::DEFAULT).expect("mvc");
    let p = temp_path("match-mvc.npy");
    w.save(&p).expect("save");
    let other = icosphere(2);
    let err = MeanValueWeights::load(&p, &other).unwrap_err();
    assert_eq!(
        err,
        CoordsError::ShapeMismatch {
            path: p.clone(),
            kind: WeightsKind::MeanValue,
            found: m.positions.len(),
            expected: other.positions.len(),
            vertices: other.positions.len(),
            faces: other.triangles.len(),
        }
    );
    let text = err.to_string();
    assert!(
        text.contains(&p.display().to_string()) && text.contains("another cage"),
        "{text}"
    );
    assert!(matches!(
        GreenWeights::load(&p, &other).unwrap_err(),
        CoordsError::ShapeMismatch { .. }
    ));
    assert_eq!(
        MeanValueWeights::load(&p, &TriMesh::new(m.positions.clone(), vec![])).unwrap_err(),
        CoordsError::EmptyCage
    );
    let mut bad_index = m.clone();
    bad_index.triangles[4][1] = 999;
    assert!(matches!(
        MeanValueWeights::load(&p, &bad_index).unwrap_err(),
        CoordsError::IndexOutOfRange {
            face: 4,
            vertex: 999,
            ..
        }
    ));
    // The given cage becomes the rest cage.
    let loaded = MeanValueWeights::load(&p, &m).expect("load");
    assert_eq!(loaded.rest_cage(), &m);
    assert_eq!(loaded.n_points(), 3);
    let missing = temp_path("does-not-exist.npy");
    assert!(matches!(
        MeanValueWeights::load(&missing, &m).unwrap_err(),
        CoordsError::Io { .. }
    ));
    let bad_dir = temp_path("no-such-dir").join("x.npy");
    let err = w.save(&bad_dir).unwrap_err();
    assert!(
        matches!(&err, CoordsError::Io { path, kind: std::io::ErrorKind::NotFound, .. } if *path == bad_dir),
        "{err:?}"
    );
    let _ = std::fs::remove_file(&p);
}

#[test]
fn damaged_files_are_errors_not_panics() {
    let mut rng = Rng(33);
    let m = icosphere(0);
    let (nv, nf) = (m.positions.len(), m.triangles.len());
    let points = interior_points(&m, 4, 0.0, &mut rng);
    let g = green_weights(&m, &points, &CoordsOptions::DEFAULT).expect("green");
    let p = temp_path("good-green.npy");
    g.save(&p).expect("save");
    let good = std::fs::read(&p).expect("read");
    let (_, start) = npy_parts(&good);
    let q = temp_path("bad-green.npy");
    let load = |bytes: &[u8]| {
        std::fs::write(&q, bytes).expect("write");
        GreenWeights::load(&q, &m)
    };
    let corrupt = |bytes: &[u8], what: &str| {
        let err = load(bytes).unwrap_err();
        assert!(
            matches!(&err, CoordsError::CorruptFile { path, .. } if *path == q),
            "{what}: {err:?}"
        );
        assert!(err.to_string().contains(&q.display().to_string()), "{err}");
    };
    assert_eq!(load(&good).expect("intact file loads"), g);
    // Every truncation, and extra bytes.
    for len in 0..good.len() {
        corrupt(&good[..len], &format!("length {len}"));
    }
    let mut long = good.clone();
    long.extend_from_slice(&[0; 8]);
    corrupt(&long, "8 extra bytes");
    // A flipped bit in every byte of the preamble and header, the bit cycling through the
    // byte's eight positions.
    for byte in 0..start {
        let bit = byte % 8;
        let mut bad = good.clone();
        bad[byte] ^= 1 << bit;
        let err = load(&bad).unwrap_err();
        assert!(
            matches!(
                err,
                CoordsError::CorruptFile { .. }
                    | CoordsError::UnsupportedVersion { .. }
                    | CoordsError::ShapeMismatch { .. }
                    | CoordsError::WrongKind { .. }
            ),
            "byte {byte} bit {bit}: {err:?}"
        );
    }
    let mut bad = good.clone();
    bad[6] = 7;
    assert!(matches!(
        load(&bad).unwrap_err(),
        CoordsError::UnsupportedVersion { version: 7, .. }
    ));
    // Damaged weights: NaN anywhere; a vertex weight changed (its row no longer sums to one).
    let mut bad = good.clone();
    bad[start + 8 * (nv + 2)..start + 8 * (nv + 3)].copy_from_slice(&f64::NAN.to_le_bytes());
    corrupt(&bad, "NaN psi");
    let row = g.phi_row(1).unwrap();
    let k = (0..nv).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
    let o = start + 8 * ((nv + nf) + k);
    let mut bad = good.clone();
    bad[o..o + 8].copy_from_slice(&(-row[k]).to_le_bytes());
    corrupt(&bad, "flipped sign of a vertex weight");
    // Valid .npy files that are not weights of this kind and layout.
    let data: Vec<f64> = (0..4 * (nv + nf))
        .map(|k| g.phi_row(0).unwrap()[k % nv])
        .collect();
    let shape = format!("({}, {})", 4, nv + nf);
    for (dict, what) in [
        (
            format!("{{'descr': '>f8', 'fortran_order': False, 'shape': {shape}, }}"),
            "big endian",
        ),
        (
            format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}"),
            "f32",
        ),
        (
            format!("{{'descr': '<f8', 'fortran_order': True, 'shape': {shape}, }}"),
            "Fortran",
        ),
        (
            format!(
                "{{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2, {}), }}",
                nv + nf
            ),
            "3-D",
        ),
        (
            format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, 'x': 1}}"),
            "extra key",
        ),
        (
            format!("{{'descr': '<f8', 'shape': {shape}, }}"),
            "missing key",
        ),
        (
            format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, "),
            "unclosed",
        ),
        ("CGCOORDS".to_string(), "not a dict"),
    ] {
        corrupt(&npy_file(&dict, &data), what);
    }
    let mut old = b"CGCOORDS".to_vec();
    old.extend_from_slice(&[0; 64]);
    corrupt(&old, "the old cagegen format");
    // A header written another way (double quotes, no trailing comma) loads too.
    let rows: Vec<f64> = (0..4)
        .flat_map(|p| {
            let mut r = g.phi_row(p).unwrap().to_vec();
            r.extend_from_slice(g.psi_row(p).unwrap());
            r
        })
        .collect();
    let dict = format!(
        "{{\"descr\": \"<f8\", \"fortran_order\": False, \"shape\": (4, {})}}",
        nv + nf
    );
    assert_eq!(load(&npy_file(&dict, &rows)).expect("hand-made file"), g);
    for f in [&p, &q] {
        let _ = std::fs::remove_file(f);
    }
}

/// The Python interpreter for the numpy test: `CAGEGEN_PYTHON`, else `python3`.
fn python() -> String {
    std::env::var("CAGEGEN_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

#[test]
fn numpy_reads_and_writes_the_weights_files() {
    let py = python();
    let has_numpy = std::process::Command::new(&py)
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_numpy {
        println!("skipped: {py} cannot import numpy (set CAGEGEN_PYTHON to one that can)");
        return;
    }
    let mut rng = Rng(34);
    let m = icosphere(1);
    let (nv, nf) = (m.positions.len(), m.triangles.len());
    let points = interior_points(&m, 5, 0.0, &mut rng);
    let opts = CoordsOptions::DEFAULT;
    let w = mean_value_weights(&m, &points, &opts).expect("mvc");
    let g = green_weights(&m, &points, &opts).expect("green");
    let pw = temp_path("np-mvc.npy");
    let pg = temp_path("np-green.npy");
    let from_numpy = temp_path("np-resaved.npy");
    w.save(&pw).expect("save mvc");
    g.save(&pg).expect("save green");
    // numpy reads the shapes and values, and numpy.save of the same array gives the same bytes.
    let script = format!(
        "import numpy\n\
         w = numpy.load({pw:?}); g = numpy.load({pg:?})\n\
         print(w.shape, g.shape, w.dtype, g.dtype)\n\
         print(repr(float(w[3, 7])), repr(float(g[4, {nv} + 2])))\n\
         numpy.save({from_numpy:?}, g)\n",
        pw = pw.to_str().unwrap(),
        pg = pg.to_str().unwrap(),
        from_numpy = from_numpy.to_str().unwrap(),
    );
    let o = std::process::Command::new(&py)
        .args(["-c", &script])
        .output()
        .expect("python runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let mut lines = out.lines();
    assert_eq!(
        lines.next().unwrap(),
        format!("(5, {nv}) (5, {}) float64 float64", nv + nf)
    );
    let values: Vec<f64> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    assert_eq!(values[0].to_bits(), w.row(3).unwrap()[7].to_bits());
    assert_eq!(values[1].to_bits(), g.psi_row(4).unwrap()[2].to_bits());
    assert_eq!(
        std::fs::read(&from_numpy).unwrap(),
        std::fs::read(&pg).unwrap(),
        "numpy.save writes the same bytes"
    );
    assert_eq!(GreenWeights::load(&from_numpy, &m).expect("load"), g);
    for p in [&pw, &pg, &from_numpy] {
        let _ = std::fs::remove_file(p);
    }
}
