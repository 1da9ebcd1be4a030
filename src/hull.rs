//! Exact 3D convex hull of a point cloud, used by the cage checker to report the ratio of the cage
//! volume to the convex-hull volume of the input mesh. In: a slice of `[f64; 3]` points (any
//! order, any number of duplicates, exactly coplanar or cospherical subsets allowed). Out: a
//! closed, outward-oriented 2-manifold [`TriMesh`] whose vertices are exactly the extreme input
//! points (one per distinct position, numbered compactly in increasing input order), with each
//! planar facet of the hull triangulated as a fan of its corners; or its volume. The algorithm is
//! Quickhull (Barber, Dobkin, Huhdanpaa, "The Quickhull algorithm for convex hulls", ACM TOMS
//! 22(4), 1996, doi:10.1145/235815.235821) with conflict lists, started from the hull of the
//! extreme points along the 26 directions of {-1,0,1}^3 \ {0}, which also serves as the
//! Akl–Toussaint throw-away filter (Akl, Toussaint, "A fast convex hull algorithm", Inf. Proc.
//! Letters 7(5), 1978, doi:10.1016/0020-0190(78)90069-8): every point strictly inside that
//! polytope is dropped before the main loop. Every side-of-plane decision has the sign of
//! Shewchuk's exact `orient3d` (crate `robust`; a certified floating-point filter answers first
//! when its error bound proves the sign, `orient3d` otherwise), and a point is added only when it
//! is strictly above a face, so the incremental hull is always exactly the convex hull of the
//! points added so far; a final pass
//! merges exactly coplanar neighbouring triangles into facets and drops the vertices that lie in
//! the relative interior of a facet or of an edge, which is what makes the output vertices the
//! extreme points even for grids and repeated cube corners. Floating point only ranks candidates
//! (which point to add next) and never decides the shape.

use crate::geom::plane::Plane;
use crate::mesh::TriMesh;
use glam::DVec3;
use rayon::prelude::*;
use robust::{orient2d, orient3d, Coord, Coord3D};
use std::collections::HashMap;
use thiserror::Error;

/// Largest accepted absolute coordinate. Shewchuk's predicates are exact as long as no
/// intermediate product overflows; products of three coordinate differences stay far below
/// `f64::MAX` under this bound.
pub const MAX_COORDINATE: f64 = 1.0e60;

/// Why a convex hull could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum HullError {
    /// The point slice is empty.
    #[error("no input points")]
    Empty,
    /// Point `index` has a NaN or infinite coordinate.
    #[error("point {index} has a non-finite coordinate")]
    NonFinite {
        /// Index of the first offending point.
        index: usize,
    },
    /// Point `index` has a coordinate of magnitude above [`MAX_COORDINATE`].
    #[error("point {index} has a coordinate of magnitude above {MAX_COORDINATE:e}")]
    OutOfRange {
        /// Index of the first offending point.
        index: usize,
    },
    /// Fewer than four points were given.
    #[error("{count} points given; a 3D hull needs at least 4")]
    TooFewPoints {
        /// Number of points given.
        count: usize,
    },
    /// More points than `u32` indices can address.
    #[error("{count} points given; at most {} are supported", u32::MAX - 1)]
    TooManyPoints {
        /// Number of points given.
        count: usize,
    },
    /// The points span no volume: `dimension` is their affine dimension (0: all identical,
    /// 1: all collinear, 2: all coplanar), decided exactly.
    #[error("the points are degenerate: their affine dimension is {dimension}, not 3")]
    Degenerate {
        /// Affine dimension of the point set (0, 1 or 2).
        dimension: u8,
    },
    /// An internal invariant failed; this is a bug, please report it with the input.
    #[error("internal error in the convex hull (a bug, please report): {what}")]
    Bug {
        /// Which invariant failed.
        what: &'static str,
    },
}

/// The convex hull of `points` as a closed, outward-oriented (counter-clockwise seen from
/// outside) triangle mesh.
///
/// `points[i]` is a position in any consistent length unit. The result's positions are the
/// extreme points of the set (the corners of the hull), copied bit for bit from the input, one
/// per distinct position (the lowest input index wins among duplicates) and ordered by input
/// index; every planar facet with `k` corners is split into `k - 2` triangles. A hull with `V`
/// vertices has `2V - 4` triangles. Every input point lies inside or on the plane of every output
/// triangle, decided exactly, for coordinates whose magnitude is zero or within
/// `[1e-60, MAX_COORDINATE]` (smaller nonzero magnitudes can underflow inside the predicates).
///
/// Errors, checked in this order: [`HullError::Empty`]; [`HullError::NonFinite`] or
/// [`HullError::OutOfRange`] for the lowest-index point with a bad coordinate;
/// [`HullError::TooFewPoints`] (fewer than 4); [`HullError::TooManyPoints`];
/// [`HullError::Degenerate`] (no four points span a volume).
///
/// Expected time `O(n log h)`-ish for `n` points and `h` hull vertices; points strictly inside
/// the 26-direction extreme polytope are rejected in parallel with the rayon pool.
pub fn convex_hull(points: &[[f64; 3]]) -> Result<TriMesh, HullError> {
    let scan = validate(points)?;
    let mut hull = Quickhull::new(points, scan.lo, scan.hi);
    hull.run(&scan.extremes)?;
    hull.extract()
}

