//! Writing: the encoders behind [`super::write_mesh`] and the atomic write every file output of
//! the crate goes through. In: positions and [`Faces`] (checked by `validate` before a byte is
//! written), or any content a closure writes. Out: OBJ, OFF, PLY (ASCII or binary) or binary STL
//! bytes; files that appear complete or not at all ([`write_atomic`]).

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::MAX_VERTICES;
use super::{
    check_finite, Faces, Format, IoError, Kind, PlyEncoding, WriteOptions, BUF_BYTES,
    STL_TRIANGLE_BYTES,
};

pub(super) fn validate(
    format: Format,
    positions: &[[f64; 3]],
    faces: Faces<'_>,
) -> Result<(), Kind> {
    let nv = positions.len() as u64;
    if nv > MAX_VERTICES {
        return Err(Kind::TooManyVertices { count: nv });
    }
    for (vertex, p) in positions.iter().enumerate() {
        check_finite(p, vertex)?;
        if format == Format::Stl && !p.iter().all(|&c| (c as f32).is_finite()) {
            return Err(Kind::NonFiniteCoordinate {
                vertex: vertex as u64,
            });
        }
    }
    let out_of_range = |face: usize, f: &[u32]| {
        f.iter()
            .find(|&&i| u64::from(i) >= nv)
            .map(|&i| Kind::FaceIndexOutOfRange {
                face: face as u64,
                index: i64::from(i),
                vertices: nv,
            })
    };
    let bad = match faces {
        Faces::Triangles(t) => t.iter().enumerate().find_map(|(k, f)| out_of_range(k, f)),
        Faces::Quads(q) => q.iter().enumerate().find_map(|(k, f)| out_of_range(k, f)),
    };
    if let Some(kind) = bad {
        return Err(kind);
    }
    if format == Format::Stl {
        let triangles = faces.len() as u64 * (faces.arity() as u64 - 2);
        if triangles > u64::from(u32::MAX) {
            return Err(Kind::TooManyVertices { count: triangles });
        }
    }
    Ok(())
}

pub(super) fn encode(
    w: &mut dyn Write,
    format: Format,
    positions: &[[f64; 3]],
    faces: Faces<'_>,
    options: &WriteOptions,
) -> io::Result<()> {
    match format {
        Format::Obj => encode_obj(w, positions, faces),
        Format::Off => encode_off(w, positions, faces),
        Format::Ply => encode_ply(w, positions, faces, options.ply_encoding),
        Format::Stl => encode_stl(w, positions, faces),
    }
}

/// Appends `x` in the shortest form that parses back to the same bits (`{:?}` switches to
/// exponent notation for very large and small magnitudes, unlike `{}`).
fn push_f64(out: &mut Vec<u8>, x: f64) {
    // Writing into a Vec cannot fail.
    let _ = write!(out, "{x:?}");
}

fn push_u64(out: &mut Vec<u8>, mut v: u64) {
    let mut digits = [0u8; 20];
    let mut k = digits.len();
    loop {
        k -= 1;
        digits[k] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[k..]);
}

fn push_point(out: &mut Vec<u8>, p: &[f64; 3]) {
    for (k, &c) in p.iter().enumerate() {
        if k > 0 {
            out.push(b' ');
        }
        push_f64(out, c);
    }
}

/// Text formats: fills `line` per record and hands it to the writer.
fn encode_obj(w: &mut dyn Write, positions: &[[f64; 3]], faces: Faces<'_>) -> io::Result<()> {
    w.write_all(b"# written by cagegen\n")?;
    let mut line = Vec::with_capacity(128);
    for p in positions {
        line.clear();
        line.extend_from_slice(b"v ");
        push_point(&mut line, p);
        line.push(b'\n');
        w.write_all(&line)?;
    }
    faces.for_each(|f| {
        line.clear();
        line.push(b'f');
        for &i in f {
            line.push(b' ');
            push_u64(&mut line, u64::from(i) + 1);
        }
        line.push(b'\n');
        w.write_all(&line)
    })
}

fn encode_off(w: &mut dyn Write, positions: &[[f64; 3]], faces: Faces<'_>) -> io::Result<()> {
    writeln!(w, "OFF\n{} {} 0", positions.len(), faces.len())?;
    let mut line = Vec::with_capacity(128);
    for p in positions {
        line.clear();
        push_point(&mut line, p);
        line.push(b'\n');
        w.write_all(&line)?;
    }
    faces.for_each(|f| {
        line.clear();
        push_u64(&mut line, f.len() as u64);
        for &i in f {
            line.push(b' ');
            push_u64(&mut line, u64::from(i));
        }
        line.push(b'\n');
        w.write_all(&line)
    })
}

fn encode_ply(
    w: &mut dyn Write,
    positions: &[[f64; 3]],
    faces: Faces<'_>,
    encoding: PlyEncoding,
) -> io::Result<()> {
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        PlyEncoding::BinaryBigEndian => "binary_big_endian",
    };
    write!(
        w,
        "ply\nformat {format} 1.0\ncomment written by cagegen\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\nelement face {}\n\
         property list uchar uint vertex_indices\nend_header\n",
        positions.len(),
        faces.len()
    )?;
    let big = encoding == PlyEncoding::BinaryBigEndian;
    let f64_bytes = |x: f64| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    let u32_bytes = |x: u32| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    let mut rec = Vec::with_capacity(128);
    for p in positions {
        rec.clear();
        if encoding == PlyEncoding::Ascii {
            push_point(&mut rec, p);
            rec.push(b'\n');
        } else {
            for &c in p {
                rec.extend_from_slice(&f64_bytes(c));
            }
        }
        w.write_all(&rec)?;
    }
    faces.for_each(|f| {
        rec.clear();
        if encoding == PlyEncoding::Ascii {
            push_u64(&mut rec, f.len() as u64);
            for &i in f {
                rec.push(b' ');
                push_u64(&mut rec, u64::from(i));
            }
            rec.push(b'\n');
        } else {
            rec.push(f.len() as u8);
            for &i in f {
                rec.extend_from_slice(&u32_bytes(i));
            }
        }
        w.write_all(&rec)
    })
}

