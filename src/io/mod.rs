//! Mesh files in and out. [`read_polygons`] takes a path to an OBJ, PLY (ASCII or binary, either
//! endianness), OFF (incl. COFF/NOFF) or STL (ASCII or binary) file, picks the format from the
//! extension (case-insensitive), and returns a [`PolyMesh`] whose faces keep the arity they have
//! in the file (STL holds triangles only). [`read_mesh`] returns the same mesh as a [`TriMesh`],
//! each polygon fan-triangulated ([`PolyMesh::to_triangles`]). Vertices come back in file order,
//! unreferenced ones included; STL corners are welded where their positions are exactly equal.
//! Repeated-index (degenerate) faces are kept. [`write_mesh`] writes positions plus triangles or
//! quads as OBJ, PLY (binary little endian by default) or OFF, with coordinates that read back bit
//! for bit, or as binary STL (rounded to `f32`). Every write goes through [`write_atomic`]: a
//! temporary file in the target folder, flushed to disk and renamed into place only when
//! complete. The readers never panic, whatever the bytes, and never allocate more than the file
//! size can justify. Bad input gives an [`IoError`] naming the file and the problem. The formats
//! follow their usual references: Wavefront OBJ (Wavefront Technologies, *Advanced Visualizer*
//! manual, appendix B1), PLY (G. Turk, "The PLY polygon file format", 1994), OFF (Geomview
//! manual, section "OFF files") and STL (3D Systems, *StereoLithography Interface
//! Specification*, 1988). PLY headers and elements are parsed with `ply-rs-bw` and ASCII STL
//! with `stl_io`. OBJ, OFF and binary STL are read by hand: tobj renumbers vertices and drops
//! unreferenced ones, and `stl_io` treats every file that starts with "solid " as ASCII.
//!
//! Layout: this file holds the public types and entry points; `obj`, `off`, `ply` and `stl` the
//! readers (each returns a [`PolyMesh`] or an [`IoErrorKind`]), `text` the line and token
//! helpers of the text formats, and `write` the encoders and the atomic write.

use std::fs::{self, File};
use std::io::{self, BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::mesh::{PolyMesh, TriMesh};

mod obj;
mod off;
#[cfg(feature = "formats")]
mod ply;
#[cfg(feature = "formats")]
mod stl;
mod text;
mod write;

pub use write::write_atomic;

/// Bytes of one binary STL facet record (normal, three corners, attribute count).
pub(crate) const STL_TRIANGLE_BYTES: u64 = 50;

/// Stands in for the path in errors from [`read_mesh_from_bytes`] and [`write_mesh_to`].
pub const MEMORY_PATH: &str = "<memory>";

/// Most vertices a mesh may have: faces index them with `u32`.
const MAX_VERTICES: u64 = u32::MAX as u64;

/// Buffer size for file reads and writes.
const BUF_BYTES: usize = 1 << 16;

// ---------------------------------------------------------------------------------------------
// Public types
// ---------------------------------------------------------------------------------------------

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// Wavefront OBJ (`.obj`): `v` and `f` records, other records ignored.
    Obj,
    /// Stanford PLY (`.ply`): ASCII, binary little endian or binary big endian.
    Ply,
    /// Object File Format (`.off`): OFF, COFF, NOFF, CNOFF, STOFF headers.
    Off,
    /// STL (`.stl`): ASCII or binary; unindexed triangles, welded on reading.
    Stl,
}

impl Format {
    /// The format named by the extension of `path` (case-insensitive), or `None`.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?;
        [Self::Obj, Self::Ply, Self::Off, Self::Stl]
            .into_iter()
            .find(|f| ext.eq_ignore_ascii_case(f.extension()))
    }

    /// The usual lower-case extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Obj => "obj",
            Self::Ply => "ply",
            Self::Off => "off",
            Self::Stl => "stl",
        }
    }
}

