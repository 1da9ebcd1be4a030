//! Pixel-level tests of `cagegen::render`: image-space enclosure, projected sizes against the
//! documented camera fit, axis conventions, wire visibility, determinism, PNG round trip and
//! degenerate input. Meshes are built here by hand.

mod common;
use common::icosphere;
use std::path::PathBuf;

use cagegen::render::{
    coverage_masks, render, Image, Projection, RenderError, RenderOptions, Role, View,
};
use cagegen::TriMesh;

// ------------------------------------------------------------------------------------------
// Test meshes.

/// Torus around the Z axis: centre-line radius `big`, tube radius `small`, `nu` x `nv` quads
/// split in two, outward.
fn torus(big: f64, small: f64, nu: u32, nv: u32) -> TriMesh {
    let mut m = TriMesh::default();
    for i in 0..nu {
        let u = i as f64 / nu as f64 * std::f64::consts::TAU;
        for j in 0..nv {
            let v = j as f64 / nv as f64 * std::f64::consts::TAU;
            let r = big + small * v.cos();
            m.positions
                .push([r * u.cos(), r * u.sin(), small * v.sin()]);
        }
    }
    let id = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            m.triangles.push([a, b, c]);
            m.triangles.push([a, c, d]);
        }
    }
    m
}

/// Axis-aligned box `[lo, hi]`, 12 outward triangles. The +X face is split along its
/// (y=1,z=0)-(y=0,z=1) diagonal (the wire test relies on that).
fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> TriMesh {
    let corner = |k: u32| {
        [
            if k & 1 != 0 { hi[0] } else { lo[0] },
            if k & 2 != 0 { hi[1] } else { lo[1] },
            if k & 4 != 0 { hi[2] } else { lo[2] },
        ]
    };
    TriMesh {
        positions: (0..8).map(corner).collect(),
        triangles: vec![
            // -X (0,2,4,6) and +X (1,3,5,7)
            [0, 4, 6],
            [0, 6, 2],
            [1, 3, 5],
            [3, 7, 5],
            // -Y and +Y
            [0, 1, 5],
            [0, 5, 4],
            [2, 6, 7],
            [2, 7, 3],
            // -Z and +Z
            [0, 2, 3],
            [0, 3, 1],
            [4, 5, 7],
            [4, 7, 6],
        ],
    }
}

fn unit_cube() -> TriMesh {
    cuboid([0.0; 3], [1.0; 3])
}

fn opts(w: u32, h: u32) -> RenderOptions {
    RenderOptions::default().with_size(w, h)
}

/// Number of mesh pixels the cage's silhouette does not cover, and number of mesh pixels.
fn uncovered(mesh: &TriMesh, cage: &TriMesh, view: View, o: &RenderOptions) -> (usize, usize) {
    let m = coverage_masks(mesh, Some(cage), view, o).expect("masks");
    let inside = m.mesh.iter().filter(|&&b| b).count();
    let out = m
        .mesh
        .iter()
        .zip(&m.cage)
        .filter(|(&a, &c)| a && !c)
        .count();
    (out, inside)
}

/// Covered-pixel bounding box `[x0, x1) x [y0, y1)` and pixel count.
fn bbox_area(mask: &[bool], w: u32) -> ((f64, f64, f64, f64), usize) {
    let (mut x0, mut x1, mut y0, mut y1, mut n) = (u32::MAX, 0, u32::MAX, 0, 0);
    for (k, _) in mask.iter().enumerate().filter(|(_, &b)| b) {
        let (x, y) = (k as u32 % w, k as u32 / w);
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x + 1), y0.min(y), y1.max(y + 1));
        n += 1;
    }
    ((x0 as f64, x1 as f64, y0 as f64, y1 as f64), n)
}

fn perspective() -> Projection {
    Projection::Perspective {
        fov_y_degrees: 40.0,
    }
}

// ------------------------------------------------------------------------------------------
// Image-space enclosure.

