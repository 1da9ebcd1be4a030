//! Timing of `cagegen::coords`: mean value and Green coordinates of 100k points inside a
//! 1000-face torus cage, and one deformation with each, as the median of three runs. Run with
//! `cargo run --release --example coords_bench [points] [runs]`.

use std::f64::consts::PI;
use std::time::Instant;

use cagegen::coords::{green_weights, mean_value_weights, CoordsOptions};
use cagegen::TriMesh;

/// A torus of `n_major x n_minor` quads, split into outward-oriented triangles.
fn torus(n_major: usize, n_minor: usize, big_r: f64, small_r: f64) -> TriMesh {
    let mut positions = Vec::new();
    for i in 0..n_major {
        let u = 2.0 * PI * i as f64 / n_major as f64;
        for j in 0..n_minor {
            let v = 2.0 * PI * j as f64 / n_minor as f64;
            let rr = big_r + small_r * v.cos();
            positions.push([rr * u.cos(), rr * u.sin(), small_r * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % n_major) * n_minor + (j % n_minor)) as u32;
    let mut triangles = Vec::new();
    for i in 0..n_major {
        for j in 0..n_minor {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    TriMesh {
        positions,
        triangles,
    }
}

/// Points well inside the tube (within 0.8 of the tube radius of the core circle).
fn points(n: usize, big_r: f64, small_r: f64) -> Vec<[f64; 3]> {
    let mut state = 0x1234_5678_9abc_def0u64;
    let mut unit = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let u = 2.0 * PI * unit();
            let v = 2.0 * PI * unit();
            let rho = 0.8 * small_r * unit().sqrt();
            let rr = big_r + rho * v.cos();
            [rr * u.cos(), rr * u.sin(), rho * v.sin()]
        })
        .collect()
}

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// CPU time of the whole process (all threads), from `/proc/self/stat` (user + system clock
/// ticks, 100 per second on Linux), or `None` elsewhere. On a shared machine wall time
/// measures the neighbours too; CPU time does not.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Median wall and CPU seconds of `runs` calls.
fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, f64) {
    let mut wall = Vec::new();
    let mut cpu = Vec::new();
    for _ in 0..runs {
        let c0 = cpu_seconds();
        let start = Instant::now();
        std::hint::black_box(f());
        wall.push(start.elapsed().as_secs_f64());
        if let (Some(a), Some(b)) = (c0, cpu_seconds()) {
            cpu.push(b - a);
        }
    }
    let cpu = if cpu.is_empty() {
        f64::NAN
    } else {
        median(cpu)
    };
    (median(wall), cpu)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let runs: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let cage = torus(25, 20, 1.0, 0.4);
    let pts = points(n, 1.0, 0.4);
    let opts = CoordsOptions::DEFAULT;
    let nf = cage.triangles.len();
    let pairs = (n * nf) as f64;
    println!(
        "cage: {} vertices, {} faces; {} points; {} rayon threads; median of {} runs",
        cage.positions.len(),
        nf,
        n,
        rayon::current_num_threads(),
        runs
    );
    let (t, c) = time(runs, || {
        mean_value_weights(&cage, &pts, &opts).expect("mvc")
    });
    println!(
        "mean value weights: {t:.3} s wall ({:.3e} point-faces/s), {c:.2} s CPU ({:.3e} point-faces per CPU-s)",
        pairs / t,
        pairs / c
    );
    let w = mean_value_weights(&cage, &pts, &opts).expect("mvc");
    let moved: Vec<[f64; 3]> = cage
        .positions
        .iter()
        .map(|p| [p[0] * 1.1, p[1] + 0.2 * p[2], p[2]])
        .collect();
    let (t, c) = time(runs, || w.apply(&moved).expect("apply"));
    println!("mean value apply: {t:.3} s wall, {c:.2} s CPU");
    drop(w);
    let (t, c) = time(runs, || green_weights(&cage, &pts, &opts).expect("green"));
    println!(
        "green weights: {t:.3} s wall ({:.3e} point-faces/s), {c:.2} s CPU ({:.3e} point-faces per CPU-s)",
        pairs / t,
        pairs / c
    );
    let g = green_weights(&cage, &pts, &opts).expect("green");
    let moved = TriMesh {
        positions: moved,
        triangles: cage.triangles.clone(),
    };
    let (t, c) = time(runs, || g.apply(&moved).expect("apply"));
    println!("green apply: {t:.3} s wall, {c:.2} s CPU");
}