/// Volume of the convex hull of `points`, in the cube of the input length unit. Same errors as
/// [`convex_hull`]. The value is the exact hull's volume up to the rounding of an `f64` sum of
/// `2V - 4` tetrahedron volumes.
pub fn convex_hull_volume(points: &[[f64; 3]]) -> Result<f64, HullError> {
    Ok(mesh_volume(&convex_hull(points)?))
}

/// Signed volume enclosed by a closed triangle mesh (positive for an outward-oriented one), summed
/// as tetrahedra against the first vertex to keep the terms small.
fn mesh_volume(mesh: &TriMesh) -> f64 {
    let Some(origin) = mesh.positions.first() else {
        return 0.0;
    };
    let o = DVec3::from_array(*origin);
    let six_v: f64 = mesh
        .triangles
        .iter()
        .map(|t| {
            let a = DVec3::from_array(mesh.positions[t[0] as usize]) - o;
            let b = DVec3::from_array(mesh.positions[t[1] as usize]) - o;
            let c = DVec3::from_array(mesh.positions[t[2] as usize]) - o;
            a.dot(b.cross(c))
        })
        .sum();
    six_v / 6.0
}

fn validate(points: &[[f64; 3]]) -> Result<Scan, HullError> {
    if points.is_empty() {
        return Err(HullError::Empty);
    }
    let scan = scan(points);
    if let Some(index) = scan.first_bad {
        return Err(if points[index].iter().all(|c| c.is_finite()) {
            HullError::OutOfRange { index }
        } else {
            HullError::NonFinite { index }
        });
    }
    if points.len() < 4 {
        return Err(HullError::TooFewPoints {
            count: points.len(),
        });
    }
    if points.len() >= (u32::MAX - 1) as usize {
        return Err(HullError::TooManyPoints {
            count: points.len(),
        });
    }
    Ok(scan)
}

const NONE: u32 = u32::MAX;

#[inline]
fn c3(p: &[f64; 3]) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Six times the signed volume of `(a, b, c, d)`, exact in sign: positive iff `d` is strictly
/// above the plane of the triangle `a, b, c` (counter-clockwise seen from above). The magnitude
/// is only an estimate and is used to rank candidates.
#[inline]
fn height(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    -orient3d(c3(a), c3(b), c3(c), c3(d))
}

/// Exact collinearity: the three coordinate-plane projections of the cross product vanish.
fn collinear(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> bool {
    let o = |i: usize, j: usize| {
        orient2d(
            Coord { x: a[i], y: a[j] },
            Coord { x: b[i], y: b[j] },
            Coord { x: c[i], y: c[j] },
        )
    };
    o(0, 1) == 0.0 && o(1, 2) == 0.0 && o(2, 0) == 0.0
}

#[inline]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A point waiting in a face's conflict list.
#[derive(Clone, Copy, Debug, Default)]
struct Conflict {
    pos: [f64; 3],
    q: u32,
}

/// Conflict points per block of a face's list.
const BLOCK: usize = 12;

/// A piece of a face's conflict list: lists are chains of blocks drawn from one pool, so handing
/// points on streams through memory, and neither the many short lists nor their release costs
/// an allocation each.
#[derive(Clone, Copy, Debug)]
struct Block {
    items: [Conflict; BLOCK],
    len: u32,
    next: u32,
}

/// One triangle of the incremental hull. `nb[i]` is the triangle across the edge
/// `v[i] -> v[(i + 1) % 3]`. Its conflict points (strictly above it, not yet added) are in the
/// block chain starting at `head`; `far` (block, slot) is the one with the largest height
/// estimate `far_h`.
#[derive(Clone, Copy, Debug)]
struct Face {
    plane: Plane,
    v: [u32; 3],
    nb: [u32; 3],
    head: u32,
    far: (u32, u32),
    far_h: f64,
    /// Insertion stamps at which this face was last found visible / not visible.
    vis: u32,
    not_vis: u32,
    alive: bool,
    /// Bit i: the neighbour across edge i lies in the same plane (decided exactly when the edge
    /// is made; symmetric, as a zero orientation does not depend on the order of the points).
    flat: u8,
}

/// State of one hull computation; scratch vectors are kept between insertions.
struct Quickhull<'a> {
    pts: &'a [[f64; 3]],
    lo: [f64; 3],
    hi: [f64; 3],
    faces: Vec<Face>,
    free: Vec<u32>,
    /// Conflict-list blocks, with the points' coordinates stored alongside so that handing them
    /// on does not chase indices into the input; `free_blocks` are reusable.
    blocks: Vec<Block>,
    free_blocks: Vec<u32>,
    /// Scratch: (first vertex of the horizon edge, new face on it), to link the cone.
    starts: Vec<(u32, u32)>,
    stamp: u32,
    work: Vec<u32>,
    stack: Vec<u32>,
    visible: Vec<u32>,
    horizon: Vec<(u32, u8)>,
    new_faces: Vec<(u32, Plane)>,
}

impl<'a> Quickhull<'a> {
    /// `lo`, `hi`: the bounding box of `pts`.
    fn new(pts: &'a [[f64; 3]], lo: [f64; 3], hi: [f64; 3]) -> Self {
        Quickhull {
            pts,
            lo,
            hi,
            faces: Vec::new(),
            free: Vec::new(),
            blocks: Vec::new(),
            free_blocks: Vec::new(),
            starts: Vec::new(),
            stamp: 0,
            work: Vec::new(),
            stack: Vec::new(),
            visible: Vec::new(),
            horizon: Vec::new(),
            new_faces: Vec::new(),
        }
    }