/// A level-4 icosphere of radius 1 inside a level-2 icosphere of radius 1.15 (whose faces stay
/// beyond radius 1.13): in every view and both projections each mesh pixel is a cage pixel.
#[test]
fn sphere_inside_bigger_sphere_is_covered_in_every_view() {
    let mesh = icosphere(4, 1.0, [0.0; 3]);
    let cage = icosphere(2, 1.15, [0.0; 3]);
    for projection in [Projection::Orthographic, perspective()] {
        let o = opts(400, 300).with_projection(projection);
        for view in View::ALL {
            let (out, inside) = uncovered(&mesh, &cage, view, &o);
            // The sphere spans at least 120 px across in every view and projection, so a pass
            // cannot come from an empty mask.
            assert!(
                inside > 10_000,
                "{view:?}: mesh covers only {inside} pixels"
            );
            assert_eq!(
                out, 0,
                "{view:?} {projection:?}: {out} mesh pixels outside the cage"
            );
        }
    }
}

/// Torus (1, 0.3) inside a coarse torus (1, 0.45) of 16 x 8 quads, whose surface stays more than
/// 0.39 from the centre circle: covered in every view, including around the hole.
#[test]
fn torus_inside_fattened_torus_is_covered_in_every_view() {
    let mesh = torus(1.0, 0.3, 96, 32);
    let cage = torus(1.0, 0.45, 16, 8);
    for projection in [Projection::Orthographic, perspective()] {
        let o = opts(400, 300).with_projection(projection);
        for view in View::ALL {
            let (out, inside) = uncovered(&mesh, &cage, view, &o);
            assert!(inside > 5_000, "{view:?}: mesh covers only {inside} pixels");
            assert_eq!(
                out, 0,
                "{view:?} {projection:?}: {out} mesh pixels outside the cage"
            );
        }
    }
}

/// The same check fails when the "cage" does not enclose: too small, shifted, or a torus too
/// thin.
#[test]
fn non_enclosing_cages_leave_mesh_pixels_uncovered() {
    let sphere = icosphere(4, 1.0, [0.0; 3]);
    let o = opts(400, 300);
    let small = icosphere(2, 0.97, [0.0; 3]);
    let shifted = icosphere(2, 1.15, [0.4, 0.0, 0.0]);
    for view in View::ALL {
        let (out, _) = uncovered(&sphere, &small, view, &o);
        assert!(
            out > 100,
            "{view:?}: smaller cage left only {out} pixels out"
        );
    }
    // A shift along +X shows in the views where X is on screen.
    for view in [View::Front, View::Top, View::Iso] {
        let (out, _) = uncovered(&sphere, &shifted, view, &o);
        assert!(
            out > 100,
            "{view:?}: shifted cage left only {out} pixels out"
        );
    }
    let (out, _) = uncovered(
        &torus(1.0, 0.3, 96, 32),
        &torus(1.0, 0.25, 16, 8),
        View::Front,
        &o,
    );
    assert!(out > 100, "thin torus left only {out} pixels out");
}

// ------------------------------------------------------------------------------------------
// Projected sizes against the documented fit.

/// Front view of the unit cube: the projected box (1 x 1) is scaled to fill (1 - 2 margin) of
/// the tighter image side and centred, so the square is s = 0.9 * 240 = 216 px on a side around
/// the image centre. Every edge is within one pixel and the area within one pixel per edge.
#[test]
fn unit_cube_front_is_the_expected_square() {
    let o = opts(320, 240);
    let m = coverage_masks(&unit_cube(), None, View::Front, &o).unwrap();
    let s = 240.0 * (1.0 - 2.0 * o.margin);
    let ((x0, x1, y0, y1), n) = bbox_area(&m.mesh, 320);
    let (ex0, ey0) = (160.0 - s / 2.0, 120.0 - s / 2.0);
    for (got, want) in [(x0, ex0), (x1, ex0 + s), (y0, ey0), (y1, ey0 + s)] {
        assert!((got - want).abs() <= 1.0, "edge at {got}, expected {want}");
    }
    let n = n as f64;
    assert!(
        n >= (s - 2.0) * (s - 2.0) && n <= (s + 2.0) * (s + 2.0),
        "area {n}, side {s}"
    );
    // A square has no holes: every pixel of its bounding box is covered.
    assert_eq!(n, (x1 - x0) * (y1 - y0));
}

