//! Wavefront OBJ reading. In: the file's bytes. Out: a [`PolyMesh`] of the `v` records (file
//! order) and the `f` records (file order, each face's arity kept, texture and normal indices
//! after `/` dropped); every other record is ignored. Indices are 1-based or negative-relative
//! in the file and 0-based in the mesh.

use std::io::BufRead;

use super::text::{parse_i64, parse_point, show, tokens, Lines};
use super::{add_face, check_finite, data_err, Kind, MAX_VERTICES};
use crate::mesh::PolyMesh;

/// A face index past the vertices read so far: (face, index as written, resolved index).
type Forward = (u64, i64, u64);

pub(super) fn read_obj<R: BufRead>(r: R) -> Result<PolyMesh, Kind> {
    let mut lines = Lines::new(r);
    let mut mesh = PolyMesh::default();
    let mut polygon: Vec<u32> = Vec::with_capacity(8);
    let mut face: u64 = 0;
    // Readers commonly accept a face that uses a vertex defined later in the file, so an
    // absolute index past the vertices read so far is only checked at the end: the largest
    // such reference is kept.
    let mut forward: Option<Forward> = None;
    while let Some((line, text)) = lines.next()? {
        let mut toks = tokens(text);
        match toks.next() {
            Some(b"v") => {
                let p = parse_point(&mut toks, line)?;
                check_finite(&p, mesh.positions.len())?;
                if mesh.positions.len() as u64 >= MAX_VERTICES {
                    return Err(Kind::TooManyVertices {
                        count: mesh.positions.len() as u64 + 1,
                    });
                }
                mesh.positions.push(p);
            }
            Some(b"f") => {
                let nv = mesh.positions.len() as u64;
                parse_face(toks, line, face, nv, &mut polygon, &mut forward)?;
                add_face(&mut mesh, &polygon)?;
                face += 1;
            }
            _ => {}
        }
    }
    if let Some((face, index, resolved)) = forward {
        if resolved >= mesh.positions.len() as u64 {
            return Err(Kind::FaceIndexOutOfRange {
                face,
                index,
                vertices: mesh.positions.len() as u64,
            });
        }
    }
    Ok(mesh)
}

/// Reads the indices of face `face` (the tokens after `f`) into `polygon`, 0-based, when `nv`
/// vertices have been read; records in `forward` the largest index past them.
fn parse_face<'a>(
    toks: impl Iterator<Item = &'a [u8]>,
    line: u64,
    face: u64,
    nv: u64,
    polygon: &mut Vec<u32>,
    forward: &mut Option<Forward>,
) -> Result<(), Kind> {
    polygon.clear();
    for t in toks {
        let head = t.split(|&b| b == b'/').next().unwrap_or(t);
        let index =
            parse_i64(head).ok_or_else(|| data_err(line, format!("bad face index {}", show(t))))?;
        let resolved = match index {
            0 => return Err(data_err(line, "face index 0 (OBJ counts from 1)")),
            i if i > 0 => Some(i.unsigned_abs() - 1),
            i => nv.checked_sub(i.unsigned_abs()),
        };
        let resolved = match resolved {
            Some(v) if v < MAX_VERTICES => v,
            _ => {
                return Err(Kind::FaceIndexOutOfRange {
                    face,
                    index,
                    vertices: nv,
                })
            }
        };
        if resolved >= nv && forward.is_none_or(|(_, _, r)| resolved > r) {
            *forward = Some((face, index, resolved));
        }
        polygon.push(resolved as u32);
    }
    if polygon.len() < 3 {
        return Err(Kind::FaceTooSmall {
            face,
            len: polygon.len() as u64,
        });
    }
    Ok(())
}