    #[inline]
    fn p(&self, i: u32) -> &[f64; 3] {
        &self.pts[i as usize]
    }

    fn plane(&self, a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> Plane {
        Plane::new(a, b, c, &self.lo, &self.hi)
    }

    /// [`height`] of point `q` over face `f`, exact in sign.
    #[inline]
    fn side(&self, f: u32, q: u32) -> f64 {
        self.faces[f as usize].plane.side(self.p(q))
    }

    fn alloc(&mut self, v: [u32; 3], plane: Plane) -> u32 {
        let face = Face {
            plane,
            v,
            nb: [NONE; 3],
            head: NONE,
            far: (NONE, 0),
            far_h: 0.0,
            vis: 0,
            not_vis: 0,
            alive: true,
            flat: 0,
        };
        if let Some(f) = self.free.pop() {
            self.faces[f as usize] = face;
            f
        } else {
            self.faces.push(face);
            (self.faces.len() - 1) as u32
        }
    }

    fn push_conflict(&mut self, f: u32, c: Conflict, h: f64) {
        let head = self.faces[f as usize].head;
        let b = if head != NONE && (self.blocks[head as usize].len as usize) < BLOCK {
            head
        } else {
            let block = Block {
                items: [Conflict::default(); BLOCK],
                len: 0,
                next: head,
            };
            let b = if let Some(b) = self.free_blocks.pop() {
                let old = &mut self.blocks[b as usize];
                (old.len, old.next) = (0, head);
                b
            } else {
                self.blocks.push(block);
                (self.blocks.len() - 1) as u32
            };
            self.faces[f as usize].head = b;
            b
        };
        let block = &mut self.blocks[b as usize];
        let slot = block.len;
        block.items[slot as usize] = c;
        block.len += 1;
        let face = &mut self.faces[f as usize];
        // Duplicates travel together (same position, same tests) and tie here; preferring the
        // lowest index makes the surviving copy independent of the processing order.
        let better = face.far.0 == NONE
            || h > face.far_h
            || (h == face.far_h
                && c.q < self.blocks[face.far.0 as usize].items[face.far.1 as usize].q);
        if better {
            face.far = (b, slot);
            face.far_h = h;
        }
    }

    /// `extremes`: seed points, tried first in this order.
    fn run(&mut self, extremes: &[u32]) -> Result<(), HullError> {
        let [a, b, c, d] = match simplex_among(self.pts, extremes) {
            Ok(s) => s,
            // The 26 extremes can be coplanar while the whole set is not (a flat slab with one
            // point just above its middle); only an exact look at every point decides.
            Err(_) => simplex_among(self.pts, &(0..self.pts.len() as u32).collect::<Vec<_>>())?,
        };
        self.build_tetrahedron(a, b, c, d);
        // The extreme points are added first, by brute force over the few faces, so that the
        // seed polytope rejects as many points as possible in the parallel pass below.
        for &e in extremes {
            let found = (0..self.faces.len() as u32)
                .find(|&f| self.faces[f as usize].alive && self.side(f, e) > 0.0);
            if let Some(f) = found {
                let p = Conflict {
                    pos: *self.p(e),
                    q: e,
                };
                self.insert(p, f)?;
            }
        }
        self.assign_all();
        while let Some(f) = self.work.pop() {
            let face = &self.faces[f as usize];
            if face.alive && face.head != NONE {
                let p = self.blocks[face.far.0 as usize].items[face.far.1 as usize];
                self.insert(p, f)?;
            }
        }
        Ok(())
    }

    /// Faces of the tetrahedron `a, b, c, d`, where `d` is strictly below the plane of `a, b, c`.
    fn build_tetrahedron(&mut self, a: u32, b: u32, c: u32, d: u32) {
        let tris = [[a, b, c], [a, d, b], [a, c, d], [b, d, c]];
        for t in tris {
            let plane = self.plane(self.p(t[0]), self.p(t[1]), self.p(t[2]));
            self.alloc(t, plane);
        }
        for f in 0..4 {
            for i in 0..3 {
                let (u, v) = (tris[f][i], tris[f][(i + 1) % 3]);
                // Exactly one other face of a tetrahedron has the reversed edge.
                if let Some(g) =
                    (0..4).find(|&g| (0..3).any(|j| tris[g][j] == v && tris[g][(j + 1) % 3] == u))
                {
                    self.faces[f].nb[i] = g as u32;
                }
            }
        }
    }

    /// Hands every point strictly above some face of the current (seed) hull to the first such
    /// face. All other points are inside or on the seed polytope, whose corners are input points,
    /// so they can never be extreme (the Akl–Toussaint filter). A box verified to lie inside the
    /// seed polytope rejects most interior points with six comparisons.
    fn assign_all(&mut self) {
        let seed: Vec<(u32, Plane)> = (0..self.faces.len() as u32)
            .filter(|&f| self.faces[f as usize].alive)
            .map(|f| (f, self.faces[f as usize].plane))
            .collect();
        let inner = self.inner_box(&seed);
        let pts = self.pts;
        let assigned: Vec<(u32, f64)> = pts
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                if let Some((lo, hi)) = &inner {
                    if (0..3).all(|i| lo[i] < p[i] && p[i] < hi[i]) {
                        return (NONE, 0.0);
                    }
                }
                for (f, plane) in &seed {
                    let h = plane.side(p);
                    if h > 0.0 {
                        return (*f, h);
                    }
                }
                (NONE, 0.0)
            })
            .collect();
        // Live faces never outnumber 2h - 4 for h hull vertices, and every hull vertex beyond
        // the seed's is one of the points assigned now.
        let assigned_count = assigned.iter().filter(|a| a.0 != NONE).count();
        self.faces
            .reserve((2 * assigned_count + 64).saturating_sub(self.faces.len()));
        self.blocks.reserve(assigned_count / BLOCK + seed.len());
        for (q, &(f, h)) in assigned.iter().enumerate() {
            if f != NONE {
                let c = Conflict {
                    pos: pts[q],
                    q: q as u32,
                };
                self.push_conflict(f, c, h);
            }
        }
        for &(f, _) in &seed {
            if self.faces[f as usize].head != NONE {
                self.work.push(f);
            }
        }
    }

    /// An axis-aligned box inside the seed polytope: scaled from the seed's own box about its
    /// vertex centroid until the floating-point estimate fits, then accepted only if all eight
    /// corners are exactly inside or on every face.
    fn inner_box(&self, seed: &[(u32, Plane)]) -> Option<([f64; 3], [f64; 3])> {
        let mut verts: Vec<u32> = seed
            .iter()
            .flat_map(|&(f, _)| self.faces[f as usize].v)
            .collect();
        verts.sort_unstable();
        verts.dedup();
        let (vlo, vhi) = bounding_box(&verts.iter().map(|&v| *self.p(v)).collect::<Vec<_>>());
        let mut centre = [0.0; 3];
        for &v in &verts {
            for (c, x) in centre.iter_mut().zip(self.p(v)) {
                *c += x / verts.len() as f64;
            }
        }
        let half = [0, 1, 2].map(|i| 0.5 * (vhi[i] - vlo[i]));
        let mut t = f64::INFINITY;
        for (_, plane) in seed {
            let slack = -plane.estimate(&centre);
            let reach: f64 = (0..3).map(|i| plane.n[i].abs() * half[i]).sum();
            t = t.min(slack / reach);
        }
        if !(t.is_finite() && t > 0.0) {
            return None;
        }
        t *= 0.999;
        for _ in 0..8 {
            let lo = [0, 1, 2].map(|i| centre[i] - t * half[i]);
            let hi = [0, 1, 2].map(|i| centre[i] + t * half[i]);
            let fits = (0..8).all(|k| {
                let corner = [0, 1, 2].map(|i| if k & (1 << i) == 0 { lo[i] } else { hi[i] });
                seed.iter().all(|(_, plane)| {
                    let [a, b, c] = &plane.corners;
                    height(a, b, c, &corner) <= 0.0
                })
            });
            if fits {
                return Some((lo, hi));
            }
            t *= 0.5;
        }
        None
    }

    /// Adds point `apex`, which is strictly above face `f0`: deletes the faces it sees, cones the
    /// horizon to it and hands the orphaned conflict points to the new faces.
    fn insert(&mut self, apex: Conflict, f0: u32) -> Result<(), HullError> {
        let (p, p_pos) = (apex.q, apex.pos);
        self.find_visible(&p_pos, f0)?;
        self.cone_horizon(p, &p_pos)?;
        self.link_cone()?;
        self.hand_on_orphans(p);
        for k in 0..self.new_faces.len() {
            let nf = self.new_faces[k].0;
            if self.faces[nf as usize].head != NONE {
                self.work.push(nf);
            }
        }
        Ok(())
    }

    /// Collects in `visible` the faces that `p_pos` sees, searched from `f0` across edges, and
    /// in `horizon` the (visible face, edge) pairs whose neighbour it does not see.
    fn find_visible(&mut self, p_pos: &[f64; 3], f0: u32) -> Result<(), HullError> {
        self.stamp = self.stamp.checked_add(1).ok_or(HullError::Bug {
            what: "insertion stamp overflow",
        })?;
        let s = self.stamp;
        self.visible.clear();
        self.horizon.clear();
        self.new_faces.clear();
        self.stack.clear();
        self.faces[f0 as usize].vis = s;
        self.stack.push(f0);
        while let Some(f) = self.stack.pop() {
            self.visible.push(f);
            for i in 0..3 {
                let g = self.faces[f as usize].nb[i];
                let (g_vis, g_not_vis) = {
                    let gf = &self.faces[g as usize];
                    (gf.vis, gf.not_vis)
                };
                if g_vis == s {
                    continue;
                }
                if g_not_vis != s {
                    if self.faces[g as usize].plane.side(p_pos) > 0.0 {
                        self.faces[g as usize].vis = s;
                        self.stack.push(g);
                        continue;
                    }
                    self.faces[g as usize].not_vis = s;
                }
                self.horizon.push((f, i as u8));
            }
        }
        Ok(())
    }

    /// Makes a new face on each horizon edge u -> v (as oriented in its visible face) and point
    /// `p`, linked to the face beyond the edge; they are listed in `new_faces`.
    fn cone_horizon(&mut self, p: u32, p_pos: &[f64; 3]) -> Result<(), HullError> {
        for k in 0..self.horizon.len() {
            let (f, i) = self.horizon[k];
            let i = i as usize;
            let face = &self.faces[f as usize];
            let (u, v, g) = (face.v[i], face.v[(i + 1) % 3], face.nb[i]);
            let (pu, pv) = (face.plane.corners[i], face.plane.corners[(i + 1) % 3]);
            let plane = self.plane(&pu, &pv, p_pos);
            let nf = self.alloc([u, v, p], plane);
            let gface = &mut self.faces[g as usize];
            let j = (0..3)
                .find(|&j| gface.v[j] == v && gface.v[(j + 1) % 3] == u)
                .ok_or(HullError::Bug {
                    what: "horizon neighbour lacks the reversed edge",
                })?;
            gface.nb[j] = nf;
            // The edge is new, so its flatness is decided now, while both faces are at hand.
            let flat = plane.side(&gface.plane.corners[(j + 2) % 3]) == 0.0;
            gface.flat = (gface.flat & !(1 << j)) | (u8::from(flat) << j);
            let nface = &mut self.faces[nf as usize];
            nface.nb[0] = g;
            nface.flat = u8::from(flat);
            self.new_faces.push((nf, plane));
        }
        Ok(())
    }

    /// Links the new faces to each other: the face on u -> v meets the face on v -> w along
    /// v -> p.
    fn link_cone(&mut self) -> Result<(), HullError> {
        self.starts.clear();
        self.starts.extend(
            self.new_faces
                .iter()
                .map(|&(nf, _)| (self.faces[nf as usize].v[0], nf)),
        );
        // Horizons are short (six edges on average), where a scan beats sorting.
        let small = self.starts.len() <= 16;
        if !small {
            self.starts.sort_unstable();
        }
        if (small
            && (1..self.starts.len())
                .any(|i| self.starts[..i].iter().any(|s| s.0 == self.starts[i].0)))
            || (!small && self.starts.windows(2).any(|w| w[0].0 == w[1].0))
        {
            return Err(HullError::Bug {
                what: "horizon is not a simple cycle",
            });
        }
        for k in 0..self.new_faces.len() {
            let nf = self.new_faces[k].0;
            let v = self.faces[nf as usize].v[1];
            let found = if small {
                self.starts.iter().find(|s| s.0 == v).map(|s| s.1)
            } else {
                self.starts
                    .binary_search_by_key(&v, |&(u, _)| u)
                    .ok()
                    .map(|i| self.starts[i].1)
            };
            let m = found.ok_or(HullError::Bug {
                what: "horizon is not closed",
            })?;
            let w = self.faces[m as usize].plane.corners[1];
            let flat = u8::from(self.new_faces[k].1.side(&w) == 0.0);
            let nface = &mut self.faces[nf as usize];
            nface.nb[1] = m;
            nface.flat |= flat << 1;
            let mface = &mut self.faces[m as usize];
            mface.nb[2] = nf;
            mface.flat |= flat << 2;
        }
        Ok(())
    }

    /// Hands the conflict points of the visible faces (other than `p`, now added) to the first
    /// new face each is above, and deletes the visible faces.
    fn hand_on_orphans(&mut self, p: u32) {
        // Quickhull's lemma: a point above a deleted face that is above none of the new faces is
        // inside the new hull, so only the new faces need testing.
        for k in 0..self.visible.len() {
            let f = self.visible[k];
            let mut b = self.faces[f as usize].head;
            while b != NONE {
                let (len, next) = (self.blocks[b as usize].len, self.blocks[b as usize].next);
                for slot in 0..len as usize {
                    let c = self.blocks[b as usize].items[slot];
                    if c.q == p {
                        continue;
                    }
                    for m in 0..self.new_faces.len() {
                        let (nf, plane) = &self.new_faces[m];
                        let (nf, h) = (*nf, plane.side(&c.pos));
                        if h > 0.0 {
                            self.push_conflict(nf, c, h);
                            break;
                        }
                    }
                }
                // Block b is fully read and its successor saved, so it may be reused at once.
                self.free_blocks.push(b);
                b = next;
            }
            let face = &mut self.faces[f as usize];
            face.head = NONE;
            face.alive = false;
            self.free.push(f);
        }
    }

    /// Merges exactly coplanar neighbours into facets, keeps only the facet corners (the extreme
    /// points), fans each facet, and reindexes compactly in input order.
    fn extract(&self) -> Result<TriMesh, HullError> {
        // Compact the live faces in one streaming pass, so that the random accesses below go to
        // small arrays instead of the large face records.
        let mut compact = vec![NONE; self.faces.len()];
        let mut tris: Vec<[u32; 3]> = Vec::new();
        let mut raw_nbs: Vec<[u32; 3]> = Vec::new();
        let mut flat: Vec<u8> = Vec::new();
        for (f, face) in self.faces.iter().enumerate() {
            if face.alive {
                compact[f] = tris.len() as u32;
                tris.push(face.v);
                raw_nbs.push(face.nb);
                flat.push(face.flat);
            }
        }
        if flat.iter().all(|&b| b == 0) {
            // Simplicial hull (the usual case for real data): no vertex can lie inside a facet
            // or an edge, as that needs two coplanar neighbours, so every vertex is a corner.
            return Ok(self.reindexed(tris));
        }
        let nbs: Vec<[u32; 3]> = raw_nbs
            .iter()
            .map(|nb| nb.map(|g| compact.get(g as usize).copied().unwrap_or(NONE)))
            .collect();
        if nbs.iter().flatten().any(|&g| g == NONE) {
            return Err(HullError::Bug {
                what: "a live face has a dead neighbour",
            });
        }

        let mut out_tris: Vec<[u32; 3]> = Vec::with_capacity(tris.len());
        let mut walk = FacetWalk {
            tris: &tris,
            nbs: &nbs,
            flat: &flat,
            done: vec![false; tris.len()],
            group: Vec::new(),
            stack: Vec::new(),
            succ: HashMap::new(),
            ring: Vec::new(),
        };
        for t0 in 0..tris.len() {
            if flat[t0] == 0 {
                out_tris.push(tris[t0]);
                continue;
            }
            if walk.done[t0] {
                continue;
            }
            walk.gather(t0);
            walk.boundary()?;
            let corners = self.facet_corners(&walk.ring)?;
            for k in 1..corners.len() - 1 {
                out_tris.push([corners[0], corners[k], corners[k + 1]]);
            }
        }

        Ok(self.reindexed(out_tris))
    }

    /// The corners of the convex polygon with boundary `ring`: a boundary vertex collinear with
    /// its two boundary neighbours lies inside a hull edge, the corners are exactly the others.
    fn facet_corners(&self, ring: &[u32]) -> Result<Vec<u32>, HullError> {
        let r = ring.len();
        let corners: Vec<u32> = (0..r)
            .filter(|&k| {
                !collinear(
                    self.p(ring[(k + r - 1) % r]),
                    self.p(ring[k]),
                    self.p(ring[(k + 1) % r]),
                )
            })
            .map(|k| ring[k])
            .collect();
        if corners.len() < 3 {
            return Err(HullError::Bug {
                what: "facet has fewer than three corners",
            });
        }
        Ok(corners)
    }

    /// The mesh on the used input points only, numbered in increasing input order.
    fn reindexed(&self, mut tris: Vec<[u32; 3]>) -> TriMesh {
        let mut new_index = vec![NONE; self.pts.len()];
        for &v in tris.iter().flatten() {
            new_index[v as usize] = 0;
        }
        let mut positions = Vec::new();
        for (v, slot) in new_index.iter_mut().enumerate() {
            if *slot == 0 {
                *slot = positions.len() as u32;
                positions.push(self.pts[v]);
            }
        }
        for t in &mut tris {
            *t = t.map(|v| new_index[v as usize]);
        }
        TriMesh {
            positions,
            triangles: tris,
        }
    }
}