/// An off-origin 3 x 1 x 1 box seen from the front fills the width: scale = 0.9 * 320 / 3 px
/// per unit, so a 288 x 96 px rectangle centred in the image.
#[test]
fn off_origin_box_front_is_the_expected_rectangle() {
    let o = opts(320, 240);
    let boxy = cuboid([2.0, -1.0, 10.0], [5.0, 0.0, 11.0]);
    let m = coverage_masks(&boxy, None, View::Front, &o).unwrap();
    let k = 320.0 * (1.0 - 2.0 * o.margin) / 3.0;
    let ((x0, x1, y0, y1), n) = bbox_area(&m.mesh, 320);
    let (w, h) = (3.0 * k, k);
    let (ex0, ey0) = (160.0 - w / 2.0, 120.0 - h / 2.0);
    for (got, want) in [(x0, ex0), (x1, ex0 + w), (y0, ey0), (y1, ey0 + h)] {
        assert!((got - want).abs() <= 1.0, "edge at {got}, expected {want}");
    }
    assert_eq!(n as f64, (x1 - x0) * (y1 - y0));
}

/// Iso view of the unit cube: a regular hexagon. Its projected extents are sqrt 2 wide and
/// 4/sqrt 6 high, so the scale is k = min(0.9 W / sqrt 2, 0.9 H / (4/sqrt 6)); the hexagon's
/// area is sqrt 3 k^2 (the cube's shadow along a unit diagonal is |nx|+|ny|+|nz| = sqrt 3).
#[test]
fn unit_cube_iso_is_the_expected_hexagon() {
    for (w, h) in [(320u32, 240u32), (300, 400)] {
        let o = opts(w, h);
        let m = coverage_masks(&unit_cube(), None, View::Iso, &o).unwrap();
        let f = 1.0 - 2.0 * o.margin;
        let (ew, eh) = (2f64.sqrt(), 4.0 / 6f64.sqrt());
        let k = (f * w as f64 / ew).min(f * h as f64 / eh);
        let ((x0, x1, y0, y1), n) = bbox_area(&m.mesh, w);
        let want = 3f64.sqrt() * k * k;
        let rel = (n as f64 - want).abs() / want;
        assert!(
            rel < 0.01,
            "{w}x{h}: area {n}, expected {want:.0} ({:.2}%)",
            rel * 100.0
        );
        assert!(((x1 - x0) - ew * k).abs() <= 2.0, "width {}", x1 - x0);
        assert!(((y1 - y0) - eh * k).abs() <= 2.0, "height {}", y1 - y0);
        assert!(((x0 + x1) / 2.0 - w as f64 / 2.0).abs() <= 1.0);
        assert!(((y0 + y1) / 2.0 - h as f64 / 2.0).abs() <= 1.0);
    }
}

/// The 2x2 layout: front, side, top, iso panels of W/2 x H/2, all at the scale of the tightest
/// one (iso: k = min(0.9 W/2 / sqrt 2, 0.9 H/2 / (4/sqrt 6))), each centred in its panel. The
/// unit cube's front, side and top views are squares of side k there.
#[test]
fn layout_panels_share_one_scale() {
    let (w, h) = (400u32, 300u32);
    let o = opts(w, h).with_all_views();
    let img = render(&unit_cube(), None, &o).unwrap();
    let k = (0.9 * 200.0 / 2f64.sqrt()).min(0.9 * 150.0 / (4.0 / 6f64.sqrt()));
    for (x_off, y_off) in [(0u32, 0u32), (200, 0), (0, 150)] {
        let mut mask = vec![false; 200 * 150];
        for y in 0..150 {
            for x in 0..200 {
                mask[(y * 200 + x) as usize] =
                    img.pixel(x + x_off, y + y_off) != Some(o.background);
            }
        }
        let ((x0, x1, y0, y1), n) = bbox_area(&mask, 200);
        for (got, want) in [
            (x0, 100.0 - k / 2.0),
            (x1, 100.0 + k / 2.0),
            (y0, 75.0 - k / 2.0),
            (y1, 75.0 + k / 2.0),
        ] {
            assert!(
                (got - want).abs() <= 1.0,
                "panel at ({x_off}, {y_off}): edge {got}, expected {want}"
            );
        }
        assert_eq!(n as f64, (x1 - x0) * (y1 - y0));
    }
}

