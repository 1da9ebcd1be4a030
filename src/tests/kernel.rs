//! Regression and agreement tests of the kernel and the mesh index: the closest point on a
//! triangle with coincident corners, the triangle/box test on rotated needles (both found by
//! the robustness corpus and the property tests), and the clearance query against brute force.

use super::common::*;
use cagegen::geom::predicates::{closest_point_triangle, point_triangle_distance2};
use cagegen::{MeshIndex, TriMesh};
use glam::DVec3;

/// `closest_point_triangle` (and so `point_triangle_distance2`) returns NaN for a triangle with
/// two coincident corners, such as a repeated-index face `[a, a, b]`, which the readers keep,
/// whenever the point projects inside the segment: Ericson's edge-region branch divides
/// `d1 / (d1 - d3)` with both zero before the degenerate fallback is reached. The module doc
/// says degenerate triangles fall back to their edges. Consequence: `MeshIndex::closest_point`
/// skips such a face (a NaN never beats the best distance), so it reports a farther face, or
/// `None` when the needle is the only face, and the checker's Hausdorff and mean distances are
/// then wrong. (`tri_tri_distance` is not affected: its edge/edge terms cover the lost case, and
/// `f64::min` drops the NaN.)
#[test]
fn closest_point_is_nan_on_a_triangle_with_coincident_corners() {
    let needle = [DVec3::ZERO, DVec3::ZERO, DVec3::new(0.0, 0.0, 6.0)];
    let p = DVec3::new(1.0, 0.0, 3.0);
    // The nearest point of the segment from (0, 0, 0) to (0, 0, 6) is (0, 0, 3), at distance 1.
    assert_eq!(
        closest_point_triangle(p, &needle),
        DVec3::new(0.0, 0.0, 3.0)
    );
    assert_eq!(point_triangle_distance2(p, &needle), 1.0);
    // With a proper face far away, the needle is still the nearest face.
    let mesh = TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 6.0],
            [10.0, 0.0, 0.0],
            [11.0, 0.0, 0.0],
            [10.0, 1.0, 0.0],
        ],
        vec![[0, 0, 1], [2, 3, 4]],
    );
    let nearest = MeshIndex::new(&mesh).closest_point(p);
    assert_eq!(nearest.map(|(_, d)| d), Some(1.0));
}

/// `tri_box_overlap` reports no overlap for boxes whose centre lies on a degenerate (collinear)
/// triangle once its coordinates are not exact, as after the rotation into the PCA frame: the
/// last separating axis, the triangle's normal `e0 x e1`, is then pure rounding noise, and
/// `|n . v0| <= half . |n|` fails by the rounding of `n . v0` (about 5e-16 against 9e-17 in the
/// first case below). 598 of these 2000 boxes of half size 0.1 centred on a rotated needle 6.6
/// long are missed. The voxelizer relies on this test, so a needle face longer than a voxel can
/// be left outside the cage (next test). Right behaviour: the test is conservative for
/// (near-)degenerate triangles, e.g. by skipping the plane axis when the normal is below the
/// rounding of its own computation, or by bounding that rounding in `r`.
#[test]
fn tri_box_overlap_finds_boxes_centred_on_a_rotated_needle() {
    use cagegen::geom::predicates::tri_box_overlap;
    use glam::{DMat3, EulerRot};
    let mut missed = Vec::new();
    for i in 0..2000 {
        let f = f64::from(i);
        let rot = DMat3::from_euler(EulerRot::XYZ, f * 0.37, f * 0.91, f * 0.13);
        let needle = [
            DVec3::new(0.0, 2.0, 0.0),
            DVec3::new(0.0, 6.625, 0.0),
            DVec3::ZERO,
        ]
        .map(|p| rot * p);
        // The centre is on the needle up to rounding, 1e-15 against a half size of 0.1.
        let centre = rot * DVec3::new(0.0, 3.0 + (f * 0.7).sin(), 0.0);
        if !tri_box_overlap(centre, DVec3::splat(0.1), &needle) {
            missed.push(i);
        }
    }
    assert!(
        missed.is_empty(),
        "{} boxes missed, first rotations {:?}",
        missed.len(),
        &missed[..missed.len().min(5)]
    );
}

