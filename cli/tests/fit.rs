//! `cagegen fit`: a cage fitted to its mesh through the command line, with Loop (triangle cage)
//! and Catmull-Clark (quad cage), the report's figures, and bad input refused with exit 2 and
//! the file named.

use std::path::PathBuf;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cagegen"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cagegen-fit-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An ellipsoid (UV sphere scaled 1 x 0.8 x 0.6), outward, as OBJ text.
fn ellipsoid_obj(n: usize) -> String {
    use std::f64::consts::PI;
    let mut s = String::from("v 0 0 0.6\n");
    for i in 1..n {
        let th = PI * i as f64 / n as f64;
        for j in 0..2 * n {
            let ph = PI * j as f64 / n as f64;
            s += &format!(
                "v {} {} {}\n",
                th.sin() * ph.cos(),
                0.8 * th.sin() * ph.sin(),
                0.6 * th.cos()
            );
        }
    }
    s += "v 0 0 -0.6\n";
    let ring = |i: usize, j: usize| 2 + (i - 1) * 2 * n + j % (2 * n);
    let last = 2 + (n - 1) * 2 * n;
    for j in 0..2 * n {
        s += &format!("f 1 {} {}\n", ring(1, j), ring(1, j + 1));
        s += &format!("f {last} {} {}\n", ring(n - 1, j + 1), ring(n - 1, j));
    }
    for i in 1..n - 1 {
        for j in 0..2 * n {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            s += &format!("f {a} {c} {d}\nf {a} {d} {b}\n");
        }
    }
    s
}

fn face_lines(path: &std::path::Path) -> Vec<usize> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("f "))
        .map(|l| l.split_whitespace().count() - 1)
        .collect()
}

#[test]
fn fits_a_triangle_cage_with_loop_and_a_quad_cage_with_catmull_clark() {
    let d = scratch("fit");
    let mesh = d.join("ellipsoid.obj");
    std::fs::write(&mesh, ellipsoid_obj(20)).unwrap();
    let m = mesh.to_str().unwrap();
    for (quads, scheme, corners) in [(false, "loop", 3), (true, "catmull-clark", 4)] {
        let cage = d.join(format!("cage-{scheme}.obj"));
        let c = cage.to_str().unwrap();
        let mut args = vec!["cage", m, "-o", c, "-r", "6", "-q"];
        if quads {
            args.push("--quads");
        }
        let o = run(&args);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let fitted = d.join(format!("fitted-{scheme}.ply"));
        let control = d.join(format!("control-{scheme}.obj"));
        let report = d.join(format!("fit-{scheme}.json"));
        let o = run(&[
            "fit",
            m,
            "--cage",
            c,
            "--levels",
            "1",
            "-o",
            fitted.to_str().unwrap(),
            "--control",
            control.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
            "--iterations",
            "4",
        ]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(0), "{t}");
        assert!(t.contains(scheme), "{t}");
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        assert_eq!(r["scheme"], scheme);
        let max = r["max_error"].as_f64().unwrap();
        let rms = r["rms_error"].as_f64().unwrap();
        let its = r["iterations"].as_array().unwrap();
        let first = its[0]["max_error"].as_f64().unwrap();
        assert!(
            rms > 0.0 && rms <= max && max < 1e-2,
            "{scheme}: max {max}, rms {rms}"
        );
        assert!(
            first > 10.0 * max,
            "{scheme}: started at {first}, ended at {max}"
        );
        assert!(r["seconds"]["total"].as_f64().unwrap() > 0.0);
        // The control mesh is the cage refined once, with the cage's kind of face.
        let cage_faces = face_lines(&cage).len();
        let control_faces = face_lines(&control);
        assert_eq!(control_faces.len(), 4 * cage_faces);
        assert!(control_faces.iter().all(|&k| k == corners), "{scheme}");
        let surface = cagegen::io::read_mesh(&fitted).unwrap();
        assert_eq!(
            surface.positions.len() as u64,
            r["surface_vertices"].as_u64().unwrap()
        );
    }
}

