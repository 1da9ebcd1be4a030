//! Where a voxel solid closes the mesh's tunnels, and how wide each is.
//!
//! **In:** the mesh, its [`MeshIndex`], the frame and the grid of a voxel cage whose genus falls
//! short of the mesh's. **Out:** the closed tunnels found ([`LocatedTunnel`]): the box of the
//! mesh walls across each, the narrowest gap between them, and how many handles it closes.
//!
//! Not in the paper, which only raises the resolution until the genus matches (section 3.6).
//! A tunnel the grid closes is a gap between two walls of the mesh that face each other,
//! bridged by feature voxels (their dilated boxes meet both walls). So a feature voxel is a
//! *gap voxel* when, within its reach (half its dilated box's diagonal), two mesh faces face
//! each other: normals more than 120 degrees apart, each face's nearest point in front of the
//! other face (tested on the nearest face point of each of 26 normal directions). The two sides
//! of a thin plate face away from each other and do not count. Gap voxels are grouped
//! (26-connected), and a group closes tunnels
//! when taking it out of the solid lowers the solid's Euler characteristic (vertices - edges +
//! faces - cubes of its closed cubes, which is components - tunnels + cavities): each tunnel
//! it opens lowers it by one. A group in a narrow groove or a sharp concave crease leaves the
//! characteristic as it is and is not reported. A tunnel that the mesh's own
//! self-intersections shut is not told apart here; the pipeline counts the mesh's crossings in
//! each closing component's box (`ClosedTunnels::crossings`, tested on a torus plugged by a
//! sphere through its hole), which may also hold crossings unrelated to the tunnel.
//!
//! What it finds, measured (session 11): on drilled plates, every hole narrower than a cell
//! (6 of 6 at `min_tunnel` 0.1; 21 of the 22 that resolution 128 leaves closed in the
//! 24-hole part), each at its hole and 1.0 wide (the holes are 1 wide). A tunnel between
//! walls more than a cell apart, closed because the feature voxels of both walls meet (the
//! handles of a sphere, rings threaded through each other, at resolution 16), has no voxel
//! that reaches both walls and is not found; a longer reach (1.2 to 2 cells) found them but
//! its larger groups, taken out, also cut through the mesh's thin parts and counted 2 to 4
//! times the tunnels closed. The count is the solid's: a group may also cut through parts of
//! the mesh thinner than a cell, and open more than the cage closes (the fertility at
//! resolution 19: one group of 5 where the cage closes 1). Groups are taken in order while
//! their counts fit in what the cage closes; one that does not fit is left out, and the
//! component's box is then all the report says (the fertility at 19; at 16 one group of 2 of
//! the 3 closed is reported).

use crate::frame::Frame;
use crate::geom::predicates::closest_point_triangle;
use crate::mesh::{MeshIndex, TriMesh};
use crate::repair::attach_nonmanifold_edges;
use crate::voxel::{mark_features, Field, Grid, Voxel};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{HashMap, HashSet};

/// Two faces face each other when their normals' dot product is below this (120 degrees).
const FACING: f64 = -0.5;

/// One closed tunnel of the mesh, found where the voxel solid bridges its walls.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct LocatedTunnel {
    /// Where: the box of the mesh wall points found across the gap, `[min, max]`.
    pub bounds: [[f64; 3]; 2],
    /// The narrowest gap found between the facing walls (absolute).
    pub width: f64,
    /// Handles this bridge closes.
    pub count: i64,
    /// Where in the grid's frame, and across which frame axes the gap runs: what a local
    /// refinement must split to open it.
    #[serde(skip)]
    pub(crate) site: Site,
}

/// A located tunnel in the frame of its grid.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Site {
    /// The box of the wall points, frame coordinates.
    pub(crate) lo: DVec3,
    pub(crate) hi: DVec3,
    /// The frame axes some gap of the bridge runs along (at least 0.3 of its length): cells
    /// narrower along those open it, the others need not change.
    pub(crate) axes: [bool; 3],
}

/// A gap voxel: its index, the gap across it and the two wall points.
struct Gap {
    voxel: usize,
    width: f64,
    walls: [DVec3; 2],
}

