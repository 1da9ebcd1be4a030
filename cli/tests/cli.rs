//! The command line on bad and awkward input: a clear error naming the file (exit 2) or a
//! valid cage, never a panic, never a partial or overwritten file.

#[path = "../../tests/common/mod.rs"]
mod common;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cagegen"))
}

/// A fresh empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cagegen-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the binary runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Only the input files remain in the folder: no output, no temporary file.
fn assert_only(dir: &Path, names: &[&str]) {
    let mut left: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    let mut want: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(left, want);
}

fn expect_error(dir: &Path, file: &str, bytes: &[u8], needle: &str) {
    let input = dir.join(file);
    std::fs::write(&input, bytes).unwrap();
    let out = dir.join("cage.obj");
    let o = run(&["cage", input.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{file}: {t}");
    assert!(t.contains(file), "{file}: message must name the file: {t}");
    assert!(
        t.to_lowercase().contains(needle),
        "{file}: message must say '{needle}': {t}"
    );
    assert!(!t.contains("panicked"), "{t}");
    assert_only(dir, &[file]);
    std::fs::remove_file(&input).unwrap();
}

fn cube_obj() -> String {
    let mut s = String::new();
    for i in 0..8 {
        s += &format!(
            "v {} {} {}\n",
            (i & 1) as f64,
            ((i >> 1) & 1) as f64,
            ((i >> 2) & 1) as f64
        );
    }
    for f in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        s += &format!("f {} {} {} {}\n", f[0], f[1], f[2], f[3]);
    }
    s
}

#[test]
fn bad_files_give_a_clear_error_and_leave_nothing_behind() {
    let d = scratch("bad");
    expect_error(&d, "empty.obj", b"", "empty");
    expect_error(&d, "mesh.xyz", b"1 2 3\n", "extension");
    expect_error(&d, "points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces");
    expect_error(&d, "missing.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 3\n", "vertex");
    expect_error(
        &d,
        "nan.off",
        b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n",
        "finite",
    );
    expect_error(
        &d,
        "inf.obj",
        b"v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n",
        "finite",
    );
    expect_error(
        &d,
        "flat.obj",
        b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 3 2\n",
        "zero area",
    );
    // A binary STL that announces 10 triangles and holds 1.
    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&10u32.to_le_bytes());
    stl.extend_from_slice(&[0u8; 50]);
    expect_error(&d, "short.stl", &stl, "");
    // A binary PLY cut in the middle of its vertex data.
    let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    ply.extend_from_slice(&[0u8; 20]);
    expect_error(&d, "short.ply", &ply, "");
}

