//! The checker on cases built in the test, each with a known verdict.

mod common;
use cagegen::{check, CheckOptions};
use common::*;

#[test]
fn sphere_in_a_larger_sphere_is_valid() {
    let mesh = sphere([0.0; 3], 1.0, 24);
    let cage = sphere([0.0; 3], 1.3, 8);
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(r.valid, "{:?}", r.failures);
    assert_eq!(r.enclosure.vertices_not_inside, 0);
    assert_eq!(r.enclosure.faces_touching, 0);
    assert!(r.cage.closed && r.cage.oriented && r.cage.outward);
    assert_eq!(r.cage.genus, vec![Some(0)]);
    // The coarse sphere's faces cut inside radius 1.3 but stay clear of radius 1.
    assert!(
        r.enclosure.min_gap > 0.1 && r.enclosure.min_gap < 0.3,
        "{}",
        r.enclosure.min_gap
    );
    let vr = r.tightness.volume_ratio.unwrap();
    assert!(vr > 1.5 && vr < 2.3, "{vr}");
    // A margin larger than the gap makes the same cage invalid.
    let r = check(&mesh, &cage, &CheckOptions::default().with_margin(0.5));
    assert!(!r.valid && r.enclosure.faces_within_margin > 0);
}

#[test]
fn a_box_poking_through_the_mesh_is_invalid() {
    let mesh = sphere([0.0; 3], 1.0, 16);
    let cage = cuboid([-0.9, -0.9, -0.9], [0.9, 0.9, 2.0]);
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(!r.valid);
    assert!(r.enclosure.faces_touching > 0);
    assert!(r.enclosure.vertices_not_inside > 0);
    assert_eq!(r.enclosure.min_gap, 0.0);
}

#[test]
fn one_flipped_face_is_not_oriented() {
    let mesh = sphere([0.0; 3], 1.0, 12);
    let mut cage = cuboid([-2.0; 3], [2.0; 3]);
    cage.triangles[3].swap(0, 1);
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(!r.valid && !r.cage.oriented);
    assert!(r
        .failures
        .iter()
        .any(|f| matches!(f, cagegen::Failure::NotOriented { .. })));
}

#[test]
fn two_overlapping_boxes_self_intersect() {
    let mesh = sphere([0.0; 3], 0.5, 12);
    let cage = concat(
        &cuboid([-1.0; 3], [1.0; 3]),
        &cuboid([0.5, -0.5, -0.5], [2.0, 0.5, 0.5]),
    );
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(!r.valid);
    assert!(r.cage.self_intersecting_pairs > 0);
    assert!(r.cage.closed && r.cage.oriented);
}

#[test]
fn two_boxes_touching_at_one_corner_are_invalid() {
    let mesh = concat(
        &sphere([0.0; 3], 0.5, 12),
        &sphere([2.0, 2.0, 2.0], 0.5, 12),
    );
    let cage = concat(&cuboid([-1.0; 3], [1.0; 3]), &cuboid([1.0; 3], [3.0; 3]));
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(!r.valid, "a corner contact must be seen");
    assert!(r.cage.self_intersecting_pairs > 0);
    // Apart by a hair, the same boxes are fine.
    let cage = concat(
        &cuboid([-1.0; 3], [1.0; 3]),
        &cuboid([1.0 + 1e-12; 3], [3.0; 3]),
    );
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(r.valid, "{:?}", r.failures);
    assert_eq!(r.cage.components, 2);
}

#[test]
fn torus_in_a_torus_is_valid_with_genus_one() {
    let mesh = torus(2.0, 0.5, 48, 24);
    let cage = torus(2.0, 0.8, 16, 8);
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(r.valid, "{:?}", r.failures);
    assert_eq!(r.cage.genus, vec![Some(1)]);
    assert_eq!(r.mesh.genus, Some(1));
}

#[test]
fn a_cage_with_a_hole_is_not_closed() {
    let mesh = sphere([0.0; 3], 1.0, 12);
    let mut cage = cuboid([-2.0; 3], [2.0; 3]);
    cage.triangles.pop();
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(!r.valid && !r.cage.closed);
}

#[test]
fn a_mesh_outside_the_cage_is_caught_without_any_contact() {
    // A small separate part far away: no face touches, but it is not inside.
    let mesh = concat(
        &sphere([0.0; 3], 1.0, 12),
        &sphere([10.0, 0.0, 0.0], 0.5, 8),
    );
    let cage = cuboid([-2.0; 3], [2.0; 3]);
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(!r.valid);
    assert_eq!(r.enclosure.faces_touching, 0);
    let far = sphere([10.0, 0.0, 0.0], 0.5, 8).positions.len();
    assert_eq!(r.enclosure.vertices_not_inside, far);
}

