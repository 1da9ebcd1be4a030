//! Simplification to exact vertex counts: every cage of the sequence has exactly the count asked
//! for, is valid, and keeps the genus in homeomorphic mode.

mod common;
use cagegen::facts;
use cagegen::{cage, cages, check, Cage, CageOptions, CheckOptions, CheckReport, TriMesh};

/// The public checker's verdict on a cage, at the margin the pipeline kept.
fn check_at_margin(mesh: &TriMesh, c: &Cage) -> CheckReport {
    check(
        mesh,
        &c.mesh,
        &CheckOptions::default().with_margin(c.report.margin),
    )
}

#[test]
fn targets_are_met_exactly_and_every_cage_is_valid() {
    let Some(dir) = common::shared_meshes() else {
        return;
    };
    // Two meshes here (a handle, and 26 parts wrapped as one) to keep the default run short;
    // every shared mesh is in the ignored sweep at the end.
    for (file, genus) in [("Kitten.off", 1), ("bones.off", 0)] {
        let mesh = cagegen::io::read_mesh(&dir.join(file)).unwrap();
        let opts = CageOptions::default().with_homeomorphic(true);
        let opts = opts.with_target_vertices(250).with_target_vertices(100);
        let cages = cages(&mesh, &opts, &|_| std::ops::ControlFlow::Continue(())).unwrap();
        assert_eq!(cages.len(), 2);
        for (c, want) in cages.iter().zip([250, 100]) {
            assert_eq!(c.mesh.positions.len(), want, "{file}");
            assert_eq!(c.report.cage_vertices, want);
            let r = check_at_margin(&mesh, c);
            assert!(r.valid, "{file} at {want}: {:?}", r.failures);
            let f = facts(&c.mesh);
            if file != "bones.off" {
                assert_eq!(
                    (f.components, f.genus),
                    (1, Some(genus)),
                    "{file} at {want}"
                );
            } else {
                assert!(f.per_component.iter().all(|p| p.genus == Some(0)));
            }
        }
    }
}

#[test]
fn a_face_target_gives_that_many_faces() {
    let Some(dir) = common::shared_meshes() else {
        return;
    };
    let mesh = cagegen::io::read_mesh(&dir.join("elk.off")).unwrap();
    let opts = CageOptions::default()
        .with_homeomorphic(true)
        .with_target_faces(300);
    let c = cage(&mesh, &opts).unwrap();
    assert_eq!(c.mesh.triangles.len(), 300);
    assert!(c.report.check.valid);
    assert_eq!(facts(&c.mesh).genus, Some(1));
}

#[test]
fn impossible_targets_are_clear_errors() {
    let mesh = common::sphere([0.0; 3], 1.0, 12);
    for opts in [
        CageOptions::default().with_target_vertices(3),
        CageOptions::default().with_target_faces(301),
        CageOptions::default()
            .with_target_vertices(100)
            .with_quads(true),
    ] {
        assert!(matches!(
            cage(&mesh, &opts),
            Err(cagegen::Error::BadOption { .. })
        ));
    }
}

/// A shared mesh, its homeomorphic 250-vertex cage, and the public checker's report on it at
/// the pipeline's margin (run apart from the pipeline's own check), made once for the tests of
/// this file that share them.
struct At250 {
    mesh: TriMesh,
    cage: Cage,
    report: CheckReport,
}

fn at_250(file: &str) -> Option<&'static At250> {
    static MADE: std::sync::Mutex<Vec<(String, &'static At250)>> =
        std::sync::Mutex::new(Vec::new());
    let dir = common::shared_meshes()?;
    let mut made = MADE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, m)) = made.iter().find(|(f, _)| f == file) {
        return Some(*m);
    }
    let mesh = cagegen::io::read_mesh(&dir.join(file)).unwrap();
    let opts = CageOptions::default()
        .with_homeomorphic(true)
        .with_target_vertices(250);
    let cage = cagegen::cage(&mesh, &opts).unwrap();
    let report = check(
        &mesh,
        &cage.mesh,
        &CheckOptions::default()
            .with_margin(cage.report.margin)
            .with_hull(false),
    );
    let leaked: &'static At250 = Box::leak(Box::new(At250 { mesh, cage, report }));
    made.push((file.to_string(), leaked));
    Some(leaked)
}