#[test]
fn awkward_but_meaningful_input_gets_a_valid_cage() {
    let d = scratch("awkward");
    let single = d.join("triangle.obj");
    std::fs::write(&single, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let two = d.join("two-cubes.obj");
    let mut s = cube_obj();
    for i in 0..8 {
        s += &format!(
            "v {} {} {}\n",
            3.0 + (i & 1) as f64,
            ((i >> 1) & 1) as f64,
            ((i >> 2) & 1) as f64
        );
    }
    for f in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        s += &format!("f {} {} {} {}\n", f[0] + 8, f[1] + 8, f[2] + 8, f[3] + 8);
    }
    std::fs::write(&two, s).unwrap();
    for input in [&single, &two] {
        let out = d.join("out.ply");
        let o = run(&[
            "cage",
            input.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let c = run(&["check", input.to_str().unwrap(), out.to_str().unwrap()]);
        assert_eq!(c.status.code(), Some(0), "{}", text(&c));
        assert!(text(&c).contains("VALID"));
        std::fs::remove_file(&out).unwrap();
    }
}

#[test]
fn the_input_is_never_overwritten() {
    let d = scratch("overwrite");
    let input = d.join("cube.obj");
    std::fs::write(&input, cube_obj()).unwrap();
    let before = std::fs::read(&input).unwrap();
    let o = run(&[
        "cage",
        input.to_str().unwrap(),
        "-o",
        input.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("overwrite"));
    assert_eq!(std::fs::read(&input).unwrap(), before);
    assert_only(&d, &["cube.obj"]);
}

#[test]
fn check_exit_codes_follow_the_verdict() {
    let d = scratch("check");
    let mesh = d.join("cube.obj");
    std::fs::write(&mesh, cube_obj()).unwrap();
    // The cube as its own cage touches itself everywhere: invalid, exit 1.
    let o = run(&["check", mesh.to_str().unwrap(), mesh.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("INVALID"));
    // Its triangles are half squares: 45 degrees at their smallest.
    assert!(
        text(&o).contains("triangles: 0.0% with a smallest angle under 10 degrees, median smallest angle 45.0, smallest 45.00"),
        "{}",
        text(&o)
    );
    let cage = d.join("cage.off");
    let o = run(&[
        "cage",
        mesh.to_str().unwrap(),
        "-o",
        cage.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let json = d.join("check.json");
    let o = run(&[
        "check",
        mesh.to_str().unwrap(),
        cage.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["valid"], serde_json::Value::Bool(true));
    let o = run(&[
        "check",
        d.join("nope.obj").to_str().unwrap(),
        cage.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("nope.obj"));
}

#[test]
fn report_and_picture_are_written() {
    let d = scratch("report");
    let o = run(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    let obj = d.join("cube.obj");
    std::fs::write(&obj, cube_obj()).unwrap();
    let out = d.join("cage.obj");
    let rep = d.join("run.json");
    let png = d.join("cage.png");
    let o = run(&[
        "cage",
        obj.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--render",
        png.to_str().unwrap(),
        "--homeomorphic",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&rep).unwrap()).unwrap();
    for key in [
        "input",
        "resolution",
        "voxels",
        "attached_voxels",
        "split_vertices",
        "cage_vertices",
        "cage_faces",
        "topology",
        "check",
        "seconds",
    ] {
        assert!(v.get(key).is_some(), "report lacks {key}");
    }
    assert_eq!(v["valid"], serde_json::Value::Bool(true));
    assert_eq!(v["input"]["genus"], serde_json::json!(0));
    let png_bytes = std::fs::read(&png).unwrap();
    assert_eq!(&png_bytes[1..4], b"PNG");
}

#[test]
fn deform_with_the_rest_cage_gives_back_the_mesh_and_refuses_a_mismatch() {
    let d = scratch("deform");
    let mesh = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/elk.off"));
    let cage = d.join("cage.obj");
    let o = run(&[
        "cage",
        mesh.to_str().unwrap(),
        "-o",
        cage.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let input = cagegen::io::read_mesh(&mesh).unwrap();
    let b = input.bounds();
    let diag = (b.max - b.min).length();
    for coords in ["green", "mvc"] {
        let out = d.join(format!("same-{coords}.obj"));
        let weights = d.join(format!("{coords}.weights"));
        for pass in 0..2 {
            // The second pass reuses the saved weights.
            let o = run(&[
                "deform",
                mesh.to_str().unwrap(),
                "--cage",
                cage.to_str().unwrap(),
                "--deformed",
                cage.to_str().unwrap(),
                "--coords",
                coords,
                "--weights",
                weights.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
                "-q",
            ]);
            assert_eq!(
                o.status.code(),
                Some(0),
                "{coords} pass {pass}: {}",
                text(&o)
            );
            assert!(weights.is_file());
            let got = cagegen::io::read_mesh(&out).unwrap();
            assert_eq!(got.triangles, input.triangles);
            let worst = got
                .positions
                .iter()
                .zip(&input.positions)
                .map(|(p, q)| {
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
                })
                .fold(0.0, f64::max);
            assert!(worst < 1e-9 * diag, "{coords}: moved by {worst:e}");
        }
    }
    // A "deformed" cage with a face missing does not match.
    let c = cagegen::io::read_mesh(&cage).unwrap();
    let bad = d.join("bad.obj");
    cagegen::io::write_mesh(
        &bad,
        &c.positions,
        cagegen::io::Faces::Triangles(&c.triangles[1..]),
    )
    .unwrap();
    let out = d.join("never.obj");
    let o = run(&[
        "deform",
        mesh.to_str().unwrap(),
        "--cage",
        cage.to_str().unwrap(),
        "--deformed",
        bad.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("bad.obj"), "{}", text(&o));
    assert!(!out.exists());
}

#[test]
fn a_folder_gets_a_cage_and_a_report_per_mesh_and_a_summary_table() {
    let d = scratch("folder");
    let (input, output) = (d.join("in"), d.join("out"));
    std::fs::create_dir_all(&input).unwrap();
    std::fs::write(input.join("cube.obj"), cube_obj()).unwrap();
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../data/elk.off"),
        input.join("elk.off"),
    )
    .unwrap();
    std::fs::write(input.join("notes.txt"), "not a mesh").unwrap();
    let o = run(&[
        "cage",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--format",
        "ply",
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    assert!(
        t.contains("mesh") && t.contains("vertices") && t.contains("seconds"),
        "{t}"
    );
    assert_only(
        &output,
        &[
            "cube.cage.ply",
            "cube.report.json",
            "elk.cage.ply",
            "elk.report.json",
        ],
    );
    for name in ["cube", "elk"] {
        let mesh = input.join(if name == "cube" {
            "cube.obj"
        } else {
            "elk.off"
        });
        let cage = output.join(format!("{name}.cage.ply"));
        let c = run(&["check", mesh.to_str().unwrap(), cage.to_str().unwrap()]);
        assert_eq!(c.status.code(), Some(0), "{name}: {}", text(&c));
    }
}

/// `--nested` writes one cage per count, and `cagegen check` finds each coarser one valid around
/// the finer one (exit 0), with the nesting in its report.
#[test]
fn nested_cages_hold_each_other() {
    let d = scratch("nested");
    let mesh = d.join("cube.obj");
    std::fs::write(&mesh, cube_obj()).unwrap();
    let out = d.join("cage.obj");
    let report = d.join("r.json");
    let o = run(&[
        "cage",
        mesh.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--target-vertices",
        "60,20",
        "--nested",
        "--report",
        report.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let (fine, coarse) = (d.join("cage-60.obj"), d.join("cage-20.obj"));
    let o = run(&["check", fine.to_str().unwrap(), coarse.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("r-20.json")).unwrap()).unwrap();
    assert_eq!(r["nesting"]["finer_vertices"], 60);
    assert_eq!(r["nesting"]["valid"], true);
}

/// `cagegen cage` on `mesh` (written to a scratch folder `name`) with `args`, which must
/// succeed: its output text and its report.
fn cage_with_report(
    name: &str,
    mesh: &cagegen::TriMesh,
    args: &[&str],
) -> (String, serde_json::Value) {
    let d = scratch(name);
    let input = d.join("mesh.obj");
    let faces = cagegen::io::Faces::Triangles(&mesh.triangles);
    cagegen::io::write_mesh(&input, &mesh.positions, faces).unwrap();
    let (out, report) = (d.join("cage.obj"), d.join("r.json"));
    let mut all = vec![
        "cage",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    let o = run(&all);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let r = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    (text(&o), r)
}

/// A target above the capped voxel start on a closed mesh starts from the mesh offset, and the
/// summary line and the report say so.
#[test]
fn the_summary_names_the_offset_start() {
    let (t, r) = cage_with_report(
        "offset",
        &common::torus(2.0, 0.7, 72, 36),
        &["--target-vertices", "300"],
    );
    assert!(t.contains("300 cage vertices"), "{t}");
    assert!(t.contains("from the mesh offset"), "{t}");
    assert!(t.contains("genus [1] (matches), VALID"), "{t}");
    assert!(r["simplification"]["offset"]
        .as_f64()
        .is_some_and(|x| x > 0.0));
}

#[test]
fn the_summary_says_where_the_closed_tunnels_are() {
    let holes = common::spread_holes(30, 20, 6);
    let plate = common::drilled_plate(30, 20, 2.0, &holes);
    let (t, r) = cage_with_report("tunnels", &plate, &["--min-tunnel", "0.1"]);
    assert!(t.contains("6 tunnels narrower than"), "{t}");
    // The hole (of the unit cells at x, y) that a point lies in.
    let hole_of = |p: [f64; 3]| {
        holes.iter().position(|&(x, y)| {
            let (x, y) = (x as f64, y as f64);
            (x..=x + 1.0).contains(&p[0]) && (y..=y + 1.0).contains(&p[1])
        })
    };
    // The report: each hole once, its walls within it, one unit wide.
    let mut found: Vec<usize> = r["tunnels"]["located"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            let corner = |c: usize| [0, 1, 2].map(|k| l["bounds"][c][k].as_f64().unwrap());
            let h = hole_of(corner(0)).expect("walls in a hole");
            assert_eq!(hole_of(corner(1)), Some(h), "{l}");
            assert_eq!(
                (l["width"].as_f64(), l["count"].as_i64()),
                (Some(1.0), Some(1))
            );
            h
        })
        .collect();
    found.sort_unstable();
    assert_eq!(found, [0, 1, 2, 3, 4, 5]);
    // The summary line: the first three, each at a hole and one unit wide, and the rest
    // counted.
    let line = t
        .lines()
        .find(|l| l.contains("left closed"))
        .expect("a summary");
    let at = &line[line.find("; at ").expect("places") + 5..];
    let places: Vec<[f64; 3]> = at
        .split(" wide")
        .filter(|p| p.contains('('))
        .map(|p| {
            let inner = &p[p.find('(').unwrap() + 1..p.find(')').unwrap()];
            assert!(p.ends_with(") 1.000"), "{line}");
            let v: Vec<f64> = inner.split(", ").map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert_eq!(places.len(), 3, "{line}");
    assert!(places.iter().all(|&p| hole_of(p).is_some()), "{line}");
    assert!(line.contains("and 3 more"), "{line}");
    assert!(!line.contains("crosses itself"), "{line}");
}

#[test]
fn the_summary_says_when_the_mesh_shuts_a_tunnel_with_its_own_faces() {
    // A sphere through a torus's hole, crossing its tube.
    let torus = common::torus(2.0, 0.7, 72, 36);
    let plugged = common::concat(&torus, &common::sphere([0.0; 3], 1.5, 24));
    let (t, r) = cage_with_report("shut", &plugged, &["--max-resolution", "48"]);
    let crossings = r["tunnels"]["closed"][0]["crossings"].as_u64().unwrap();
    assert!(crossings > 0, "{r}");
    let line = t
        .lines()
        .find(|l| l.contains("left closed"))
        .expect("a summary");
    assert!(
        line.contains(&format!(
            "the mesh also crosses itself in the part closing them ({crossings} face pairs)"
        )),
        "{line}"
    );
}
