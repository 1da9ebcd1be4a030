//! The offset start: the mesh itself, pushed out along its vertex normals, as the fine cage a
//! target's simplification starts from.
//!
//! In: a closed, manifold, consistently oriented mesh, its [`MeshIndex`] and facts, the margin
//! and an [`OffsetPlan`] (the distances to try, shortest last, and the vertex normals). Out:
//! the first offset that is a valid cage by the exact checker (closed, outward, embedded, at least the margin from the mesh, every part of
//! the mesh inside), on the mesh's referenced vertices renumbered, or `None`.
//!
//! Not in the paper, which always starts from the voxel cage (sections 3.1-3.4). A small mesh
//! has fewer vertices than the fine voxel cage a large target needs (the Kitten has 1,850; the
//! voxel start for 1000 vertices has tens of thousands), and its own faces are better planes
//! for the collapses than a voxel staircase; the offset has the mesh's genus by construction.
//! Nested Cages (Sacht et al. 2015) starts from the mesh too, decimated, and flows it outward.
//! A vertex-normal offset folds where the mesh is concave at a scale below the distance (the
//! fandisk and the fertility at 0.6 voxel, the elephant at 1), and where a few slivers give
//! neighbouring vertices normals far apart (the rocker arm crosses itself at 9 face pairs at
//! any distance). So where the offset crosses itself, the normals of the crossing faces'
//! vertices and their neighbours are averaged with their neighbours', a few rounds, before the
//! exact check (the rocker arm is then valid after one round). It also crosses itself where the
//! mesh does (the elk at any distance); the checker refuses it, and the pipeline then takes
//! the voxel route.

use crate::check::{check_prepared, self_intersecting_pairs, CheckOptions};
use crate::mesh::{edges_of, vertex_normals, MeshFacts, MeshIndex, NormalWeights, TriMesh};
use glam::DVec3;

/// The offset cage (as checked, and its positions for the simplification) and the distance it
/// was pushed out by.
pub(crate) struct Offset {
    pub(crate) mesh: TriMesh,
    pub(crate) positions: Vec<DVec3>,
    pub(crate) distance: f64,
}

/// Rounds of normal smoothing where an offset crosses itself, at each distance, before it is
/// given up. One round unfolds the rocker arm's slivers; crossings the mesh makes itself (the
/// elk) stay whatever the normals.
const UNFOLD_ROUNDS: usize = 3;

/// How to push a mesh out: the distances to try, first to last, in units of a length given
/// with it, and at each the vertex normals to try, in order.
pub(crate) struct OffsetPlan {
    pub(crate) distances: &'static [f64],
    pub(crate) weights: &'static [NormalWeights],
    /// The margin its cages keep when none is asked for, in the same unit.
    pub(crate) margin: f64,
}

/// The first offset of `mesh` along `plan` (distances in units of `unit`, each with the
/// normals in order; normals smoothed where the offset crosses itself) that is a valid cage
/// with `margin`, or `None`. Area- and angle-weighted normals agree on most meshes, but on
/// slivers the area weights tilt a normal so far that mesh faces end within the margin (the
/// rocker arm), and the angle weights fold less at long distances (the elephant); which comes
/// first is the caller's measured choice. A field in which some vertex has no normal is
/// skipped.
pub(crate) fn offset_cage(
    mesh: &TriMesh,
    index: &MeshIndex,
    facts: &MeshFacts,
    margin: f64,
    unit: f64,
    plan: &OffsetPlan,
) -> Option<Offset> {
    let (base, triangles) = referenced(mesh);
    let fields: Vec<Vec<DVec3>> = plan
        .weights
        .iter()
        .filter_map(|&w| {
            unit_normals(vertex_normals(
                base.len(),
                &triangles,
                |v| base[v as usize],
                w,
            ))
        })
        .collect();
    let ring = neighbours(base.len(), &triangles);
    // Only the verdict is wanted: few distance samples, no hull.
    let opts = CheckOptions {
        margin,
        samples: 64,
        hull: false,
    };
    let valid = |d: f64, normals: &Vec<DVec3>| {
        let (positions, cage) = unfolded(&base, &triangles, normals.clone(), &ring, d)?;
        check_prepared(mesh, index, Some(facts), &cage, &opts)
            .valid
            .then_some(Offset {
                mesh: cage,
                positions,
                distance: d,
            })
    };
    plan.distances
        .iter()
        .find_map(|&d| fields.iter().find_map(|normals| valid(d * unit, normals)))
}