/// The compacted live faces of a finished hull, and the scratch for walking its facets (maximal
/// groups of exactly coplanar neighbours).
struct FacetWalk<'t> {
    tris: &'t [[u32; 3]],
    nbs: &'t [[u32; 3]],
    flat: &'t [u8],
    /// Faces already put in a facet.
    done: Vec<bool>,
    /// The faces of the current facet.
    group: Vec<usize>,
    stack: Vec<usize>,
    /// Boundary of the current facet: the vertex after each boundary vertex.
    succ: HashMap<u32, u32>,
    /// The boundary as one cycle of vertices.
    ring: Vec<u32>,
}

impl FacetWalk<'_> {
    /// Collects in `group` the facet of face `t0`, found across its flat edges.
    fn gather(&mut self, t0: usize) {
        self.group.clear();
        self.done[t0] = true;
        self.stack.push(t0);
        while let Some(t) = self.stack.pop() {
            self.group.push(t);
            for (i, &g) in self.nbs[t].iter().enumerate() {
                let g = g as usize;
                if self.flat[t] & (1 << i) != 0 && !self.done[g] {
                    self.done[g] = true;
                    self.stack.push(g);
                }
            }
        }
    }

    /// Puts the boundary of the facet in `group` into `ring`, as one cycle.
    fn boundary(&mut self) -> Result<(), HullError> {
        // The facet is a triangulated convex polygon, so its boundary is one simple cycle.
        self.succ.clear();
        for &t in &self.group {
            for i in 0..3 {
                if self.flat[t] & (1 << i) == 0
                    && self
                        .succ
                        .insert(self.tris[t][i], self.tris[t][(i + 1) % 3])
                        .is_some()
                {
                    return Err(HullError::Bug {
                        what: "facet boundary is not a simple cycle",
                    });
                }
            }
        }
        let Some(&start) = self.succ.keys().next() else {
            return Err(HullError::Bug {
                what: "closed coplanar region without boundary",
            });
        };
        self.ring.clear();
        let mut u = start;
        loop {
            self.ring.push(u);
            u = *self.succ.get(&u).ok_or(HullError::Bug {
                what: "facet boundary is not closed",
            })?;
            if u == start {
                break;
            }
            if self.ring.len() > self.succ.len() {
                return Err(HullError::Bug {
                    what: "facet boundary does not return to its start",
                });
            }
        }
        if self.ring.len() != self.succ.len() {
            return Err(HullError::Bug {
                what: "facet boundary has several cycles",
            });
        }
        Ok(())
    }
}

