//! PLY reading (ASCII, binary little endian, binary big endian). In: the file's bytes. Out: a
//! [`PolyMesh`] of the `vertex` element's `x`, `y`, `z` (any scalar type, as `f64`) and the
//! `face` element's `vertex_indices` (or `vertex_index`) lists, each face's arity kept; other
//! properties and elements are read past and dropped. The header and the elements are parsed
//! with `ply-rs-bw`; the sizes the header announces are checked against the file size first.

use std::io::{self, BufRead, Read};

use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    BeginList, ElementDef, Encoding, Header, PropertyAccess, PropertyAccessResult, PropertyType,
    ScalarType,
};

use super::text::MIN_LINE_BYTES;
use super::{
    absurd, add_face, capped, check_finite, data_err, header_err, read_err, truncated, Kind,
    MAX_VERTICES,
};
use crate::mesh::PolyMesh;

/// Passes reads through and counts the bytes consumed, so the header length is known.
struct Counting<R> {
    inner: R,
    consumed: u64,
}

impl<R: BufRead> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.consumed += n as u64;
        Ok(n)
    }

    fn read_exact(&mut self, buf: &mut [u8]) -> io::Result<()> {
        self.inner.read_exact(buf)?;
        self.consumed += buf.len() as u64;
        Ok(())
    }
}

impl<R: BufRead> BufRead for Counting<R> {
    fn fill_buf(&mut self) -> io::Result<&[u8]> {
        self.inner.fill_buf()
    }

    fn consume(&mut self, amt: usize) {
        self.consumed += amt as u64;
        self.inner.consume(amt);
    }
}

/// One PLY vertex: only x, y, z are kept, whatever their scalar type.
struct PlyVertex([f64; 3]);