/// The mesh's tunnels that the voxel solid of `mesh` on `grid` closes, in the order of their
/// first voxel, holding at most `closed` tunnels in all (what the cage closes): a group that
/// would take the sum past it opens more in the solid than the cage closes (it cuts through
/// the mesh's parts thinner than a cell too) and is left out.
pub(crate) fn locate_closed_tunnels(
    mesh: &TriMesh,
    index: &MeshIndex,
    frame: &Frame,
    grid: &Grid,
    closed: i64,
) -> Vec<LocatedTunnel> {
    let mut left = closed;
    bridges(mesh, index, frame, grid, 1.0)
        .filter(|t| {
            let fits = t.count <= left;
            left -= if fits { t.count } else { 0 };
            fits
        })
        .collect()
}

/// Where a local refinement may open the tunnels the voxel solid on `grid` closes: the
/// bridges found with twice the reach, each opening at least one handle of the solid. The
/// longer reach also finds tunnels wider than a cell, closed where the feature voxels of both
/// walls meet; its groups may cut through parts of the mesh thinner than a cell as well and
/// count more than the cage closes, which costs a refinement only some needless cells.
pub(crate) fn refinement_sites(
    mesh: &TriMesh,
    index: &MeshIndex,
    frame: &Frame,
    grid: &Grid,
) -> Vec<LocatedTunnel> {
    bridges(mesh, index, frame, grid, 2.0).collect()
}

/// The groups of gap voxels (within `reach` times half their dilated box's diagonal of two
/// facing walls) whose removal opens some handle of the voxel solid on `grid`, in the order
/// of their first voxel.
fn bridges<'a>(
    mesh: &TriMesh,
    index: &MeshIndex,
    frame: &'a Frame,
    grid: &Grid,
    reach: f64,
) -> impl Iterator<Item = LocatedTunnel> + 'a {
    // The same solid the voxel cage was extracted from.
    let mut field = mark_features(mesh, grid);
    field.flood_fill();
    attach_nonmanifold_edges(&mut field);
    let gaps = gap_voxels(&field, mesh, index, frame, reach);
    let groups = groups(grid, &gaps);
    groups.into_iter().filter_map(move |group| {
        let cells: Vec<usize> = group.iter().map(|&g| gaps[g].voxel).collect();
        let count = -euler_change(&field, &cells);
        (count > 0).then(|| located(&gaps, &group, count, frame))
    })
}

/// The report entry of a group of gaps that closes `count` handles.
fn located(gaps: &[Gap], group: &[usize], count: i64, frame: &Frame) -> LocatedTunnel {
    let mut lo = DVec3::INFINITY;
    let mut hi = DVec3::NEG_INFINITY;
    let mut site = Site {
        lo: DVec3::INFINITY,
        hi: DVec3::NEG_INFINITY,
        axes: [false; 3],
    };
    let mut width = f64::INFINITY;
    for &g in group {
        let [a, b] = gaps[g].walls.map(|w| frame.to_local(w));
        let across = (b - a).abs();
        for k in 0..3 {
            site.axes[k] |= across[k] >= 0.3 * across.length();
        }
        for (w, l) in gaps[g].walls.into_iter().zip([a, b]) {
            lo = lo.min(w);
            hi = hi.max(w);
            site.lo = site.lo.min(l);
            site.hi = site.hi.max(l);
        }
        width = width.min(gaps[g].width);
    }
    LocatedTunnel {
        bounds: [lo.to_array(), hi.to_array()],
        width,
        count,
        site,
    }
}

/// The feature voxels of `field` that bridge two facing walls of the mesh within `scale` times
/// their reach, in voxel order.
fn gap_voxels(
    field: &Field,
    mesh: &TriMesh,
    index: &MeshIndex,
    frame: &Frame,
    scale: f64,
) -> Vec<Gap> {
    let g = &field.grid;
    let outward = outward_faces(mesh, index);
    (0..field.kinds.len())
        .into_par_iter()
        .filter(|&v| matches!(field.kinds[v], Voxel::Feature | Voxel::Attached))
        .filter_map(|v| {
            let (centre, half) = g.cell_box(g.coords(v));
            // Half the diagonal of the dilated box: the faces that made the voxel a feature
            // voxel.
            let reach = scale * (half + DVec3::splat(g.dilation)).length();
            let centre = frame.to_world(centre);
            gap_at(index, &outward, centre, reach).map(|(width, walls)| Gap {
                voxel: v,
                width,
                walls,
            })
        })
        .collect()
}