fn bounding_box(pts: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let init = || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    pts.par_chunks(8192)
        .map(|chunk| {
            let (mut lo, mut hi) = init();
            for p in chunk {
                for i in 0..3 {
                    lo[i] = lo[i].min(p[i]);
                    hi[i] = hi[i].max(p[i]);
                }
            }
            (lo, hi)
        })
        .reduce(init, |(alo, ahi), (blo, bhi)| {
            (
                [0, 1, 2].map(|i| alo[i].min(blo[i])),
                [0, 1, 2].map(|i| ahi[i].max(bhi[i])),
            )
        })
}

/// The 13 directions of {-1,0,1}^3 \ {0} up to sign; each gives a minimum and a maximum point.
const DIRECTIONS: [[f64; 3]; 13] = [
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, 1.0, -1.0],
    [1.0, 1.0, 1.0],
    [1.0, 1.0, -1.0],
    [1.0, -1.0, 1.0],
    [1.0, -1.0, -1.0],
];

/// What one pass over the input finds: the extreme points along the 26 directions (deduplicated,
/// sorted; floating point ranks them, as any input points make a valid seed), the bounding box,
/// and the lowest index of a point with a non-finite or out-of-range coordinate.
struct Scan {
    extremes: Vec<u32>,
    lo: [f64; 3],
    hi: [f64; 3],
    first_bad: Option<usize>,
}

