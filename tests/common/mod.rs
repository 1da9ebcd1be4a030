//! Shared helpers of the integration tests: small meshes built in code, and the shared test
//! corpus (`../shared/meshes`, or `CAGEGEN_MESHES`), skipped with a printed reason when absent.
#![allow(dead_code)]

use cagegen::TriMesh;
use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::PathBuf;

/// A UV sphere of radius `r` about `c`, outward, with `n` rings.
pub fn sphere(c: [f64; 3], r: f64, n: usize) -> TriMesh {
    let mut m = TriMesh::default();
    let p = |x: f64, y: f64, z: f64| [c[0] + r * x, c[1] + r * y, c[2] + r * z];
    m.positions.push(p(0.0, 0.0, 1.0));
    for i in 1..n {
        let th = PI * i as f64 / n as f64;
        for j in 0..2 * n {
            let ph = PI * j as f64 / n as f64;
            m.positions
                .push(p(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
        }
    }
    m.positions.push(p(0.0, 0.0, -1.0));
    let ring = |i: usize, j: usize| (1 + (i - 1) * 2 * n + j % (2 * n)) as u32;
    let last = (m.positions.len() - 1) as u32;
    for j in 0..2 * n {
        m.triangles.push([0, ring(1, j), ring(1, j + 1)]);
        m.triangles.push([last, ring(n - 1, j + 1), ring(n - 1, j)]);
    }
    for i in 1..n - 1 {
        for j in 0..2 * n {
            let (a, b, cc, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            m.triangles.push([a, cc, d]);
            m.triangles.push([a, d, b]);
        }
    }
    m
}

/// An axis-aligned box from `lo` to `hi`, outward, 12 triangles.
pub fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> TriMesh {
    let mut m = TriMesh::default();
    for i in 0..8u32 {
        m.positions.push([
            if i & 1 != 0 { hi[0] } else { lo[0] },
            if i & 2 != 0 { hi[1] } else { lo[1] },
            if i & 4 != 0 { hi[2] } else { lo[2] },
        ]);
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

/// A torus about the z axis with radii `big` and `small`, outward.
pub fn torus(big: f64, small: f64, nu: usize, nv: usize) -> TriMesh {
    let mut m = TriMesh::default();
    for i in 0..nu {
        let u = 2.0 * PI * i as f64 / nu as f64;
        for j in 0..nv {
            let v = 2.0 * PI * j as f64 / nv as f64;
            let rr = big + small * v.cos();
            m.positions
                .push([rr * u.cos(), rr * u.sin(), small * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + j % nv) as u32;
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            m.triangles.push([a, b, c]);
            m.triangles.push([a, c, d]);
        }
    }
    m
}

/// Both meshes as one.
pub fn concat(a: &TriMesh, b: &TriMesh) -> TriMesh {
    let mut m = a.clone();
    let off = m.positions.len() as u32;
    m.positions.extend_from_slice(&b.positions);
    m.triangles
        .extend(b.triangles.iter().map(|t| t.map(|i| i + off)));
    m
}

/// The shared mesh folder, or `None` (with the reason printed) when it is not there.
pub fn shared_meshes() -> Option<PathBuf> {
    let dir = std::env::var_os("CAGEGEN_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/meshes")));
    if dir.join("manifest.json").is_file() {
        Some(dir)
    } else {
        println!(
            "skipped: the shared test meshes are not at {} (set CAGEGEN_MESHES)",
            dir.display()
        );
        None
    }
}

/// The manifest's entries of the shared meshes in `dir` (each mesh's facts: `file`, `genus`,
/// `components`, `watertight`, ...); empty when the manifest cannot be read.
pub fn manifest_meshes(dir: &std::path::Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap_or_default();
    let manifest: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    manifest["meshes"].as_array().cloned().unwrap_or_default()
}

/// Icosphere: icosahedron with `levels` midpoint subdivisions, vertices on the sphere of
/// `radius` around `center`, outward. Its faces lie inside the sphere, at least
/// `radius * cos(largest vertex-to-face-centre angle)` from the centre.
pub fn icosphere(levels: u32, radius: f64, center: [f64; 3]) -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut p: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::new();
        let mut m = |a: u32, b: u32, p: &mut Vec<[f64; 3]>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (x, y) = (p[a as usize], p[b as usize]);
                p.push([
                    0.5 * (x[0] + y[0]),
                    0.5 * (x[1] + y[1]),
                    0.5 * (x[2] + y[2]),
                ]);
                p.len() as u32 - 1
            })
        };
        for &[a, b, c] in &tris {
            let (ab, bc, ca) = (m(a, b, &mut p), m(b, c, &mut p), m(c, a, &mut p));
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    for q in &mut p {
        let l = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
        *q = [
            center[0] + q[0] / l * radius,
            center[1] + q[1] / l * radius,
            center[2] + q[2] / l * radius,
        ];
    }
    TriMesh {
        positions: p,
        triangles: tris,
    }
}

/// SplitMix64: deterministic inputs without a random-number crate, so failures reproduce.
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// A plate of `nx` by `ny` unit cells, `thickness` thick, with a square through-hole at each
/// cell of `holes` (no two holes may touch, even at a corner, or an edge would be shared by
/// four faces). Closed, outward, manifold, genus `holes.len()`; vertices on the integer grid.
pub fn drilled_plate(nx: usize, ny: usize, thickness: f64, holes: &[(usize, usize)]) -> TriMesh {
    let hole: std::collections::HashSet<(usize, usize)> = holes.iter().copied().collect();
    let solid = |i: i64, j: i64| {
        i >= 0
            && j >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && !hole.contains(&(i as usize, j as usize))
    };
    let mut m = TriMesh::default();
    let mut ids: HashMap<(usize, usize, usize), u32> = HashMap::new();
    let mut v = |i: usize, j: usize, z: usize, m: &mut TriMesh| {
        *ids.entry((i, j, z)).or_insert_with(|| {
            m.positions.push([i as f64, j as f64, z as f64 * thickness]);
            m.positions.len() as u32 - 1
        })
    };
    for i in 0..nx {
        for j in 0..ny {
            if !solid(i as i64, j as i64) {
                continue;
            }
            let c = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let top = c.map(|(a, b)| v(a, b, 1, &mut m));
            let bot = c.map(|(a, b)| v(a, b, 0, &mut m));
            m.triangles
                .extend([[top[0], top[1], top[2]], [top[0], top[2], top[3]]]);
            m.triangles
                .extend([[bot[0], bot[2], bot[1]], [bot[0], bot[3], bot[2]]]);
            // A wall on each side that borders a hole or the outside.
            for (di, dj, p, q) in [(1, 0, 1, 2), (-1, 0, 3, 0), (0, 1, 2, 3), (0, -1, 0, 1)] {
                if !solid(i as i64 + di, j as i64 + dj) {
                    m.triangles
                        .extend([[bot[p], bot[q], top[q]], [bot[p], top[q], top[p]]]);
                }
            }
        }
    }
    m
}

/// `k` holes spread evenly over an `nx` by `ny` plate, none touching another or the rim.
pub fn spread_holes(nx: usize, ny: usize, k: usize) -> Vec<(usize, usize)> {
    let cols = ((k * nx) as f64 / ny as f64).sqrt().ceil().max(1.0) as usize;
    let rows = k.div_ceil(cols);
    (0..k)
        .map(|h| {
            let (r, c) = (h / cols, h % cols);
            let x = ((c as f64 + 0.5) * nx as f64 / cols as f64) as usize;
            let y = ((r as f64 + 0.5) * ny as f64 / rows as f64) as usize;
            (x, y)
        })
        .collect()
}

/// A chain of `k` interlinked rings (tori of radii `big`, `small`), alternately in the xz
/// and xy planes, each threaded through the last: `k` components of genus 1.
pub fn ring_chain(k: usize, big: f64, small: f64) -> TriMesh {
    let mut m = TriMesh::default();
    for r in 0..k {
        let mut t = torus(big, small, 48, 12);
        for p in &mut t.positions {
            // Odd rings stand up (in the xz plane) so that they pass through their neighbours.
            if r % 2 == 1 {
                *p = [p[0], p[2], p[1]];
            }
            p[0] += r as f64 * 1.5 * big;
        }
        if r % 2 == 1 {
            // The swap of y and z mirrors the ring; turn its faces back outward.
            for f in &mut t.triangles {
                f.swap(1, 2);
            }
        }
        m = concat(&m, &t);
    }
    m
}

/// A unit sphere with `k` handles: tori of radii `big`, `small` centred on the sphere's
/// surface, half sunk into it. One cage component holds the sphere and the tori, and the
/// union's genus is `k`.
pub fn sphere_with_handles(k: usize, big: f64, small: f64) -> TriMesh {
    let mut m = icosphere(3, 1.0, [0.0; 3]);
    for h in 0..k {
        // Handles around the equator, each ring in the plane through the sphere's axis.
        let a = 2.0 * PI * h as f64 / k as f64;
        let (c, s) = (a.cos(), a.sin());
        let mut t = torus(big, small, 48, 12);
        for p in &mut t.positions {
            // The torus lies in the xy plane; stand it in the plane spanned by the radial
            // direction (c, s, 0) and z, then move its centre onto the sphere.
            // (x, y, z) -> x along the radial direction, y along z, z along the tangent
            // (s, -c, 0): a rotation, so the faces stay outward.
            let (x, y, z) = (p[0], p[1], p[2]);
            *p = [x * c + z * s + c, x * s - z * c + s, y];
        }
        m = concat(&m, &t);
    }
    m
}

/// A block `side` x `side` x `height` with one square hole `hole` wide through its middle
/// (along z): genus 1, 64 triangles, the hole as small beside the block as asked.
pub fn holed_block(side: f64, hole: f64, height: f64) -> TriMesh {
    let a = 0.5 * (side - hole);
    let at = [0.0, a, a + hole, side];
    mapped(&drilled_plate(3, 3, 1.0, &[(1, 1)]), |p| {
        [at[p[0] as usize], at[p[1] as usize], p[2] * height]
    })
}

/// `m` moved by `f`, point by point (an affine map keeps it outward when its determinant is
/// positive).
pub fn mapped(m: &TriMesh, f: impl Fn([f64; 3]) -> [f64; 3]) -> TriMesh {
    TriMesh::new(
        m.positions.iter().map(|&p| f(p)).collect(),
        m.triangles.clone(),
    )
}

/// An ellipsoid about `c` with semi-axes `r`, turned by `tilt` radians about the y axis
/// (from x toward z), outward.
pub fn ellipsoid(c: [f64; 3], r: [f64; 3], tilt: f64, rings: usize) -> TriMesh {
    let (s, co) = tilt.sin_cos();
    mapped(&sphere([0.0; 3], 1.0, rings), |p| {
        let [x, y, z] = [p[0] * r[0], p[1] * r[1], p[2] * r[2]];
        [c[0] + co * x - s * z, c[1] + y, c[2] + s * x + co * z]
    })
}

/// Every mesh of `parts` as one (overlapping, so the union is what a cage sees).
pub fn union_of(parts: &[TriMesh]) -> TriMesh {
    parts.iter().fold(TriMesh::default(), |m, p| concat(&m, p))
}

/// A long-necked quadruped, 2.5 long and 2.5 high, genus 0: a body, four legs 0.16 thick,
/// a neck 1.5 long rising at 50 degrees, and a head, as overlapping ellipsoids.
pub fn long_necked_quadruped() -> TriMesh {
    let mut parts = vec![ellipsoid([0.0, 0.0, 1.0], [1.0, 0.35, 0.35], 0.0, 32)];
    for (x, y) in [(0.7, 0.2), (0.7, -0.2), (-0.7, 0.2), (-0.7, -0.2)] {
        parts.push(ellipsoid([x, y, 0.5], [0.08, 0.08, 0.55], 0.0, 24));
    }
    let tilt = 50f64.to_radians();
    parts.push(ellipsoid([1.3, 0.0, 1.55], [0.75, 0.1, 0.1], tilt, 32));
    parts.push(ellipsoid([1.85, 0.0, 2.15], [0.28, 0.11, 0.11], 0.0, 24));
    union_of(&parts)
}

/// A jug with two handles, genus 2: a body of radius 1 (1.3 high) and two rings of radius
/// 0.55 and thickness 0.16 standing in the xz plane on either side, half sunk into it.
pub fn jug_with_two_handles() -> TriMesh {
    let body = ellipsoid([0.0; 3], [1.0, 1.0, 1.3], 0.0, 40);
    // The torus about z, stood up about x (y -> z, z -> -y keeps the orientation) and moved.
    let ring = torus(0.55, 0.08, 64, 16);
    let handle = |cx: f64| mapped(&ring, move |p| [p[0] + cx, -p[2], p[1] + 0.1]);
    union_of(&[body, handle(1.05), handle(-1.05)])
}