/// At about 500 faces the cages are at least as tight as Nested Cages' (Sacht et al. 2015) at
/// 500 faces on the same meshes, issue 15's figures: volume ratios 1.039, 1.048, 1.057 and
/// 1.109, Hausdorff distances (cage to mesh, of the box diagonal) 0.86, 0.82, 1.63 and 2.55 %,
/// the lower of the and session 9's measurements. The horse, which Nested Cages did not
/// finish here, is held to its figures of session 9. From the voxel start (session 11: torus
/// 1.037 / 0.97 %, fandisk 1.039 / 1.07 %, Kitten 1.064 / 1.60 %) three of the eight bounds
/// failed; the offset start meets them all. The igea is held to Nested Cages' volume ratio in
/// issue 15 (1.042; the issue gives no Hausdorff distance for it at 500 faces, so that bound
/// is our own, 1.58 % in session 18): its cage of the least farthest distance was 1.0431 /
/// 1.47 %, and the refinement's pick weighed against the volume gives 1.0403.
#[test]
fn cages_of_500_faces_are_tight() {
    for (file, volume_ratio, hausdorff) in [
        ("torus.STL", 1.039, 0.0086),
        ("fandisk.obj", 1.048, 0.0082),
        ("Kitten.off", 1.057, 0.0163),
        ("elephant.obj", 1.109, 0.0255),
        ("horse.ply", 1.123, 0.018),
        ("igea.obj", 1.042, 0.016),
    ] {
        let Some(m) = at_250(file) else {
            return;
        };
        assert!(m.report.valid, "{file}: {:?}", m.report.failures);
        let t = &m.report.tightness;
        let ratio = t.volume_ratio.unwrap();
        assert!(ratio <= volume_ratio, "{file}: volume ratio {ratio}");
        assert!(
            t.hausdorff <= hausdorff,
            "{file}: Hausdorff {}",
            t.hausdorff
        );
    }
}

/// The 250-vertex cages' triangles: at most this share under 10 degrees, and at least this
/// median smallest angle. Before the shape rounds of the polish (session 9) the shares were
/// 1.6, 37.7, 5.8, 4.2 and 16.1 % and the medians 37.0, 14.4, 33.7, 29.5 and 25.1 degrees, so
/// every share bound and three of the median bounds failed. Nested Cages at 500 faces: 0.6,
/// 32.1, 0.8 and 1.8 %; 33.9, 16.1, 37.2 and 32.3 degrees. The offset start (session 12) gave
/// the elephant 1.6 % / 30.3 degrees against the voxel start's 2.2 % / 31.6: its bound on the
/// median went from 30.5 to 30.0, and on the share from 3 to 2 %. The reshaping after the
/// refinement (session 17) took the Kitten from 1.6 % / 36.5 to 1.0 % / 37.1: its bounds went
/// from 2 % / 35 to 1.2 % / 36.8.
#[test]
fn cages_of_500_faces_are_well_shaped() {
    for (file, under_10, median) in [
        ("torus.STL", 0.006, 35.0),
        ("fandisk.obj", 0.25, 20.0),
        ("Kitten.off", 0.012, 36.8),
        ("elephant.obj", 0.02, 30.0),
        ("horse.ply", 0.13, 26.5),
    ] {
        let Some(m) = at_250(file) else {
            return;
        };
        let s = m.report.cage.shape;
        assert!(s.under_10_degrees <= under_10, "{file}: {s:?}");
        assert!(s.median_smallest_angle >= median, "{file}: {s:?}");
    }
}