impl PlyVertex {
    fn set(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        let slot = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.0[slot] = v;
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for PlyVertex {
    fn new() -> Self {
        Self([0.0; 3])
    }
    fn set_char(&mut self, name: &str, v: i8) -> PropertyAccessResult {
        self.set(name, f64::from(v))
    }
    fn set_uchar(&mut self, name: &str, v: u8) -> PropertyAccessResult {
        self.set(name, f64::from(v))
    }
    fn set_short(&mut self, name: &str, v: i16) -> PropertyAccessResult {
        self.set(name, f64::from(v))
    }
    fn set_ushort(&mut self, name: &str, v: u16) -> PropertyAccessResult {
        self.set(name, f64::from(v))
    }
    fn set_int(&mut self, name: &str, v: i32) -> PropertyAccessResult {
        self.set(name, f64::from(v))
    }
    fn set_uint(&mut self, name: &str, v: u32) -> PropertyAccessResult {
        self.set(name, f64::from(v))
    }
    fn set_float(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        self.set(name, f64::from(v))
    }
    fn set_double(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        self.set(name, v)
    }
}

/// One PLY face: the index list, in the integer type the header declares.
struct PlyFace<T>(Vec<T>);

fn is_index_list(name: &str) -> bool {
    name == "vertex_indices" || name == "vertex_index"
}

macro_rules! ply_face_access {
    ($t:ty, $begin:ident) => {
        impl PropertyAccess for PlyFace<$t> {
            fn new() -> Self {
                Self(Vec::new())
            }
            fn $begin(&mut self, name: &str, _len: usize) -> BeginList<'_, $t> {
                if is_index_list(name) {
                    BeginList::Fill(&mut self.0)
                } else {
                    BeginList::UseSetter
                }
            }
        }
    };
}

ply_face_access!(i8, begin_list_char);
ply_face_access!(u8, begin_list_uchar);
ply_face_access!(i16, begin_list_short);
ply_face_access!(u16, begin_list_ushort);
ply_face_access!(i32, begin_list_int);
ply_face_access!(u32, begin_list_uint);

/// Elements other than vertex and face are read (they may sit in between) and dropped.
struct PlySkip;

impl PropertyAccess for PlySkip {
    fn new() -> Self {
        Self
    }
}

fn scalar_bytes(t: &ScalarType) -> u64 {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// Fewest payload bytes one element can take: binary sizes with empty lists; for ASCII one line,
/// holding a token unless the element has no properties.
fn min_element_bytes(def: &ElementDef, encoding: Encoding) -> u64 {
    match encoding {
        Encoding::Ascii if def.properties.is_empty() => 1,
        Encoding::Ascii => MIN_LINE_BYTES,
        Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => def
            .properties
            .values()
            .map(|p| match &p.data_type {
                PropertyType::Scalar(t) | PropertyType::List(t, _) => scalar_bytes(t),
            })
            .sum(),
    }
}

/// The ply-rs-bw message on one line, without its "Line N: " prefix, and the line.
fn ply_message(e: &ply_rs_bw::parser::ParseError) -> (Option<u64>, String) {
    let text = e.to_string();
    let line = e.line().map(|l| l as u64);
    let text = match text.split_once(": ") {
        Some((head, tail)) if line.is_some() && head.starts_with("Line ") => tail,
        _ => &text,
    };
    let flat: Vec<&str> = text.split_whitespace().collect();
    (line, flat.join(" "))
}

pub(super) fn read_ply<R: BufRead>(r: R, len: u64) -> Result<PolyMesh, Kind> {
    let mut reader = Reader::new(Counting {
        inner: r,
        consumed: 0,
    });
    let header = read_header(&mut reader)?;
    let left = len.saturating_sub(reader.get_ref().consumed);
    let encoding = header.encoding;
    let vertex_def = vertex_element(&header)?;
    let nv = vertex_def.count as u64;
    let Some(face_def) = header.elements.get("face") else {
        return Err(Kind::NoFaces { vertices: nv });
    };
    let index_type = face_index_type(face_def)?;
    check_sizes(&header, left, len)?;

    let positions = Vec::with_capacity(capped(nv, left, min_element_bytes(vertex_def, encoding)));
    let nf = face_def.count as u64;
    let faces = capped(nf, left, min_element_bytes(face_def, encoding));
    let mut sink = FaceSink {
        nv,
        polygon: Vec::with_capacity(8),
        mesh: PolyMesh::with_capacity(positions, faces, faces.saturating_mul(3)),
    };
    let mut line = (reader.line() as u64).saturating_sub(1);
    let src = reader.get_mut();
    for def in header.elements.values() {
        if def.name == "vertex" {
            let positions = &mut sink.mesh.positions;
            read_elements(src, encoding, def, &mut line, |v: PlyVertex, _| {
                check_finite(&v.0, positions.len())?;
                positions.push(v.0);
                Ok(())
            })?;
        } else if def.name == "face" {
            read_faces_as(&index_type, src, encoding, def, &mut line, &mut sink)?;
        } else if def.properties.is_empty() && encoding != Encoding::Ascii {
            // Takes no bytes: nothing to skip.
        } else {
            read_elements(src, encoding, def, &mut line, |_: PlySkip, _| Ok(()))?;
        }
    }
    Ok(sink.mesh)
}

fn read_header<R: BufRead>(reader: &mut Reader<Counting<R>>) -> Result<Header, Kind> {
    Parser::<PlySkip>::new().read_header(reader).map_err(|e| {
        let (line, reason) = ply_message(&e);
        if e.kind() == io::ErrorKind::InvalidData && line.is_none() {
            // read_line's UTF-8 failure: binary bytes where the header should be.
            header_err(None, "the header is not text (or lacks end_header)")
        } else {
            header_err(line, reason)
        }
    })
}

/// The vertex element, checked to have scalar `x`, `y`, `z` and an addressable count.
fn vertex_element(header: &Header) -> Result<&ElementDef, Kind> {
    let vertex_def = header
        .elements
        .get("vertex")
        .ok_or_else(|| header_err(None, "no vertex element"))?;
    for axis in ["x", "y", "z"] {
        match vertex_def.properties.get(axis) {
            Some(p) if matches!(p.data_type, PropertyType::Scalar(_)) => {}
            Some(_) => {
                return Err(header_err(
                    None,
                    format!("vertex property {axis} is a list"),
                ))
            }
            None => return Err(header_err(None, format!("vertex has no property {axis}"))),
        }
    }
    let nv = vertex_def.count as u64;
    if nv > MAX_VERTICES {
        return Err(Kind::TooManyVertices { count: nv });
    }
    Ok(vertex_def)
}

/// The integer type of the face element's one index list.
fn face_index_type(face_def: &ElementDef) -> Result<ScalarType, Kind> {
    let mut index_lists = face_def
        .properties
        .values()
        .filter(|p| is_index_list(&p.name));
    match (index_lists.next(), index_lists.next()) {
        (Some(p), None) => match &p.data_type {
            PropertyType::List(_, t) => Ok(t.clone()),
            PropertyType::Scalar(_) => Err(header_err(
                None,
                format!("face property {} is not a list", p.name),
            )),
        },
        (None, _) => Err(header_err(None, "face has no vertex_indices list")),
        (Some(_), Some(_)) => Err(header_err(
            None,
            "face has both vertex_indices and vertex_index",
        )),
    }
}

/// Refuses a header whose elements cannot fit in the `left` bytes after it (of `len` in all).
fn check_sizes(header: &Header, left: u64, len: u64) -> Result<(), Kind> {
    let mut need: u128 = 0;
    for def in header.elements.values() {
        need += def.count as u128 * u128::from(min_element_bytes(def, header.encoding));
        // The last ASCII line may lack its newline.
        if need.saturating_sub(1) > u128::from(left) {
            return Err(absurd(&def.name, def.count as u64, len));
        }
    }
    Ok(())
}

/// The faces collected so far and what checking the next one needs.
struct FaceSink {
    /// Vertex count the header announces.
    nv: u64,
    polygon: Vec<u32>,
    mesh: PolyMesh,
}

/// Reads the face element with its index list in the integer type `index_type`.
fn read_faces_as<R: BufRead>(
    index_type: &ScalarType,
    src: &mut Counting<R>,
    encoding: Encoding,
    def: &ElementDef,
    line: &mut u64,
    sink: &mut FaceSink,
) -> Result<(), Kind> {
    match index_type {
        ScalarType::Char => read_faces::<_, i8>(src, encoding, def, line, sink),
        ScalarType::UChar => read_faces::<_, u8>(src, encoding, def, line, sink),
        ScalarType::Short => read_faces::<_, i16>(src, encoding, def, line, sink),
        ScalarType::UShort => read_faces::<_, u16>(src, encoding, def, line, sink),
        ScalarType::Int => read_faces::<_, i32>(src, encoding, def, line, sink),
        ScalarType::UInt => read_faces::<_, u32>(src, encoding, def, line, sink),
        ScalarType::Float | ScalarType::Double => Err(Kind::Unsupported {
            feature: "face vertex indices stored as floating point".into(),
        }),
    }
}

fn read_faces<R: BufRead, T>(
    src: &mut Counting<R>,
    encoding: Encoding,
    def: &ElementDef,
    line: &mut u64,
    sink: &mut FaceSink,
) -> Result<(), Kind>
where
    T: Copy + Into<i64>,
    PlyFace<T>: PropertyAccess,
{
    read_elements(src, encoding, def, line, |f: PlyFace<T>, face| {
        if f.0.len() < 3 {
            return Err(Kind::FaceTooSmall {
                face,
                len: f.0.len() as u64,
            });
        }
        sink.polygon.clear();
        for &i in &f.0 {
            let index: i64 = i.into();
            match u64::try_from(index) {
                Ok(v) if v < sink.nv => sink.polygon.push(v as u32),
                _ => {
                    return Err(Kind::FaceIndexOutOfRange {
                        face,
                        index,
                        vertices: sink.nv,
                    });
                }
            }
        }
        add_face(&mut sink.mesh, &sink.polygon)
    })
}

/// Reads the `def.count` elements of one PLY element type, handing each to `each` with its
/// ordinal. ASCII lines are read here so that errors carry line numbers.
fn read_elements<R: BufRead, E: PropertyAccess>(
    src: &mut Counting<R>,
    encoding: Encoding,
    def: &ElementDef,
    line: &mut u64,
    mut each: impl FnMut(E, u64) -> Result<(), Kind>,
) -> Result<(), Kind> {
    let parser = Parser::<E>::new();
    let count = def.count as u64;
    let mut text = String::new();
    for i in 0..count {
        let element = match encoding {
            Encoding::Ascii => {
                text.clear();
                *line += 1;
                let n = src.read_line(&mut text).map_err(|e| {
                    if e.kind() == io::ErrorKind::InvalidData {
                        data_err(*line, "not UTF-8 text")
                    } else {
                        read_err(e)
                    }
                })?;
                if n == 0 {
                    return Err(truncated(&def.name, i, count));
                }
                parser.read_ascii_element(&text, def).map_err(|e| {
                    data_err(*line, format!("{} {i}: {}", def.name, ply_message(&e).1))
                })?
            }
            Encoding::BinaryLittleEndian => parser
                .read_little_endian_element(src, def)
                .map_err(|e| binary_err(&e, def, i))?,
            Encoding::BinaryBigEndian => parser
                .read_big_endian_element(src, def)
                .map_err(|e| binary_err(&e, def, i))?,
        };
        each(element, i)?;
    }
    Ok(())
}

fn binary_err(e: &ply_rs_bw::parser::ParseError, def: &ElementDef, i: u64) -> Kind {
    if e.kind() == io::ErrorKind::UnexpectedEof {
        truncated(&def.name, i, def.count as u64)
    } else {
        Kind::MalformedData {
            line: None,
            reason: format!("{} {i}: {}", def.name, ply_message(e).1),
        }
    }
}

// ---------------------------------------------------------------------------------------------
