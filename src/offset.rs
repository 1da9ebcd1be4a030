//! The offset start: the mesh itself, pushed out along its vertex normals, as the fine cage a
//! target's simplification starts from.
//!
//! In: a closed, manifold, consistently oriented mesh, its [`MeshIndex`] and facts, the margin
//! and the distances to try, shortest last. Out: the first offset that is a valid cage by the
//! exact checker (closed, outward, embedded, at least the margin from the mesh, every part of
//! the mesh inside), on the mesh's referenced vertices renumbered, or `None`.
//!
//! Not in the paper, which always starts from the voxel cage (sections 3.1-3.4). A small mesh
//! has fewer vertices than the fine voxel cage a large target needs (the Kitten has 1,850; the
//! voxel start for 1000 vertices has tens of thousands), and its own faces are better planes
//! for the collapses than a voxel staircase; the offset has the mesh's genus by construction.
//! Nested Cages (Sacht et al. 2015) starts from the mesh too, decimated, and flows it outward.
//! A vertex-normal offset folds where the mesh is concave at a scale below the distance (the
//! fandisk and the fertility at 0.6 voxel, the elephant at 1), and crosses itself where the
//! mesh does (the elk at any distance); the checker refuses it, and the pipeline then takes
//! the voxel route.

use crate::check::{check_prepared, CheckOptions};
use crate::mesh::{area_vertex_normals, MeshFacts, MeshIndex, TriMesh};
use glam::DVec3;

/// The offset cage (as checked, and its positions for the simplification) and the distance it
/// was pushed out by.
pub(crate) struct Offset {
    pub(crate) mesh: TriMesh,
    pub(crate) positions: Vec<DVec3>,
    pub(crate) distance: f64,
}

/// The first of `distances` at which `mesh` pushed out along its area-weighted vertex normals
/// is a valid cage with `margin`, or `None` (also when a vertex has no normal).
pub(crate) fn offset_cage(
    mesh: &TriMesh,
    index: &MeshIndex,
    facts: &MeshFacts,
    margin: f64,
    distances: &[f64],
) -> Option<Offset> {
    let (base, triangles) = referenced(mesh);
    let normals = vertex_normals(&base, &triangles)?;
    // Only the verdict is wanted: few distance samples, no hull.
    let opts = CheckOptions {
        margin,
        samples: 64,
        hull: false,
    };
    distances.iter().find_map(|&d| {
        let positions: Vec<DVec3> = base
            .iter()
            .zip(&normals)
            .map(|(&p, &n)| p + n * d)
            .collect();
        let cage = TriMesh::new(
            positions.iter().map(|p| p.to_array()).collect(),
            triangles.clone(),
        );
        check_prepared(mesh, index, Some(facts), &cage, &opts)
            .valid
            .then_some(Offset {
                mesh: cage,
                positions,
                distance: d,
            })
    })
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

/// Unit area-weighted vertex normals; `None` when one vanishes.
fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Option<Vec<DVec3>> {
    let n = area_vertex_normals(positions.len(), triangles, |v| positions[v as usize]);
    n.iter().all(|v| *v != DVec3::ZERO).then_some(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshIndex;

    /// An axis-aligned box as a closed, outward triangle mesh.
    fn cube(h: f64) -> TriMesh {
        crate::tests::common::cuboid([0.0; 3], [h; 3])
    }

    #[test]
    fn a_box_pushed_out_is_a_valid_cage_at_the_first_distance() {
        let m = cube(1.0);
        let (index, facts) = MeshIndex::with_facts(&m);
        let o = offset_cage(&m, &index, &facts, 0.01, &[0.1, 0.05]).expect("an offset");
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
        assert!(offset_cage(&m, &index, &facts, 0.2, &[0.1, 0.05]).is_none());
    }

    #[test]
    fn unreferenced_vertices_are_left_out() {
        let mut m = cube(1.0);
        m.positions.push([5.0, 5.0, 5.0]);
        let (index, facts) = MeshIndex::with_facts(&m);
        let o = offset_cage(&m, &index, &facts, 0.01, &[0.1]).expect("an offset");
        assert_eq!(o.positions.len(), 8);
    }
}
