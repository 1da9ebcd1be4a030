//! What the fuzz targets assert, shared with the replay test `tests/fuzz_regressions.rs` at the
//! repository root (which includes this file by path), so a saved input is replayed through
//! exactly the checks that found it.
//!
//! Readers: `cagegen::io::read_mesh_from_bytes` never panics; when it returns a mesh, the mesh
//! has faces, every index is in range and every coordinate is finite, and writing it as OBJ, PLY
//! or OFF and reading it back gives the same positions (bit for bit) and triangles, as the io
//! module documents. Pipeline: the bytes decode into a small mesh and options; `cagegen::cage`
//! never panics and never reports an internal error, and a cage it returns passes
//! `cagegen::check` with the margin its report states.
#![allow(dead_code)]

use cagegen::io::{read_mesh_from_bytes, write_mesh_to, Faces, Format, WriteOptions};
use cagegen::{CageOptions, CheckOptions, TriMesh};

/// Reads `data` as `format` and checks what a successful read promises.
pub fn check_reader(data: &[u8], format: Format) {
    let Ok(mesh) = read_mesh_from_bytes(data, format) else {
        return;
    };
    assert!(!mesh.triangles.is_empty(), "a mesh read without faces");
    let n = mesh.positions.len();
    for (f, t) in mesh.triangles.iter().enumerate() {
        assert!(
            t.iter().all(|&i| (i as usize) < n),
            "face {f} {t:?} out of range of {n} vertices"
        );
    }
    for (v, p) in mesh.positions.iter().enumerate() {
        assert!(
            p.iter().all(|c| c.is_finite()),
            "vertex {v} {p:?} not finite"
        );
    }
    for out in [Format::Obj, Format::Ply, Format::Off] {
        let mut bytes = Vec::new();
        write_mesh_to(
            &mut bytes,
            out,
            &mesh.positions,
            Faces::Triangles(&mesh.triangles),
            &WriteOptions::default(),
        )
        .unwrap_or_else(|e| panic!("a mesh read from {format:?} does not write as {out:?}: {e}"));
        let back = read_mesh_from_bytes(&bytes, out)
            .unwrap_or_else(|e| panic!("{out:?} written from {format:?} does not read back: {e}"));
        assert_eq!(
            back.triangles, mesh.triangles,
            "{out:?} round trip changed the faces"
        );
        let bits = |m: &TriMesh| -> Vec<[u64; 3]> {
            m.positions.iter().map(|p| p.map(f64::to_bits)).collect()
        };
        assert_eq!(
            bits(&back),
            bits(&mesh),
            "{out:?} round trip changed positions"
        );
    }
}

/// Scales the decoded grid coordinates (index by three bits of the flags byte).
const SCALES: [f64; 8] = [1.0, 1e-6, 1e6, 1e-30, 1e30, 0.5, 1024.0, 1e-3];
/// Offsets added after scaling (two bits of the flags byte).
const OFFSETS: [f64; 4] = [0.0, 1e6, -1e3, 1e9];
/// Most vertices and triangles decoded, so that one run stays in milliseconds.
const MAX_VERTICES: usize = 16;
const MAX_TRIANGLES: usize = 24;

/// Decodes fuzz bytes into a small mesh and cage options: byte 0 gives the resolution (4..=8),
/// byte 1 the smoothing iterations (0..=3), byte 2 flags (frame, scale, offset, target), byte 3 the
/// vertex count (3..=16); then one byte per coordinate on a grid of step 1/8 in [-16, 16)
/// (so coincident, collinear and coplanar corners are common), then three bytes per triangle,
/// each an index modulo the vertex count. `None` when there are too few bytes for one triangle.
pub fn decode(data: &[u8]) -> Option<(TriMesh, CageOptions)> {
    let (&[r, s, flags, nv], rest) = data.split_first_chunk::<4>()?;
    let nv = 3 + nv as usize % (MAX_VERTICES - 2);
    if rest.len() < 3 * nv + 3 {
        return None;
    }
    let (coords, faces) = rest.split_at(3 * nv);
    let scale = SCALES[(flags >> 1) as usize & 7];
    let offset = OFFSETS[(flags >> 4) as usize & 3];
    let positions = coords
        .chunks_exact(3)
        .map(|c| [0, 1, 2].map(|k| (c[k] as i8) as f64 / 8.0 * scale + offset))
        .collect();
    let triangles = faces
        .chunks_exact(3)
        .take(MAX_TRIANGLES)
        .map(|t| [t[0], t[1], t[2]].map(|b| (b as usize % nv) as u32))
        .collect();
    let frame = if flags & 1 == 0 {
        cagegen::FrameKind::Pca
    } else {
        cagegen::FrameKind::Axis
    };
    // The plain cage, as when the corpus was found (the genus search became the default later).
    let opts = CageOptions::default()
        .with_homeomorphic(false)
        .with_resolution(4 + r as usize % 5)
        .with_smooth_iterations(s as usize % 4)
        .with_frame(frame);
    // Bit 6 asks for a simplification to a small vertex count (collapses, tightening and the
    // joint descent).
    let opts = if flags & 64 != 0 {
        opts.with_target_vertices(6 + s as usize % 10)
    } else {
        opts
    };
    Some((TriMesh::new(positions, triangles), opts))
}

/// Runs the pipeline on the decoded input and checks its contract.
pub fn check_pipeline(data: &[u8]) {
    let Some((mesh, opts)) = decode(data) else {
        return;
    };
    match cagegen::cage(&mesh, &opts) {
        Ok(c) => {
            assert!(c.report.check.valid, "cage returned with an invalid report");
            // Checked again from scratch (its own index), with the margin the report promises;
            // few samples, since they only feed the tightness figures.
            let mut o = CheckOptions::default().with_margin(c.report.margin);
            o.samples = 64;
            let r = cagegen::check(&mesh, &c.mesh, &o);
            assert!(r.valid, "cage returned but check says: {:?}", r.failures);
        }
        Err(cagegen::Error::Bug { message: m }) => {
            if std::env::var_os("CAGEGEN_FUZZ_SKIP_KNOWN").is_some()
                && margin_below_ulps(&mesh, &opts)
            {
                return;
            }
            panic!("internal error: {m}")
        }
        Err(_) => {}
    }
}

/// The open bug `tiny_mesh_far_from_the_origin_is_not_an_internal_error`: whether the absolute
/// margin (5% of a voxel) is below 64 ulps of the largest coordinate. With
/// `CAGEGEN_FUZZ_SKIP_KNOWN` set, internal errors on such inputs are not reported, so that a
/// fuzzing session can look past that bug; without it they are.
fn margin_below_ulps(mesh: &TriMesh, opts: &CageOptions) -> bool {
    let (mut lo, mut hi, mut big) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3], 0.0f64);
    for p in &mesh.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
            big = big.max(p[k].abs());
        }
    }
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    // The inputs ask for a resolution and no genus search, so the offset start (and its
    // smaller margin) never runs.
    let fraction = opts.margin.unwrap_or(cagegen::DEFAULT_MARGIN);
    let margin = fraction * extent
        / (match opts.resolution {
            cagegen::Resolution::Voxels(n) => n,
            _ => 16,
        }) as f64;
    margin < 64.0 * f64::EPSILON * big
}