#[test]
fn bad_fit_input_names_the_file() {
    let d = scratch("bad");
    let mesh = d.join("ellipsoid.obj");
    std::fs::write(&mesh, ellipsoid_obj(8)).unwrap();
    let m = mesh.to_str().unwrap();
    let out = d.join("out.obj");
    let o = out.to_str().unwrap();
    // Three triangles on one edge.
    let fin = d.join("fin.obj");
    std::fs::write(
        &fin,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
    )
    .unwrap();
    let missing = d.join("missing.obj");
    let tri = d.join("tri.obj");
    std::fs::write(
        &tri,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    for (cage, extra, needle) in [
        (&fin, vec![], "more than two faces"),
        (&missing, vec![], "missing.obj"),
        (&tri, vec!["--scheme", "catmull-clark"], "quads"),
        (&tri, vec!["--smoothness=-1"], "smoothness"),
        (
            &tri,
            vec!["--minimax=1"],
            "--minimax 1 must be at least 0 and below 1",
        ),
    ] {
        let mut args = vec!["fit", m, "--cage", cage.to_str().unwrap(), "-o", o];
        args.extend(extra);
        let r = run(&args);
        let t = text(&r);
        assert_eq!(r.status.code(), Some(2), "{t}");
        assert!(t.contains(needle), "expected '{needle}' in: {t}");
        assert!(!t.contains("panicked"), "{t}");
        assert!(!out.exists(), "{t}");
    }
    // The fitted surface may not overwrite an input.
    let r = run(&["fit", m, "--cage", tri.to_str().unwrap(), "-o", m]);
    assert_eq!(r.status.code(), Some(2), "{}", text(&r));
}

/// The sample elk shipped in the repository (genus 1).
fn elk() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/elk.off"))
}

#[test]
fn without_a_cage_fit_builds_one_of_the_meshs_genus_and_warns_about_a_wrong_one() {
    let d = scratch("nocage");
    let (elk, fitted, cage, report) = (
        elk(),
        d.join("fitted.obj"),
        d.join("cage.obj"),
        d.join("fit.json"),
    );
    let o = run(&[
        "fit",
        elk.to_str().unwrap(),
        "--levels",
        "1",
        "--cage-vertices",
        "150,120",
        "--goal",
        "0",
        "--save-cage",
        cage.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "-o",
        fitted.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    assert!(!t.contains("warning"), "{t}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(r["max_error"].as_f64().unwrap() < 0.1, "{r}");
    // A goal of 0 is never met: both sizes are tried, and the better fit is kept with its cage.
    let tries = r["cage_tries"].as_array().unwrap();
    let sizes: Vec<u64> = tries
        .iter()
        .map(|x| x["vertices"].as_u64().unwrap())
        .collect();
    assert_eq!(sizes, [150, 120], "{r}");
    let best = tries.iter().min_by(|x, y| {
        let e = |v: &serde_json::Value| v["max_error"].as_f64().unwrap();
        e(x).total_cmp(&e(y))
    });
    let best = best.unwrap();
    assert_eq!(r["max_error"], best["max_error"], "{r}");
    assert_eq!(r["cage_vertices"], best["vertices"], "{r}");
    let c = cagegen::io::read_mesh(&cage).unwrap();
    assert_eq!(c.positions.len() as u64, best["vertices"].as_u64().unwrap());
    assert_eq!(cagegen::facts(&c).genus, Some(1));
    assert!(cagegen::io::read_mesh(&fitted).unwrap().positions.len() > c.positions.len());

    // The paper's plain 16^3 cage of the elk has genus 3: a fit from it is warned about.
    let plain = d.join("plain.obj");
    let o = run(&[
        "cage",
        elk.to_str().unwrap(),
        "--plain",
        "-o",
        plain.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    // The summary line says what is wrong with it, against the mesh's genus.
    assert!(
        t.contains("genus [3] of [1] (2 handle(s) the mesh does not have)"),
        "{t}"
    );
    let o = run(&[
        "fit",
        elk.to_str().unwrap(),
        "--cage",
        plain.to_str().unwrap(),
        "--iterations",
        "1",
        "-o",
        fitted.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    assert!(
        t.contains("warning") && t.contains("genus 3") && t.contains("genus 1"),
        "{t}"
    );
}

#[test]
fn bad_options_of_the_built_cage_are_refused_before_any_work() {
    let d = scratch("goal");
    let (elk, out) = (elk(), d.join("fitted.obj"));
    // Each refused with exit code 2 and a message naming the option, before any cage is built
    // (no fit is reported) and with nothing written.
    let refused = |options: &[&str], says: &str| {
        let mut args = vec!["fit", elk.to_str().unwrap(), "-o", out.to_str().unwrap()];
        args.extend_from_slice(options);
        let o = run(&args);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{t}");
        assert!(t.contains(says), "{t}");
        assert!(!t.contains("max error"), "{t}");
        assert!(!out.exists());
    };
    refused(&["--goal=-1"], "--goal -1 must be zero or positive");
    refused(
        &["--cage-vertices", "700,3"],
        "--cage-vertices: a cage has at least 4 vertices, not 3",
    );
    // Catmull-Clark needs quads, which the cages built here are not: said, not fitted as Loop.
    refused(
        &["--scheme", "catmull-clark"],
        "--scheme catmull-clark needs a quad cage",
    );
}
