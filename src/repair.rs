//! Non-manifold repair of the voxel surface (paper section 3.3, figures 5 and 6).
//!
//! In: a tri-value [`Field`] (for edges) and the extracted [`QuadSurface`] (for vertices). Out:
//! the same, changed so that the surface is a closed 2-manifold, and the number of repairs. A
//! non-manifold edge (two solid voxels meeting only along an edge, four quads on it) is fixed by
//! voxel attaching: one of the two outer voxels at the edge becomes solid, so the cage only grows
//! and enclosure holds; the fill is redone, since attaching can close off a pocket. After that
//! the only non-manifold configurations left are two solid (or two outer) voxels meeting at a
//! single corner, fixed by vertex split: one copy of the corner per fan of quads, each copy moved
//! a small distance toward the middle of its own fan so the copies no longer coincide. Every
//! point of a moved fan is within that distance (in the max norm) of a face of an outer voxel,
//! so the surface keeps its distance from the mesh minus the offset.

use crate::extract::QuadSurface;
use crate::voxel::{Field, Voxel};

/// Attaches outer voxels at non-manifold edges until there are none; returns how many voxels
/// were attached.
pub fn attach_nonmanifold_edges(field: &mut Field) -> usize {
    let g = field.grid.clone();
    let strides = [1usize, g.dims[0], g.dims[0] * g.dims[1]];
    let mut total = 0;
    loop {
        let mut attached = 0;
        for idx in 0..g.len() {
            let c = g.coords(idx);
            for a in 0..3 {
                let (b, cc) = ((a + 1) % 3, (a + 2) % 3);
                if c[b] + 1 >= g.dims[b] || c[cc] + 1 >= g.dims[cc] {
                    continue;
                }
                let v = [
                    idx,
                    idx + strides[b],
                    idx + strides[cc],
                    idx + strides[b] + strides[cc],
                ];
                let s = v.map(|x| field.solid(x));
                let pick = if s[0] && s[3] && !s[1] && !s[2] {
                    Some((v[1], v[2]))
                } else if s[1] && s[2] && !s[0] && !s[3] {
                    Some((v[0], v[3]))
                } else {
                    None
                };
                if let Some((x, y)) = pick {
                    // Attach the more enclosed of the two outer voxels: it fills a concavity
                    // rather than growing a bump.
                    let chosen = if solid_neighbours(field, y) > solid_neighbours(field, x) {
                        y
                    } else {
                        x
                    };
                    field.kinds[chosen] = Voxel::Attached;
                    attached += 1;
                }
            }
        }
        if attached == 0 {
            return total;
        }
        total += attached;
        field.flood_fill();
    }
}

fn solid_neighbours(field: &Field, idx: usize) -> usize {
    let g = &field.grid;
    let c = g.coords(idx);
    let strides = [1usize, g.dims[0], g.dims[0] * g.dims[1]];
    let mut n = 0;
    for a in 0..3 {
        if c[a] > 0 && field.solid(idx - strides[a]) {
            n += 1;
        }
        if c[a] + 1 < g.dims[a] && field.solid(idx + strides[a]) {
            n += 1;
        }
    }
    n
}

/// Splits every vertex whose quads form more than one fan, moving each copy by `offset` toward
/// the centre of its fan; returns how many extra vertices were made.
pub fn split_nonmanifold_vertices(s: &mut QuadSurface, offset: f64) -> usize {
    let nv = s.positions.len();
    let mut start = vec![0usize; nv + 1];
    for q in &s.quads {
        for &v in q {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..nv {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut inc = vec![0u32; start[nv]];
    for (f, q) in s.quads.iter().enumerate() {
        for &v in q {
            inc[fill[v as usize]] = f as u32;
            fill[v as usize] += 1;
        }
    }
    let mut made = 0;
    let mut moves: Vec<(u32, glam::DVec3)> = Vec::new();
    for v in 0..nv {
        let faces = &inc[start[v]..start[v + 1]];
        let fan = fans_at(&s.quads, v as u32, faces);
        let nfans = fan.iter().copied().max().map_or(0, |m| m + 1);
        if nfans < 2 {
            continue;
        }
        let p = s.positions[v];
        for f_id in 0..nfans {
            let members: Vec<u32> = faces
                .iter()
                .zip(&fan)
                .filter(|(_, &l)| l == f_id)
                .map(|(&f, _)| f)
                .collect();
            let (mut sum, mut cnt) = (glam::DVec3::ZERO, 0.0);
            for &f in &members {
                for &u in &s.quads[f as usize] {
                    if u != v as u32 {
                        sum += s.positions[u as usize];
                        cnt += 1.0;
                    }
                }
            }
            let dir = (sum / cnt - p).normalize_or_zero();
            let id = if f_id == 0 {
                v as u32
            } else {
                s.positions.push(p);
                made += 1;
                (s.positions.len() - 1) as u32
            };
            for &f in &members {
                for x in s.quads[f as usize].iter_mut() {
                    if *x == v as u32 {
                        *x = id;
                    }
                }
            }
            moves.push((id, p + dir * offset));
        }
    }
    for (id, p) in moves {
        s.positions[id as usize] = p;
    }
    made
}

/// Labels the quads around `v` by fan: quads sharing an edge at `v` get the same label.
fn fans_at(quads: &[[u32; 4]], v: u32, faces: &[u32]) -> Vec<u32> {
    let n = faces.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let mut ends: Vec<(u32, usize)> = Vec::with_capacity(2 * n);
    for (i, &f) in faces.iter().enumerate() {
        let q = quads[f as usize];
        if let Some(k) = q.iter().position(|&x| x == v) {
            ends.push((q[(k + 1) % 4], i));
            ends.push((q[(k + 3) % 4], i));
        }
    }
    ends.sort_unstable();
    for w in ends.windows(2) {
        if w[0].0 == w[1].0 {
            let (a, b) = (root(&mut parent, w[0].1), root(&mut parent, w[1].1));
            parent[a.max(b)] = a.min(b);
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut next = 0;
    let mut out = vec![0u32; n];
    for i in 0..n {
        let r = root(&mut parent, i);
        if label[r] == u32::MAX {
            label[r] = next;
            next += 1;
        }
        out[i] = label[r];
    }
    out
}
