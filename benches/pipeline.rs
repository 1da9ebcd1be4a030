//! Pipeline benchmark: per-stage medians and peak memory, on the shared meshes and on large
//! meshes made from a real one by midpoint subdivision (the same surface, four times the
//! triangles per level).
//!
//! `cargo bench --bench pipeline` runs the standard set; `-- --quick` a small one; `-- --targets`
//! the README's 250-vertex cages and the offset start's 1000-vertex ones alone; `-- --mesh FILE --resolution N [--subdivide K] [--runs R]`
//! or `-- --mesh FILE --target N [--subdivide K] [--runs R]` one configuration. Each configuration runs in a
//! child process so its peak memory (VmHWM) is its own. Times are medians over the runs.

use cagegen::io::{read_mesh, write_mesh, Faces};
use cagegen::{cage, CageOptions, TriMesh};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Splits every triangle into four at its edge midpoints (shared midpoints welded).
fn subdivide(m: &TriMesh) -> TriMesh {
    let mut out = TriMesh {
        positions: m.positions.clone(),
        triangles: Vec::with_capacity(m.triangles.len() * 4),
    };
    let mut mid: HashMap<(u32, u32), u32> = HashMap::with_capacity(m.triangles.len() * 3 / 2);
    let mut midpoint = |a: u32, b: u32, out: &mut TriMesh| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            let (p, q) = (m.positions[a as usize], m.positions[b as usize]);
            out.positions.push([
                (p[0] + q[0]) * 0.5,
                (p[1] + q[1]) * 0.5,
                (p[2] + q[2]) * 0.5,
            ]);
            (out.positions.len() - 1) as u32
        })
    };
    for t in &m.triangles {
        let ab = midpoint(t[0], t[1], &mut out);
        let bc = midpoint(t[1], t[2], &mut out);
        let ca = midpoint(t[2], t[0], &mut out);
        out.triangles.extend_from_slice(&[
            [t[0], ab, ca],
            [ab, t[1], bc],
            [ca, bc, t[2]],
            [ab, bc, ca],
        ]);
    }
    out
}

/// CPU seconds this process has used (user + system), from /proc: on a shared machine a steadier
/// figure than wall time.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1.split_whitespace().collect::<Vec<_>>();
            let ticks = rest.get(11)?.parse::<f64>().ok()? + rest.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(0.0)
}