/// Whether each entry of the index's triangles is wound outward: its part of the mesh has a
/// positive signed volume (a part wound inward, like the horse, has its normals flipped).
fn outward_faces(mesh: &TriMesh, index: &MeshIndex) -> Vec<bool> {
    let parts = index.representatives.len();
    let mut volume = vec![0.0; parts];
    for (t, &c) in mesh.triangles.iter().zip(&index.face_component) {
        let [a, b, d] = t.map(|i| DVec3::from(mesh.positions[i as usize]));
        volume[c as usize] += a.dot(b.cross(d));
    }
    index
        .face_of
        .iter()
        .map(|&f| volume[index.face_component[f as usize] as usize] >= 0.0)
        .collect()
}

/// The narrowest gap between two faces within `reach` of `centre` that face each other, with
/// the two wall points; `None` when no two do. The faces within reach are sorted into the 26
/// directions of a cube's faces, edges and corners by their normal, each direction keeping the
/// face point nearest `centre`, and the pairs of directions are tested: linear in the faces
/// within reach, which a dense mesh has many of.
fn gap_at(
    index: &MeshIndex,
    outward: &[bool],
    centre: DVec3,
    reach: f64,
) -> Option<(f64, [DVec3; 2])> {
    let r2 = reach * reach;
    let mut nearest: [Option<(f64, DVec3, DVec3)>; 27] = [None; 27];
    index.bvh.visit(
        |b| b.distance_squared(centre) <= r2,
        |k| {
            let t = &index.tris[k as usize];
            let q = closest_point_triangle(centre, t);
            let d2 = (q - centre).length_squared();
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
            if d2 <= r2 && n != DVec3::ZERO {
                let n = if outward[k as usize] { n } else { -n };
                let slot = &mut nearest[direction(n)];
                if slot.is_none_or(|(d, _, _)| d2 < d) {
                    *slot = Some((d2, q, n));
                }
            }
            true
        },
    );
    let near: Vec<(DVec3, DVec3)> = nearest.iter().flatten().map(|&(_, q, n)| (q, n)).collect();
    let mut best: Option<(f64, [DVec3; 2])> = None;
    for (i, &(q1, n1)) in near.iter().enumerate() {
        for &(q2, n2) in &near[i + 1..] {
            if n1.dot(n2) < FACING && (q2 - q1).dot(n1) > 0.0 && (q1 - q2).dot(n2) > 0.0 {
                let w = (q2 - q1).length();
                if best.is_none_or(|(b, _)| w < b) {
                    best = Some((w, [q1, q2]));
                }
            }
        }
    }
    best
}

/// Which of the 26 directions (and the unused middle, 13) unit vector `n` is nearest: each
/// coordinate rounded to -1, 0 or 1 at a third of the way.
fn direction(n: DVec3) -> usize {
    let m = n / n.abs().max_element();
    let d = |x: f64| (x.round() + 1.0) as usize;
    d(m.x) + 3 * d(m.y) + 9 * d(m.z)
}

/// The 26-connected groups of `gaps` (indices into it), each in voxel order, ordered by their
/// first voxel.
fn groups(grid: &Grid, gaps: &[Gap]) -> Vec<Vec<usize>> {
    let at: HashMap<usize, usize> = gaps.iter().enumerate().map(|(i, g)| (g.voxel, i)).collect();
    let mut seen = vec![false; gaps.len()];
    let mut out = Vec::new();
    for start in 0..gaps.len() {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        let mut group = vec![start];
        let mut k = 0;
        while k < group.len() {
            let [i, j, l] = grid.coords(gaps[group[k]].voxel).map(|x| x as i64);
            k += 1;
            for n in neighbours_26(grid, [i, j, l]) {
                if let Some(&m) = at.get(&n) {
                    if !seen[m] {
                        seen[m] = true;
                        group.push(m);
                    }
                }
            }
        }
        group.sort_unstable();
        out.push(group);
    }
    out
}

/// The `d`-th (0 to 26, 13 being `c` itself) point of the 3x3x3 block around `c`.
fn around(c: [i64; 3], d: i64) -> [i64; 3] {
    [c[0] + d % 3 - 1, c[1] + (d / 3) % 3 - 1, c[2] + d / 9 - 1]
}