/// The faces handed to the writers: triangles or quads, indices into the positions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Faces<'a> {
    /// Triangles, three vertex indices each.
    Triangles(&'a [[u32; 3]]),
    /// Quads, four vertex indices each, in boundary order. STL output splits each into the
    /// triangles `(0, 1, 2)` and `(0, 2, 3)`, which is also what every reader here makes of a quad.
    Quads(&'a [[u32; 4]]),
}

impl Faces<'_> {
    /// Number of faces.
    pub fn len(&self) -> usize {
        match self {
            Self::Triangles(t) => t.len(),
            Self::Quads(q) => q.len(),
        }
    }

    /// True when there are no faces.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn for_each(&self, mut f: impl FnMut(&[u32]) -> io::Result<()>) -> io::Result<()> {
        match self {
            Self::Triangles(t) => t.iter().try_for_each(|x| f(x)),
            Self::Quads(q) => q.iter().try_for_each(|x| f(x)),
        }
    }

    fn arity(&self) -> usize {
        match self {
            Self::Triangles(_) => 3,
            Self::Quads(_) => 4,
        }
    }
}

impl<'a> From<&'a [[u32; 3]]> for Faces<'a> {
    fn from(t: &'a [[u32; 3]]) -> Self {
        Self::Triangles(t)
    }
}

impl<'a> From<&'a [[u32; 4]]> for Faces<'a> {
    fn from(q: &'a [[u32; 4]]) -> Self {
        Self::Quads(q)
    }
}

/// How PLY payloads are encoded on writing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PlyEncoding {
    /// Text, one element per line.
    Ascii,
    /// Binary, little endian (the common choice; the default).
    BinaryLittleEndian,
    /// Binary, big endian.
    BinaryBigEndian,
}

/// Options for [`write_mesh_with`] and [`write_mesh_to`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub struct WriteOptions {
    /// Payload encoding of PLY files. Default value: [`PlyEncoding::BinaryLittleEndian`].
    pub ply_encoding: PlyEncoding,
}

impl WriteOptions {
    /// The defaults, as a constant.
    pub const DEFAULT: Self = Self {
        ply_encoding: PlyEncoding::BinaryLittleEndian,
    };