/// `base` pushed out by `d` along `normals`, smoothed at the crossings until the offset does
/// not cross itself (at most [`UNFOLD_ROUNDS`] rounds): its positions and the cage, or `None`.
fn unfolded(
    base: &[DVec3],
    triangles: &[[u32; 3]],
    mut normals: Vec<DVec3>,
    ring: &Neighbours,
    d: f64,
) -> Option<(Vec<DVec3>, TriMesh)> {
    for round in 0..=UNFOLD_ROUNDS {
        let (positions, cage) = pushed(base, triangles, &normals, d);
        let crossing = crossings(&cage);
        if crossing.is_empty() {
            return Some((positions, cage));
        }
        if round == UNFOLD_ROUNDS {
            break;
        }
        let mut at = vec![false; base.len()];
        for t in crossing.iter().flatten() {
            for &v in &triangles[*t as usize] {
                at[v as usize] = true;
                for &u in ring.of(v) {
                    at[u as usize] = true;
                }
            }
        }
        normals = smoothed(normals, ring, &at);
    }
    None
}

/// `base` pushed out by `d` along `normals`: the positions, and the cage on `triangles`.
fn pushed(
    base: &[DVec3],
    triangles: &[[u32; 3]],
    normals: &[DVec3],
    d: f64,
) -> (Vec<DVec3>, TriMesh) {
    let positions: Vec<DVec3> = base.iter().zip(normals).map(|(&p, &n)| p + n * d).collect();
    let cage = TriMesh::new(
        positions.iter().map(|p| p.to_array()).collect(),
        triangles.to_vec(),
    );
    (positions, cage)
}

/// The face pairs of `cage` that cross.
fn crossings(cage: &TriMesh) -> Vec<[u32; 2]> {
    let tris: Vec<_> = (0..cage.triangles.len()).map(|t| cage.tri(t)).collect();
    self_intersecting_pairs(cage, &tris)
}

/// `normals` with each vertex marked in `at`, in order, replaced by the mean of its own and its
/// neighbours' as they are by then (unit; unchanged where that mean vanishes).
fn smoothed(mut normals: Vec<DVec3>, ring: &Neighbours, at: &[bool]) -> Vec<DVec3> {
    for v in (0..normals.len()).filter(|&v| at[v]) {
        let sum: DVec3 = ring.of(v as u32).iter().map(|&u| normals[u as usize]).sum();
        let n = (sum + normals[v]).normalize_or_zero();
        if n != DVec3::ZERO {
            normals[v] = n;
        }
    }
    normals
}

/// Each vertex's neighbours along the edges, in one flat list.
struct Neighbours {
    start: Vec<usize>,
    list: Vec<u32>,
}

impl Neighbours {
    fn of(&self, v: u32) -> &[u32] {
        &self.list[self.start[v as usize]..self.start[v as usize + 1]]
    }
}

/// The neighbours of the `n` vertices of `triangles`.
fn neighbours(n: usize, triangles: &[[u32; 3]]) -> Neighbours {
    let edges = edges_of(n, triangles);
    let mut start = vec![0usize; n + 1];
    for e in &edges {
        start[e.a as usize + 1] += 1;
        start[e.b as usize + 1] += 1;
    }
    for v in 0..n {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut list = vec![0u32; start[n]];
    for e in &edges {
        for (from, to) in [(e.a, e.b), (e.b, e.a)] {
            list[fill[from as usize]] = to;
            fill[from as usize] += 1;
        }
    }
    Neighbours { start, list }
}

/// The mesh's referenced vertices and its triangles renumbered onto them.
fn referenced(mesh: &TriMesh) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut map = vec![u32::MAX; mesh.positions.len()];
    let mut positions = Vec::new();
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                let m = &mut map[i as usize];
                if *m == u32::MAX {
                    *m = positions.len() as u32;
                    positions.push(DVec3::from(mesh.positions[i as usize]));
                }
                *m
            })
        })
        .collect();
    (positions, triangles)
}