fn encode_stl(w: &mut dyn Write, positions: &[[f64; 3]], faces: Faces<'_>) -> io::Result<()> {
    // NUL padding: a header that cannot be mistaken for ASCII "solid".
    let mut header = [0u8; 80];
    let tag = b"binary STL written by cagegen";
    header[..tag.len()].copy_from_slice(tag);
    w.write_all(&header)?;
    let count = faces.len() * (faces.arity() - 2);
    w.write_all(&(count as u32).to_le_bytes())?;
    let mut rec = [0u8; STL_TRIANGLE_BYTES as usize];
    let mut triangle = |a: u32, b: u32, c: u32| -> io::Result<()> {
        let [pa, pb, pc] = [a, b, c].map(|i| positions[i as usize].map(|x| x as f32));
        let n = unit_normal(pa, pb, pc);
        for (k, v) in [n, pa, pb, pc].iter().flatten().enumerate() {
            rec[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
        w.write_all(&rec)
    };
    faces.for_each(|f| {
        for k in 1..f.len() - 1 {
            triangle(f[0], f[k], f[k + 1])?;
        }
        Ok(())
    })
}

/// The facet normal STL wants; zero for a degenerate triangle.
fn unit_normal(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> [f32; 3] {
    let u = [0, 1, 2].map(|k| f64::from(b[k]) - f64::from(a[k]));
    let v = [0, 1, 2].map(|k| f64::from(c[k]) - f64::from(a[k]));
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 && len.is_finite() {
        n.map(|x| (x / len) as f32)
    } else {
        [0.0; 3]
    }
}

// ---------------------------------------------------------------------------------------------
// Atomic writes and file identity
// ---------------------------------------------------------------------------------------------

/// Deletes the temporary file unless the write completed (also when `f` panics).
struct TempGuard {
    path: PathBuf,
    keep: bool,
}

impl Drop for TempGuard {
    fn drop(&mut self) {
        if !self.keep {
            let _ = fs::remove_file(&self.path);
        }
    }
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes a file all at once or not at all. `f` writes the content to a buffered writer on a
/// new temporary file `.<name>.<pid>-<n>.tmp` in the folder of `path`. When it returns `Ok`,
/// the buffer is flushed, the file's data is synced to disk and the file is renamed over `path`.
/// On any error (or a panic in `f`) the temporary file is removed and `path` is left as it was.
/// Readers therefore see either the old file or the complete new one. The folder itself is not
/// synced, so after a power loss the rename may be lost (the old file stays), never half of it.
///
/// Mesh files ([`super::write_mesh`]), cage weights ([`crate::coords::MeanValueWeights::save`])
/// and pictures ([`crate::render::Image::save_png`]) are all written through this function.
///
/// ```
/// let dir = std::env::temp_dir().join(format!("cagegen-doc-atomic-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("note.txt");
/// cagegen::io::write_atomic(&path, |w| w.write_all(b"whole")).unwrap();
/// // A failing writer leaves the old content, and no temporary file behind.
/// let failed = cagegen::io::write_atomic(&path, |w| {
///     w.write_all(b"half")?;
///     Err(std::io::Error::other("disk full"))
/// });
/// assert!(failed.is_err());
/// assert_eq!(std::fs::read(&path).unwrap(), b"whole");
/// assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
/// std::fs::remove_dir_all(&dir).unwrap();
/// ```
///
/// # Errors
/// `Write` with the I/O error kind of whatever failed (creating, writing, renaming).
pub fn write_atomic(
    path: &Path,
    f: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), IoError> {
    let err = |e: io::Error| IoError {
        path: path.to_path_buf(),
        kind: Kind::Write { kind: e.kind() },
    };
    let name = path
        .file_name()
        .ok_or_else(|| err(io::ErrorKind::InvalidInput.into()))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let (tmp_path, file) = create_temp(dir, &name.to_string_lossy()).map_err(err)?;
    let mut guard = TempGuard {
        path: tmp_path,
        keep: false,
    };
    let mut w = BufWriter::with_capacity(BUF_BYTES, file);
    f(&mut w).map_err(err)?;
    let file = w.into_inner().map_err(|e| err(e.into_error()))?;
    file.sync_all().map_err(err)?;
    drop(file);
    fs::rename(&guard.path, path).map_err(err)?;
    guard.keep = true;
    Ok(())
}

fn create_temp(dir: &Path, name: &str) -> io::Result<(PathBuf, File)> {
    let pid = std::process::id();
    loop {
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let candidate = dir.join(format!(".{name}.{pid}-{n}.tmp"));
        match File::options()
            .write(true)
            .create_new(true)
            .open(&candidate)
        {
            Ok(file) => return Ok((candidate, file)),
            // Left behind by an earlier process with the same pid: try the next number.
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < u64::MAX => {}
            Err(e) => return Err(e),
        }
    }
}
