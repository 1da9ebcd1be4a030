//! Tests of `cagegen::io`: round trips of every writer, every reader on small literal files,
//! every error kind, atomic writes, `same_file`, a randomized no-panic test, and the shared
//! mesh corpus against its manifest.

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

mod common;
use common::Rng;

use cagegen::io::{
    read_mesh, read_mesh_from_bytes, read_polygons, read_polygons_from_bytes, same_file,
    write_atomic, write_mesh, write_mesh_to, write_mesh_with, Faces, Format, IoError, IoErrorKind,
    PlyEncoding, WriteOptions,
};
use cagegen::{PolyMesh, TriMesh};

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// A fresh folder under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        static N: AtomicU64 = AtomicU64::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("cagegen-io-test-{}-{tag}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        Self(dir)
    }

    fn file(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let path = self.0.join(name);
        std::fs::write(&path, bytes).expect("write test file");
        path
    }

    fn entries(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .expect("list temp dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn read_text(dir: &TempDir, name: &str, text: &str) -> Result<TriMesh, IoError> {
    read_mesh(&dir.file(name, text.as_bytes()))
}

/// Reads `name` holding `bytes`, expects an error, checks that its message names the file, and
/// returns its kind.
fn read_err(dir: &TempDir, name: &str, bytes: &[u8]) -> IoErrorKind {
    let path = dir.file(name, bytes);
    let err = read_mesh(&path).expect_err("this file must be rejected");
    let message = err.to_string();
    assert!(
        message.contains(name),
        "message {message:?} does not name {name}"
    );
    assert_eq!(err.path, path);
    err.kind
}

fn bits(p: &[[f64; 3]]) -> Vec<[u64; 3]> {
    p.iter().map(|v| v.map(f64::to_bits)).collect()
}

/// Fan triangulation, written independently of the library: polygon k gives (v0, vi, vi+1).
fn fan_of(polygons: &[&[u32]]) -> Vec<[u32; 3]> {
    let mut out = Vec::new();
    for p in polygons {
        for i in 1..p.len() - 1 {
            out.push([p[0], p[i], p[i + 1]]);
        }
    }
    out
}

/// Coordinates that stress shortest round-trip printing: extremes, subnormals, signed zero,
/// values with 17 significant digits, plus random bit patterns of finite numbers.
fn nasty_positions(rng: &mut Rng, n: usize) -> Vec<[f64; 3]> {
    let special = [
        0.0,
        -0.0,
        1.0,
        -1.5,
        0.1 + 0.2,
        std::f64::consts::PI,
        1e-300,
        -1e300,
        f64::MAX,
        f64::MIN_POSITIVE,
        5e-324,
        123_456_789_012_345_680.0,
        1e-7,
        1e16,
        -2.5e-5,
    ];
    let mut out: Vec<[f64; 3]> = special
        .chunks(3)
        .map(|c| [c[0], c[1 % c.len()], c[2 % c.len()]])
        .collect();
    while out.len() < n {
        let mut p = [0.0; 3];
        for c in &mut p {
            *c = loop {
                let x = f64::from_bits(rng.next_u64());
                if x.is_finite() {
                    break x;
                }
            };
        }
        out.push(p);
    }
    out
}

fn random_triangles(rng: &mut Rng, nv: usize, n: usize) -> Vec<[u32; 3]> {
    (0..n)
        .map(|_| [0; 3].map(|_: u32| rng.below(nv) as u32))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Round trips
// ---------------------------------------------------------------------------------------------

#[test]
fn round_trip_triangles_bit_exact_in_every_lossless_format() {
    let dir = TempDir::new("rt");
    let mut rng = Rng(1);
    let positions = nasty_positions(&mut rng, 40);
    // Includes degenerate triangles (repeated indices): they must survive unchanged.
    let triangles = random_triangles(&mut rng, positions.len(), 90);
    let cases = [
        ("m.obj", WriteOptions::DEFAULT),
        ("m.off", WriteOptions::DEFAULT),
        ("m.ply", WriteOptions::DEFAULT),
        (
            "ascii.ply",
            WriteOptions::DEFAULT.with_ply_encoding(PlyEncoding::Ascii),
        ),
        (
            "be.ply",
            WriteOptions::DEFAULT.with_ply_encoding(PlyEncoding::BinaryBigEndian),
        ),
        ("upper.OBJ", WriteOptions::DEFAULT),
    ];
    for (name, options) in cases {
        let path = dir.0.join(name);
        write_mesh_with(&path, &positions, Faces::Triangles(&triangles), &options).expect("write");
        let back = read_mesh(&path).expect("read back");
        assert_eq!(bits(&back.positions), bits(&positions), "{name}");
        assert_eq!(back.triangles, triangles, "{name}");
    }
    // Only the final files remain: no temporary left behind.
    assert_eq!(dir.entries().len(), cases.len());
}

#[test]
fn round_trip_quads_read_back_as_their_fans() {
    let dir = TempDir::new("quads");
    let mut rng = Rng(2);
    let positions = nasty_positions(&mut rng, 30);
    let quads: Vec<[u32; 4]> = (0..25)
        .map(|_| [0; 4].map(|_: u32| rng.below(positions.len()) as u32))
        .collect();
    let polygons: Vec<&[u32]> = quads.iter().map(|q| &q[..]).collect();
    let expected = fan_of(&polygons);
    for name in ["q.obj", "q.off", "q.ply"] {
        let path = dir.0.join(name);
        write_mesh(&path, &positions, Faces::Quads(&quads)).expect("write");
        let back = read_mesh(&path).expect("read back");
        assert_eq!(bits(&back.positions), bits(&positions), "{name}");
        assert_eq!(back.triangles, expected, "{name}");
    }
}

fn faces_of(mesh: &PolyMesh) -> Vec<Vec<u32>> {
    mesh.faces().map(<[u32]>::to_vec).collect()
}

#[test]
fn read_polygons_gives_back_the_quads_written() {
    let dir = TempDir::new("polyq");
    let mut rng = Rng(3);
    let positions = nasty_positions(&mut rng, 30);
    let quads: Vec<[u32; 4]> = (0..25)
        .map(|_| [0; 4].map(|_: u32| rng.below(positions.len()) as u32))
        .collect();
    for (name, enc) in [
        ("q.obj", PlyEncoding::Ascii),
        ("q.off", PlyEncoding::Ascii),
        ("a.ply", PlyEncoding::Ascii),
        ("le.ply", PlyEncoding::BinaryLittleEndian),
        ("be.ply", PlyEncoding::BinaryBigEndian),
    ] {
        let path = dir.0.join(name);
        let options = WriteOptions::DEFAULT.with_ply_encoding(enc);
        write_mesh_with(&path, &positions, Faces::Quads(&quads), &options).expect("write");
        let poly = read_polygons(&path).expect("read polygons");
        assert_eq!(bits(&poly.positions), bits(&positions), "{name}");
        assert!(poly.is_all_quads(), "{name}");
        assert_eq!(poly.quads().as_deref(), Some(&quads[..]), "{name}");
        // read_mesh is the fan of the same polygons, bit for bit.
        assert_eq!(
            read_mesh(&path).expect("read"),
            poly.to_triangles(),
            "{name}"
        );
    }
    // STL holds triangles only: two per quad, never quads.
    let path = dir.0.join("q.stl");
    let square = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    write_mesh(&path, &square, Faces::Quads(&[[0, 1, 2, 3]])).expect("write");
    let poly = read_polygons(&path).expect("read stl");
    assert!(poly.is_all_triangles() && !poly.is_all_quads());
    assert_eq!(faces_of(&poly), vec![vec![0, 1, 2], vec![0, 2, 3]]);
    assert_eq!(poly.quads(), None);
}

#[test]
fn read_polygons_keeps_mixed_arities_in_every_text_format() {
    let dir = TempDir::new("polym");
    let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 2 2\n\
               f 1 2 3 4\nf 5/1 4/2 3/3\nf -5 -4 -3 -2 -1\n";
    let off = "OFF\n5 3 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 2 2\n\
               4 0 1 2 3\n3 4 3 2\n5 0 1 2 3 4\n";
    let expected = vec![vec![0, 1, 2, 3], vec![4, 3, 2], vec![0, 1, 2, 3, 4]];
    for (name, text) in [("m.obj", obj), ("m.off", off)] {
        let poly = read_polygons(&dir.file(name, text.as_bytes())).expect(name);
        assert_eq!(faces_of(&poly), expected, "{name}");
        assert_eq!(poly.max_arity(), 5);
        assert!(!poly.is_all_quads() && !poly.is_all_triangles());
        assert_eq!(poly.quads(), None);
        let refs: Vec<&[u32]> = expected.iter().map(|f| &f[..]).collect();
        assert_eq!(
            read_text(&dir, name, text).expect(name).triangles,
            fan_of(&refs)
        );
    }
    let poly = read_polygons_from_bytes(PLY_ASCII.as_bytes(), Format::Ply).expect("ply");
    assert_eq!(faces_of(&poly), vec![vec![0, 1, 2, 3], vec![4, 1, 0]]);
    assert_eq!(poly.positions.len(), 5);
}

#[test]
fn read_polygons_errors_name_the_file_as_read_mesh_does() {
    let dir = TempDir::new("polye");
    let path = dir.file("bad.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2 7\n");
    let err = read_polygons(&path).expect_err("index out of range");
    assert_eq!(err.path, path);
    assert_eq!(
        err.kind,
        IoErrorKind::FaceIndexOutOfRange {
            face: 0,
            index: 7,
            vertices: 3
        }
    );
    assert!(err.to_string().contains("bad.off"), "{err}");
    assert_eq!(read_mesh(&path).expect_err("same error"), err);
    let memory = read_polygons_from_bytes(b"v 0 0 0\n", Format::Obj).expect_err("no faces");
    assert_eq!(memory.kind, IoErrorKind::NoFaces { vertices: 1 });
    assert_eq!(memory.path, PathBuf::from(cagegen::io::MEMORY_PATH));
}

#[test]
fn round_trip_stl_keeps_f32_positions_and_first_appearance_order() {
    let dir = TempDir::new("stl");
    // Distinct f32-exact positions, each first used in index order, so welding rebuilds them.
    let positions: Vec<[f64; 3]> = (0..12)
        .map(|i| {
            let t = f64::from(i);
            [t * 0.5, -t * 0.25, f64::from(1.0f32 / (t as f32 + 1.0))]
        })
        .collect();
    let triangles = vec![
        [0, 1, 2],
        [3, 4, 5],
        [2, 1, 3],
        [6, 7, 8],
        [9, 10, 11],
        [11, 0, 6],
    ];
    let path = dir.0.join("t.stl");
    write_mesh(&path, &positions, Faces::Triangles(&triangles)).expect("write");
    assert_eq!(
        std::fs::metadata(&path).expect("written").len(),
        84 + 50 * triangles.len() as u64
    );
    let back = read_mesh(&path).expect("read back");
    assert_eq!(bits(&back.positions), bits(&positions));
    assert_eq!(back.triangles, triangles);

    // Quads are split like the readers split them.
    let quads = [[0u32, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]];
    write_mesh(&path, &positions, Faces::Quads(&quads)).expect("write quads");
    let back = read_mesh(&path).expect("read back");
    assert_eq!(back.triangles, fan_of(&[&quads[0], &quads[1], &quads[2]]));
}

#[test]
fn write_mesh_to_memory_matches_the_file_writer() {
    let dir = TempDir::new("mem");
    let positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let triangles = [[0u32, 1, 2]];
    for format in [Format::Obj, Format::Off, Format::Ply, Format::Stl] {
        let mut bytes = Vec::new();
        write_mesh_to(
            &mut bytes,
            format,
            &positions,
            Faces::Triangles(&triangles),
            &WriteOptions::default(),
        )
        .expect("write to memory");
        let path = dir.0.join(format!("m.{}", format.extension()));
        write_mesh(&path, &positions, Faces::Triangles(&triangles)).expect("write file");
        assert_eq!(
            std::fs::read(&path).expect("read file"),
            bytes,
            "{format:?}"
        );
        let back = read_mesh_from_bytes(&bytes, format).expect("read from memory");
        assert_eq!(back.positions, positions);
        assert_eq!(back.triangles, triangles);
    }
}

// ---------------------------------------------------------------------------------------------
// Readers on literal files
// ---------------------------------------------------------------------------------------------

#[test]
fn obj_polygons_comments_index_forms_and_unreferenced_vertices() {
    let dir = TempDir::new("obj");
    let text = "# a comment\r\n\
                mtllib x.mtl\n\
                o thing\n\
                v 0 0 0\n\
                v 1 0 0   # trailing comment\n\
                v 1 1 0 0.5 0.5 0.5\n\
                v 0 1 0\n\
                v 9 9 9\n\
                vt 0 0\n\
                vn 0 0 1\n\
                g part\n\
                usemtl m\n\
                s off\n\
                f 1 2 3 4\n\
                f 1/1 2/1/1 3//1\n\
                f -4 -3 -2\n\
                \n\
                l 1 2\n\
                f 1 2 3 4 5\r\n";
    let mesh = read_text(&dir, "poly.obj", text).expect("read");
    assert_eq!(
        mesh.positions,
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [9.0, 9.0, 9.0]
        ]
    );
    // -4 -3 -2 with five vertices defined means 2 3 4 (1-based), i.e. 1 2 3 (0-based).
    let expected = fan_of(&[&[0, 1, 2, 3], &[0, 1, 2], &[1, 2, 3], &[0, 1, 2, 3, 4]]);
    assert_eq!(mesh.triangles, expected);
}

#[test]
fn obj_face_may_use_a_vertex_defined_later() {
    let dir = TempDir::new("objfwd");
    let mesh = read_text(&dir, "fwd.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n").expect("read");
    assert_eq!(mesh.positions.len(), 3);
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
}

#[test]
fn off_comments_coff_noff_face_colours_and_inline_counts() {
    let dir = TempDir::new("off");
    let coff = "# made by hand\n\
                COFF\n\
                \n\
                # counts\n\
                5 2 0\n\
                0 0 0 255 0 0 255\n\
                1 0 0 0 255 0 255\n\
                1 1 0 0 0 255 255  # comment\n\
                0 1 0 255 255 255 255\n\
                0.5 0.5 1e-3 1 1 1 1\n\
                4 0 1 2 3 0.1 0.2 0.3\n\
                3 0 1 4 255 0 0\n";
    let mesh = read_text(&dir, "c.off", coff).expect("read COFF");
    assert_eq!(mesh.positions.len(), 5);
    assert_eq!(mesh.positions[4], [0.5, 0.5, 1e-3]);
    assert_eq!(mesh.triangles, fan_of(&[&[0, 1, 2, 3], &[0, 1, 4]]));

    let noff = "NOFF 3 1 3\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 2 1 0\n";
    let mesh = read_text(&dir, "n.off", noff).expect("read NOFF with inline counts");
    assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
    assert_eq!(mesh.triangles, vec![[2, 1, 0]]);
}

const PLY_ASCII: &str = "ply\n\
format ascii 1.0\n\
comment extra properties, an element in between, polygons\n\
obj_info hand made\n\
element vertex 5\n\
property float x\n\
property float y\n\
property float z\n\
property float confidence\n\
property uchar red\n\
element material 1\n\
property float shine\n\
element face 2\n\
property uchar flags\n\
property list uchar int vertex_index\n\
end_header\n\
0 0 0 0.5 1\n\
1 0 0 0.5 2\n\
1 1 0 0.5 3\n\
0 1 0 0.5 4\n\
-0.036872 0.127727 0.00440925 0.9 5\n\
0.25\n\
7 4 0 1 2 3\n\
0 3 4 1 0\n";

#[test]
fn ply_ascii_with_extra_properties_polygons_and_vertex_index() {
    let dir = TempDir::new("plya");
    let mesh = read_text(&dir, "a.ply", PLY_ASCII).expect("read");
    assert_eq!(mesh.positions.len(), 5);
    // Float properties arrive as f32 and widen exactly.
    assert_eq!(
        mesh.positions[4],
        [
            f64::from(-0.036872f32),
            f64::from(0.127727f32),
            f64::from(0.00440925f32)
        ]
    );
    assert_eq!(mesh.triangles, fan_of(&[&[0, 1, 2, 3], &[4, 1, 0]]));
}

/// A binary PLY built byte by byte: float vertices with normals, `list uchar int` faces, one
/// quad, one triangle.
fn binary_ply(big_endian: bool, list_type: &str) -> Vec<u8> {
    let format = if big_endian {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut b = format!(
        "ply\nformat {format} 1.0\ncomment VCGLIB generated\nelement vertex 4\n\
         property float x\nproperty float y\nproperty float z\nproperty float nx\n\
         property float ny\nproperty float nz\nelement face 2\n\
         property list {list_type} vertex_indices\nend_header\n"
    )
    .into_bytes();
    let f = |x: f32| {
        if big_endian {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    for v in [
        [0.0f32, 0.0, 0.0],
        [1.5, 0.0, 0.0],
        [1.0, 1.0, 0.25],
        [0.0, 1.0, -3.0],
    ] {
        for c in v.iter().chain(&[0.0, 0.0, 1.0]) {
            b.extend_from_slice(&f(*c));
        }
    }
    let (count_type, index_type) = list_type.split_once(' ').expect("two types");
    let push = |b: &mut Vec<u8>, ty: &str, v: u32| match ty {
        "uchar" | "uint8" => b.push(v as u8),
        "ushort" => b.extend_from_slice(&if big_endian {
            (v as u16).to_be_bytes()
        } else {
            (v as u16).to_le_bytes()
        }),
        "int" | "uint" => b.extend_from_slice(&if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }),
        other => panic!("test helper lacks {other}"),
    };
    for face in [&[0u32, 1, 2, 3][..], &[3, 2, 1]] {
        push(&mut b, count_type, face.len() as u32);
        for &i in face {
            push(&mut b, index_type, i);
        }
    }
    b
}

#[test]
fn ply_binary_both_endians_and_list_types() {
    let dir = TempDir::new("plyb");
    let expected_positions = vec![
        [0.0, 0.0, 0.0],
        [1.5, 0.0, 0.0],
        [1.0, 1.0, 0.25],
        [0.0, 1.0, -3.0],
    ];
    let expected_triangles = fan_of(&[&[0, 1, 2, 3], &[3, 2, 1]]);
    for big in [false, true] {
        for list in ["uchar int", "uchar uint", "int uint", "uint8 ushort"] {
            let name = format!("b-{big}-{}.ply", list.replace(' ', "-"));
            let mesh = read_mesh(&dir.file(&name, &binary_ply(big, list))).expect(&name);
            assert_eq!(mesh.positions, expected_positions, "{name}");
            assert_eq!(mesh.triangles, expected_triangles, "{name}");
        }
    }
}

/// A binary STL whose header starts with "solid", the classic detection trap.
fn solid_header_binary_stl(triangles: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut b = b"solid trap".to_vec();
    b.resize(80, b' ');
    b.extend_from_slice(&(triangles.len() as u32).to_le_bytes());
    for t in triangles {
        b.extend_from_slice(&[0u8; 12]);
        for v in t {
            for c in v {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

#[test]
fn stl_binary_with_solid_header_is_read_as_binary_and_welded() {
    let dir = TempDir::new("stlb");
    let (a, b, c, d) = (
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    );
    // A tetrahedron; -0.0 in the last corner is the same position as 0.0.
    let minus_zero_a = [-0.0f32, 0.0, -0.0];
    let tris = [[a, c, b], [a, b, d], [b, c, d], [c, minus_zero_a, d]];
    let mesh = read_mesh(&dir.file("trap.STL", &solid_header_binary_stl(&tris))).expect("read");
    assert_eq!(
        mesh.positions,
        [a, c, b, d].map(|p| p.map(f64::from)).to_vec()
    );
    assert_eq!(
        mesh.triangles,
        vec![[0, 1, 2], [0, 2, 3], [2, 1, 3], [1, 0, 3]]
    );
}

#[test]
fn stl_ascii_named_and_bare_solid() {
    let dir = TempDir::new("stla");
    let body = "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n endloop\nendfacet\n\
                facet normal 0 0 1\n outer loop\n  vertex 1 0 0\n  vertex 1 1 0\n  vertex 0 1 0\n endloop\nendfacet\n";
    for (name, first) in [("named.stl", "solid square\n"), ("bare.stl", "solid\n")] {
        let text = format!("{first}{body}endsolid\n");
        let mesh = read_text(&dir, name, &text).expect(name);
        assert_eq!(
            mesh.positions,
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [1.0, 1.0, 0.0]
            ],
            "{name}"
        );
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [1, 3, 2]], "{name}");
    }
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

#[test]
fn error_cannot_open_and_unknown_extension() {
    let dir = TempDir::new("open");
    let missing = dir.0.join("missing.obj");
    let err = read_mesh(&missing).expect_err("missing");
    assert_eq!(
        err.kind,
        IoErrorKind::Open {
            kind: std::io::ErrorKind::NotFound
        }
    );
    assert!(err.to_string().contains("missing.obj"));

    let sub = dir.0.join("folder.off");
    std::fs::create_dir(&sub).expect("mkdir");
    let err = read_mesh(&sub).expect_err("a directory");
    assert!(matches!(err.kind, IoErrorKind::Open { .. }), "{err}");

    assert_eq!(
        read_err(&dir, "mesh.xyz", b"v 0 0 0\n"),
        IoErrorKind::UnknownExtension {
            extension: "xyz".into()
        }
    );
    assert_eq!(
        read_err(&dir, "noext", b"v 0 0 0\n"),
        IoErrorKind::UnknownExtension {
            extension: String::new()
        }
    );
}

#[test]
fn error_empty_file_in_every_format() {
    let dir = TempDir::new("empty");
    for ext in ["obj", "ply", "off", "stl"] {
        assert_eq!(
            read_err(&dir, &format!("empty.{ext}"), b""),
            IoErrorKind::Empty
        );
    }
}

#[test]
fn error_truncated() {
    let dir = TempDir::new("trunc");
    let kind = read_err(&dir, "short.off", b"OFF\n4 1 0\n0 0 0\n1 0 0\n");
    assert_eq!(
        kind,
        IoErrorKind::Truncated {
            what: "vertices".into(),
            read: 2,
            expected: 4
        }
    );
    let kind = read_err(
        &dir,
        "short-faces.off",
        b"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    );
    assert_eq!(
        kind,
        IoErrorKind::Truncated {
            what: "faces".into(),
            read: 1,
            expected: 2
        }
    );

    let ply = binary_ply(false, "uchar int");
    let kind = read_err(&dir, "short.ply", &ply[..ply.len() - 3]);
    assert_eq!(
        kind,
        IoErrorKind::Truncated {
            what: "face".into(),
            read: 1,
            expected: 2
        }
    );

    let ascii = PLY_ASCII.rsplit_once("0 3 4 1 0").expect("last face").0;
    assert_eq!(
        read_err(&dir, "short-ascii.ply", ascii.as_bytes()),
        IoErrorKind::Truncated {
            what: "face".into(),
            read: 1,
            expected: 2
        }
    );

    let t = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let mut stl = solid_header_binary_stl(&[t, t, t]);
    stl[80] = 0; // Header "solid" with NUL bytes in it: binary, not ASCII.
    stl[80..84].copy_from_slice(&3u32.to_le_bytes());
    stl.truncate(84 + 50 * 2 + 7);
    assert_eq!(
        read_err(&dir, "short.stl", &stl),
        IoErrorKind::Truncated {
            what: "triangles".into(),
            read: 2,
            expected: 3
        }
    );
    assert!(matches!(
        read_err(&dir, "tiny.stl", b"\x01\x02\x03"),
        IoErrorKind::Truncated { .. }
    ));
}

#[test]
fn error_malformed_header_and_lines_with_line_numbers() {
    let dir = TempDir::new("malformed");
    assert!(matches!(
        read_err(&dir, "magic.ply", b"plx\nformat ascii 1.0\nend_header\n"),
        IoErrorKind::MalformedHeader { .. }
    ));
    assert!(matches!(
        read_err(
            &dir,
            "noend.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\n"
        ),
        IoErrorKind::MalformedHeader { .. }
    ));
    assert!(matches!(
        read_err(&dir, "noxyz.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n0\n"),
        IoErrorKind::MalformedHeader { reason, .. } if reason.contains("property y")
    ));
    assert!(matches!(
        read_err(&dir, "keyword.off", b"# c\nOFX\n3 1 0\n"),
        IoErrorKind::MalformedHeader { line: Some(2), .. }
    ));
    assert!(matches!(
        read_err(&dir, "counts.off", b"OFF\n3 x 0\n"),
        IoErrorKind::MalformedHeader { line: Some(2), .. }
    ));

    let kind = read_err(&dir, "bad-v.obj", b"# c\nv 0 0 0\nv 1 zero 0\nf 1 2 1\n");
    assert!(matches!(
        kind,
        IoErrorKind::MalformedData { line: Some(3), .. }
    ));
    let message = IoError {
        path: "bad-v.obj".into(),
        kind,
    }
    .to_string();
    assert!(message.contains("line 3"), "{message}");
    assert!(matches!(
        read_err(&dir, "short-v.obj", b"v 0 0\n"),
        IoErrorKind::MalformedData { line: Some(1), .. }
    ));
    assert!(matches!(
        read_err(&dir, "zero.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"),
        IoErrorKind::MalformedData { line: Some(4), .. }
    ));
    assert!(matches!(
        read_err(
            &dir,
            "bad-f.off",
            b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n"
        ),
        IoErrorKind::MalformedData { line: Some(6), .. }
    ));
    // PLY_ASCII has 16 header lines; the second vertex is line 18.
    let broken = PLY_ASCII.replace("1 0 0 0.5 2\n", "1 0 oops 0.5 2\n");
    assert!(matches!(
        read_err(&dir, "bad-line.ply", broken.as_bytes()),
        IoErrorKind::MalformedData { line: Some(18), .. }
    ));
    assert!(matches!(
        read_err(&dir, "bin.off", b"OFF BINARY\n"),
        IoErrorKind::Unsupported { .. }
    ));
}

#[test]
fn error_face_index_out_of_range() {
    let dir = TempDir::new("range");
    assert_eq!(
        read_err(
            &dir,
            "r.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n"
        ),
        IoErrorKind::FaceIndexOutOfRange {
            face: 1,
            index: 7,
            vertices: 3
        }
    );
    assert_eq!(
        read_err(&dir, "neg.obj", b"v 0 0 0\nv 1 0 0\nf -1 -2 -3\n"),
        IoErrorKind::FaceIndexOutOfRange {
            face: 0,
            index: -3,
            vertices: 2
        }
    );
    assert_eq!(
        read_err(&dir, "r.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
        IoErrorKind::FaceIndexOutOfRange {
            face: 0,
            index: 3,
            vertices: 3
        }
    );
    let ply = PLY_ASCII.replace("0 3 4 1 0\n", "0 3 4 1 5\n");
    assert_eq!(
        read_err(&dir, "r.ply", ply.as_bytes()),
        IoErrorKind::FaceIndexOutOfRange {
            face: 1,
            index: 5,
            vertices: 5
        }
    );
    let message = IoError {
        path: "r.ply".into(),
        kind: IoErrorKind::FaceIndexOutOfRange {
            face: 1,
            index: 5,
            vertices: 5,
        },
    }
    .to_string();
    assert!(message.contains("face 1 indexes vertex 5 but there are only 5"));
}

#[test]
fn error_non_finite_coordinate() {
    let dir = TempDir::new("nan");
    assert_eq!(
        read_err(&dir, "nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"),
        IoErrorKind::NonFiniteCoordinate { vertex: 1 }
    );
    assert_eq!(
        read_err(
            &dir,
            "inf.off",
            b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 -inf\n3 0 1 2\n"
        ),
        IoErrorKind::NonFiniteCoordinate { vertex: 2 }
    );
    // Vertex 1's y coordinate in the binary PLY: header, one 24-byte vertex, then x.
    let mut ply = binary_ply(false, "uchar int");
    let start = ply
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("header")
        + 11;
    ply[start + 24 + 4..start + 24 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_eq!(
        read_err(&dir, "nan.ply", &ply),
        IoErrorKind::NonFiniteCoordinate { vertex: 1 }
    );
    let inf = [f32::INFINITY, 0.0, 0.0];
    let stl = solid_header_binary_stl(&[[[0.0; 3], [1.0, 0.0, 0.0], inf]]);
    assert_eq!(
        read_err(&dir, "inf.stl", &stl),
        IoErrorKind::NonFiniteCoordinate { vertex: 2 }
    );
}

#[test]
fn error_face_with_fewer_than_three_vertices() {
    let dir = TempDir::new("small");
    assert_eq!(
        read_err(
            &dir,
            "s.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n"
        ),
        IoErrorKind::FaceTooSmall { face: 1, len: 2 }
    );
    assert_eq!(
        read_err(&dir, "s.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n"),
        IoErrorKind::FaceTooSmall { face: 0, len: 2 }
    );
    let ply = PLY_ASCII.replace("7 4 0 1 2 3\n", "7 0\n");
    assert_eq!(
        read_err(&dir, "s.ply", ply.as_bytes()),
        IoErrorKind::FaceTooSmall { face: 0, len: 0 }
    );
}

#[test]
fn error_no_faces() {
    let dir = TempDir::new("nofaces");
    assert_eq!(
        read_err(&dir, "cloud.obj", b"v 0 0 0\nv 1 0 0\n# nothing else\n"),
        IoErrorKind::NoFaces { vertices: 2 }
    );
    assert_eq!(
        read_err(&dir, "cloud.off", b"OFF\n2 0 0\n0 0 0\n1 0 0\n"),
        IoErrorKind::NoFaces { vertices: 2 }
    );
    assert_eq!(
        read_err(
            &dir,
            "cloud.ply",
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n"
        ),
        IoErrorKind::NoFaces { vertices: 2 }
    );
    let stl = solid_header_binary_stl(&[]);
    assert_eq!(
        read_err(&dir, "none.stl", &stl),
        IoErrorKind::NoFaces { vertices: 0 }
    );
}

#[test]
fn error_absurd_header_counts_are_rejected_before_allocating() {
    let dir = TempDir::new("absurd");
    let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
                    property float y\nproperty float z\nelement face 2000000000\n\
                    property list uchar int vertex_indices\nend_header\n"
        .to_vec();
    ply.resize(1024, 0);
    let bytes = ply.len() as u64;
    assert_eq!(
        read_err(&dir, "huge.ply", &ply),
        IoErrorKind::AbsurdCount {
            what: "face".into(),
            count: 2_000_000_000,
            bytes
        }
    );
    // Elements without properties take no bytes in binary; a huge count of them is harmless.
    let mut ply =
        b"ply\nformat binary_little_endian 1.0\nelement nothing 4000000000\nelement vertex 3\n\
                    property float x\nproperty float y\nproperty float z\nelement face 0\n\
                    property list uchar int vertex_indices\nend_header\n"
            .to_vec();
    ply.extend_from_slice(&[0u8; 36]);
    assert_eq!(
        read_err(&dir, "empty-elements.ply", &ply),
        IoErrorKind::NoFaces { vertices: 3 }
    );
    // ASCII elements take a line each, even without properties.
    let mut ply = b"ply\nformat ascii 1.0\nelement nothing 4000000000\nelement vertex 1\n\
                    property float x\nproperty float y\nproperty float z\nelement face 1\n\
                    property list uchar int vertex_indices\nend_header\n"
        .to_vec();
    ply.resize(1024, b'\n');
    assert!(matches!(
        read_err(&dir, "ascii-empty-elements.ply", &ply),
        IoErrorKind::AbsurdCount {
            count: 4_000_000_000,
            ..
        }
    ));
    let mut off = b"OFF\n3 2000000000 0\n0 0 0\n1 0 0\n0 1 0\n".to_vec();
    off.resize(1024, b'\n');
    assert!(matches!(
        read_err(&dir, "huge.off", &off),
        IoErrorKind::AbsurdCount {
            count: 2_000_000_000,
            ..
        }
    ));
    assert!(matches!(
        read_err(&dir, "huge-v.off", b"OFF\n99999999999 1 0\n"),
        IoErrorKind::TooManyVertices { .. }
    ));
    let mut stl = solid_header_binary_stl(&[]);
    stl[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        read_err(&dir, "huge.stl", &stl),
        IoErrorKind::Truncated { expected, .. } if expected == u64::from(u32::MAX)
    ));
}

#[test]
fn write_rejects_bad_input_and_leaves_nothing() {
    let dir = TempDir::new("werr");
    let positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let err = write_mesh(
        &dir.0.join("bad.obj"),
        &positions,
        Faces::Triangles(&[[0, 1, 2], [0, 1, 3]]),
    )
    .expect_err("index 3 of 3");
    assert_eq!(
        err.kind,
        IoErrorKind::FaceIndexOutOfRange {
            face: 1,
            index: 3,
            vertices: 3
        }
    );
    assert!(err.to_string().contains("bad.obj"));
    let err = write_mesh(
        &dir.0.join("nan.ply"),
        &[[0.0, f64::NAN, 0.0]],
        Faces::Triangles(&[[0, 0, 0]]),
    )
    .expect_err("NaN");
    assert_eq!(err.kind, IoErrorKind::NonFiniteCoordinate { vertex: 0 });
    let err = write_mesh(
        &dir.0.join("big.stl"),
        &[[1e300, 0.0, 0.0]],
        Faces::Triangles(&[[0, 0, 0]]),
    )
    .expect_err("beyond f32");
    assert_eq!(err.kind, IoErrorKind::NonFiniteCoordinate { vertex: 0 });
    let err = write_mesh(
        &dir.0.join("m.xyz"),
        &positions,
        Faces::Triangles(&[[0, 1, 2]]),
    )
    .expect_err("extension");
    assert_eq!(
        err.kind,
        IoErrorKind::UnknownExtension {
            extension: "xyz".into()
        }
    );
    let err = write_mesh(
        &dir.0.join("no/such/folder/m.obj"),
        &positions,
        Faces::Triangles(&[[0, 1, 2]]),
    )
    .expect_err("missing folder");
    assert_eq!(
        err.kind,
        IoErrorKind::Write {
            kind: std::io::ErrorKind::NotFound
        }
    );
    assert!(dir.entries().is_empty(), "left: {:?}", dir.entries());
}

// ---------------------------------------------------------------------------------------------
// Atomic writes and same_file
// ---------------------------------------------------------------------------------------------

#[test]
fn write_atomic_replaces_whole_or_not_at_all() {
    let dir = TempDir::new("atomic");
    let path = dir.file("report.json", b"old");
    write_atomic(&path, |w| w.write_all(b"new content")).expect("write");
    assert_eq!(std::fs::read(&path).expect("read"), b"new content");

    let err = write_atomic(&path, |w| {
        w.write_all(&[b'x'; 200_000])?;
        Err(std::io::Error::other("disk full, say"))
    })
    .expect_err("closure failed");
    assert_eq!(
        err.kind,
        IoErrorKind::Write {
            kind: std::io::ErrorKind::Other
        }
    );
    assert_eq!(std::fs::read(&path).expect("read"), b"new content");
    assert_eq!(dir.entries(), vec!["report.json".to_string()]);

    let result = std::panic::catch_unwind(|| {
        let _ = write_atomic(&path, |w| {
            w.write_all(b"partial")?;
            panic!("writer panicked");
        });
    });
    assert!(result.is_err());
    assert_eq!(std::fs::read(&path).expect("read"), b"new content");
    assert_eq!(dir.entries(), vec!["report.json".to_string()]);

    // Writing onto a directory fails and cleans up.
    let sub = dir.0.join("sub");
    std::fs::create_dir(&sub).expect("mkdir");
    std::fs::write(sub.join("keep"), b"k").expect("write");
    assert!(write_atomic(&sub, |w| w.write_all(b"x")).is_err());
    assert_eq!(
        dir.entries(),
        vec!["report.json".to_string(), "sub".to_string()]
    );
}

#[test]
fn same_file_resolves_paths_and_links() {
    let dir = TempDir::new("same");
    let a = dir.file("a.obj", b"v 0 0 0\n");
    let b = dir.file("b.obj", b"v 0 0 0\n");
    let sub = dir.0.join("sub");
    std::fs::create_dir(&sub).expect("mkdir");
    assert!(same_file(&a, &a));
    assert!(same_file(&a, &sub.join("..").join("a.obj")));
    assert!(!same_file(&a, &b));
    assert!(!same_file(&a, &dir.0.join("missing.obj")));
    assert!(!same_file(
        &dir.0.join("missing.obj"),
        &dir.0.join("missing.obj")
    ));
    #[cfg(unix)]
    {
        let link = dir.0.join("link.obj");
        std::os::unix::fs::symlink(&a, &link).expect("symlink");
        assert!(same_file(&a, &link));
        let hard = dir.0.join("hard.obj");
        std::fs::hard_link(&a, &hard).expect("hard link");
        assert!(same_file(&a, &hard));
        assert!(!same_file(&b, &hard));
    }
}

// ---------------------------------------------------------------------------------------------
// No panic on any bytes
// ---------------------------------------------------------------------------------------------

/// Valid small files of every format and flavour, to be mangled.
fn seed_files() -> Vec<(Format, Vec<u8>)> {
    let positions = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [-1.0e-3, 2.5, 7.0],
    ];
    let quads = [[0u32, 1, 2, 3], [4, 3, 2, 1]];
    let mut seeds = Vec::new();
    for (format, enc) in [
        (Format::Obj, PlyEncoding::Ascii),
        (Format::Off, PlyEncoding::Ascii),
        (Format::Stl, PlyEncoding::Ascii),
        (Format::Ply, PlyEncoding::Ascii),
        (Format::Ply, PlyEncoding::BinaryLittleEndian),
        (Format::Ply, PlyEncoding::BinaryBigEndian),
    ] {
        let mut bytes = Vec::new();
        write_mesh_to(
            &mut bytes,
            format,
            &positions,
            Faces::Quads(&quads),
            &WriteOptions::DEFAULT.with_ply_encoding(enc),
        )
        .expect("seed");
        seeds.push((format, bytes));
    }
    seeds.push((Format::Ply, PLY_ASCII.as_bytes().to_vec()));
    seeds.push((Format::Ply, binary_ply(true, "int uint")));
    let t = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    seeds.push((Format::Stl, solid_header_binary_stl(&[t, t])));
    seeds.push((
        Format::Stl,
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid x\n".to_vec(),
    ));
    seeds.push((
        Format::Off,
        b"COFF\n# c\n3 1 0\n0 0 0 1 1 1 1\n1 0 0 1 1 1 1\n0 1 0 1 1 1 1\n3 0 1 2 9 9 9\n".to_vec(),
    ));
    seeds.push((
        Format::Obj,
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/1 -2//1 3/4\n".to_vec(),
    ));
    seeds
}

fn mutate(rng: &mut Rng, bytes: &mut Vec<u8>) {
    // Bytes that matter to the parsers: digits, separators, signs, header words' letters.
    const INTERESTING: &[u8] = b"0123456789 \n\r\t-+.e#/fvnOFsolid\x00\xff\x7f\x80";
    for _ in 0..1 + rng.below(4) {
        let len = bytes.len();
        match rng.below(6) {
            0 if len > 0 => bytes[rng.below(len)] = rng.next_u64() as u8,
            1 if len > 0 => bytes[rng.below(len)] = INTERESTING[rng.below(INTERESTING.len())],
            2 => bytes.insert(
                rng.below(len + 1),
                INTERESTING[rng.below(INTERESTING.len())],
            ),
            3 if len > 0 => {
                bytes.remove(rng.below(len));
            }
            4 if len > 0 => bytes.truncate(rng.below(len)),
            _ if len > 0 => {
                // Overwrite a word with a large number: counts and indices.
                let at = rng.below(len);
                let big: &[u8] = [
                    &b"4294967295"[..],
                    b"99999999999999999999",
                    b"-1",
                    b"2000000000",
                ][rng.below(4)];
                bytes.splice(at..(at + big.len()).min(len), big.iter().copied());
            }
            _ => bytes.push(rng.next_u64() as u8),
        }
    }
}

#[test]
fn readers_never_panic_on_random_mutations_truncations_and_noise() {
    let seeds = seed_files();
    // Every seed reads cleanly before mangling, so the mutations start from valid input.
    for (format, bytes) in &seeds {
        read_mesh_from_bytes(bytes, *format).expect("seed must be valid");
    }
    let formats = [Format::Obj, Format::Ply, Format::Off, Format::Stl];
    let mut rng = Rng(0xC0FFEE);
    let mut outcomes = [0usize; 2];
    for (format, bytes) in &seeds {
        // Every truncation.
        for cut in 0..bytes.len() {
            outcomes[read_mesh_from_bytes(&bytes[..cut], *format).is_ok() as usize] += 1;
        }
        // Random mutations, read in the seed's format and in a random one.
        for _ in 0..1500 {
            let mut m = bytes.clone();
            mutate(&mut rng, &mut m);
            outcomes[read_mesh_from_bytes(&m, *format).is_ok() as usize] += 1;
            let other = formats[rng.below(formats.len())];
            outcomes[read_mesh_from_bytes(&m, other).is_ok() as usize] += 1;
        }
    }
    // Pure noise, and noise behind a valid-looking start.
    let starts: [&[u8]; 6] = [
        b"",
        b"ply\nformat binary_little_endian 1.0\n",
        b"OFF\n",
        b"solid ",
        b"v ",
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n",
    ];
    for _ in 0..3000 {
        let mut m = starts[rng.below(starts.len())].to_vec();
        for _ in 0..rng.below(300) {
            m.push(rng.next_u64() as u8);
        }
        for format in formats {
            outcomes[read_mesh_from_bytes(&m, format).is_ok() as usize] += 1;
        }
    }
    // Both outcomes occur: the mangling is neither harmless nor always fatal.
    assert!(outcomes[0] > 0 && outcomes[1] > 0, "{outcomes:?}");
}

// ---------------------------------------------------------------------------------------------
// The shared mesh corpus
// ---------------------------------------------------------------------------------------------

fn meshes_dir() -> PathBuf {
    std::env::var_os("CAGEGEN_MESHES").map_or_else(
        || PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/meshes")),
        PathBuf::from,
    )
}

fn json_u64(entry: &serde_json::Value, key: &str) -> u64 {
    entry[key]
        .as_u64()
        .unwrap_or_else(|| panic!("manifest field {key} in {entry}"))
}

#[test]
fn shared_meshes_match_the_manifest() {
    let dir = meshes_dir();
    let manifest_path = dir.join("manifest.json");
    let Ok(text) = std::fs::read_to_string(&manifest_path) else {
        println!(
            "skipped: no mesh corpus at {} (set CAGEGEN_MESHES)",
            dir.display()
        );
        return;
    };
    let manifest: serde_json::Value = serde_json::from_str(&text).expect("manifest JSON");
    let entries = manifest["meshes"]
        .as_array()
        .or_else(|| manifest.as_array())
        .expect("manifest lists meshes");
    assert!(!entries.is_empty());
    for entry in entries {
        let file = entry["file"].as_str().expect("file name");
        let mesh = read_mesh(&dir.join(file)).unwrap_or_else(|e| panic!("{e}"));
        let welded = entry["stl_vertices_welded"].as_bool().unwrap_or(false);
        let vertices = if welded {
            json_u64(entry, "vertices")
        } else {
            json_u64(entry, "file_vertex_records")
        };
        assert_eq!(mesh.positions.len() as u64, vertices, "{file}: vertices");
        assert!(entry["all_faces_triangles"].as_bool().unwrap_or(false));
        assert_eq!(
            mesh.triangles.len() as u64,
            json_u64(entry, "faces"),
            "{file}: faces"
        );
        // The index structure, checked through counts the manifest computed independently.
        let referenced: HashSet<u32> = mesh.triangles.iter().flatten().copied().collect();
        assert_eq!(
            referenced.len() as u64,
            json_u64(entry, "referenced_vertices"),
            "{file}: referenced vertices"
        );
        let edges: HashSet<(u32, u32)> = mesh
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        assert_eq!(
            edges.len() as u64,
            json_u64(entry, "edges"),
            "{file}: edges"
        );
        let degenerate = mesh
            .triangles
            .iter()
            .filter(|t| t[0] == t[1] || t[1] == t[2] || t[2] == t[0])
            .count();
        assert_eq!(
            degenerate as u64,
            json_u64(entry, "degenerate_index_faces"),
            "{file}"
        );
        // The coordinates, through the bounding box extent (max - min is exact in both).
        let extent: Vec<f64> = (0..3)
            .map(|k| {
                let (lo, hi) = mesh
                    .positions
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(lo, hi), p| {
                        (lo.min(p[k]), hi.max(p[k]))
                    });
                hi - lo
            })
            .collect();
        let expected: Vec<f64> = entry["bbox_extent"]
            .as_array()
            .expect("bbox_extent")
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect();
        // Not bit for bit: for bones.off the manifest's x extent (11.26645) is one ulp from the
        // difference of the correctly rounded extremes (11.266449999999999, which Python's
        // float() gives too), so its producer rounded somewhere. 1e-12 is a few ulps.
        for (k, (got, want)) in extent.iter().zip(&expected).enumerate() {
            assert!(
                (got - want).abs() <= 1e-12 * want.abs(),
                "{file}: bounding box extent {k}: {got} vs {want}"
            );
        }
    }
}