    /// These options with the PLY encoding set to `encoding`.
    pub const fn with_ply_encoding(mut self, encoding: PlyEncoding) -> Self {
        self.ply_encoding = encoding;
        self
    }
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A failed read or write: the file and what went wrong with it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct IoError {
    /// The file read or written ([`MEMORY_PATH`] for in-memory data).
    pub path: PathBuf,
    /// What went wrong.
    pub kind: IoErrorKind,
}

/// What went wrong in an [`IoError`]. Face numbers count faces as they appear in the file (before
/// triangulation) and vertex numbers count vertex records, both from 0. STL reports corner
/// numbers (three per triangle, in file order) as vertex numbers.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum IoErrorKind {
    /// The file could not be opened (missing, not permitted, a directory, ...).
    #[error("cannot open: {kind}")]
    Open {
        /// The I/O error kind.
        kind: io::ErrorKind,
    },
    /// Reading failed after the file was opened.
    #[error("cannot read: {kind}")]
    Read {
        /// The I/O error kind.
        kind: io::ErrorKind,
    },
    /// Creating, writing or renaming the output failed.
    #[error("cannot write: {kind}")]
    Write {
        /// The I/O error kind.
        kind: io::ErrorKind,
    },
    /// The extension names no supported format.
    #[error("unknown mesh extension {extension:?} (expected .obj, .ply, .off or .stl)")]
    UnknownExtension {
        /// The extension, without the dot (empty if none).
        extension: String,
    },
    /// The file has no bytes at all.
    #[error("the file is empty")]
    Empty,
    /// The file ends before the records its header or structure announced.
    #[error("the file ends after {read} of {expected} {what}")]
    Truncated {
        /// What was being read ("vertices", "faces", a PLY element name, ...).
        what: String,
        /// How many were complete.
        read: u64,
        /// How many were announced.
        expected: u64,
    },
    /// The header is malformed or missing something needed.
    #[error("malformed header{}: {reason}", at_line(*line))]
    MalformedHeader {
        /// 1-based line number, where one applies.
        line: Option<u64>,
        /// What is wrong.
        reason: String,
    },
    /// A data record (vertex, face, facet) is malformed.
    #[error("malformed data{}: {reason}", at_line(*line))]
    MalformedData {
        /// 1-based line number, where one applies (not for binary payloads).
        line: Option<u64>,
        /// What is wrong.
        reason: String,
    },
    /// A face refers to a vertex that does not exist. `index` is as written in the file (1-based
    /// or negative-relative for OBJ, 0-based elsewhere).
    #[error("face {face} indexes vertex {index} but there are only {vertices} vertices")]
    FaceIndexOutOfRange {
        /// The face.
        face: u64,
        /// The index it uses.
        index: i64,
        /// How many vertices exist.
        vertices: u64,
    },
    /// A vertex has a NaN or infinite coordinate (or, on STL output, one beyond `f32` range).
    #[error("vertex {vertex} has a NaN or infinite coordinate")]
    NonFiniteCoordinate {
        /// The vertex.
        vertex: u64,
    },
    /// A face lists fewer than 3 vertices.
    #[error("face {face} has {len} vertices; a face needs at least 3")]
    FaceTooSmall {
        /// The face.
        face: u64,
        /// How many vertices it lists.
        len: u64,
    },
    /// The format's reader is behind a cargo feature this build left out.
    #[error(
        "reading .{format} files needs cagegen's `formats` feature, which this build leaves out"
    )]
    NotBuilt {
        /// The format's extension.
        format: &'static str,
    },
    /// The file holds vertices but no face: a point cloud, not a surface.
    #[error("no faces (the file holds {vertices} vertices and no face: a point cloud?)")]
    NoFaces {
        /// How many vertices it holds.
        vertices: u64,
    },
    /// The header announces more records than a file of this size can hold.
    #[error("the header announces {count} {what}, more than a file of {bytes} bytes can hold")]
    AbsurdCount {
        /// What was announced ("vertices", "faces", a PLY element name).
        what: String,
        /// The announced count.
        count: u64,
        /// The file size.
        bytes: u64,
    },
    /// More vertices (or faces, for STL output) than 32-bit indices can address.
    #[error("{count} vertices or faces are more than 32-bit indices can address")]
    TooManyVertices {
        /// The count.
        count: u64,
    },
    /// A valid file using a feature this reader does not handle (binary OFF, 4D OFF, ...).
    #[error("unsupported: {feature}")]
    Unsupported {
        /// The feature.
        feature: String,
    },
}

fn at_line(line: Option<u64>) -> String {
    line.map_or_else(String::new, |l| format!(" at line {l}"))
}

type Kind = IoErrorKind;

fn data_err(line: u64, reason: impl Into<String>) -> Kind {
    Kind::MalformedData {
        line: Some(line),
        reason: reason.into(),
    }
}

fn header_err(line: Option<u64>, reason: impl Into<String>) -> Kind {
    Kind::MalformedHeader {
        line,
        reason: reason.into(),
    }
}

fn truncated(what: &str, read: u64, expected: u64) -> Kind {
    Kind::Truncated {
        what: what.to_owned(),
        read,
        expected,
    }
}

fn read_err(e: io::Error) -> Kind {
    Kind::Read { kind: e.kind() }
}

fn absurd(what: &str, count: u64, bytes: u64) -> Kind {
    Kind::AbsurdCount {
        what: what.to_owned(),
        count,
        bytes,
    }
}

// ---------------------------------------------------------------------------------------------
// Reading: entry points
// ---------------------------------------------------------------------------------------------

