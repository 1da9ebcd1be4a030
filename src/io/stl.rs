//! STL reading (binary, or ASCII when the file says `solid` and its size does not fit the binary
//! layout). In: the file's bytes. Out: a [`PolyMesh`] of triangles only, with corners welded into
//! one vertex where their positions are exactly equal (`-0.0` and `0.0` alike), numbered in order
//! of first appearance; facet normals and attribute bytes are ignored. ASCII STL is parsed with
//! `stl_io`.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::io::{self, BufRead, Read};

use super::{add_face, capped, read_err, truncated, Kind, MAX_VERTICES, STL_TRIANGLE_BYTES};
use crate::mesh::PolyMesh;

/// Multiplicative hasher for the weld table: the keys are coordinate bits, not attacker-chosen
/// strings, and SipHash would double the binary STL read time.
#[derive(Default)]
struct WeldHasher(u64);

impl Hasher for WeldHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(26) ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_u128(&mut self, v: u128) {
        self.write_u64(v as u64);
        self.write_u64((v >> 64) as u64);
    }
    fn finish(&self) -> u64 {
        self.0 ^ (self.0 >> 29)
    }
}

/// Merges exactly equal corner positions into one vertex, numbered in order of first appearance.
struct Welder {
    map: HashMap<u128, u32, BuildHasherDefault<WeldHasher>>,
    mesh: PolyMesh,
}

impl Welder {
    fn with_capacity(triangles: usize) -> Self {
        // Closed meshes have about half as many vertices as triangles.
        let vertices = triangles / 2 + 16;
        Self {
            map: HashMap::with_capacity_and_hasher(vertices, BuildHasherDefault::default()),
            mesh: PolyMesh::with_capacity(Vec::with_capacity(vertices), triangles, 3 * triangles),
        }
    }

    /// `corner` is the corner number, for the error message.
    fn vertex(&mut self, p: [f32; 3], corner: u64) -> Result<u32, Kind> {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(Kind::NonFiniteCoordinate { vertex: corner });
        }
        // -0.0 and 0.0 are the same position.
        let bits = p.map(|c| if c == 0.0 { 0 } else { c.to_bits() });
        let key = u128::from(bits[0]) | u128::from(bits[1]) << 32 | u128::from(bits[2]) << 64;
        let next = self.mesh.positions.len();
        match self.map.entry(key) {
            std::collections::hash_map::Entry::Occupied(e) => Ok(*e.get()),
            std::collections::hash_map::Entry::Vacant(e) => {
                if next as u64 >= MAX_VERTICES {
                    return Err(Kind::TooManyVertices {
                        count: next as u64 + 1,
                    });
                }
                e.insert(next as u32);
                self.mesh.positions.push(p.map(f64::from));
                Ok(next as u32)
            }
        }
    }

    fn triangle(&mut self, corners: [[f32; 3]; 3], t: u64) -> Result<(), Kind> {
        let mut tri = [0u32; 3];
        for (k, (slot, p)) in tri.iter_mut().zip(corners).enumerate() {
            *slot = self.vertex(p, 3 * t + k as u64)?;
        }
        add_face(&mut self.mesh, &tri)
    }

    fn finish(self) -> PolyMesh {
        self.mesh
    }
}

const STL_HEADER_BYTES: u64 = 84;

pub(super) fn read_stl<R: BufRead>(mut r: R, len: u64) -> Result<PolyMesh, Kind> {
    let mut head = [0u8; STL_HEADER_BYTES as usize];
    let got = read_up_to(&mut r, &mut head)?;
    let head = &head[..got];
    let says_solid =
        head.starts_with(b"solid") && head.get(5).is_none_or(|b| b.is_ascii_whitespace());
    // ASCII STL is UTF-8 without NUL bytes; a binary count below 2^24 holds a NUL, most others
    // a byte that UTF-8 forbids. A multi-byte character cut by the 84-byte window still counts
    // as text.
    let text_like = !head.contains(&0)
        && std::str::from_utf8(head).map_or_else(|e| e.error_len().is_none(), |_| true);
    if got < STL_HEADER_BYTES as usize {
        if says_solid {
            return read_stl_ascii(r, head);
        }
        return Err(truncated(
            "bytes of the binary STL header",
            got as u64,
            STL_HEADER_BYTES,
        ));
    }
    let n = u64::from(u32::from_le_bytes([head[80], head[81], head[82], head[83]]));
    let expected = STL_HEADER_BYTES + STL_TRIANGLE_BYTES * n;
    // The size check decides first: binary files whose header starts with "solid" are common.
    if expected != len && says_solid && text_like {
        return read_stl_ascii(r, head);
    }
    if expected > len {
        let read = (len - STL_HEADER_BYTES) / STL_TRIANGLE_BYTES;
        return Err(truncated("triangles", read, n));
    }
    let mut welder = Welder::with_capacity(capped(n, len, STL_TRIANGLE_BYTES));
    let mut rec = [0u8; STL_TRIANGLE_BYTES as usize];
    for t in 0..n {
        r.read_exact(&mut rec).map_err(|e| {
            if e.kind() == io::ErrorKind::UnexpectedEof {
                truncated("triangles", t, n)
            } else {
                read_err(e)
            }
        })?;
        let f = |k: usize| f32::from_le_bytes([rec[k], rec[k + 1], rec[k + 2], rec[k + 3]]);
        // Bytes 0..12 hold the facet normal, 48..50 the attribute count: both unused.
        let corners = [
            [f(12), f(16), f(20)],
            [f(24), f(28), f(32)],
            [f(36), f(40), f(44)],
        ];
        welder.triangle(corners, t)?;
    }
    Ok(welder.finish())
}

fn read_up_to<R: Read>(r: &mut R, buf: &mut [u8]) -> Result<usize, Kind> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(read_err(e)),
        }
    }
    Ok(got)
}

fn read_stl_ascii<R: BufRead>(mut r: R, head: &[u8]) -> Result<PolyMesh, Kind> {
    let mut data = head.to_vec();
    r.read_to_end(&mut data).map_err(read_err)?;
    if std::str::from_utf8(&data).is_err() {
        return Err(Kind::MalformedData {
            line: None,
            reason: "ASCII STL (starts with \"solid\") that is not UTF-8 text".into(),
        });
    }
    // stl_io recognises ASCII only by "solid " with a space; a bare "solid" line is common.
    if data.get(5) != Some(&b' ') {
        data.insert(5, b' ');
    }
    let stl_err = |e: io::Error| Kind::MalformedData {
        line: None,
        reason: format!("ASCII STL: {e}"),
    };
    let mut cursor = io::Cursor::new(data);
    let facets = stl_io::create_stl_reader(&mut cursor).map_err(stl_err)?;
    let mut welder = Welder::with_capacity(0);
    for (t, facet) in facets.enumerate() {
        let facet = facet.map_err(stl_err)?;
        welder.triangle(facet.vertices.map(|v| v.0), t as u64)?;
    }
    Ok(welder.finish())
}
