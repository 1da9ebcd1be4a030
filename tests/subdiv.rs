//! Subdivision operators and fitting (`cagegen::subdiv`): the matrices against hand-written
//! rules and known masks, the limit masks against the schemes they belong to, the Catmull-Clark
//! cube against values derived by hand, bad control meshes, and fits of cagegen cages to meshes
//! of the shared corpus with the errors measured again here, both ways.

mod common;

use cagegen::subdiv::{
    catmull_clark_limit_matrix, catmull_clark_matrix, fit, loop_limit_matrix,
    loop_subdivision_matrix, ControlMesh, FitOptions, FitResult, SparseMatrix, SubdivError,
};
use cagegen::MeshIndex;
use cagegen::{cage, CageOptions, TriMesh};
use glam::DVec3;
use std::collections::{BTreeSet, HashMap};
use std::f64::consts::PI;

// ---------------------------------------------------------------------------------------------
// Small meshes
// ---------------------------------------------------------------------------------------------

/// Deterministic jitter in [-1, 1), so that no symmetry hides a wrong weight.
fn jitter(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn jittered(mut m: TriMesh, amount: f64) -> TriMesh {
    let mut seed = 7;
    for p in &mut m.positions {
        for c in p.iter_mut() {
            *c += amount * jitter(&mut seed);
        }
    }
    m
}

fn tetrahedron() -> TriMesh {
    TriMesh::new(
        vec![
            [1.0, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, 1.0],
        ],
        vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    )
}

fn octahedron() -> TriMesh {
    let p = vec![
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let t = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    TriMesh::new(p, t)
}

/// Quads of a torus about z (`nu` x `nv`, every vertex of valence 4).
fn quad_torus(nu: usize, nv: usize) -> (Vec<[f64; 3]>, Vec<[u32; 4]>) {
    let mut p = Vec::new();
    for i in 0..nu {
        let u = 2.0 * PI * i as f64 / nu as f64;
        for j in 0..nv {
            let v = 2.0 * PI * j as f64 / nv as f64;
            let r = 2.0 + 0.7 * v.cos();
            p.push([r * u.cos(), r * u.sin(), 0.7 * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + j % nv) as u32;
    let mut q = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            q.push([id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (p, q)
}

/// The cube `[-1, 1]^3` as six outward quads.
fn cube_quads() -> (Vec<[f64; 3]>, Vec<[u32; 4]>) {
    let p = (0..8)
        .map(|i| {
            [
                if i & 1 != 0 { 1.0 } else { -1.0 },
                if i & 2 != 0 { 1.0 } else { -1.0 },
                if i & 4 != 0 { 1.0 } else { -1.0 },
            ]
        })
        .collect();
    let q = vec![
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    (p, q)
}

/// The surface of the cube `[-1, 1]^3` with each face cut into `k x k` squares, each split into
/// two triangles (outward).
fn grid_cube(k: usize) -> TriMesh {
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut m = TriMesh::default();
    let mut vid = |m: &mut TriMesh, g: [i64; 3]| -> u32 {
        *index.entry(g).or_insert_with(|| {
            m.positions.push(g.map(|c| 2.0 * c as f64 / k as f64 - 1.0));
            (m.positions.len() - 1) as u32
        })
    };
    let k = k as i64;
    // For each face: the fixed axis and value, and two in-face axes ordered so that u x v points
    // outward.
    for (axis, side) in [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)] {
        let (mut u, mut v) = ((axis + 1) % 3, (axis + 2) % 3);
        if side == 0 {
            std::mem::swap(&mut u, &mut v);
        }
        for i in 0..k {
            for j in 0..k {
                let at = |di: i64, dj: i64| {
                    let mut g = [0i64; 3];
                    g[axis] = side * k;
                    g[u] = i + di;
                    g[v] = j + dj;
                    g
                };
                let [a, b, c, d] = [at(0, 0), at(1, 0), at(1, 1), at(0, 1)].map(|g| vid(&mut m, g));
                m.triangles.push([a, b, c]);
                m.triangles.push([a, c, d]);
            }
        }
    }
    m
}

/// An open `k x k` grid of unit squares in the plane z = 0, as quads.
fn quad_grid(k: usize) -> (Vec<[f64; 3]>, Vec<[u32; 4]>) {
    let mut p = Vec::new();
    for j in 0..=k {
        for i in 0..=k {
            p.push([i as f64, j as f64, 0.0]);
        }
    }
    let id = |i: usize, j: usize| (j * (k + 1) + i) as u32;
    let mut q = Vec::new();
    for j in 0..k {
        for i in 0..k {
            q.push([id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (p, q)
}

fn tri_grid(k: usize) -> TriMesh {
    let (p, q) = quad_grid(k);
    TriMesh::new(
        p,
        q.iter()
            .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
            .collect(),
    )
}

fn closed_triangle_meshes() -> Vec<(&'static str, TriMesh)> {
    vec![
        ("tetrahedron", jittered(tetrahedron(), 0.1)),
        ("octahedron", jittered(octahedron(), 0.1)),
        ("sphere", jittered(common::sphere([0.0; 3], 1.0, 6), 0.02)),
        ("torus", jittered(common::torus(2.0, 0.7, 9, 7), 0.02)),
    ]
}

fn assert_affine_rows(m: &SparseMatrix, what: &str) {
    for i in 0..m.rows() {
        let (c, v) = m.row(i);
        let sum: f64 = v.iter().sum();
        assert!((sum - 1.0).abs() < 1e-12, "{what}: row {i} sums to {sum}");
        assert!(
            v.iter().all(|&w| w > 0.0),
            "{what}: row {i} has a weight <= 0: {c:?} {v:?}"
        );
    }
}

fn max_diff(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| DVec3::from(*p).distance(DVec3::from(*q)))
        .fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------------
// Matrices
// ---------------------------------------------------------------------------------------------

#[test]
fn rows_are_affine_with_positive_weights() {
    for (name, m) in closed_triangle_meshes()
        .into_iter()
        .chain([("grid", tri_grid(4))])
    {
        let n = m.positions.len();
        for levels in 0..3 {
            let r = loop_subdivision_matrix(&m.triangles, n, levels).unwrap();
            assert_eq!(r.matrix.cols(), n);
            assert_eq!(r.faces.len(), m.triangles.len() << (2 * levels));
            assert_affine_rows(&r.matrix, &format!("{name} loop level {levels}"));
            let limit = loop_limit_matrix(&r.faces, r.matrix.rows()).unwrap();
            assert_affine_rows(&limit, &format!("{name} loop limit level {levels}"));
        }
    }
    let quads = [quad_torus(6, 5), cube_quads(), quad_grid(3)];
    for (k, (p, q)) in quads.iter().enumerate() {
        for levels in 0..3 {
            let r = catmull_clark_matrix(q, p.len(), levels).unwrap();
            assert_eq!(r.faces.len(), q.len() << (2 * levels));
            assert_affine_rows(&r.matrix, &format!("quad mesh {k} level {levels}"));
            let limit = catmull_clark_limit_matrix(&r.faces, r.matrix.rows()).unwrap();
            assert_affine_rows(&limit, &format!("quad mesh {k} limit level {levels}"));
        }
    }
}

/// One Loop step written straight from the rules, looking everything up by scanning the
/// triangles: the even point `(1 - n b) v + b sum(neighbours)` with Loop's
/// `b = (5/8 - (3/8 + cos(2 pi / n) / 4)^2) / n`, the odd point `3/8 (a + b) + 1/8 (c + d)`, and
/// the numbering documented on `loop_subdivision_matrix`.
fn loop_step_by_hand(m: &TriMesh) -> TriMesh {
    let n = m.positions.len();
    let p = |i: u32| DVec3::from(m.positions[i as usize]);
    let mut out = Vec::new();
    for v in 0..n as u32 {
        let mut nb = BTreeSet::new();
        for t in &m.triangles {
            if let Some(k) = t.iter().position(|&x| x == v) {
                nb.insert(t[(k + 1) % 3]);
                nb.insert(t[(k + 2) % 3]);
            }
        }
        let k = nb.len() as f64;
        let c = 3.0 / 8.0 + (2.0 * PI / k).cos() / 4.0;
        let beta = (5.0 / 8.0 - c * c) / k;
        let sum = nb.iter().fold(DVec3::ZERO, |s, &u| s + p(u));
        out.push((p(v) * (1.0 - k * beta) + sum * beta).to_array());
    }
    let mut edges: Vec<(u32, u32)> = Vec::new();
    for t in &m.triangles {
        for i in 0..3 {
            let (a, b) = (t[i].min(t[(i + 1) % 3]), t[i].max(t[(i + 1) % 3]));
            if !edges.contains(&(a, b)) {
                edges.push((a, b));
            }
        }
    }
    for &(a, b) in &edges {
        let opposite: Vec<u32> = m
            .triangles
            .iter()
            .filter(|t| t.contains(&a) && t.contains(&b))
            .map(|t| *t.iter().find(|&&x| x != a && x != b).unwrap())
            .collect();
        assert_eq!(opposite.len(), 2);
        let e = (p(a) + p(b)) * 0.375 + (p(opposite[0]) + p(opposite[1])) * 0.125;
        out.push(e.to_array());
    }
    let edge_vertex = |a: u32, b: u32| {
        let key = (a.min(b), a.max(b));
        (n + edges.iter().position(|&e| e == key).unwrap()) as u32
    };
    let mut tris = Vec::new();
    for &[a, b, c] in &m.triangles {
        let (ab, bc, ca) = (edge_vertex(a, b), edge_vertex(b, c), edge_vertex(c, a));
        tris.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    TriMesh::new(out, tris)
}

#[test]
fn loop_step_matches_a_hand_implementation() {
    for (name, m) in closed_triangle_meshes() {
        let r = loop_subdivision_matrix(&m.triangles, m.positions.len(), 1).unwrap();
        let hand = loop_step_by_hand(&m);
        assert_eq!(r.faces, hand.triangles, "{name}: connectivity");
        let d = max_diff(&r.matrix.apply(&m.positions), &hand.positions);
        assert!(d < 1e-12, "{name}: positions differ by {d}");
        // Two steps are the hand step twice.
        let r2 = loop_subdivision_matrix(&m.triangles, m.positions.len(), 2).unwrap();
        let hand2 = loop_step_by_hand(&hand);
        assert_eq!(r2.faces, hand2.triangles, "{name}: level 2 connectivity");
        let d2 = max_diff(&r2.matrix.apply(&m.positions), &hand2.positions);
        assert!(d2 < 1e-12, "{name}: level 2 positions differ by {d2}");
    }
}

#[test]
fn regular_meshes_get_the_known_masks() {
    // Loop on a torus where every vertex has valence 6: b(6) = 1/16, so a vertex keeps 5/8 and
    // gives 1/16 to each neighbour; an edge point is 3/8, 3/8, 1/8, 1/8; the limit mask is 1/2
    // and 1/12 (w = 3 / (8 b) = 6, (6 v + sum) / 12).
    let m = common::torus(2.0, 0.7, 8, 6);
    let n = m.positions.len();
    let r = loop_subdivision_matrix(&m.triangles, n, 1).unwrap();
    let limit = loop_limit_matrix(&m.triangles, n).unwrap();
    for v in 0..n {
        let (c, w) = r.matrix.row(v);
        assert_eq!(c.len(), 7);
        for (&j, &x) in c.iter().zip(w) {
            let want = if j as usize == v {
                5.0 / 8.0
            } else {
                1.0 / 16.0
            };
            assert!((x - want).abs() < 1e-15, "vertex {v}: weight {x} of {j}");
        }
        let (c, w) = limit.row(v);
        assert_eq!(c.len(), 7);
        for (&j, &x) in c.iter().zip(w) {
            let want = if j as usize == v { 0.5 } else { 1.0 / 12.0 };
            assert!((x - want).abs() < 1e-15, "limit {v}: weight {x} of {j}");
        }
    }
    for e in n..r.matrix.rows() {
        let (_, w) = r.matrix.row(e);
        let mut w = w.to_vec();
        w.sort_by(f64::total_cmp);
        assert_eq!(w, vec![0.125, 0.125, 0.375, 0.375], "edge point {e}");
    }
    // Catmull-Clark on a torus of quads, valence 4: vertex 9/16, 3/32 (edge neighbours), 1/64
    // (diagonals); edge 3/8, 3/8 and 1/16 four times; face 1/4 four times; limit 4/9, 1/9,
    // 1/36 (the bicubic B-spline masks).
    let (p, q) = quad_torus(6, 5);
    let n = p.len();
    let r = catmull_clark_matrix(&q, n, 1).unwrap();
    let limit = catmull_clark_limit_matrix(&q, n).unwrap();
    let sorted = |m: &SparseMatrix, i: usize| {
        let mut w = m.row(i).1.to_vec();
        w.sort_by(f64::total_cmp);
        w
    };
    let close = |a: &[f64], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-15)
    };
    let mut vertex = vec![1.0 / 64.0; 4];
    vertex.extend([3.0 / 32.0; 4]);
    vertex.push(9.0 / 16.0);
    let mut lim = vec![1.0 / 36.0; 4];
    lim.extend([1.0 / 9.0; 4]);
    lim.push(4.0 / 9.0);
    for v in 0..n {
        assert!(close(&sorted(&r.matrix, v), &vertex), "vertex {v}");
        assert!(close(&sorted(&limit, v), &lim), "limit {v}");
    }
    let ne = 2 * q.len();
    for e in n..n + ne {
        assert!(close(
            &sorted(&r.matrix, e),
            &[0.0625, 0.0625, 0.0625, 0.0625, 0.375, 0.375]
        ));
    }
    for f in n + ne..r.matrix.rows() {
        assert!(close(&sorted(&r.matrix, f), &[0.25; 4]));
    }
}

#[test]
fn boundary_rules_are_the_cubic_b_spline() {
    // On an open grid a boundary vertex other than a corner has two boundary neighbours along
    // a straight line: 3/4, 1/8, 1/8 per step, 2/3, 1/6, 1/6 in the limit, for both schemes.
    let (p, q) = quad_grid(3);
    let t = tri_grid(3);
    let cc = catmull_clark_matrix(&q, p.len(), 1).unwrap();
    let cc_limit = catmull_clark_limit_matrix(&q, p.len()).unwrap();
    let lp = loop_subdivision_matrix(&t.triangles, p.len(), 1).unwrap();
    let lp_limit = loop_limit_matrix(&t.triangles, p.len()).unwrap();
    // Vertex 1 is (1, 0): boundary neighbours 0 and 2.
    for (m, w) in [
        (&cc.matrix, [0.75, 0.125]),
        (&lp.matrix, [0.75, 0.125]),
        (&cc_limit, [2.0 / 3.0, 1.0 / 6.0]),
        (&lp_limit, [2.0 / 3.0, 1.0 / 6.0]),
    ] {
        assert_eq!(m.row(1).0, &[0, 1, 2]);
        assert!((m.get(1, 1) - w[0]).abs() < 1e-15);
        assert!((m.get(1, 0) - w[1]).abs() < 1e-15);
        assert!((m.get(1, 2) - w[1]).abs() < 1e-15);
    }
    // The limit boundary is the cubic B-spline of the boundary polygon, corners included (they
    // get no special rule, so they are cut). It lies on y = 0 exactly where four consecutive
    // boundary vertices do: between (1, 0) and (2, 0), which holds 2^3 + 1 points of level 3.
    // The plane holds everything.
    for (name, surface) in [
        (
            "loop",
            ControlMesh::Triangles {
                positions: t.positions.clone(),
                triangles: t.triangles.clone(),
            },
        ),
        (
            "catmull-clark",
            ControlMesh::Quads {
                positions: p.clone(),
                quads: q.clone(),
            },
        ),
    ] {
        let s = surface.limit_surface(3).unwrap();
        assert!(
            s.positions.iter().all(|x| x[2] == 0.0),
            "{name}: left the plane"
        );
        let on_edge: Vec<_> = s.positions.iter().filter(|x| x[1].abs() < 1e-12).collect();
        assert_eq!(on_edge.len(), 9, "{name}: limit points on y = 0");
        assert!(
            on_edge.iter().all(|x| (1.0..=2.0).contains(&x[0])),
            "{name}"
        );
    }
}

#[test]
fn limit_masks_are_stationary() {
    // The limit mask is the left eigenvector of the subdivision matrix: the limit of an old
    // vertex does not change when the mesh is refined first.
    let check = |limit0: &SparseMatrix, limit1_s: &SparseMatrix, n: usize, what: &str| {
        for v in 0..n {
            let (c0, w0) = limit0.row(v);
            let (c1, w1) = limit1_s.row(v);
            assert_eq!(c0, c1, "{what}: support of vertex {v}");
            for (a, b) in w0.iter().zip(w1) {
                assert!((a - b).abs() < 1e-14, "{what}: vertex {v}: {a} vs {b}");
            }
        }
    };
    for (name, m) in closed_triangle_meshes()
        .into_iter()
        .chain([("grid", tri_grid(4))])
    {
        let n = m.positions.len();
        let l0 = loop_limit_matrix(&m.triangles, n).unwrap();
        let r = loop_subdivision_matrix(&m.triangles, n, 1).unwrap();
        let l1 = loop_limit_matrix(&r.faces, r.matrix.rows()).unwrap();
        check(&l0, &l1.mul(&r.matrix), n, name);
    }
    for (k, (p, q)) in [quad_torus(6, 5), cube_quads(), quad_grid(3)]
        .iter()
        .enumerate()
    {
        let l0 = catmull_clark_limit_matrix(q, p.len()).unwrap();
        let r = catmull_clark_matrix(q, p.len(), 1).unwrap();
        let l1 = catmull_clark_limit_matrix(&r.faces, r.matrix.rows()).unwrap();
        check(&l0, &l1.mul(&r.matrix), p.len(), &format!("quad mesh {k}"));
    }
}

#[test]
fn limit_points_of_a_flat_region_stay_in_its_plane() {
    // A cube whose faces are 8 x 8 grids: a Loop limit point depends only on control points
    // within two rings of it, so every limit point farther than three grid steps from the
    // face's border lies exactly in the face's plane; the rest bulge inward.
    let k = 8;
    let h = 2.0 / k as f64;
    let m = grid_cube(k);
    let control = ControlMesh::Triangles {
        positions: m.positions.clone(),
        triangles: m.triangles.clone(),
    };
    let s = control.limit_surface(2).unwrap();
    let mut inner = 0;
    for p in &s.positions {
        if p[2] > 0.5 && p[0].abs() < 1.0 - 3.0 * h && p[1].abs() < 1.0 - 3.0 * h {
            inner += 1;
            assert!((p[2] - 1.0).abs() < 1e-12, "{p:?} left the plane z = 1");
        }
        assert!(
            p.iter().all(|c| c.abs() <= 1.0 + 1e-12),
            "{p:?} outside the cube"
        );
    }
    // (k - 6) h wide in control steps, 4 sample steps per control step at level 2.
    assert!(
        inner >= (4 * (k - 6) - 1).pow(2),
        "only {inner} inner samples"
    );
}

#[test]
fn catmull_clark_cube_limit_is_known() {
    // Derivation. Cube [-1, 1]^3, every vertex of valence 3. One step: the face point of +z is
    // (0, 0, 1); the edge point of the edge from (1, 1, 1) to (1, -1, 1) is the mean of its ends
    // and the face points (0, 0, 1), (1, 0, 0): (3/4, 0, 3/4); the corner (1, 1, 1) moves to
    // (F + 2R) / 3 with F = (1/3, 1/3, 1/3), R = (2/3, 2/3, 2/3): (5/9, 5/9, 5/9). The face
    // point is then regular (valence 4) with mask 16 : 4 (edge neighbours) : 1 (diagonals) / 36,
    // so its limit is z = (16 + 4 * 4 * 3/4 + 4 * 5/9) / 36 = 68/81. A corner's limit, valence 3,
    // is (9 v + 4 sum(e) + sum(d)) / 24 = (9 + 4 - 1) / 24 = 1/2 per coordinate.
    let (p, q) = cube_quads();
    let control = ControlMesh::Quads {
        positions: p.clone(),
        quads: q.clone(),
    };
    let corners = control.limit_positions().unwrap();
    for c in &corners {
        assert!(
            c.iter().all(|x| (x.abs() - 0.5).abs() < 1e-15),
            "corner limit {c:?}"
        );
    }
    let level1 = control.subdivide(1).unwrap();
    let limit1 = level1.limit_positions().unwrap();
    // Face points come after the 8 vertices and 12 edge points; face 1 is the +z face.
    let top = limit1[8 + 12 + 1];
    assert!(top[0].abs() < 1e-15 && top[1].abs() < 1e-15, "{top:?}");
    assert!((top[2] - 68.0 / 81.0).abs() < 1e-15, "{top:?}");
    // Every limit point lies strictly inside the cube, and none passes the face centres
    // along any axis (sampled at level 4).
    let s = control.limit_surface(4).unwrap();
    for x in &s.positions {
        assert!(
            x.iter().all(|c| c.abs() <= 68.0 / 81.0 + 1e-12),
            "{x:?} beyond the face centres"
        );
    }
    // The refined points converge to the limit surface: each level's points are closer to
    // their own limits than the previous level's.
    let mut previous = f64::INFINITY;
    for level in 0..5 {
        let m = control.subdivide(level).unwrap();
        let gap = max_diff(m.positions(), &m.limit_positions().unwrap());
        assert!(gap < previous, "level {level}: {gap} >= {previous}");
        previous = gap;
    }
    assert!(
        previous < 0.01,
        "level 4 points still {previous} from the limit"
    );
}

#[test]
fn the_two_ways_of_evaluating_agree() {
    // Composed matrices and step-by-step refinement give the same points.
    let m = jittered(common::torus(2.0, 0.7, 9, 7), 0.02);
    let control = ControlMesh::Triangles {
        positions: m.positions.clone(),
        triangles: m.triangles.clone(),
    };
    let stencils = control.limit_stencils(3).unwrap();
    let surface = control.limit_surface(3).unwrap();
    assert_eq!(stencils.triangles, surface.triangles);
    assert!(max_diff(&stencils.matrix.apply(&m.positions), &surface.positions) < 1e-12);
    let r = loop_subdivision_matrix(&m.triangles, m.positions.len(), 3).unwrap();
    let stepped = control.subdivide(3).unwrap();
    assert!(max_diff(&r.matrix.apply(&m.positions), stepped.positions()) < 1e-12);
    // The parents of level-3 faces are the control faces they lie in: 64 children each.
    let mut count = vec![0; m.triangles.len()];
    for &f in &r.parents {
        count[f as usize] += 1;
    }
    assert!(count.iter().all(|&c| c == 64));
}

// ---------------------------------------------------------------------------------------------
// Bad control meshes
// ---------------------------------------------------------------------------------------------

#[test]
fn bad_control_meshes_are_refused() {
    let t = tetrahedron();
    assert_eq!(
        loop_subdivision_matrix(&t.triangles, 3, 1).err(),
        Some(SubdivError::VertexOutOfRange {
            face: 1,
            vertex: 3,
            count: 3
        })
    );
    assert_eq!(
        loop_subdivision_matrix(&[[0, 1, 1]], 3, 1).err(),
        Some(SubdivError::DegenerateFace { face: 0 })
    );
    assert_eq!(
        loop_subdivision_matrix(&[], 0, 1).err(),
        Some(SubdivError::NoFaces)
    );
    // A fin: three triangles on edge (0, 1).
    let fin = [[0, 1, 2], [1, 0, 3], [0, 1, 4]];
    assert_eq!(
        loop_subdivision_matrix(&fin, 5, 1).err(),
        Some(SubdivError::NonManifoldEdge { a: 0, b: 1 })
    );
    // Two tetrahedra sharing only vertex 0.
    let mut bowtie = t.triangles.clone();
    bowtie.extend(
        t.triangles
            .iter()
            .map(|f| f.map(|v| if v == 0 { 0 } else { v + 3 })),
    );
    assert_eq!(
        loop_subdivision_matrix(&bowtie, 7, 1).err(),
        Some(SubdivError::NonManifoldVertex { vertex: 0 })
    );
    // One face flipped.
    let mut flipped = t.triangles.clone();
    flipped[0] = [0, 2, 1];
    assert!(matches!(
        loop_subdivision_matrix(&flipped, 4, 1),
        Err(SubdivError::InconsistentOrientation { .. })
    ));
    assert_eq!(
        loop_limit_matrix(&t.triangles, 5).err(),
        Some(SubdivError::UnreferencedVertex { vertex: 4 })
    );
    let (p, mut q) = cube_quads();
    q.push(q[0]);
    assert!(matches!(
        catmull_clark_matrix(&q, p.len(), 1),
        Err(SubdivError::NonManifoldEdge { .. })
    ));
    let mut nan = ControlMesh::Triangles {
        positions: t.positions.clone(),
        triangles: t.triangles.clone(),
    };
    nan.positions_mut()[2][1] = f64::NAN;
    assert_eq!(
        fit(&t, &nan, &FitOptions::default()).err(),
        Some(SubdivError::NonFiniteControl { vertex: 2 })
    );
    let good = ControlMesh::Triangles {
        positions: t.positions.clone(),
        triangles: t.triangles.clone(),
    };
    assert_eq!(
        fit(&TriMesh::default(), &good, &FitOptions::default()).err(),
        Some(SubdivError::EmptyMesh)
    );
    assert_eq!(
        fit(&t, &good, &FitOptions::default().with_sample_levels(0)).err(),
        Some(SubdivError::BadOption {
            option: "sample_levels"
        })
    );
    assert_eq!(
        fit(
            &t,
            &good,
            &FitOptions::default().with_tangential_weight(0.0)
        )
        .err(),
        Some(SubdivError::BadOption {
            option: "tangential_weight"
        })
    );
    let bad_mesh = TriMesh::new(t.positions.clone(), vec![[0, 1, 9]]);
    assert_eq!(
        fit(&bad_mesh, &good, &FitOptions::default()).err(),
        Some(SubdivError::MeshVertexOutOfRange {
            face: 0,
            vertex: 9,
            count: 4
        })
    );
}

// ---------------------------------------------------------------------------------------------
// Fitting
// ---------------------------------------------------------------------------------------------

/// The two-sided errors of `r.surface` against `mesh`, measured here from scratch in the frame
/// where the mesh's bounding box has its longest side 2: surface vertices to the mesh, and mesh
/// vertices and face centroids to the surface. Returns (max, rms, scale).
fn measure(mesh: &TriMesh, surface: &TriMesh) -> (f64, f64, f64) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for t in &mesh.triangles {
        for &v in t {
            lo = lo.min(DVec3::from(mesh.positions[v as usize]));
            hi = hi.max(DVec3::from(mesh.positions[v as usize]));
        }
    }
    let scale = 2.0 / (hi - lo).max_element();
    let on_mesh = MeshIndex::new(mesh);
    let on_surface = MeshIndex::new(surface);
    let mut d: Vec<f64> = surface
        .positions
        .iter()
        .map(|&p| on_mesh.closest_point(p.into()).unwrap().1)
        .collect();
    let mut used = vec![false; mesh.positions.len()];
    for t in &mesh.triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let mut probes: Vec<DVec3> = (0..mesh.positions.len())
        .filter(|&v| used[v])
        .map(|v| DVec3::from(mesh.positions[v]))
        .collect();
    probes.extend((0..mesh.triangles.len()).map(|t| {
        let [a, b, c] = mesh.tri(t);
        (a + b + c) / 3.0
    }));
    d.extend(
        probes
            .iter()
            .map(|&p| on_surface.closest_point(p).unwrap().1),
    );
    let max = d.iter().fold(0.0f64, |m, &x| m.max(x)) * scale;
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt() * scale;
    (max, rms, scale)
}

/// Checks a fit's reported figures against an independent measurement and its iterations.
fn check_fit(name: &str, mesh: &TriMesh, r: &FitResult) {
    let (max, rms, scale) = measure(mesh, &r.surface);
    assert!((scale / r.scale - 1.0).abs() < 1e-12, "{name}: scale");
    assert!(
        (max / r.max_error - 1.0).abs() < 1e-6,
        "{name}: reported max {} but measured {max}",
        r.max_error
    );
    assert!(
        (rms / r.rms_error - 1.0).abs() < 1e-6,
        "{name}: reported rms {} but measured {rms}",
        r.rms_error
    );
    assert!(
        (r.max_error - r.surface_to_mesh_max.max(r.mesh_to_surface_max)).abs() < 1e-15,
        "{name}: the max is one of the two sides"
    );
    // Each level's best state beats its start, and the finest level's RMS error falls
    // from one iteration to the next until it stops.
    let finest = r.iterations.last().unwrap().level;
    for level in 0..=finest {
        let its: Vec<_> = r.iterations.iter().filter(|i| i.level == level).collect();
        if its.is_empty() {
            continue;
        }
        let best = its
            .iter()
            .map(|i| i.max_error)
            .fold(f64::INFINITY, f64::min);
        assert!(
            best < its[0].max_error,
            "{name}: level {level} never improved"
        );
        assert!(
            its.last().unwrap().rms_error < its[0].rms_error,
            "{name}: level {level} rms"
        );
    }
    let last: Vec<_> = r.iterations.iter().filter(|i| i.level == finest).collect();
    for w in last.windows(2).take(3) {
        assert!(
            w[1].rms_error < w[0].rms_error,
            "{name}: rms rose from {} to {} at iteration {}",
            w[0].rms_error,
            w[1].rms_error,
            w[1].iteration
        );
    }
    println!(
        "{name}: control level {finest} of this fit: max {:.4e}, rms {:.4e} (surface to mesh {:.4e}, mesh to surface {:.4e}), {} control points, {} iterations, {:.2} s",
        r.max_error,
        r.rms_error,
        r.surface_to_mesh_max,
        r.mesh_to_surface_max,
        r.control.positions().len(),
        r.iterations.len(),
        r.seconds.total
    );
}

fn corpus_mesh(file: &str) -> Option<TriMesh> {
    let dir = common::shared_meshes()?;
    Some(cagegen::io::read_mesh(&dir.join(file)).expect(file))
}

/// Fits one level from the default cage, then the next level from that result; both must meet
/// `bounds` (max-norm errors for levels 1 and 2), and the second must improve on the first.
fn fit_corpus_mesh(file: &str, quads: bool, bounds: [f64; 2]) {
    let Some(mesh) = corpus_mesh(file) else {
        return;
    };
    let c = cage(&mesh, &CageOptions::default().with_quads(quads)).unwrap();
    assert!(
        c.report.check.valid && c.report.topology_matches,
        "{file}: cage"
    );
    let control = match c.quads {
        Some(quads) => ControlMesh::Quads {
            positions: c.mesh.positions.clone(),
            quads,
        },
        None => ControlMesh::Triangles {
            positions: c.mesh.positions.clone(),
            triangles: c.mesh.triangles.clone(),
        },
    };
    let r1 = fit(&mesh, &control, &FitOptions::default()).unwrap();
    let name = format!("{file} {}", if quads { "catmull-clark" } else { "loop" });
    check_fit(&name, &mesh, &r1);
    assert_eq!(
        r1.control.positions().len(),
        control.subdivide(1).unwrap().positions().len()
    );
    assert!(
        r1.iterations[0].max_error > 10.0 * r1.max_error,
        "{name}: the cage was already close?"
    );
    assert!(
        r1.max_error < bounds[0],
        "{name}: level 1 max error {}",
        r1.max_error
    );
    if bounds[1].is_finite() {
        // The second level of the progressive fit: refine the level-1 fit once and fit that,
        // with one sample level fewer than the default to keep the test short (the samples are
        // still twice as dense as the control points along each edge, and the final
        // measurement one level finer still).
        let next = FitOptions::default()
            .with_coarse_first(false)
            .with_sample_levels(1)
            .with_iterations(8);
        let r2 = fit(&mesh, &r1.control, &next).unwrap();
        check_fit(&format!("{name} (second level)"), &mesh, &r2);
        assert!(
            r2.max_error < bounds[1],
            "{name}: level 2 max error {}",
            r2.max_error
        );
        assert!(r2.max_error < r1.max_error && r2.rms_error < r1.rms_error);
    }
}

#[test]
fn fits_fandisk_with_loop() {
    // Measured: 2.5e-3 after one level, 2.2e-3 after a second fit from that one (least squares
    // alone: 4.4e-3 and 1.9e-3; the paper: 7.764e-3 after one).
    fit_corpus_mesh("fandisk.obj", false, [4e-3, 4e-3]);
}

#[test]
fn fits_rocker_arm_with_loop() {
    // Measured: 9.7e-3 after one level, 5.5e-3 after a second fit from that one (least squares
    // alone: 1.05e-2 and 5.2e-3). The largest distance is from a mesh
    // vertex at a sharp corner near the end of the arm (the normals of its faces spread over
    // more than 90 degrees), which the smooth surface of one level rounds off.
    fit_corpus_mesh("rocker-arm.obj", false, [1.5e-2, 7e-3]);
}

/// Issue 18's goal, one Loop level under 1e-2, on the armadillo, whose 700-vertex cage misses
/// it (1.28e-2: its fingers and claws): the fit from cages of its own meets it by default
/// (from 1000 vertices, 9.71e-3; 42 s for both tries).
#[test]
fn the_armadillo_fits_under_a_hundredth_from_its_own_cages() {
    use cagegen::subdiv::{fit_own_cage, OwnCageOptions};
    let Some(mesh) = corpus_mesh("armadillo.obj") else {
        println!("skipped: the shared meshes are not here");
        return;
    };
    let own = OwnCageOptions::default();
    let r = fit_own_cage(
        &mesh,
        &CageOptions::default(),
        &own,
        &FitOptions::default(),
        |_, _| {},
    )
    .unwrap();
    // The tries stop at the first fit that meets the goal, and the best is kept (measured:
    // 1.28e-2 from 700 vertices, 9.71e-3 from 1000).
    let (last, before) = r.tries.split_last().unwrap();
    assert!(last.max_error <= own.goal, "{:?}", r.tries);
    assert!(
        before.iter().all(|t| t.max_error > own.goal),
        "{:?}",
        r.tries
    );
    assert_eq!(r.fit.max_error, last.max_error);
    assert_eq!(r.cage.mesh.positions.len(), last.vertices);
    assert_eq!(r.stopped, None);
    check_fit("armadillo.obj from its own cages", &mesh, &r.fit);
}

/// Issue 18's goal on every closed one-part shared mesh (by the manifest's facts: watertight,
/// manifold, one component; all but the open scans and the 26 bones): one Loop level from the
/// cages `fit_own_cage` builds with its defaults is at most 1e-2 (measured 8.05e-4 to
/// 9.71e-3, session 19; the fits that can miss it are in BENCHMARKS.md).
#[test]
#[ignore = "about 3 minutes; run with --ignored"]
fn every_closed_one_part_shared_mesh_fits_under_a_hundredth() {
    use cagegen::subdiv::{fit_own_cage, OwnCageOptions};
    let Some(dir) = common::shared_meshes() else {
        println!("skipped: the shared meshes are not here");
        return;
    };
    let meshes = common::manifest_meshes(&dir);
    let closed: Vec<&str> = meshes
        .iter()
        .filter(|m| m["watertight"] == true && m["manifold"] == true && m["components"] == 1)
        .map(|m| m["file"].as_str().unwrap())
        .collect();
    assert!(closed.len() >= 10, "{closed:?}");
    let own = OwnCageOptions::default();
    for file in closed {
        let mesh = cagegen::io::read_mesh(&dir.join(file)).unwrap();
        let (cage_opts, fit_opts) = (CageOptions::default(), FitOptions::default());
        let r = fit_own_cage(&mesh, &cage_opts, &own, &fit_opts, |_, _| {}).unwrap();
        println!("{file}: {:.3e} from {:?}", r.fit.max_error, r.tries);
        assert!(r.fit.max_error <= own.goal, "{file}: {:?}", r.tries);
    }
}

#[test]
fn fits_fandisk_with_catmull_clark() {
    // Measured: 4.4e-3 after one level (least squares alone: 7.6e-3).
    fit_corpus_mesh("fandisk.obj", true, [6e-3, f64::INFINITY]);
}

#[test]
fn fitting_is_scale_free() {
    // The same problem in other units and at another place gives the same normalized errors
    // and the same control points, mapped. The ellipsoid is jittered: in a symmetric setup a
    // mesh point can be exactly as far from two surface points, and rounding picks the foot.
    let mut mesh = jittered(common::sphere([0.0; 3], 1.0, 24), 0.002);
    for p in &mut mesh.positions {
        p[1] *= 0.8;
        p[2] *= 0.6;
    }
    let c = cage(&mesh, &CageOptions::default().with_resolution(6)).unwrap();
    let control = ControlMesh::Triangles {
        positions: c.mesh.positions.clone(),
        triangles: c.mesh.triangles.clone(),
    };
    let opts = FitOptions::default().with_iterations(4);
    let a = fit(&mesh, &control, &opts).unwrap();
    let (k, shift) = (250.0, DVec3::new(3.0, -7.0, 11.0));
    let map = |p: &[f64; 3]| (DVec3::from(*p) * k + shift).to_array();
    let big = TriMesh::new(
        mesh.positions.iter().map(map).collect(),
        mesh.triangles.clone(),
    );
    let big_control = ControlMesh::Triangles {
        positions: c.mesh.positions.iter().map(map).collect(),
        triangles: c.mesh.triangles.clone(),
    };
    let b = fit(&big, &big_control, &opts).unwrap();
    assert!((a.scale / b.scale / k - 1.0).abs() < 1e-12);
    assert!(
        (a.max_error / b.max_error - 1.0).abs() < 1e-6,
        "{} vs {}",
        a.max_error,
        b.max_error
    );
    assert!((a.rms_error / b.rms_error - 1.0).abs() < 1e-6);
    let mapped: Vec<[f64; 3]> = a.control.positions().iter().map(map).collect();

    assert!(max_diff(&mapped, b.control.positions()) < 1e-6 * k);
    check_fit("ellipsoid", &mesh, &a);
    assert!(a.max_error < 1e-2, "ellipsoid: max {}", a.max_error);
}

// ---------------------------------------------------------------------------------------------
// Fits of shapes built here (issue 18, item 5)
// ---------------------------------------------------------------------------------------------

/// A closed 2-manifold of the union of the overlapping parts of `soup`: their plain voxel cage
/// at resolution 128, which stands about half a voxel (0.2 % of the extent) off the parts.
fn union_surface(soup: &TriMesh) -> TriMesh {
    let opts = CageOptions::default()
        .with_homeomorphic(false)
        .with_resolution(128);
    cage(soup, &opts).unwrap().mesh
}

/// What `cagegen fit MESH` does without `--cage`, on a shape built here: a 700-vertex cage
/// of the shape's genus, then one Loop level, which must come within `bound` (max-norm, the
/// longest side 2).
fn fit_built_shape(name: &str, soup: TriMesh, genus: i64, bound: f64) {
    let mesh = union_surface(&soup);
    assert_eq!(
        cagegen::facts(&mesh).genus,
        Some(genus),
        "{name}: the union"
    );
    let c = cage(&mesh, &CageOptions::default().with_target_vertices(700)).unwrap();
    assert!(c.report.check.valid, "{name}: cage");
    assert_eq!(
        cagegen::facts(&c.mesh).genus,
        Some(genus),
        "{name}: cage genus"
    );
    let control = ControlMesh::Triangles {
        positions: c.mesh.positions.clone(),
        triangles: c.mesh.triangles.clone(),
    };
    let r = fit(&mesh, &control, &FitOptions::default()).unwrap();
    check_fit(name, &mesh, &r);
    assert!(r.max_error < bound, "{name}: max error {}", r.max_error);
}

/// About two minutes: run with `cargo test --release --test subdiv -- --ignored`.
#[test]
#[ignore]
fn fits_a_long_necked_quadruped() {
    fit_built_shape("quadruped", common::long_necked_quadruped(), 0, 1e-2);
}

#[test]
#[ignore]
fn fits_a_jug_with_two_handles() {
    fit_built_shape("jug", common::jug_with_two_handles(), 2, 1e-2);
}