/// Reads the mesh in `path`, choosing the format by extension (`.obj`, `.ply`, `.off`, `.stl`,
/// any case): [`read_polygons`] with each polygon `v0 v1 .. vk` fan-triangulated into
/// `(v0, vi, vi+1)`. Positions are in the file's units, in file order, unreferenced vertices
/// included (STL: welded corners, in order of first appearance). Triangles come in file order.
///
/// # Errors
/// Any [`IoErrorKind`] but `Write`, with `path` in the error.
pub fn read_mesh(path: &Path) -> Result<TriMesh, IoError> {
    Ok(read_polygons(path)?.into_triangles())
}

/// Reads a mesh of the given format from memory: the same readers as [`read_mesh`], for tests,
/// fuzzing and callers that hold the bytes already. Errors name [`MEMORY_PATH`].
///
/// # Errors
/// As [`read_mesh`], except `Open` and `UnknownExtension`.
pub fn read_mesh_from_bytes(bytes: &[u8], format: Format) -> Result<TriMesh, IoError> {
    Ok(read_polygons_from_bytes(bytes, format)?.into_triangles())
}

/// Reads the mesh in `path` with each face as the file gives it: OBJ, OFF and PLY polygons keep
/// their arity (a quad file gives quads, see [`PolyMesh::quads`]), STL gives triangles. The
/// positions, the face order and the errors are those of [`read_mesh`], which is this followed
/// by [`PolyMesh::to_triangles`].
///
/// ```
/// let dir = std::env::temp_dir().join(format!("cagegen-doc-poly-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("square.obj");
/// std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
/// let poly = cagegen::io::read_polygons(&path).unwrap();
/// assert_eq!(poly.quads(), Some(vec![[0, 1, 2, 3]]));
/// assert_eq!(cagegen::io::read_mesh(&path).unwrap().triangles, [[0, 1, 2], [0, 2, 3]]);
/// std::fs::remove_dir_all(&dir).unwrap();
/// ```
///
/// # Errors
/// As [`read_mesh`].
pub fn read_polygons(path: &Path) -> Result<PolyMesh, IoError> {
    let err = |kind| IoError {
        path: path.to_path_buf(),
        kind,
    };
    let format = Format::from_path(path).ok_or_else(|| err(unknown_extension(path)))?;
    let file = File::open(path).map_err(|e| err(Kind::Open { kind: e.kind() }))?;
    let meta = file
        .metadata()
        .map_err(|e| err(Kind::Open { kind: e.kind() }))?;
    if meta.is_dir() {
        return Err(err(Kind::Open {
            kind: io::ErrorKind::IsADirectory,
        }));
    }
    read_any(
        BufReader::with_capacity(BUF_BYTES, file),
        meta.len(),
        format,
    )
    .map_err(err)
}

/// [`read_polygons`] from memory; errors name [`MEMORY_PATH`].
///
/// # Errors
/// As [`read_mesh_from_bytes`].
pub fn read_polygons_from_bytes(bytes: &[u8], format: Format) -> Result<PolyMesh, IoError> {
    read_any(bytes, bytes.len() as u64, format).map_err(|kind| IoError {
        path: PathBuf::from(MEMORY_PATH),
        kind,
    })
}

fn unknown_extension(path: &Path) -> Kind {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    Kind::UnknownExtension { extension: ext }
}

/// `len` is the total byte count of the source; header counts are checked against it.
fn read_any<R: BufRead>(r: R, len: u64, format: Format) -> Result<PolyMesh, Kind> {
    if len == 0 {
        return Err(Kind::Empty);
    }
    let mesh = match format {
        Format::Obj => obj::read_obj(r)?,
        Format::Off => off::read_off(r, len)?,
        #[cfg(feature = "formats")]
        Format::Ply => ply::read_ply(r, len)?,
        #[cfg(feature = "formats")]
        Format::Stl => stl::read_stl(r, len)?,
        #[cfg(not(feature = "formats"))]
        Format::Ply | Format::Stl => {
            return Err(Kind::NotBuilt {
                format: format.extension(),
            })
        }
    };
    if mesh.face_count() == 0 {
        return Err(Kind::NoFaces {
            vertices: mesh.positions.len() as u64,
        });
    }
    Ok(mesh)
}

