//! OFF reading (Geomview's Object File Format, with the `ST`, `C` and `N` prefixes). In: the
//! file's bytes. Out: a [`PolyMesh`] of the announced vertices and faces, in file order, each
//! face's arity kept; per-vertex extras (normals, colours, texture coordinates) and face colours
//! are ignored. Binary and 4D/n-D OFF are refused as unsupported.

use std::io::BufRead;

use super::text::{parse_i64, parse_point, parse_u64, show, tokens, Lines, MIN_LINE_BYTES};
use super::{
    absurd, add_face, capped, check_finite, data_err, header_err, truncated, Kind, MAX_VERTICES,
};
use crate::mesh::PolyMesh;

pub(super) fn read_off<R: BufRead>(r: R, len: u64) -> Result<PolyMesh, Kind> {
    let mut lines = Lines::new(r);
    let (nv, nf) = read_header(&mut lines)?;
    // Each vertex and face takes a line (the last may lack its newline), so a header announcing
    // more than fits is rejected before anything is reserved.
    let left = len.saturating_sub(lines.consumed);
    let vertex_bytes = u128::from(nv) * u128::from(MIN_LINE_BYTES);
    let face_bytes = u128::from(nf) * u128::from(MIN_LINE_BYTES);
    if vertex_bytes > u128::from(left) + 1 {
        return Err(absurd("vertices", nv, len));
    }
    if (vertex_bytes + face_bytes).saturating_sub(1) > u128::from(left) {
        return Err(absurd("faces", nf, len));
    }
    let positions = read_vertices(&mut lines, nv, capped(nv, left, MIN_LINE_BYTES))?;
    let faces = capped(nf, left, MIN_LINE_BYTES);
    let mut mesh = PolyMesh::with_capacity(positions, faces, faces.saturating_mul(3));
    read_faces(&mut lines, nf, &mut mesh)?;
    Ok(mesh)
}

/// The keyword and the vertex and face counts (on the keyword's line or the next one).
fn read_header<R: BufRead>(lines: &mut Lines<R>) -> Result<(u64, u64), Kind> {
    let (line, text) = lines
        .next_content()?
        .ok_or_else(|| header_err(None, "no OFF keyword"))?;
    let mut toks = tokens(text);
    let keyword = toks.next().unwrap_or_default();
    check_keyword(keyword, line)?;
    let counts: Vec<&[u8]> = toks.collect();
    if counts
        .first()
        .is_some_and(|t| t.eq_ignore_ascii_case(b"BINARY"))
    {
        return Err(Kind::Unsupported {
            feature: "binary OFF".into(),
        });
    }
    let (nv, nf) = if counts.is_empty() {
        let (line, text) = lines
            .next_content()?
            .ok_or_else(|| header_err(None, "no vertex and face counts"))?;
        let counts: Vec<&[u8]> = tokens(text).collect();
        parse_counts(&counts, line)?
    } else {
        parse_counts(&counts, line)?
    };
    if nv > MAX_VERTICES {
        return Err(Kind::TooManyVertices { count: nv });
    }
    Ok((nv, nf))
}

fn read_vertices<R: BufRead>(
    lines: &mut Lines<R>,
    nv: u64,
    capacity: usize,
) -> Result<Vec<[f64; 3]>, Kind> {
    let mut positions = Vec::with_capacity(capacity);
    for i in 0..nv {
        let (line, text) = lines
            .next_content()?
            .ok_or_else(|| truncated("vertices", i, nv))?;
        let p = parse_point(&mut tokens(text), line)?;
        check_finite(&p, positions.len())?;
        positions.push(p);
    }
    Ok(positions)
}

fn read_faces<R: BufRead>(lines: &mut Lines<R>, nf: u64, mesh: &mut PolyMesh) -> Result<(), Kind> {
    let nv = mesh.positions.len() as u64;
    let mut polygon: Vec<u32> = Vec::with_capacity(8);
    for face in 0..nf {
        let (line, text) = lines
            .next_content()?
            .ok_or_else(|| truncated("faces", face, nf))?;
        let mut toks = tokens(text);
        let first = toks.next().unwrap_or_default();
        let n = parse_u64(first)
            .ok_or_else(|| data_err(line, format!("bad face size {}", show(first))))?;
        if n < 3 {
            return Err(Kind::FaceTooSmall { face, len: n });
        }
        polygon.clear();
        // Tokens past the n indices (face colours) are ignored.
        for k in 0..n {
            let t = toks.next().ok_or_else(|| {
                data_err(line, format!("face announces {n} vertices but lists {k}"))
            })?;
            let index =
                parse_i64(t).ok_or_else(|| data_err(line, format!("bad index {}", show(t))))?;
            match u64::try_from(index) {
                Ok(v) if v < nv => polygon.push(v as u32),
                _ => {
                    return Err(Kind::FaceIndexOutOfRange {
                        face,
                        index,
                        vertices: nv,
                    });
                }
            }
        }
        add_face(mesh, &polygon)?;
    }
    Ok(())
}

/// Accepts `[ST][C][N]OFF`; the 4D and n-D variants are valid OFF but not surfaces in 3D.
fn check_keyword(keyword: &[u8], line: u64) -> Result<(), Kind> {
    let Some(prefix) = keyword.strip_suffix(b"OFF") else {
        return Err(header_err(
            Some(line),
            format!("expected OFF, COFF or NOFF, found {}", show(keyword)),
        ));
    };
    if prefix.contains(&b'4') || prefix.contains(&b'n') {
        return Err(Kind::Unsupported {
            feature: format!("{} (only 3D OFF is read)", show(keyword)),
        });
    }
    let rest = prefix.strip_prefix(b"ST").unwrap_or(prefix);
    let rest = rest.strip_prefix(b"C").unwrap_or(rest);
    let rest = rest.strip_prefix(b"N").unwrap_or(rest);
    if rest.is_empty() {
        Ok(())
    } else {
        Err(header_err(
            Some(line),
            format!("unknown OFF keyword {}", show(keyword)),
        ))
    }
}

fn parse_counts(counts: &[&[u8]], line: u64) -> Result<(u64, u64), Kind> {
    let get = |k: usize, what: &str| {
        let t = counts
            .get(k)
            .ok_or_else(|| header_err(Some(line), format!("missing {what} count")))?;
        parse_u64(t).ok_or_else(|| header_err(Some(line), format!("bad {what} count {}", show(t))))
    };
    Ok((get(0, "vertex")?, get(1, "face")?))
}