#[test]
fn an_inward_cage_is_caught() {
    let mesh = sphere([0.0; 3], 1.0, 12);
    let mut cage = cuboid([-2.0; 3], [2.0; 3]);
    for t in cage.triangles.iter_mut() {
        t.swap(1, 2);
    }
    let r = check(&mesh, &cage, &CheckOptions::default());
    assert!(!r.valid && !r.cage.outward && r.cage.oriented);
}

#[test]
fn triangle_shape_counts_the_slivers_and_the_median_smallest_angle() {
    let mesh = sphere([0.5, 0.5, 0.5], 0.2, 12);
    // A unit box: every triangle is half a square, 45 degrees at its smallest.
    let r = check(&mesh, &cuboid([0.0; 3], [1.0; 3]), &CheckOptions::default());
    let s = r.cage.shape;
    assert_eq!(s.under_10_degrees, 0.0);
    assert!((s.median_smallest_angle - 45.0).abs() < 1e-9, "{s:?}");
    assert!((s.smallest_angle - 45.0).abs() < 1e-9, "{s:?}");
    // A slab 0.05 thick: its eight side triangles have atan(0.05) = 2.86 degrees, the four on
    // top and bottom 45; the median of twelve lies between the sixth and seventh, both slivers.
    let slab = cuboid([0.0; 3], [1.0, 1.0, 0.05]);
    let s = check(&mesh, &slab, &CheckOptions::default()).cage.shape;
    let thin = 0.05f64.atan().to_degrees();
    assert!((s.under_10_degrees - 8.0 / 12.0).abs() < 1e-12, "{s:?}");
    assert!((s.median_smallest_angle - thin).abs() < 1e-9, "{s:?}");
    assert!((s.smallest_angle - thin).abs() < 1e-9, "{s:?}");
}

/// The checker's bracket of the cage-to-mesh Hausdorff distance, absolute.
fn hausdorff_bracket(mesh: &cagegen::TriMesh, cage: &cagegen::TriMesh) -> (f64, f64) {
    let t = check(mesh, cage, &CheckOptions::default()).tightness;
    let b = mesh.bounds();
    let diag = (b.max - b.min).length();
    (t.hausdorff * diag, t.hausdorff_upper.unwrap() * diag)
}

/// Outside a convex mesh the distance to it is convex, so over each face of a cage its
/// largest value is at a corner: the cage's one-sided Hausdorff distance is its farthest
/// vertex's. The branch and bound must report exactly that, and bracket it within a hundredth.
#[test]
fn the_hausdorff_distance_around_a_convex_mesh_is_its_farthest_corner() {
    let mesh = icosphere(2, 0.2, [0.1, -0.05, 0.0]);
    let cage = sphere([0.0; 3], 1.0, 6);
    let index = cagegen::MeshIndex::new(&mesh);
    let farthest = cage
        .positions
        .iter()
        .map(|&p| index.closest_point(glam::DVec3::from(p)).unwrap().1)
        .fold(0.0, f64::max);
    let (lo, hi) = hausdorff_bracket(&mesh, &cage);
    assert!(
        (lo - farthest).abs() <= 1e-12 * farthest,
        "{lo} against {farthest}"
    );
    assert!(hi >= farthest && hi <= 1.01 * lo, "{lo} .. {hi}");
}

/// Around a torus the distance is not convex: on a flat box close around it, it peaks inside
/// the bottom face, below the hole (about 0.82 there, 0.77 at the farthest corner). The bracket
/// must hold the farthest of dense samples of the box's faces (39,621 points a triangle), and
/// the farthest point found must be within a hundredth of it.
#[test]
fn the_hausdorff_bracket_holds_the_farthest_of_dense_samples() {
    let mesh = torus(1.0, 0.3, 48, 24);
    let cage = cuboid([-1.32, -1.4, -0.5], [1.4, 1.35, 0.45]);
    let index = cagegen::MeshIndex::new(&mesh);
    let mut dense = 0.0f64;
    for t in &cage.triangles {
        let [a, b, c] = t.map(|i| glam::DVec3::from(cage.positions[i as usize]));
        const K: usize = 280;
        for i in 0..=K {
            for j in 0..=K - i {
                let (u, w) = (i as f64 / K as f64, j as f64 / K as f64);
                let p = a + (b - a) * u + (c - a) * w;
                dense = dense.max(index.closest_point(p).unwrap().1);
            }
        }
    }
    let (lo, hi) = hausdorff_bracket(&mesh, &cage);
    assert!(
        dense <= hi * (1.0 + 1e-12),
        "dense samples reach {dense}, above {hi}"
    );
    assert!(
        lo * 1.01 >= dense && hi <= 1.01 * lo,
        "{lo} .. {hi} against {dense}"
    );
    assert!(dense > 0.8, "the farthest point is below the hole: {dense}");
}
