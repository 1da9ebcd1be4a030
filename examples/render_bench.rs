//! Render timing on a subdivided icosahedron of 1.31M triangles (8 levels of 4-to-1 splits), with
//! and without a coarse cage. Prints the median of 3 runs of each case.
//!
//! Usage: `cargo run --release --example render_bench [OUT_DIR]`; with `OUT_DIR`, the pictures
//! are also written there as PNG files.

use std::collections::HashMap;
use std::time::Instant;

use cagegen::render::{render, RenderOptions};
use cagegen::TriMesh;

/// Unit icosphere after `levels` midpoint subdivisions: 20 * 4^levels triangles, outward.
fn icosphere(levels: u32, radius: f64) -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut positions: Vec<[f64; 3]> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .to_vec();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(triangles.len() * 4);
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<[f64; 3]>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (positions[a as usize], positions[b as usize]);
                positions.push([
                    0.5 * (p[0] + q[0]),
                    0.5 * (p[1] + q[1]),
                    0.5 * (p[2] + q[2]),
                ]);
                positions.len() as u32 - 1
            })
        };
        for &[a, b, c] in &triangles {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    for p in &mut positions {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        *p = [p[0] / l * radius, p[1] / l * radius, p[2] / l * radius];
    }
    TriMesh {
        positions,
        triangles,
    }
}

fn median_of_3(mut f: impl FnMut() -> f64) -> f64 {
    let mut t = [f(), f(), f()];
    t.sort_by(f64::total_cmp);
    t[1]
}

fn main() {
    let out_dir = std::env::args().nth(1);
    let mesh = icosphere(8, 1.0);
    let cage = icosphere(2, 1.08);
    println!(
        "mesh: {} triangles, {} vertices; cage: {} triangles; threads: {}",
        mesh.triangles.len(),
        mesh.positions.len(),
        cage.triangles.len(),
        rayon::current_num_threads()
    );
    let cases: [(&str, bool, RenderOptions); 4] = [
        ("iso_mesh_only", false, RenderOptions::default()),
        ("iso_with_cage", true, RenderOptions::default()),
        (
            "iso_smooth_with_cage",
            true,
            RenderOptions::default().with_smooth(true),
        ),
        (
            "layout_2x2_with_cage",
            true,
            RenderOptions::default().with_all_views(),
        ),
    ];
    for (name, with_cage, opts) in &cases {
        let c = with_cage.then_some(&cage);
        let mut last = None;
        let secs = median_of_3(|| {
            let t0 = Instant::now();
            let img = render(&mesh, c, opts).expect("bench render");
            let dt = t0.elapsed().as_secs_f64();
            last = Some(img);
            dt
        });
        println!(
            "{name:>22}: {}x{}: median of 3 = {:.3} s",
            opts.width, opts.height, secs
        );
        if let (Some(dir), Some(img)) = (&out_dir, &last) {
            let path = std::path::Path::new(dir).join(format!("{name}.png"));
            img.save_png(&path).expect("save png");
        }
    }
}
