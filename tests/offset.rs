//! The offset start (issue 15): a target on a closed mesh with fewer vertices than its fine
//! voxel start simplifies the mesh itself, pushed out along its vertex normals, when that is a
//! valid cage; otherwise the voxel route runs as before. The 250-vertex cages of
//! `tests/simplify.rs` start from it too.

mod common;
use cagegen::{
    cage, check, facts, Cage, CageOptions, CheckOptions, CheckReport, OffsetStart, TriMesh,
    DEFAULT_MARGIN, OFFSET_MARGIN,
};

fn checked(mesh: &TriMesh, c: &Cage) -> CheckReport {
    let opts = CheckOptions::default()
        .with_margin(c.report.margin)
        .with_hull(false);
    check(mesh, &c.mesh, &opts)
}

fn start_offset(c: &Cage) -> Option<f64> {
    c.report.simplification.as_ref().expect("a target").offset
}

#[test]
fn a_large_target_on_a_closed_mesh_starts_from_its_offset_and_is_tighter() {
    let torus = common::torus(2.0, 0.7, 72, 36);
    let opts = CageOptions::default().with_target_vertices(300);
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("pool")
    };
    let c = pool(3).install(|| cage(&torus, &opts)).unwrap();
    let one = pool(1).install(|| cage(&torus, &opts)).unwrap();
    assert_eq!(c.mesh, one.mesh, "the cage depends on the thread count");
    let d = start_offset(&c).expect("the offset start");
    assert!(d > c.report.margin && d < c.report.voxel_size, "{d}");
    // 300 vertices are above the capped fine start: the offset's own, smaller margin.
    let voxel = c.report.voxel_size;
    assert!((c.report.margin - OFFSET_MARGIN * voxel).abs() < 1e-12 * voxel);
    assert_eq!(c.report.offset_start, OffsetStart::Used { distance: d });
    let s = c.report.simplification.as_ref().unwrap();
    assert_eq!(s.start_vertices, torus.positions.len());
    // Where the simplification's time went: every phase ran, and together they fit in it.
    let p = s.stats.seconds;
    let phases = [p.collapse, p.polish, p.refine, p.reshape];
    assert!(phases.iter().all(|&x| x > 0.0), "{p:?}");
    assert!(
        phases.iter().sum::<f64>() <= c.report.seconds.simplify,
        "{p:?}"
    );
    assert!(
        c.report.resolutions_tried.is_empty(),
        "no voxel grid was made"
    );
    assert_eq!(c.mesh.positions.len(), 300);
    let r = checked(&torus, &c);
    assert!(r.valid, "{:?}", r.failures);
    assert_eq!(facts(&c.mesh).genus, Some(1));
    assert!(c.report.topology_matches);
    // A margin asked for is kept.
    let asked = cage(&torus, &opts.clone().with_margin(DEFAULT_MARGIN)).unwrap();
    assert!(start_offset(&asked).is_some());
    let asked_voxel = asked.report.voxel_size;
    assert!((asked.report.margin - DEFAULT_MARGIN * asked_voxel).abs() < 1e-12 * asked_voxel);
    // The voxel route, asked for by naming the same resolution and margin, is looser.
    let at_n = opts.clone().with_resolution(c.report.resolution);
    let voxel = cage(&torus, &at_n.with_margin(OFFSET_MARGIN)).unwrap();
    assert_eq!(start_offset(&voxel), None);
    assert_eq!(voxel.report.margin, c.report.margin);
    let v = checked(&torus, &voxel);
    assert!(v.valid, "{:?}", v.failures);
    let (ours, theirs) = (r.tightness.volume_ratio, v.tightness.volume_ratio);
    assert!(ours < theirs, "offset {ours:?}, voxel {theirs:?}");
}

#[test]
fn a_mesh_whose_offset_meets_itself_takes_the_voxel_route() {
    // Two closed spheres through each other: each part is manifold, their offsets cross.
    let a = common::sphere([0.0; 3], 1.0, 24);
    let b = common::sphere([1.2, 0.0, 0.0], 1.0, 24);
    let m = common::concat(&a, &b);
    let f = facts(&m);
    assert!(f.watertight && f.manifold && f.oriented, "eligible: {f:?}");
    let c = cage(&m, &CageOptions::default().with_target_vertices(300)).unwrap();
    assert_eq!(start_offset(&c), None);
    assert!(!c.report.resolutions_tried.is_empty());
    assert_eq!(c.mesh.positions.len(), 300);
    let r = checked(&m, &c);
    assert!(r.valid, "{:?}", r.failures);
    assert!(c.report.seconds.offset > 0.0, "the offset was tried");
    assert_eq!(c.report.offset_start, OffsetStart::Refused);
    assert_keeps_the_voxel_routes_margin(&c);
}

/// A voxel-route cage keeps [`DEFAULT_MARGIN`], whatever margin the refused or stuck offset
/// start would have kept.
fn assert_keeps_the_voxel_routes_margin(c: &Cage) {
    let voxel = c.report.voxel_size;
    let m = c.report.margin;
    assert!(
        (m - DEFAULT_MARGIN * voxel).abs() < 1e-12 * voxel,
        "{m} of {voxel}"
    );
}