fn scan(pts: &[[f64; 3]]) -> Scan {
    const CHUNK: usize = 8192;
    // Per direction: (min value, its index, max value, its index), lowest index on ties.
    type Ext = [(f64, u32, f64, u32); 13];
    let init: Ext = [(f64::INFINITY, NONE, f64::NEG_INFINITY, NONE); 13];
    let (ext, first_bad) = pts
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut acc = init;
            let mut bad = None;
            for (j, p) in chunk.iter().enumerate() {
                if p.iter().any(|x| !x.is_finite() || x.abs() > MAX_COORDINATE) {
                    bad = bad.or(Some(c * CHUNK + j));
                    continue;
                }
                let i = (c * CHUNK + j) as u32;
                for (e, d) in acc.iter_mut().zip(&DIRECTIONS) {
                    let s = dot(d, p);
                    if s < e.0 {
                        e.0 = s;
                        e.1 = i;
                    }
                    if s > e.2 {
                        e.2 = s;
                        e.3 = i;
                    }
                }
            }
            (acc, bad)
        })
        .reduce(
            || (init, None),
            |(mut a, abad), (b, bbad)| {
                for (x, y) in a.iter_mut().zip(&b) {
                    if y.0 < x.0 || (y.0 == x.0 && y.1 < x.1) {
                        (x.0, x.1) = (y.0, y.1);
                    }
                    if y.2 > x.2 || (y.2 == x.2 && y.3 < x.3) {
                        (x.2, x.3) = (y.2, y.3);
                    }
                }
                let bad = match (abad, bbad) {
                    (Some(x), Some(y)) => Some(x.min(y)),
                    (x, y) => x.or(y),
                };
                (a, bad)
            },
        );
    let mut extremes: Vec<u32> = ext.iter().flat_map(|e| [e.1, e.3]).collect();
    extremes.retain(|&i| i != NONE);
    extremes.sort_unstable();
    extremes.dedup();
    // The first three directions are the axes, whose dot products are the coordinates exactly.
    Scan {
        extremes,
        lo: [ext[0].0, ext[1].0, ext[2].0],
        hi: [ext[0].2, ext[1].2, ext[2].2],
        first_bad,
    }
}

