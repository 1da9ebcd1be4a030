//! The whole pipeline on the shared test meshes: every cage valid, the default (homeomorphic)
//! cage of the mesh's genus, and the paper's plain cage sizes at 16^3.

mod common;
use cagegen::facts;
use cagegen::stages::{frame, FrameKind};
use cagegen::{cage, check, CageOptions, CheckOptions, TriMesh};
use rayon::prelude::*;
use serde_json::Value;

struct Case {
    file: String,
    genus: Option<i64>,
    components: usize,
    mesh: TriMesh,
}

/// The corpus, read once for all tests of this file.
fn corpus() -> Option<&'static [Case]> {
    static CORPUS: std::sync::OnceLock<Option<Vec<Case>>> = std::sync::OnceLock::new();
    CORPUS.get_or_init(read_corpus).as_deref()
}

fn read_corpus() -> Option<Vec<Case>> {
    let dir = common::shared_meshes()?;
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).ok()?).ok()?;
    let cases = manifest["meshes"]
        .as_array()?
        .par_iter()
        .map(|m| {
            let file = m["file"].as_str().unwrap_or_default().to_string();
            let mesh = cagegen::io::read_mesh(&dir.join(&file))
                .unwrap_or_else(|e| panic!("reading {file}: {e}"));
            Case {
                genus: m["genus"].as_i64(),
                components: m["components"].as_u64().unwrap_or(0) as usize,
                file,
                mesh,
            }
        })
        .collect();
    Some(cases)
}

/// Runs the pipeline and re-checks its cage through the public checker.
fn valid_cage(c: &Case, opts: &CageOptions) -> cagegen::Cage {
    let out = cage(&c.mesh, opts).unwrap_or_else(|e| panic!("{}: {e}", c.file));
    let margin = out.report.margin;
    let r = check(
        &c.mesh,
        &out.mesh,
        &CheckOptions::default().with_margin(margin),
    );
    assert!(r.valid, "{}: {:?}", c.file, r.failures);
    assert!(
        r.enclosure.min_gap >= margin,
        "{}: gap {}",
        c.file,
        r.enclosure.min_gap
    );
    assert_eq!(r.enclosure.vertices_not_inside, 0, "{}", c.file);
    out
}

#[test]
fn every_shared_mesh_gets_a_valid_plain_voxel_cage() {
    let Some(cases) = corpus() else { return };
    for c in cases {
        let out = valid_cage(c, &CageOptions::default().with_homeomorphic(false));
        let r = &out.report;
        println!(
            "{}: {} vertices at {:?}, volume ratio {:?}, Hausdorff {:.4}",
            c.file,
            r.cage_vertices,
            r.grid,
            r.check.tightness.volume_ratio,
            r.check.tightness.hausdorff
        );
        assert_eq!(r.resolution, 16);
        // The paper's 16^3 cages have several hundred to about 1500 vertices.
        assert!(
            (200..=1500).contains(&r.cage_vertices),
            "{}: {} cage vertices",
            c.file,
            r.cage_vertices
        );
        // Tighter than the mesh's own PCA box.
        let f = frame(&c.mesh, FrameKind::Pca).unwrap();
        let e = f.extent();
        let box_volume = e.x * e.y * e.z;
        assert!(
            out.mesh.signed_volume() < box_volume,
            "{}: cage volume {} vs box {}",
            c.file,
            out.mesh.signed_volume(),
            box_volume
        );
    }
}

#[test]
fn the_default_cage_keeps_the_genus_of_every_closed_mesh() {
    let Some(cases) = corpus() else { return };
    let opts = CageOptions::default();
    assert!(opts.homeomorphic, "homeomorphic by default");
    let mut genera_seen = std::collections::BTreeSet::new();
    for c in cases {
        let out = valid_cage(c, &opts);
        let r = &out.report;
        assert!(r.topology_matches, "{}: {:?}", c.file, r.topology);
        if let (Some(g), 1) = (c.genus, c.components) {
            // One mesh part: one cage component, of the mesh's genus, computed afresh.
            let cf = facts(&out.mesh);
            assert_eq!(cf.components, 1, "{}", c.file);
            assert_eq!(cf.genus, Some(g), "{}", c.file);
            genera_seen.insert(g);
        }
    }
    // The corpus has genus 0, 1 and higher: all three were exercised.
    assert!(genera_seen.contains(&0) && genera_seen.contains(&1));
    assert!(genera_seen.iter().any(|&g| g > 1));
}

#[test]
fn quads_describe_the_same_cage_as_the_triangles() {
    let Some(cases) = corpus() else { return };
    let c = cases.iter().find(|c| c.file == "fandisk.obj").unwrap();
    let out = valid_cage(c, &CageOptions::default().with_quads(true));
    let quads = out.quads.as_ref().unwrap();
    assert_eq!(quads.len() * 2, out.mesh.triangles.len());
    assert_eq!(cagegen::stages::split_quads(quads), out.mesh.triangles);
}

#[test]
fn several_resolutions_and_frames_stay_valid() {
    let Some(cases) = corpus() else { return };
    for name in ["Kitten.off", "bones.off", "bunny.ply", "stanford-bunny.obj"] {
        let c = cases.iter().find(|c| c.file == name).unwrap();
        for (n, fk) in [
            (4, FrameKind::Pca),
            (9, FrameKind::Axis),
            (24, FrameKind::Pca),
        ] {
            let plain = CageOptions::default().with_homeomorphic(false);
            let out = valid_cage(c, &plain.with_resolution(n).with_frame(fk));
            assert_eq!(out.report.resolution, n);
        }
    }
}

/// The same cage, bit for bit, on one thread and on four: every parallel sum (the frame's
/// moments, the checker's figures) is taken over fixed chunks in a fixed order, and every
/// parallel decision is made per item. The torus has more triangles than one chunk of the
/// frame's sums, and the target run adds the simplification and its tightening.
#[test]
fn cages_do_not_depend_on_the_thread_count() {
    let mesh = common::torus(1.0, 0.3, 160, 64);
    assert!(mesh.triangles.len() > 2 * 8192);
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("pool")
    };
    for opts in [
        CageOptions::default(),
        CageOptions::default()
            .with_homeomorphic(true)
            .with_target_vertices(120),
    ] {
        let one = pool(1).install(|| cage(&mesh, &opts)).expect("cage");
        let four = pool(4).install(|| cage(&mesh, &opts)).expect("cage");
        assert!(one.report.check.valid);
        assert_eq!(one.mesh, four.mesh);
        assert_eq!(one.report.check, four.report.check);
    }
}