/// `normals` when every vertex has one.
fn unit_normals(normals: Vec<DVec3>) -> Option<Vec<DVec3>> {
    normals.iter().all(|v| *v != DVec3::ZERO).then_some(normals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshIndex;

    /// A plan of `distances`, area-weighted normals first.
    fn both(distances: &'static [f64]) -> OffsetPlan {
        OffsetPlan {
            distances,
            weights: &[NormalWeights::Area, NormalWeights::Angle],
            margin: 0.0,
        }
    }

    /// An axis-aligned box as a closed, outward triangle mesh.
    fn cube(h: f64) -> TriMesh {
        crate::tests::common::cuboid([0.0; 3], [h; 3])
    }

    #[test]
    fn a_box_pushed_out_is_a_valid_cage_at_the_first_distance() {
        let m = cube(1.0);
        let (index, facts) = MeshIndex::with_facts(&m);
        let o = offset_cage(&m, &index, &facts, 0.01, 1.0, &both(&[0.1, 0.05])).expect("an offset");
        assert_eq!(o.distance, 0.1);
        assert_eq!((o.positions.len(), o.mesh.triangles.len()), (8, 12));
        assert!(o.mesh.signed_volume() > 1.0);
    }

    #[test]
    fn an_offset_within_the_margin_is_refused() {
        let m = cube(1.0);
        let (index, facts) = MeshIndex::with_facts(&m);
        // Every corner ends the distance from where it was on the mesh, so nearer than the
        // margin: the shorter distance is refused too.
        assert!(offset_cage(&m, &index, &facts, 0.2, 1.0, &both(&[0.1, 0.05])).is_none());
    }

    #[test]
    fn two_crossed_normals_are_smoothed_until_the_offset_no_longer_crosses_itself() {
        let m = crate::tests::common::icosphere(2, 1.0, [0.0; 3]);
        let (base, triangles) = referenced(&m);
        let mut normals: Vec<DVec3> = base.iter().map(|p| p.normalize()).collect();
        // The normals at the ends of one edge turned toward each other (as a sliver between
        // them may turn them): pushed out by more than the edge is long, the two ends swap
        // sides and their faces fold through each other.
        let [a, b] = [triangles[0][0] as usize, triangles[0][1] as usize];
        let along = (base[b] - base[a]).normalize();
        normals[a] = (normals[a] + along).normalize();
        normals[b] = (normals[b] - along).normalize();
        let ring = neighbours(base.len(), &triangles);
        let (_, plain) = pushed(&base, &triangles, &normals, 0.4);
        assert!(!crossings(&plain).is_empty());
        let (positions, cage) = unfolded(&base, &triangles, normals, &ring, 0.4).expect("unfolded");
        assert!(crossings(&cage).is_empty());
        // Only the crossing faces' vertices and their neighbours moved.
        let moved = positions
            .iter()
            .zip(&plain.positions)
            .filter(|(p, q)| p.to_array() != **q)
            .count();
        assert!(moved > 0 && moved < 40, "{moved} of {}", positions.len());
    }

    #[test]
    fn the_rocker_arms_slivers_are_unfolded_into_a_valid_cage() {
        let Some(dir) = crate::tests::common::shared_meshes() else {
            return;
        };
        let m = crate::io::read_mesh(&dir.join("rocker-arm.obj")).unwrap();
        let (index, facts) = MeshIndex::with_facts(&m);
        // About the pipeline's figures at 1000 vertices: a voxel of 1/96 of the longest side,
        // a margin of a twentieth of it, 0.3 voxel out.
        let voxel = (index.bounds.max - index.bounds.min).max_element() / 96.0;
        let (margin, d) = (voxel / 20.0, 0.3 * voxel);
        let (base, triangles) = referenced(&m);
        let area = vertex_normals(
            base.len(),
            &triangles,
            |v| base[v as usize],
            NormalWeights::Area,
        );
        let (_, plain) = pushed(&base, &triangles, &area, d);
        assert!(!crossings(&plain).is_empty());
        // Unfolded, the area normals alone still leave mesh faces within the margin: the
        // angle-weighted ones are what makes it valid.
        let ring = neighbours(base.len(), &triangles);
        let (_, area_cage) = unfolded(&base, &triangles, area, &ring, d).expect("unfolded");
        let opts = CheckOptions {
            margin,
            samples: 64,
            hull: false,
        };
        assert!(!check_prepared(&m, &index, Some(&facts), &area_cage, &opts).valid);
        let o = offset_cage(&m, &index, &facts, margin, d, &both(&[1.0])).expect("a valid offset");
        assert_eq!(o.distance, d);
    }

    #[test]
    fn unreferenced_vertices_are_left_out() {
        let mut m = cube(1.0);
        m.positions.push([5.0, 5.0, 5.0]);
        let (index, facts) = MeshIndex::with_facts(&m);
        let o = offset_cage(&m, &index, &facts, 0.01, 1.0, &both(&[0.1])).expect("an offset");
        assert_eq!(o.positions.len(), 8);
    }
}