/// Perspective front view of the unit cube shows its front face (the back face hides behind
/// it): a centred square of half-side f * 0.5 / (d - 0.5), where f = (H/2) / tan(fov/2) and the
/// bounding sphere (radius sqrt 3 / 2) at distance d spans the panel less its margins:
/// R/d = sin(atan(0.9 * min(W, H) / 2 / f)).
#[test]
fn unit_cube_perspective_front_is_the_front_face() {
    let (w, h) = (320u32, 240u32);
    let o = opts(w, h).with_projection(perspective());
    let m = coverage_masks(&unit_cube(), None, View::Front, &o).unwrap();
    let f = h as f64 / 2.0 / (20f64.to_radians()).tan();
    let theta = (0.9 * 240.0 / 2.0 / f).atan();
    let d = (3f64.sqrt() / 2.0) / theta.sin();
    let half = f * 0.5 / (d - 0.5);
    let ((x0, x1, y0, y1), _) = bbox_area(&m.mesh, w);
    for (got, want) in [
        (x0, 160.0 - half),
        (x1, 160.0 + half),
        (y0, 120.0 - half),
        (y1, 120.0 + half),
    ] {
        assert!((got - want).abs() <= 1.0, "edge at {got}, expected {want}");
    }
}

/// The documented camera frames: a small marker cube displaced along +X, +Y or +Z inside a big
/// frame box (the "cage", which fixes the camera) lands on the documented side of the image.
#[test]
fn axis_conventions_match_the_documentation() {
    let frame = cuboid([-1.0; 3], [1.0; 3]);
    let marker = |d: [f64; 3]| {
        let c = [0.7 * d[0], 0.7 * d[1], 0.7 * d[2]];
        cuboid(
            [c[0] - 0.1, c[1] - 0.1, c[2] - 0.1],
            [c[0] + 0.1, c[1] + 0.1, c[2] + 0.1],
        )
    };
    // (view, axis, expected screen direction (right, up) of that axis, or None when along the
    // view direction).
    let s2 = std::f64::consts::FRAC_1_SQRT_2;
    let cases: [(View, [f64; 3], (f64, f64)); 12] = [
        (View::Front, [1.0, 0.0, 0.0], (1.0, 0.0)),
        (View::Front, [0.0, 1.0, 0.0], (0.0, 1.0)),
        (View::Front, [0.0, 0.0, 1.0], (0.0, 0.0)),
        (View::Side, [1.0, 0.0, 0.0], (0.0, 0.0)),
        (View::Side, [0.0, 1.0, 0.0], (0.0, 1.0)),
        (View::Side, [0.0, 0.0, 1.0], (-1.0, 0.0)),
        (View::Top, [1.0, 0.0, 0.0], (1.0, 0.0)),
        (View::Top, [0.0, 1.0, 0.0], (0.0, 0.0)),
        (View::Top, [0.0, 0.0, 1.0], (0.0, -1.0)),
        (View::Iso, [1.0, 0.0, 0.0], (s2, -1.0 / 6f64.sqrt())),
        (View::Iso, [0.0, 1.0, 0.0], (0.0, 2.0 / 6f64.sqrt())),
        (View::Iso, [0.0, 0.0, 1.0], (-s2, -1.0 / 6f64.sqrt())),
    ];
    let o = opts(300, 300);
    for (view, axis, (er, eu)) in cases {
        let m = coverage_masks(&marker(axis), Some(&frame), view, &o).unwrap();
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for (k, _) in m.mesh.iter().enumerate().filter(|(_, &b)| b) {
            sx += (k % 300) as f64 + 0.5;
            sy += (k / 300) as f64 + 0.5;
            n += 1.0;
        }
        assert!(n > 0.0, "{view:?} {axis:?}: marker not visible");
        // Offset of the marker's centroid from the image centre, in (right, up) pixels.
        let (dr, du) = (sx / n - 150.0, 150.0 - sy / n);
        // Frame box half-size 1 projects to >= 100 px, so the 0.7 offset is >= 50 px.
        let tol = 3.0;
        let scale = (dr * dr + du * du).sqrt().max(1e-9);
        if er == 0.0 && eu == 0.0 {
            assert!(scale < tol, "{view:?} {axis:?}: moved by ({dr}, {du})");
        } else {
            let len = (er * er + eu * eu).sqrt();
            let cos = (dr * er + du * eu) / (scale * len);
            assert!(
                scale > 30.0 && cos > 0.999,
                "{view:?} {axis:?}: moved by ({dr}, {du})"
            );
        }
    }
}