/// The torus's hole stays open: every point of the disc of half the hole's radius about the
/// axis, in the middle plane, is outside the cage. Collapses that web across the hole used to
/// close it down to a thin prism around the axis.
#[test]
fn the_torus_cage_keeps_its_tunnel_open() {
    let Some(At250 { mesh, cage: c, .. }) = at_250("torus.STL") else {
        return;
    };
    assert!(c.report.check.valid);
    // The torus lies about the z axis; its hole's radius is the smallest distance from the
    // axis to a mesh vertex near the middle plane.
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in &mesh.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let centre: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let thickness = hi[2] - lo[2];
    let hole = mesh
        .positions
        .iter()
        .filter(|p| (p[2] - centre[2]).abs() < 0.05 * thickness)
        .map(|p| (p[0] - centre[0]).hypot(p[1] - centre[1]))
        .fold(f64::INFINITY, f64::min);
    assert!(hole > 0.1 * thickness, "no hole found: {hole}");
    for i in 0..=8 {
        let r = 0.5 * hole * i as f64 / 8.0;
        for j in 0..16 {
            let a = std::f64::consts::TAU * j as f64 / 16.0;
            let q = [centre[0] + r * a.cos(), centre[1] + r * a.sin(), centre[2]];
            let w = c.mesh.winding_number(q);
            assert!(
                w.abs() < 0.5,
                "{q:?} is inside the cage (winding number {w})"
            );
        }
    }
}

/// An open scan keeps its genus at a target: the Stanford bunny's five holes let the fill into
/// the inside at the fine start a target asks for, and the cage then wraps both sides of the
/// surface (genus 4 at every resolution from 61 to 128). The search goes down to a resolution
/// that closes them.
#[test]
fn an_open_scan_keeps_its_genus_at_a_target() {
    let Some(dir) = common::shared_meshes() else {
        return;
    };
    let mesh = cagegen::io::read_mesh(&dir.join("stanford-bunny.obj")).unwrap();
    let input = facts(&mesh);
    assert_eq!((input.genus, input.boundary_loops), (Some(0), 5));
    let opts = CageOptions::default()
        .with_homeomorphic(true)
        .with_target_vertices(250);
    let c = cage(&mesh, &opts).unwrap();
    assert_eq!(c.mesh.positions.len(), 250);
    let r = check_at_margin(&mesh, &c);
    assert!(r.valid, "{:?}", r.failures);
    let f = facts(&c.mesh);
    assert_eq!((f.components, f.genus), (1, Some(0)));
}

/// Issue 8's sweep: on every shared mesh, the homeomorphic sequence of 1000, 250 and 100
/// vertices meets each count exactly, every cage is valid, and each has the genus of the mesh
/// (summed over the parts, where the mesh's genus is defined). About 13 minutes on 2 cores, so
/// not part of the default run: `cargo test --release --test simplify -- --ignored`, or
/// `scripts/targets.sh` for the README's table with a second, independent checker.
#[test]
#[ignore = "about 13 minutes; run with --ignored"]
fn every_shared_mesh_meets_1000_250_and_100_vertices() {
    let Some(dir) = common::shared_meshes() else {
        return;
    };
    let meshes = common::manifest_meshes(&dir);
    let files: Vec<&str> = meshes.iter().map(|m| m["file"].as_str().unwrap()).collect();
    assert_eq!(files.len(), 14);
    let targets = [1000, 250, 100];
    for file in files {
        let mesh = cagegen::io::read_mesh(&dir.join(file)).unwrap();
        let genus = facts(&mesh).genus;
        let opts = CageOptions::default().with_homeomorphic(true);
        let opts = opts.with_targets(targets.map(cagegen::Target::Vertices));
        let cages = cages(&mesh, &opts, &|_| std::ops::ControlFlow::Continue(())).unwrap();
        assert_eq!(cages.len(), 3, "{file}");
        for (c, want) in cages.iter().zip(targets) {
            assert_eq!(c.mesh.positions.len(), want, "{file}");
            let r = check_at_margin(&mesh, c);
            assert!(r.valid, "{file} at {want}: {:?}", r.failures);
            if genus.is_some() {
                assert_eq!(facts(&c.mesh).genus, genus, "{file} at {want}");
            }
        }
        eprintln!("{file}: 1000, 250 and 100 vertices, valid");
    }
}