/// The linear indices of the (up to 26) voxels around `c` inside the grid.
fn neighbours_26(grid: &Grid, c: [i64; 3]) -> impl Iterator<Item = usize> + '_ {
    (0..27).filter(|&d| d != 13).filter_map(move |d| {
        let n = around(c, d);
        inside(grid, n).then(|| grid.index(n[0] as usize, n[1] as usize, n[2] as usize))
    })
}

fn inside(grid: &Grid, c: [i64; 3]) -> bool {
    (0..3).all(|k| c[k] >= 0 && (c[k] as usize) < grid.dims[k])
}

/// How the Euler characteristic of the solid (the union of the closed cubes of its solid
/// voxels) changes when `cells` (solid voxels) are taken out. Cells, faces, edges and corners
/// are named by doubled coordinates (odd along the axes they span); one of dimension `d` that
/// no remaining solid cube holds is lost, and changes the characteristic by `-(-1)^d`.
fn euler_change(field: &Field, cells: &[usize]) -> i64 {
    let g = &field.grid;
    let removed: HashSet<usize> = cells.iter().copied().collect();
    let kept = |c: [i64; 3]| {
        inside(g, c) && {
            let v = g.index(c[0] as usize, c[1] as usize, c[2] as usize);
            field.solid(v) && !removed.contains(&v)
        }
    };
    let mut seen: HashSet<[i64; 3]> = HashSet::new();
    let mut change = 0;
    for &v in cells {
        let c = g.coords(v).map(|x| 2 * x as i64 + 1);
        for d in 0..27 {
            let e = around(c, d);
            if !seen.insert(e) {
                continue;
            }
            // The cubes holding element e: along an axis it spans (odd), the cube's own
            // coordinate; along one it does not, the cubes on either side.
            let held = (0..8).any(|s: i64| {
                let mut cube = [0i64; 3];
                for k in 0..3 {
                    let side = if (s >> k) & 1 == 0 { -1 } else { 1 };
                    cube[k] = if e[k] % 2 != 0 {
                        if side == 1 {
                            return false;
                        }
                        (e[k] - 1) / 2
                    } else {
                        (e[k] + side - 1) / 2
                    };
                }
                kept(cube)
            });
            if !held {
                let dim = e.iter().filter(|&&x| x % 2 != 0).count();
                change -= if dim % 2 == 0 { 1 } else { -1 };
            }
        }
    }
    change
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{frame, FrameKind};

    /// A field of `n`^3 voxels on a unit frame, solid where `solid` says.
    fn field(n: usize, solid: impl Fn([usize; 3]) -> bool) -> Field {
        let m = crate::tests::common::cuboid([0.0; 3], [1.0; 3]);
        let fr = frame(&m, FrameKind::Axis).unwrap();
        let grid = Grid {
            frame: fr,
            origin: [0.0; 3],
            voxel: 1.0,
            dims: [n; 3],
            dilation: 0.0,
            planes: None,
        };
        let kinds = (0..n * n * n)
            .map(|v| {
                if solid(grid.coords(v)) {
                    Voxel::Feature
                } else {
                    Voxel::Outer
                }
            })
            .collect();
        Field { grid, kinds }
    }

    #[test]
    fn taking_the_plug_out_of_a_ring_opens_one_tunnel() {
        // A 3x3x1 slab in a 5^3 grid; its middle cell is the plug.
        let f = field(5, |[i, j, k]| {
            (1..4).contains(&i) && (1..4).contains(&j) && k == 2
        });
        let plug = f.grid.index(2, 2, 2);
        assert_eq!(euler_change(&f, &[plug]), -1);
        // A corner cell is not a plug: the slab stays one disc.
        assert_eq!(euler_change(&f, &[f.grid.index(1, 1, 2)]), 0);
        // Taking out a middle row cuts the slab in two.
        let row: Vec<usize> = (1..4).map(|i| f.grid.index(i, 2, 2)).collect();
        assert_eq!(euler_change(&f, &row), 1);
    }

    #[test]
    fn a_hollow_box_loses_its_cavity_when_a_wall_cell_goes() {
        // A 3^3 shell (26 cells around an empty middle): one component, one cavity (χ = 2).
        let f = field(5, |[i, j, k]| {
            let c = [i, j, k];
            c.iter().all(|x| (1..4).contains(x)) && c != [2, 2, 2]
        });
        // The middle of a wall: the cavity opens to the outside.
        assert_eq!(euler_change(&f, &[f.grid.index(2, 2, 1)]), -1);
    }
}
