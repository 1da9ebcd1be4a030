//! Regression tests for library bugs found by the robustness corpus, the property tests and
//! fuzzing (issue "Any input: a corpus of messy meshes and fuzzing"). Each test states the right
//! behaviour; all five bugs are fixed (tri_box_overlap bounds its rounding, meshes out of the
//! supported range or too small for their position get a clear error, closest points on
//! triangles with coincident corners fall back to the edges).

use cagegen::{cage, check, CageOptions, CheckOptions, Error, TriMesh};

fn tetrahedron(scale: f64) -> TriMesh {
    TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [scale, 0.0, 0.0],
            [0.0, scale, 0.0],
            [0.0, 0.0, scale],
        ],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
}

/// A tetrahedron with finite coordinates of size 1e78 and up (or 1e-90 and below) is refused with
/// `Error::AllDegenerate`, "every face of the mesh has zero area", which is false: the frame
/// computes each face's area as `0.5 |(b - a) x (c - a)|`, whose squared length overflows to
/// infinity (or underflows to zero), and such faces are skipped as if degenerate. The mesh
/// passes `validate_mesh` (finite coordinates, valid indices). Right behaviour: a valid cage
/// (every predicate is scale invariant, so the mesh can be normalised to its bounding box first),
/// or at least an error that names the real problem (coordinates out of the supported range).
#[test]
fn huge_and_tiny_meshes_are_not_called_zero_area() {
    for scale in [1e78, 1e100, 1e300, 1e-90, 1e-300] {
        let mesh = tetrahedron(scale);
        match cage(&mesh, &CageOptions::default().with_resolution(8)) {
            Ok(c) => assert!(
                check(&mesh, &c.mesh, &CheckOptions::default()).valid,
                "scale {scale}: invalid cage"
            ),
            Err(Error::AllDegenerate) => {
                panic!("scale {scale}: a tetrahedron is called 'every face has zero area'")
            }
            Err(e) => assert!(
                !matches!(e, Error::Bug { .. }),
                "scale {scale}: internal error {e}"
            ),
        }
    }
}

/// A mesh only a few hundred units in the last place (ulps) of its coordinates across gets an
/// internal error (`Error::Bug`, exit 3 from the CLI) instead of a cage or a clear refusal. The
/// margin is 5% of a voxel edge; when that is about one ulp of the coordinates (a mesh of ~10
/// ulps at `-r 8`, ~300 ulps at `-r 16`), cage vertices cannot be placed in `f64` world
/// coordinates with the gap the checker demands, and the final check fails (degenerate and
/// self-intersecting cage faces, mesh vertices not strictly inside, faces closer than the
/// margin). Found by the `pipeline` fuzz target (`fuzz/regressions/pipeline/`): one triangle
/// 7e-7 across at 1e9, where the ulp is 1.2e-7. Right behaviour: a valid cage, or a clear
/// input error (exit 2) saying the mesh is too small for its distance from the origin, decided
/// before the pipeline runs (absolute margin against the spacing of `f64` at the mesh's
/// largest coordinate).
#[test]
fn tiny_mesh_far_from_the_origin_is_not_an_internal_error() {
    // The fuzz input, decoded: coordinates 1e9 + k/8 * 1e-6.
    let at = |k: [i32; 3]| k.map(|c| f64::from(c) / 8.0 * 1e-6 + 1e9);
    let triangle = TriMesh::new(
        vec![at([6, 5, 6]), at([7, 5, 5]), at([1, 0, 0])],
        vec![[2, 0, 1]],
    );
    let mut cases = vec![(
        triangle,
        CageOptions::default()
            .with_resolution(8)
            .with_smooth_iterations(2),
    )];
    // Tetrahedra of 10 and 300 ulps at 1e6 and 1e9.
    for (offset, ulps, r) in [(1e6, 10.0, 8), (1e9, 300.0, 16), (1e9, 10.0, 8)] {
        let s = ulps * f64::EPSILON * offset;
        let m = TriMesh::new(
            tetrahedron(s)
                .positions
                .iter()
                .map(|p| p.map(|c| c + offset))
                .collect(),
            tetrahedron(s).triangles,
        );
        cases.push((m, CageOptions::default().with_resolution(r)));
    }
    for (k, (mesh, opts)) in cases.iter().enumerate() {
        match cage(mesh, opts) {
            Ok(c) => assert!(
                check(mesh, &c.mesh, &CheckOptions::default()).valid,
                "case {k}: invalid cage"
            ),
            Err(Error::Bug { message: m }) => panic!("case {k}: internal error: {m}"),
            Err(_) => {}
        }
    }
}

/// A collinear face longer than a voxel is not voxelized in the PCA frame (previous test), so the
/// cage leaves part of it outside, the final check fails, and `cage` returns `Error::Bug` (exit 3)
/// at every resolution and smoothing tried (4 to 16, 0 to 20 iterations); the world frame works.
/// Found by the `pipeline` fuzz target (`fuzz/regressions/pipeline/needle-outside-the-cage`,
/// minimized): a needle from (0, 0, 0) to (0, 6.625, 0) through (0, 2, 0), sharing a vertex with
/// one proper triangle. The same happens to the Kitten with one 0.3-diagonal needle face stuck on
/// (3 of 20 directions tried, at the default resolution 16).
#[test]
fn needle_face_longer_than_a_voxel_is_caged() {
    let mesh = TriMesh::new(
        vec![
            [0.0, 2.0, 0.0],
            [0.0, 6.625, 0.0],
            [0.0, 0.0, 0.0],
            [4.0, 0.0, 0.0],
            [0.0, 4.0, 4.0],
        ],
        vec![[0, 1, 2], [1, 3, 4]],
    );
    for r in [4, 8, 16] {
        for s in [0, 3, 20] {
            let opts = CageOptions::default()
                .with_resolution(r)
                .with_smooth_iterations(s);
            match cage(&mesh, &opts) {
                Ok(c) => assert!(check(&mesh, &c.mesh, &CheckOptions::default()).valid),
                Err(e) => panic!("resolution {r}, {s} smoothing iterations: {e}"),
            }
        }
    }
}