// ------------------------------------------------------------------------------------------
// The picture itself.

/// Without a cage, the pixels that differ from the background are exactly the mesh's coverage
/// mask (the mesh colour, however lit, is never the background grey).
#[test]
fn shaded_pixels_are_the_mesh_coverage() {
    let mesh = torus(1.0, 0.3, 48, 16);
    for smooth in [false, true] {
        let o = opts(200, 150).with_view(View::Iso).with_smooth(smooth);
        let img = render(&mesh, None, &o).unwrap();
        let m = coverage_masks(&mesh, None, View::Iso, &o).unwrap();
        for (k, &covered) in m.mesh.iter().enumerate() {
            let px = &img.data[3 * k..3 * k + 3];
            assert_eq!(px != o.background, covered, "pixel {k} (smooth {smooth})");
        }
    }
}

/// Two-sided lighting: flipping every triangle (a mesh wound inward) gives the same picture,
/// flat or smooth.
#[test]
fn inward_winding_renders_the_same() {
    let mesh = torus(1.0, 0.3, 48, 16);
    let mut flipped = mesh.clone();
    for t in &mut flipped.triangles {
        t.swap(1, 2);
    }
    for smooth in [false, true] {
        let o = opts(256, 192).with_all_views().with_smooth(smooth);
        let a = render(&mesh, None, &o).unwrap();
        let b = render(&flipped, None, &o).unwrap();
        assert!(a == b, "smooth {smooth}: inward mesh renders differently");
    }
}

/// Pixel centre of world point `p` in the orthographic iso view of the unit cube (fit from the
/// documentation: projected extents sqrt 2 by 4/sqrt 6, box centre at the image centre).
fn iso_pixel(p: [f64; 3], w: u32, h: u32, margin: f64) -> (u32, u32) {
    let k = ((1.0 - 2.0 * margin) * w as f64 / 2f64.sqrt())
        .min((1.0 - 2.0 * margin) * h as f64 / (4.0 / 6f64.sqrt()));
    let q = [p[0] - 0.5, p[1] - 0.5, p[2] - 0.5];
    let r = (q[0] - q[2]) / 2f64.sqrt();
    let u = (-q[0] + 2.0 * q[1] - q[2]) / 6f64.sqrt();
    let x = w as f64 / 2.0 + r * k;
    let y = h as f64 / 2.0 - u * k;
    (x.floor() as u32, y.floor() as u32)
}

/// Iso view of a cube cage with no mesh and no fill. Around a point on a hidden edge (from the
/// far corner (0,0,0)) nothing is drawn with `hidden_wire_alpha = 0`, and with alpha `a` each
/// pixel's departure from the background is `a` times the one at alpha 1, where the wire
/// reaches at least half strength (a 1.5 px wire passes within 0.71 px of some pixel centre of
/// the 3x3 block around the point). Around a point on a visible edge the pixels are the same
/// for every alpha, and reach at least half strength. The hidden point (0.25, 0, 0) lines up
/// with (1, 0.75, 0.75) on the front face x = 1, which is 0.25 from that face's edges and off
/// its diagonal, so no visible wire comes near it.
#[test]
fn hidden_wires_are_faint_or_absent() {
    let cube = unit_cube();
    let empty = TriMesh::default();
    let (w, h) = (320u32, 240u32);
    let base = opts(w, h).with_view(View::Iso).with_cage_alpha(0.0);
    let hidden = iso_pixel([0.25, 0.0, 0.0], w, h, base.margin);
    let visible = iso_pixel([1.0, 1.0, 0.25], w, h, base.margin);
    let bg = base.background.map(|c| c as f64);
    let wire = base.wire_color.map(|c| c as f64);
    let with_alpha = |a: f64| {
        let mut o = base.clone();
        o.hidden_wire_alpha = a;
        render(&empty, Some(&cube), &o).unwrap()
    };
    let (none, half, full) = (with_alpha(0.0), with_alpha(0.5), with_alpha(1.0));
    // Strength of the wire colour in a pixel: 0 = background, 1 = wire colour (red channel,
    // where the two differ most).
    let strength = |img: &Image, x: u32, y: u32| {
        (img.pixel(x, y).unwrap()[0] as f64 - bg[0]) / (wire[0] - bg[0])
    };
    let block = |(cx, cy): (u32, u32), r: u32| {
        (cy - r..=cy + r).flat_map(move |y| (cx - r..=cx + r).map(move |x| (x, y)))
    };
    for (x, y) in block(hidden, 3) {
        assert_eq!(
            none.pixel(x, y).unwrap(),
            base.background,
            "hidden wire drawn at alpha 0"
        );
        let (s_half, s_full) = (strength(&half, x, y), strength(&full, x, y));
        assert!((s_half - 0.5 * s_full).abs() <= 1.0 / (bg[0] - wire[0]) + 1e-9);
    }
    let darkest = |img: &Image, c| {
        block(c, 1)
            .map(|(x, y)| strength(img, x, y))
            .fold(0.0, f64::max)
    };
    assert!(darkest(&full, hidden) >= 0.5);
    for (x, y) in block(visible, 3) {
        assert_eq!(
            none.pixel(x, y),
            full.pixel(x, y),
            "visible wire depends on hidden alpha"
        );
    }
    assert!(darkest(&none, visible) >= 0.5);
}

