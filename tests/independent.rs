//! Our checker's verdicts against an independent one written with other tools
//! (`tests/helpers/independent_check.py`: libigl with CGAL's exact predicates, trimesh). Runs
//! when Python has those packages (`pip install -r tests/helpers/requirements.txt`), and skips
//! with a printed reason otherwise.

mod common;
use cagegen::io::{write_mesh, Faces};
use cagegen::{cage, check, CageOptions, CheckOptions, TriMesh};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn python_ready() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import igl, trimesh, numpy, scipy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        println!("skipped: python3 with igl, trimesh, numpy and scipy is not available");
    }
    ok
}

fn independent(mesh: &Path, cage: &Path) -> (i32, Value) {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/helpers/independent_check.py"
    );
    let o = Command::new("python3")
        .args([script, mesh.to_str().unwrap(), cage.to_str().unwrap()])
        .output()
        .expect("python3 runs");
    let v: Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "independent checker printed no JSON ({e}): {}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    (o.status.code().unwrap_or(-1), v)
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("cagegen-indep-{}-{name}", std::process::id()))
}

/// Compares the two checkers on one mesh/cage pair; returns our verdict.
fn compare(name: &str, mesh_path: &Path, mesh: &TriMesh, c: &TriMesh) -> bool {
    let path = tmp(&format!("{name}.obj"));
    write_mesh(&path, &c.positions, Faces::Triangles(&c.triangles)).unwrap();
    let ours = check(mesh, c, &CheckOptions::default());
    let (code, theirs) = independent(mesh_path, &path);
    let _ = std::fs::remove_file(&path);
    let tc = &theirs["cage"];
    let te = &theirs["enclosure"];
    assert_eq!(
        code == 0,
        ours.valid,
        "{name}: verdicts differ: {:?} vs {}",
        ours.failures,
        theirs["reasons"]
    );
    assert_eq!(tc["faces"].as_u64(), Some(ours.cage.faces as u64), "{name}");
    assert_eq!(
        tc["components"].as_u64(),
        Some(ours.cage.components as u64),
        "{name}"
    );
    assert_eq!(
        tc["euler_characteristic"].as_i64(),
        Some(ours.cage.euler),
        "{name}"
    );
    assert_eq!(tc["closed"].as_bool(), Some(ours.cage.closed), "{name}");
    assert_eq!(
        tc["consistently_oriented"].as_bool(),
        Some(ours.cage.oriented),
        "{name}"
    );
    assert_eq!(
        tc["self_intersecting_pairs"].as_u64(),
        Some(ours.cage.self_intersecting_pairs as u64),
        "{name}"
    );
    assert_eq!(
        te["mesh_cage_intersect"].as_bool(),
        Some(ours.enclosure.faces_touching > 0),
        "{name}"
    );
    if ours.enclosure.faces_touching == 0 {
        assert_eq!(
            te["mesh_vertices_outside"].as_u64(),
            Some(ours.enclosure.vertices_not_inside as u64),
            "{name}"
        );
    }
    ours.valid
}

#[test]
fn verdicts_agree_with_an_independent_checker() {
    let Some(dir) = common::shared_meshes() else {
        return;
    };
    if !python_ready() {
        return;
    }
    for file in [
        "elk.off",
        "Kitten.off",
        "bones.off",
        "fandisk.obj",
        "bunny.ply",
        "torus.STL",
    ] {
        let mesh_path = dir.join(file);
        let mesh = cagegen::io::read_mesh(&mesh_path).unwrap();
        let out = cage(&mesh, &CageOptions::default()).unwrap();
        assert!(
            compare(file, &mesh_path, &mesh, &out.mesh),
            "{file}: our cage must be valid"
        );

        // Shrunk toward its centre the cage cuts the mesh: both must say so.
        let b = mesh.bounds();
        let c = b.center();
        let mut shrunk = out.mesh.clone();
        for p in shrunk.positions.iter_mut() {
            for k in 0..3 {
                p[k] = c[k] + 0.8 * (p[k] - c[k]);
            }
        }
        assert!(!compare(
            &format!("{file}-shrunk"),
            &mesh_path,
            &mesh,
            &shrunk
        ));

        // One face flipped.
        let mut flipped = out.mesh.clone();
        flipped.triangles[0].swap(1, 2);
        assert!(!compare(
            &format!("{file}-flipped"),
            &mesh_path,
            &mesh,
            &flipped
        ));

        // One vertex pushed deep inside: faces cross the mesh and each other.
        let mut dented = out.mesh.clone();
        let v = dented.triangles[0][0] as usize;
        for k in 0..3 {
            dented.positions[v][k] = c[k] + 0.1 * (dented.positions[v][k] - c[k]);
        }
        assert!(!compare(
            &format!("{file}-dented"),
            &mesh_path,
            &mesh,
            &dented
        ));
    }
}