#[test]
fn an_offset_start_that_gets_stuck_falls_back_to_the_voxel_route() {
    // 72 icosahedra in a row, 6 apart: the offset is a valid cage of 72 parts, which the
    // collapses cannot bring under 4 vertices each (284 asked for); the voxel grid (cells of
    // about 5) joins them into one.
    let mut m = TriMesh::default();
    for i in 0..72 {
        let s = common::icosphere(0, 1.0, [6.0 * i as f64, 0.0, 0.0]);
        m = common::concat(&m, &s);
    }
    let c = cage(&m, &CageOptions::default().with_target_vertices(284)).unwrap();
    let OffsetStart::Stuck { reached, target } = c.report.offset_start else {
        panic!("not stuck: {:?}", c.report.offset_start);
    };
    assert!(reached >= 4 * 72 && target == 284, "{reached} {target}");
    assert_eq!(start_offset(&c), None);
    assert_keeps_the_voxel_routes_margin(&c);
    assert!(!c.report.resolutions_tried.is_empty());
    assert_eq!(c.mesh.positions.len(), 284);
    let r = checked(&m, &c);
    assert!(r.valid, "{:?}", r.failures);
}

/// At 1000 vertices (about 2000 faces), the offset start's cages are at least as tight as
/// Nested Cages' at 2000 faces (issue 15: Kitten 1.015 / 0.76 %, fandisk 1.019 / 0.38 %). The
/// shape bounds are our own: Nested Cages' Kitten has 0.4 % / 44.6 degrees, which we miss. The
/// voxel start's cages of 59dedfe fail every bound (Kitten 1.036 / 0.87 % / 4.9 % / 32.2,
/// fandisk 1.028 / 0.80 % / 7.8 % / 30.8); the offset start's at a margin of 0.05 voxel failed
/// five of the eight (session 11: Kitten 1.024 / 0.84 % / 1.1 % / 40.9, fandisk 1.018 /
/// 0.31 % / 1.6 % / 33.5). The reshaping after the refinement (session 17) took the fandisk
/// from 0.6 % / 34.5 to 0.4 % / 35.4, and its shape bounds from 1 % / 34 to 0.5 % / 35. The
/// refinement's pick weighed against the volume (session 18) took the Kitten from 1.0134 /
/// 0.50 % / 0.8 % / 40.2 to 1.0129 / 0.48 % / 0.5 % / 40.6, and its shape bounds from 1.5 % /
/// 40 to 0.6 % / 40.5. Bounds: volume ratio, Hausdorff (of the diagonal), share under 10
/// degrees, median smallest angle.
#[test]
fn cages_of_2000_faces_from_the_offset_are_tight_and_well_shaped() {
    let Some(dir) = common::shared_meshes() else {
        return;
    };
    for (file, volume, hausdorff, under_10, median) in [
        ("Kitten.off", 1.015, 0.0076, 0.006, 40.5),
        ("fandisk.obj", 1.019, 0.0038, 0.005, 35.0),
    ] {
        let mesh = cagegen::io::read_mesh(&dir.join(file)).expect(file);
        let c = cage(&mesh, &CageOptions::default().with_target_vertices(1000)).unwrap();
        assert!(start_offset(&c).is_some(), "{file}: the offset start");
        assert_eq!(c.mesh.positions.len(), 1000);
        assert_eq!(facts(&c.mesh).genus, facts(&mesh).genus, "{file}");
        let r = checked(&mesh, &c);
        assert!(r.valid, "{file}: {:?}", r.failures);
        let (t, s) = (&r.tightness, r.cage.shape);
        assert!(t.volume_ratio.unwrap() <= volume, "{file}: {t:?}");
        assert!(t.hausdorff <= hausdorff, "{file}: {t:?}");
        assert!(s.under_10_degrees <= under_10, "{file}: {s:?}");
        assert!(s.median_smallest_angle >= median, "{file}: {s:?}");
    }
}

/// Far from the origin, the offset's own margin (0.02 voxel) can be below what the coordinates
/// resolve while the usual one is not: with no margin asked for, the run keeps the usual one
/// instead of failing.
#[test]
fn far_from_the_origin_the_offset_keeps_the_usual_margin_rather_than_failing() {
    let mut torus = common::torus(2.0, 0.7, 72, 36);
    for p in &mut torus.positions {
        p[0] += 2e11;
    }
    let opts = CageOptions::default().with_target_vertices(300);
    assert!(
        cage(&torus, &opts.clone().with_margin(OFFSET_MARGIN)).is_err(),
        "0.02 voxel is below the coordinates' precision here"
    );
    let c = cage(&torus, &opts).unwrap();
    assert!(start_offset(&c).is_some());
    let voxel = c.report.voxel_size;
    assert!((c.report.margin - DEFAULT_MARGIN * voxel).abs() < 1e-12 * voxel);
    assert_eq!(c.mesh.positions.len(), 300);
    assert!(checked(&torus, &c).valid);
}