/// The cage fill is blended over the mesh only where the cage's front layer is in front: with
/// the sphere inside the cage, mesh pixels change when the fill is turned on; the same pixels
/// of a cage that sits inside the mesh (a bad cage) do not change.
#[test]
fn cage_fill_only_where_the_cage_is_in_front() {
    let sphere = icosphere(3, 1.0, [0.0; 3]);
    let outer = icosphere(2, 1.15, [0.0; 3]);
    let inner = icosphere(2, 0.5, [0.0; 3]);
    let o = opts(200, 200).with_view(View::Front).with_wire(false);
    let plain = render(&sphere, None, &o).unwrap();
    let centre = (100, 100);
    let with_outer = render(&sphere, Some(&outer), &o).unwrap();
    assert_ne!(
        with_outer.pixel(centre.0, centre.1),
        plain.pixel(centre.0, centre.1)
    );
    // The inner cage changes the camera fit, so compare against a render with the same fit.
    let plain_inner_fit = render(&sphere, Some(&inner), &o.clone().with_cage_alpha(0.0)).unwrap();
    let with_inner = render(&sphere, Some(&inner), &o).unwrap();
    assert!(
        with_inner == plain_inner_fit,
        "hidden cage fill was blended"
    );
}

// ------------------------------------------------------------------------------------------
// Determinism.

/// Same input, same bytes: twice in a row, and in rayon pools of 1, 2 and 3 threads, for the
/// 2x2 layout with a cage, smooth shading and both projections.
#[test]
fn renders_are_deterministic_across_runs_and_thread_counts() {
    let mesh = icosphere(5, 1.0, [0.0; 3]);
    let cage = torus(0.6, 0.55, 12, 8);
    for projection in [Projection::Orthographic, perspective()] {
        let o = opts(321, 243)
            .with_all_views()
            .with_smooth(true)
            .with_projection(projection);
        let first = render(&mesh, Some(&cage), &o).unwrap();
        assert!(first == render(&mesh, Some(&cage), &o).unwrap());
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let img = pool.install(|| render(&mesh, Some(&cage), &o)).unwrap();
            assert!(img == first, "{threads} threads gave a different picture");
        }
    }
}

// ------------------------------------------------------------------------------------------
// PNG output.

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cagegen-render-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn decode(path: &std::path::Path) -> (u32, u32, png::ColorType, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, info.color_type, buf)
}