fn peak_memory_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|k| k.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// One configuration, in this process; prints one result line.
fn child(mesh_path: &Path, resolution: usize, subdivide_levels: usize, runs: usize) {
    let mut mesh = read_mesh(mesh_path).expect("readable mesh");
    for _ in 0..subdivide_levels {
        mesh = subdivide(&mesh);
    }
    let dir = std::env::temp_dir().join(format!("cagegen-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ply = dir.join("input.ply");
    write_mesh(&ply, &mesh.positions, Faces::Triangles(&mesh.triangles)).unwrap();
    // The stage timings are of one grid: the paper's plain cage at this resolution, without the
    // genus search the default adds.
    let opts = CageOptions::default()
        .with_resolution(resolution)
        .with_homeomorphic(false);
    let mut stages: Vec<(&str, Vec<f64>)> = [
        "read",
        "prepare",
        "frame",
        "voxelize",
        "fill",
        "repair",
        "extract",
        "smooth",
        "check",
        "write",
        "cage_total",
    ]
    .iter()
    .map(|s| (*s, Vec::new()))
    .collect();
    let mut last = None;
    let mut cpu = Vec::new();
    for _ in 0..runs {
        let c0 = cpu_seconds();
        let t = Instant::now();
        let m = read_mesh(&ply).unwrap();
        let read = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let c = cage(&m, &opts).expect("cage");
        let total = t.elapsed().as_secs_f64();
        let t = Instant::now();
        write_mesh(
            &dir.join("cage.ply"),
            &c.mesh.positions,
            Faces::Triangles(&c.mesh.triangles),
        )
        .unwrap();
        let write = t.elapsed().as_secs_f64();
        cpu.push(cpu_seconds() - c0);
        let s = c.report.seconds;
        let vals = [
            read,
            s.prepare,
            s.frame,
            s.voxelize,
            s.fill,
            s.repair_edges + s.repair_vertices + s.topology,
            s.extract,
            s.smooth,
            s.check,
            write,
            total,
        ];
        for (st, v) in stages.iter_mut().zip(vals) {
            st.1.push(v);
        }
        last = Some(c.report);
    }
    let r = last.unwrap();
    let name = mesh_path.file_name().unwrap().to_string_lossy();
    let tris = mesh.triangles.len();
    let med: Vec<String> = stages
        .iter()
        .map(|(n, v)| format!("{n}={:.4}", median(v.clone())))
        .collect();
    let total = median(stages.last().unwrap().1.clone());
    println!(
        "RESULT mesh={name} subdivide={subdivide_levels} triangles={tris} resolution={resolution} cage_vertices={} valid={} {} cpu_seconds={:.2} us_per_triangle={:.3} peak_mb={:.0}",
        r.cage_vertices,
        r.check.valid,
        med.join(" "),
        median(cpu),
        total / tris as f64 * 1e6,
        peak_memory_mb()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A homeomorphic cage of exactly `target` vertices (the README's tightness table); prints one
/// result line.
fn target_child(mesh_path: &Path, target: usize, subdivide_levels: usize, runs: usize) {
    let mut mesh = read_mesh(mesh_path).expect("readable mesh");
    for _ in 0..subdivide_levels {
        mesh = subdivide(&mesh);
    }
    let opts = CageOptions::default()
        .with_homeomorphic(true)
        .with_target_vertices(target);
    let (mut total, mut simplify, mut cpu) = (Vec::new(), Vec::new(), Vec::new());
    // The simplification's phases: collapse, polish, refine, reshape.
    let mut phases: [Vec<f64>; 4] = Default::default();
    let mut last = None;
    for _ in 0..runs {
        let (t, c0) = (Instant::now(), cpu_seconds());
        let c = cage(&mesh, &opts).expect("cage");
        total.push(t.elapsed().as_secs_f64());
        cpu.push(cpu_seconds() - c0);
        simplify.push(c.report.seconds.simplify);
        if let Some(s) = c.report.simplification.as_ref() {
            let p = s.stats.seconds;
            for (v, x) in phases
                .iter_mut()
                .zip([p.collapse, p.polish, p.refine, p.reshape])
            {
                v.push(x);
            }
        }
        last = Some(c.report);
    }
    let phases = phases.map(|v| if v.is_empty() { f64::NAN } else { median(v) });
    let r = last.unwrap();
    let t = r.check.tightness;
    let start = match r.simplification.as_ref().and_then(|s| s.offset) {
        Some(_) => "offset",
        None => "voxels",
    };
    println!(
        "TARGET mesh={} subdivide={subdivide_levels} triangles={} target={target} start={start} cage_vertices={} valid={} volume_ratio={:.4} hausdorff={:.4} median_seconds={:.2} median_simplify={:.2} simplify_collapse={:.2} simplify_polish={:.2} simplify_refine={:.2} simplify_reshape={:.2} median_cpu_seconds={:.2} peak_mb={:.0}",
        mesh_path.file_name().unwrap().to_string_lossy(),
        mesh.triangles.len(),
        r.cage_vertices,
        r.check.valid,
        t.volume_ratio.unwrap_or(f64::NAN),
        t.hausdorff,
        median(total),
        median(simplify),
        phases[0],
        phases[1],
        phases[2],
        phases[3],
        median(cpu),
        peak_memory_mb()
    );
}

/// The checker alone (mesh index included) on a mesh and a cage made for it.
fn check_only(mesh_path: &Path, resolution: usize, subdivide_levels: usize, runs: usize) {
    let mut mesh = read_mesh(mesh_path).expect("readable mesh");
    for _ in 0..subdivide_levels {
        mesh = subdivide(&mesh);
    }
    let c = cage(
        &mesh,
        &CageOptions::default()
            .with_resolution(resolution)
            .with_homeomorphic(false),
    )
    .expect("cage");
    let opts = cagegen::CheckOptions::default().with_margin(c.report.margin);
    let (mut times, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        let (t, c0) = (Instant::now(), cpu_seconds());
        let r = cagegen::check(&mesh, &c.mesh, &opts);
        times.push(t.elapsed().as_secs_f64());
        cpu.push(cpu_seconds() - c0);
        assert!(r.valid);
    }
    println!(
        "CHECK mesh={} subdivide={subdivide_levels} triangles={} cage_vertices={} median_seconds={:.4} median_cpu_seconds={:.2} peak_mb={:.0}",
        mesh_path.file_name().unwrap().to_string_lossy(),
        mesh.triangles.len(),
        c.mesh.positions.len(),
        median(times),
        median(cpu),
        peak_memory_mb()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
    };
    if let Some(mesh) = get("--mesh") {
        let res = get("--resolution")
            .and_then(|s| s.parse().ok())
            .unwrap_or(32);
        let sub = get("--subdivide").and_then(|s| s.parse().ok()).unwrap_or(0);
        let runs = get("--runs").and_then(|s| s.parse().ok()).unwrap_or(5);
        if let Some(target) = get("--target").and_then(|s| s.parse().ok()) {
            target_child(Path::new(mesh), target, sub, runs);
        } else if args.iter().any(|a| a == "--check-only") {
            check_only(Path::new(mesh), res, sub, runs);
        } else {
            child(Path::new(mesh), res, sub, runs);
        }
        return;
    }
    let dir = std::env::var_os("CAGEGEN_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/meshes")));
    if !dir.is_dir() {
        println!("no meshes at {} (set CAGEGEN_MESHES)", dir.display());
        return;
    }
    let quick = args.iter().any(|a| a == "--quick");
    let targets_only = args.iter().any(|a| a == "--targets");
    let mut configs: Vec<(String, usize, usize, usize)> = Vec::new();
    let exe = std::env::current_exe().unwrap();
    // Target mode: the five meshes of the README's tightness table at 250 vertices, and at
    // 1000 the meshes the offset start serves.
    if !quick {
        let sets: [(&str, [&str; 5]); 2] = [
            (
                "250",
                [
                    "torus.STL",
                    "fandisk.obj",
                    "Kitten.off",
                    "elephant.obj",
                    "horse.ply",
                ],
            ),
            (
                "1000",
                [
                    "torus.STL",
                    "fandisk.obj",
                    "Kitten.off",
                    "fertility.off",
                    "elephant.obj",
                ],
            ),
        ];
        for (target, meshes) in sets {
            for m in meshes {
                let args = ["--target", target, "--runs", "3"];
                let what = format!("{m} at {target} vertices");
                run_child(&exe, &dir.join(m), &args, &what);
            }
        }
        if targets_only {
            return;
        }
    }
    // The checker: a 1M-triangle mesh (igea subdivided once) against a cage of about 5k
    // vertices (resolution 40).
    if !quick {
        let args = [
            "--resolution",
            "40",
            "--subdivide",
            "1",
            "--runs",
            "5",
            "--check-only",
        ];
        run_child(&exe, &dir.join("igea.obj"), &args, "the checker on igea");
    }
    if quick {
        configs.push(("elk.off".into(), 16, 0, 3));
        configs.push(("igea.obj".into(), 32, 0, 3));
    } else {
        for m in [
            "elk.off",
            "fandisk.obj",
            "armadillo.obj",
            "horse.ply",
            "dragon_vrip_res2.ply",
        ] {
            configs.push((m.into(), 16, 0, 3));
        }
        // igea: 269k triangles; subdivided once 1.07M, twice 4.3M.
        for (sub, runs) in [(0, 3), (1, 3), (2, 1)] {
            for res in [16, 32, 64] {
                configs.push(("igea.obj".into(), res, sub, runs));
            }
        }
    }
    for (m, res, sub, runs) in configs {
        let (res_s, sub_s, runs_s) = (res.to_string(), sub.to_string(), runs.to_string());
        let args = [
            "--resolution",
            &res_s,
            "--subdivide",
            &sub_s,
            "--runs",
            &runs_s,
        ];
        run_child(&exe, &dir.join(&m), &args, &format!("{m} at {res}"));
    }
}

/// Runs one configuration of this bench in a child process (`--mesh mesh` and `args`), passing
/// its result lines on and its error output, named by `what`, when it fails.
fn run_child(exe: &Path, mesh: &Path, args: &[&str], what: &str) {
    let out = Command::new(exe)
        .arg("--mesh")
        .arg(mesh)
        .args(args)
        .output()
        .expect("child runs");
    print!("{}", String::from_utf8_lossy(&out.stdout));
    if !out.status.success() {
        eprintln!("{what}: {}", String::from_utf8_lossy(&out.stderr));
    }
}