fn random_vec(rng: &mut Rng) -> glam::DVec3 {
    glam::DVec3::new(rng.unit(), rng.unit(), rng.unit()) * 2.0 - 1.0
}

/// The smoothing's clearance query against the distance to every mesh face, one by one: it
/// refuses exactly the triangles that come closer than `need`, and otherwise returns a bound
/// between `need` and the true distance that is not uselessly low. With `hover`, the query
/// triangles lie across the direction from the mesh's centre to a vertex, just off it (on a
/// sphere: hovering over the surface as a cage face does, where the nodes' slabs decide).
fn clearance_agrees_with_brute_force(mesh: &cagegen::TriMesh, queries: usize, hover: bool) {
    use cagegen::geom::predicates::tri_tri_distance;
    let index = cagegen::MeshIndex::new(mesh);
    let b = mesh.bounds();
    let diag = (b.max - b.min).length();
    let mut rng = Rng(7);
    let (mut refused, mut ratios) = (0, Vec::new());
    let mut witness = None;
    for _ in 0..queries {
        let v = mesh.pos((rng.unit() * mesh.positions.len() as f64) as u32);
        let size = diag * (0.002 + 0.05 * rng.unit());
        let need = diag * (1e-4 + 1e-2 * rng.unit());
        let t = if hover {
            let up = (v - (b.min + b.max) * 0.5).normalize();
            let flat = |x: DVec3| x - up * up.dot(x);
            let c = v + up * (need * (0.5 + rng.unit()));
            [(); 3].map(|_| c + flat(random_vec(&mut rng)) * size)
        } else {
            let c = v + random_vec(&mut rng) * (0.05 * diag * rng.unit());
            [(); 3].map(|_| c + random_vec(&mut rng) * size)
        };
        let cap = 0.02 * diag;
        let brute = (0..mesh.triangles.len())
            .map(|f| tri_tri_distance(&t, &mesh.tri(f)))
            .fold(f64::INFINITY, f64::min);
        // A witness left by the previous query changes where the search starts, never the
        // answer.
        let with_witness = index.clearance_with_witness(&t, need, cap, &mut witness);
        assert_eq!(with_witness.is_none(), brute < need, "witness {witness:?}");
        match index.clearance(&t, need, cap) {
            None => {
                assert!(brute < need, "refused at distance {brute} >= {need}");
                refused += 1;
            }
            Some(l) => {
                assert!(brute >= need, "accepted at distance {brute} < {need}");
                let top = brute.min(need + cap);
                assert!(
                    l >= need && l <= top * (1.0 + 1e-12),
                    "{need} <= {l} <= {top}"
                );
                ratios.push(l / top);
            }
        }
    }
    assert!(refused > 0 && !ratios.is_empty(), "{refused} refused");
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    println!("{refused} refused, median bound / distance {median:.3}");
    assert!(median > 0.3, "median bound / distance {median}");
}

#[test]
fn clearance_query_agrees_with_brute_force() {
    clearance_agrees_with_brute_force(&icosphere(4, 1.0, [0.0; 3]), 400, false);
    clearance_agrees_with_brute_force(&icosphere(6, 1.0, [0.3, -0.2, 0.1]), 150, true);
    let Some(dir) = shared_meshes() else { return };
    let fandisk = cagegen::io::read_mesh(&dir.join("fandisk.obj")).unwrap();
    clearance_agrees_with_brute_force(&fandisk, 300, false);
}