/// The PNG decodes to the same pixels; overwriting works; no temporary file stays behind.
#[test]
fn png_round_trip_and_no_leftovers() {
    let dir = scratch_dir("png");
    let img = render(
        &icosphere(3, 1.0, [0.0; 3]),
        Some(&icosphere(1, 1.3, [0.0; 3])),
        &opts(203, 151).with_all_views(),
    )
    .unwrap();
    let path = dir.join("pic.png");
    for _ in 0..2 {
        img.save_png(&path).unwrap();
        let (w, h, color, data) = decode(&path);
        assert_eq!((w, h, color), (203, 151, png::ColorType::Rgb));
        assert!(data == img.data, "decoded pixels differ");
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("pic.png")]);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Saving into a folder that does not exist is an I/O error, creates nothing, and leaves the
/// parent folder as it was.
#[test]
fn png_into_missing_folder_is_an_error_and_writes_nothing() {
    let dir = scratch_dir("missing");
    let img = render(&unit_cube(), None, &opts(32, 24)).unwrap();
    let target = dir.join("no-such-folder").join("pic.png");
    let err = img.save_png(&target).unwrap_err();
    assert!(matches!(err, RenderError::Io { .. }), "{err:?}");
    assert!(!dir.join("no-such-folder").exists());
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A malformed image (wrong buffer length) is refused before any file is touched.
#[test]
fn png_of_malformed_image_is_refused() {
    let dir = scratch_dir("bad");
    let img = Image {
        width: 4,
        height: 4,
        data: vec![0; 47],
    };
    let err = img.save_png(dir.join("x.png")).unwrap_err();
    assert!(
        matches!(err, RenderError::BadImage { len: 47, .. }),
        "{err:?}"
    );
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

// ------------------------------------------------------------------------------------------
// Degenerate and bad input.

fn all_background(img: &Image, bg: [u8; 3]) -> bool {
    img.data.chunks(3).all(|p| p == bg)
}

#[test]
fn empty_scene_is_an_error() {
    let empty = TriMesh::default();
    let err = render(&empty, None, &opts(64, 48)).unwrap_err();
    assert!(matches!(err, RenderError::EmptyScene), "{err:?}");
    let err = render(&empty, Some(&empty), &opts(64, 48)).unwrap_err();
    assert!(matches!(err, RenderError::EmptyScene), "{err:?}");
    // Vertices without triangles are nothing to draw either.
    let points = TriMesh {
        positions: vec![[0.0; 3], [1.0; 3]],
        triangles: vec![],
    };
    assert!(matches!(
        render(&points, None, &opts(64, 48)),
        Err(RenderError::EmptyScene)
    ));
}

/// An empty mesh with a cage draws the cage (and only where the cage mask says).
#[test]
fn empty_mesh_with_cage_draws_the_cage() {
    let empty = TriMesh::default();
    let cage = icosphere(1, 1.0, [0.0; 3]);
    let o = opts(120, 90).with_wire(false);
    let img = render(&empty, Some(&cage), &o).unwrap();
    let m = coverage_masks(&empty, Some(&cage), View::Iso, &o).unwrap();
    assert!(m.mesh.iter().all(|&b| !b));
    for (k, &c) in m.cage.iter().enumerate() {
        assert_eq!(img.data[3 * k..3 * k + 3] != o.background, c, "pixel {k}");
    }
}

/// Degenerate triangles (collinear or repeated corners) and a zero-size mesh (every vertex at
/// one point) draw nothing: a background-only picture, no error, in every view and layout. As
/// a cage they draw no fill either; their edges still draw as wires unless they have zero
/// length, so wires stay on only for the zero-size case.
#[test]
fn degenerate_and_zero_size_meshes_give_blank_pictures() {
    let collinear = TriMesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0],
            [2.0, 2.0, 2.0],
            [0.0, 5.0, 1.0],
        ],
        triangles: vec![[0, 1, 2], [3, 3, 0], [1, 1, 1]],
    };
    let point = TriMesh {
        positions: vec![[3.0, -2.0, 7.0]; 3],
        triangles: vec![[0, 1, 2], [2, 1, 0]],
    };
    for (mesh, wire) in [(&collinear, false), (&point, true)] {
        for projection in [Projection::Orthographic, perspective()] {
            for o in [
                opts(64, 48),
                opts(64, 48).with_all_views().with_smooth(true),
            ] {
                let o = o.with_projection(projection).with_wire(wire);
                let img = render(mesh, None, &o).unwrap();
                assert!(all_background(&img, o.background));
                let img = render(mesh, Some(mesh), &o).unwrap();
                assert!(all_background(&img, o.background));
            }
        }
    }
    // A mesh mixing good and degenerate triangles draws the good ones.
    let mut mixed = unit_cube();
    mixed.triangles.push([0, 0, 1]);
    let a = coverage_masks(&mixed, None, View::Front, &opts(64, 48)).unwrap();
    let b = coverage_masks(&unit_cube(), None, View::Front, &opts(64, 48)).unwrap();
    assert_eq!(a, b);
}