/// Four of the `cand` points spanning a tetrahedron, as `[a, b, c, d]` with `d` strictly below
/// the plane of `a, b, c`. Floating point picks large candidates, exact predicates confirm them,
/// and exact scans of `cand` are the fallback, so `Degenerate` means that the affine dimension of
/// the `cand` points really is below 3.
fn simplex_among(pts: &[[f64; 3]], cand: &[u32]) -> Result<[u32; 4], HullError> {
    let p = |i: u32| &pts[i as usize];
    let v = |i: u32| DVec3::from_array(pts[i as usize]);
    let argmax = |key: &dyn Fn(u32) -> f64| -> Option<u32> {
        let mut best: Option<(f64, u32)> = None;
        for &i in cand {
            let k = key(i);
            if best.is_none_or(|(bk, _)| k > bk) {
                best = Some((k, i));
            }
        }
        best.map(|(_, i)| i)
    };
    let a = *cand.first().ok_or(HullError::Degenerate { dimension: 0 })?;
    // b: farthest from a among the points at another position (ranked by a key that is -1 at a's
    // position, so any distinct point beats it even when the squared distance underflows).
    let b = argmax(&|i| {
        if p(i) == p(a) {
            -1.0
        } else {
            v(i).distance_squared(v(a))
        }
    })
    .filter(|&b| p(b) != p(a))
    .ok_or(HullError::Degenerate { dimension: 0 })?;
    let ab = v(b) - v(a);
    let c = argmax(&|i| ab.cross(v(i) - v(a)).length_squared())
        .filter(|&c| !collinear(p(a), p(b), p(c)))
        .or_else(|| cand.iter().copied().find(|&c| !collinear(p(a), p(b), p(c))))
        .ok_or(HullError::Degenerate { dimension: 1 })?;
    let normal = ab.cross(v(c) - v(a));
    let d = argmax(&|i| normal.dot(v(i) - v(a)).abs())
        .filter(|&d| height(p(a), p(b), p(c), p(d)) != 0.0)
        .or_else(|| {
            cand.iter()
                .copied()
                .find(|&d| height(p(a), p(b), p(c), p(d)) != 0.0)
        })
        .ok_or(HullError::Degenerate { dimension: 2 })?;
    if height(p(a), p(b), p(c), p(d)) > 0.0 {
        Ok([a, c, b, d])
    } else {
        Ok([a, b, c, d])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64.
    fn rng(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The static filter must never give a sign that differs from `orient3d`. The hard cases are
    /// points within a few ulps of the plane (where the filter must defer), for triangles of all
    /// shapes, sizes and offsets from the origin.
    #[test]
    fn plane_filter_agrees_with_orient3d() {
        let mut s = 42u64;
        let mut deferred = 0;
        let mut decided_near = 0;
        for case in 0..20_000 {
            let scale = 2f64.powi((case % 13) * 4 - 24);
            let offset = [1e3, -7e2, 3e1].map(|c| c * (case % 3) as f64);
            let pt = |s: &mut u64| [0, 1, 2].map(|i| offset[i] + scale * (2.0 * rng(s) - 1.0));
            let a = pt(&mut s);
            let b = pt(&mut s);
            let mut c = pt(&mut s);
            if case % 4 == 1 {
                // Sliver: c near the midpoint of ab.
                let t = 1e-9 * scale;
                c = [0, 1, 2].map(|i| 0.5 * (a[i] + b[i]) + t * (rng(&mut s) - 0.5));
            }
            let mut queries = Vec::new();
            for _ in 0..8 {
                let (u, v) = (3.0 * rng(&mut s) - 1.0, 3.0 * rng(&mut s) - 1.0);
                let on = [0, 1, 2].map(|i| a[i] + u * (b[i] - a[i]) + v * (c[i] - a[i]));
                for k in [-3i64, -1, 0, 1, 3] {
                    let axis = (rng(&mut s) * 3.0) as usize;
                    let mut q = on;
                    q[axis] = f64::from_bits((q[axis].to_bits() as i64 + k) as u64);
                    queries.push(q);
                }
                // Exactly on the plane through a corner, and far off it.
                queries.push(a);
                queries.push([0, 1, 2].map(|i| on[i] + scale * (rng(&mut s) - 0.5)));
            }
            let mut all = queries.clone();
            all.extend([a, b, c]);
            let (lo, hi) = bounding_box(&all);
            let plane = Plane::new(&a, &b, &c, &lo, &hi);
            for q in &queries {
                let exact = height(&a, &b, &c, q);
                let filtered = plane.side(q);
                assert_eq!(
                    exact.partial_cmp(&0.0),
                    filtered.partial_cmp(&0.0),
                    "case {case}: {a:?} {b:?} {c:?} {q:?}"
                );
                let est = plane.estimate(q);
                if est.abs() <= plane.bound {
                    deferred += 1;
                } else if exact.abs() < 1e-6 * scale.powi(3) {
                    decided_near += 1;
                }
            }
        }
        // Both branches were exercised, including fast decisions very close to the plane.
        assert!(
            deferred > 1000 && decided_near > 1000,
            "{deferred} {decided_near}"
        );
    }

    /// Inserts `pts` one by one in the given order (not Quickhull's farthest-first order), each
    /// at a visible face found by brute force, as the seed phase does for the 26 extremes.
    fn hull_in_order(pts: &[[f64; 3]]) -> Result<TriMesh, HullError> {
        let (lo, hi) = bounding_box(pts);
        let mut qh = Quickhull::new(pts, lo, hi);
        let all: Vec<u32> = (0..pts.len() as u32).collect();
        let [a, b, c, d] = simplex_among(pts, &all)?;
        qh.build_tetrahedron(a, b, c, d);
        for &e in &all {
            let found = (0..qh.faces.len() as u32)
                .find(|&f| qh.faces[f as usize].alive && qh.side(f, e) > 0.0);
            if let Some(f) = found {
                qh.insert(
                    Conflict {
                        pos: pts[e as usize],
                        q: e,
                    },
                    f,
                )?;
            }
        }
        qh.extract()
    }

    /// Closed, consistently oriented, every input point inside or on every face.
    fn assert_closed_convex(pts: &[[f64; 3]], m: &TriMesh) {
        let mut edges = std::collections::HashSet::new();
        for t in &m.triangles {
            for i in 0..3 {
                assert!(edges.insert((t[i], t[(i + 1) % 3])), "directed edge twice");
            }
        }
        for &(u, v) in &edges {
            assert!(edges.contains(&(v, u)), "open edge");
        }
        let v = m.positions.len() as i64;
        assert_eq!(v - edges.len() as i64 / 2 + m.triangles.len() as i64, 2);
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            assert!(
                pts.iter().all(|q| height(&a, &b, &c, q) <= 0.0),
                "point outside"
            );
        }
    }

    /// Arbitrary insertion orders on lattice sets (coplanar faces everywhere, points landing on
    /// facet planes and edge lines) must keep the incremental hull exact: same corners as the
    /// farthest-first run, closed and convex.
    #[test]
    fn any_insertion_order_gives_the_same_hull() {
        let mut s = 7u64;
        for case in 0..300 {
            let side = 2 + case % 5;
            let n = 5 + (rng(&mut s) * 60.0) as usize;
            let pts: Vec<[f64; 3]> = (0..n)
                .map(|_| [0, 1, 2].map(|_| (rng(&mut s) * side as f64).floor()))
                .collect();
            let in_order = hull_in_order(&pts);
            let quick = convex_hull(&pts);
            match (&in_order, &quick) {
                (Ok(a), Ok(b)) => {
                    assert_closed_convex(&pts, a);
                    assert_eq!(a.positions, b.positions, "case {case}");
                }
                (Err(HullError::Degenerate { .. }), Err(HullError::Degenerate { .. })) => {}
                _ => panic!("case {case}: {in_order:?} vs {quick:?}"),
            }
        }
    }
}
