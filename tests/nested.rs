//! Nested sequences (issue 15, item 4): with `nested`, each coarser cage strictly encloses the
//! next finer one and the mesh, by the exact checker, at exact counts and the mesh's genus.

mod common;

use cagegen::{cages, check, CageOptions, CheckOptions, TriMesh};
use std::ops::ControlFlow;

/// The checker's verdict on `outer` around `inner` at `margin`.
fn encloses(inner: &TriMesh, outer: &TriMesh, margin: f64) -> cagegen::CheckReport {
    check(
        inner,
        outer,
        &CheckOptions::default().with_margin(margin).with_hull(false),
    )
}

/// A torus (genus 1) cut at 200, 80 and 40 vertices, nested: every level valid around the mesh
/// and around the level before, of genus 1, with the nesting in its report; and the tightness
/// in each report is measured against the mesh, not against the finer cage.
#[test]
fn each_coarser_cage_encloses_the_finer_one_and_the_mesh() {
    let mesh = common::torus(1.0, 0.3, 96, 32);
    let opts = CageOptions::default()
        .with_target_vertices(200)
        .with_target_vertices(80)
        .with_target_vertices(40)
        .with_nested(true);
    let out = cages(&mesh, &opts, &|_| ControlFlow::Continue(())).unwrap();
    let sizes: Vec<usize> = out.iter().map(|c| c.mesh.positions.len()).collect();
    assert_eq!(sizes, [200, 80, 40]);
    for (k, c) in out.iter().enumerate() {
        let r = encloses(&mesh, &c.mesh, c.report.margin);
        assert!(r.valid, "level {k} around the mesh: {:?}", r.failures);
        assert!(
            c.report.topology_matches,
            "level {k}: {:?}",
            c.report.topology
        );
        assert_eq!(
            c.report.check.tightness.volume_ratio,
            r.tightness.volume_ratio
        );
        if k == 0 {
            assert!(c.report.nesting.is_none());
            continue;
        }
        let finer = &out[k - 1].mesh;
        let r = encloses(finer, &c.mesh, c.report.margin);
        assert!(
            r.valid,
            "level {k} around level {}: {:?}",
            k - 1,
            r.failures
        );
        let n = c.report.nesting.as_ref().unwrap();
        assert!(n.valid && n.min_gap >= c.report.margin);
        assert_eq!(n.finer_vertices, finer.positions.len());
        // A shell around a shell holds more volume (the genus above says the hole stays open).
        let (v_fine, v) = (
            out[k - 1].report.check.tightness.volume_ratio.unwrap(),
            c.report.check.tightness.volume_ratio.unwrap(),
        );
        assert!(v > v_fine, "level {k}: volume ratio {v} after {v_fine}");
    }
}