#[test]
fn bad_indices_and_coordinates_are_reported() {
    let mut mesh = unit_cube();
    mesh.triangles[5] = [0, 1, 8];
    match render(&mesh, None, &opts(64, 48)) {
        Err(RenderError::IndexOutOfRange {
            role: Role::Mesh,
            triangle: 5,
            vertex: 8,
            vertex_count: 8,
        }) => {}
        other => panic!("{other:?}"),
    }
    let mut cage = unit_cube();
    cage.positions[3][1] = f64::NAN;
    match render(&unit_cube(), Some(&cage), &opts(64, 48)) {
        Err(RenderError::NonFinite {
            role: Role::Cage,
            vertex: 3,
        }) => {}
        other => panic!("{other:?}"),
    }
    // An unreferenced non-finite vertex is ignored.
    let mut extra = unit_cube();
    extra.positions.push([f64::INFINITY, 0.0, 0.0]);
    let a = render(&extra, None, &opts(64, 48)).unwrap();
    assert!(a == render(&unit_cube(), None, &opts(64, 48)).unwrap());
}

#[test]
fn bad_options_are_reported() {
    let cube = unit_cube();
    let check = |o: RenderOptions| render(&cube, None, &o).unwrap_err();
    assert!(matches!(
        check(opts(0, 10)),
        RenderError::BadSize { width: 0, .. }
    ));
    assert!(matches!(check(opts(10, 9000)), RenderError::BadSize { .. }));
    assert!(matches!(
        check(opts(1, 10).with_all_views()),
        RenderError::BadSize { .. }
    ));
    let mut o = opts(10, 10);
    o.views = vec![View::Front, View::Top];
    assert!(matches!(check(o), RenderError::BadViewCount { count: 2 }));
    let mut o = opts(10, 10);
    o.views.clear();
    assert!(matches!(check(o), RenderError::BadViewCount { count: 0 }));
    let o = opts(10, 10).with_cage_alpha(f64::NAN);
    assert!(matches!(
        check(o),
        RenderError::BadOption { name: "cage_alpha" }
    ));
    let mut o = opts(10, 10);
    o.margin = 0.5;
    assert!(matches!(
        check(o),
        RenderError::BadOption { name: "margin" }
    ));
    let o = opts(10, 10).with_projection(Projection::Perspective { fov_y_degrees: 0.0 });
    assert!(matches!(
        check(o),
        RenderError::BadOption { name: "projection" }
    ));
}

/// Scale and translation of the whole scene do not change the picture (everything is fitted in
/// a normalized frame), down to tiny and up to huge coordinates. Scales are powers of two so the
/// input itself is scaled exactly.
#[test]
fn picture_is_invariant_to_scene_scale_and_offset() {
    let mesh = icosphere(3, 1.0, [0.0; 3]);
    let cage = icosphere(1, 1.3, [0.0; 3]);
    let o = opts(160, 120).with_smooth(true);
    let reference = render(&mesh, Some(&cage), &o).unwrap();
    for (s, t) in [(2f64.powi(-40), 0.0), (2f64.powi(60), 0.0), (1.0, 1024.0)] {
        let map = |m: &TriMesh| TriMesh {
            positions: m
                .positions
                .iter()
                .map(|p| [p[0] * s + t, p[1] * s + t, p[2] * s - t])
                .collect(),
            triangles: m.triangles.clone(),
        };
        let img = render(&map(&mesh), Some(&map(&cage)), &o).unwrap();
        let differing = img
            .data
            .chunks(3)
            .zip(reference.data.chunks(3))
            .filter(|(a, b)| a != b)
            .count();
        // Translation rounds the input; allow a few pixels flipping along edges, none else.
        let allowed = if t == 0.0 { 0 } else { 8 };
        assert!(
            differing <= allowed,
            "scale {s}, offset {t}: {differing} pixels differ"
        );
    }
}