/// The hinted distance query, the one bounded to a radius (the descent's samples) and the one
/// within reach (the collapses' reach test) against the distance to every mesh face: the same
/// distance, or `None` / `false` exactly when it is beyond the radius, whatever the hint left by
/// the query before. And the mesh's first corners, each once (the descent's contacts).
#[test]
fn hinted_and_bounded_distances_agree_with_brute_force() {
    let mesh = icosphere(3, 1.0, [0.0; 3]);
    let index = MeshIndex::new(&mesh);
    let mut rng = Rng(11);
    let (mut hint, mut bounded, mut reach) = (None, None, None);
    let (mut inside, mut beyond) = (0, 0);
    for _ in 0..3000 {
        let p = random_vec(&mut rng) * 1.6;
        let r = 0.3 * rng.unit();
        let brute = (0..mesh.triangles.len())
            .map(|f| point_triangle_distance2(p, &mesh.tri(f)))
            .fold(f64::INFINITY, f64::min)
            .sqrt();
        let d = index.distance_with_hint(p, &mut hint);
        assert!(
            (d - brute).abs() <= 1e-12 * (1.0 + brute),
            "{d} against {brute}"
        );
        match index.distance_within(p, r, &mut bounded) {
            Some(x) => {
                assert!(
                    x <= r && (x - brute).abs() <= 1e-12 * (1.0 + brute),
                    "{x} {brute} {r}"
                );
                inside += 1;
            }
            None => {
                assert!(brute > r * (1.0 - 1e-12), "{brute} within {r} not found");
                beyond += 1;
            }
        }
        let near = index.within(p, r, &mut reach);
        assert!(
            near == (brute <= r) || (brute - r).abs() <= 1e-12,
            "{brute} {r} {near}"
        );
    }
    assert!(
        inside > 100 && beyond > 100,
        "{inside} inside, {beyond} beyond"
    );
    let corners = index.first_corners();
    let mut expected: Vec<[u64; 3]> = index
        .tris
        .iter()
        .map(|t| t[0].to_array().map(f64::to_bits))
        .collect();
    expected.sort_unstable();
    expected.dedup();
    let mut got: Vec<[u64; 3]> = corners
        .points
        .iter()
        .map(|p| p.to_array().map(f64::to_bits))
        .collect();
    got.sort_unstable();
    assert_eq!(got, expected);
    assert_eq!(corners.bvh.len(), got.len());
}

/// The checker's bracket of the Hausdorff distance when its cap of splits stops it: no upper
/// bound (`None`, never a bound that does not hold), and the farthest point measured so far as
/// the lower one, which a search allowed to close the bracket only raises. Around a torus the
/// distance over a box close around it peaks inside a face (below the hole), not at a corner,
/// so a handful of splits cannot close it.
#[test]
fn the_hausdorff_bracket_gives_no_upper_bound_when_its_splits_run_out() {
    use cagegen::check::hausdorff_bounds;
    let mesh = torus(1.0, 0.3, 48, 24);
    let cage = cuboid([-1.32, -1.4, -0.5], [1.4, 1.35, 0.45]);
    let index = MeshIndex::new(&mesh);
    let tris: Vec<_> = (0..cage.triangles.len()).map(|t| cage.tri(t)).collect();
    let corners = cage
        .positions
        .iter()
        .map(|&p| index.closest_point(DVec3::from(p)).unwrap().1)
        .fold(0.0, f64::max);
    let (lo0, up0) = hausdorff_bounds(&tris, &index, 0.01, 0.0, 0);
    assert_eq!(up0, None);
    assert_eq!(lo0, corners, "no split: the farthest corner");
    let (lo, up) = hausdorff_bounds(&tris, &index, 0.01, 0.0, 8);
    assert_eq!(up, None, "8 splits closed the bracket at {lo}");
    let (lo_all, up_all) = hausdorff_bounds(&tris, &index, 0.01, 0.0, 500_000);
    let up_all = up_all.expect("closed within the cap");
    assert!(lo0 <= lo && lo <= lo_all && lo_all <= up_all && up_all <= 1.01 * lo_all);
    assert!(lo_all > corners, "the farthest point is inside a face");
}