/// Capacity to reserve for `count` records of at least `min_bytes` each when `bytes_left` bytes
/// remain: a header can lie, the file size cannot.
fn capped(count: u64, bytes_left: u64, min_bytes: u64) -> usize {
    let fit = bytes_left / min_bytes.max(1);
    usize::try_from(count.min(fit)).unwrap_or(usize::MAX)
}

/// Appends a polygon of at least 3 vertices (the readers check the size first, to name the
/// face); fails only when the mesh would hold more than `u32::MAX` face corners.
fn add_face(mesh: &mut PolyMesh, polygon: &[u32]) -> Result<(), Kind> {
    if mesh.push_face(polygon) {
        Ok(())
    } else {
        Err(Kind::TooManyVertices {
            count: mesh.indices().len() as u64 + polygon.len() as u64,
        })
    }
}

fn check_finite(p: &[f64; 3], vertex: usize) -> Result<(), Kind> {
    if p.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(Kind::NonFiniteCoordinate {
            vertex: vertex as u64,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Writing: entry points
// ---------------------------------------------------------------------------------------------

/// Writes `positions` and `faces` to `path` in the format named by its extension (`.obj`,
/// `.ply` binary little endian, `.off`, `.stl` binary), atomically (see [`write_atomic`]).
/// OBJ, OFF and ASCII PLY coordinates are printed in Rust's shortest round-trip form and PLY
/// binary stores `f64`, so all of these read back bit for bit. STL stores `f32`.
///
/// # Errors
/// `UnknownExtension`; `FaceIndexOutOfRange` or `NonFiniteCoordinate` for bad input (checked
/// before anything is written); `TooManyVertices`; `Write` when the file system refuses.
pub fn write_mesh(path: &Path, positions: &[[f64; 3]], faces: Faces<'_>) -> Result<(), IoError> {
    write_mesh_with(path, positions, faces, &WriteOptions::DEFAULT)
}

/// [`write_mesh`] with options (PLY encoding).
///
/// # Errors
/// As [`write_mesh`].
pub fn write_mesh_with(
    path: &Path,
    positions: &[[f64; 3]],
    faces: Faces<'_>,
    options: &WriteOptions,
) -> Result<(), IoError> {
    let err = |kind| IoError {
        path: path.to_path_buf(),
        kind,
    };
    let format = Format::from_path(path).ok_or_else(|| err(unknown_extension(path)))?;
    write::validate(format, positions, faces).map_err(err)?;
    write_atomic(path, |w| {
        write::encode(w, format, positions, faces, options)
    })
}

/// Writes the mesh in `format` to any writer (no temporary file); errors name [`MEMORY_PATH`].
///
/// # Errors
/// As [`write_mesh`], except `UnknownExtension`.
pub fn write_mesh_to(
    w: &mut dyn Write,
    format: Format,
    positions: &[[f64; 3]],
    faces: Faces<'_>,
    options: &WriteOptions,
) -> Result<(), IoError> {
    let err = |kind| IoError {
        path: PathBuf::from(MEMORY_PATH),
        kind,
    };
    write::validate(format, positions, faces).map_err(err)?;
    let mut w = io::BufWriter::with_capacity(BUF_BYTES, w);
    write::encode(&mut w, format, positions, faces, options)
        .and_then(|()| w.flush())
        .map_err(|e| err(Kind::Write { kind: e.kind() }))
}

/// True when `a` and `b` name the same existing file (after resolving symbolic links and `..`;
/// on Unix also hard links). False if either does not exist. Lets a CLI refuse to overwrite its
/// input.
pub fn same_file(a: &Path, b: &Path) -> bool {
    let (Ok(ca), Ok(cb)) = (fs::canonicalize(a), fs::canonicalize(b)) else {
        return false;
    };
    if ca == cb {
        return true;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(ma), Ok(mb)) = (fs::metadata(&ca), fs::metadata(&cb)) {
            return ma.dev() == mb.dev() && ma.ino() == mb.ino();
        }
    }
    false
}
