//! Pictures of a mesh and its cage: a small CPU renderer. In go a dense triangle mesh, an optional
//! cage (any triangle mesh) and [`RenderOptions`]; out comes an RGB8 [`Image`] (and a PNG through
//! [`Image::save_png`]) showing the mesh shaded (Lambert diffuse from a headlight and a key light,
//! plus a Blinn-Phong highlight, Phong 1975, doi:10.1145/360825.360839; flat face normals or
//! area-weighted vertex normals; two-sided, so meshes wound inward look the same), with the
//! cage over it as a see-through fill and an anti-aliased wireframe. The camera looks at the
//! bounding box of the cage and the mesh from one of four fixed directions ([`View`]), or shows
//! all four in a 2x2 layout. Triangles are scan-converted on a fixed-point grid with the top-left
//! fill rule of Direct3D 10 / Pineda's edge functions (Pineda 1988, doi:10.1145/378456.378457), so
//! triangles sharing an edge cover every pixel centre once; the image is split into horizontal
//! strips that rayon renders in parallel, each strip visiting its own triangles in index order,
//! which makes the output independent of the thread count. Wires are coverage-based (distance from
//! the pixel centre to the segment, box-filtered). [`coverage_masks`] exposes which pixels the mesh
//! and the cage's silhouette cover, for image-space enclosure checks.
//!
//! Conventions. World axes are right-handed. Each view is a camera frame (right, up, back), where
//! back points from the scene to the camera: [`View::Front`] sits on +Z looking toward -Z with +X
//! right and +Y up; [`View::Side`] sits on +X looking toward -X with -Z right and +Y up;
//! [`View::Top`] sits on +Y looking down with +X right and -Z up; [`View::Iso`] sits on
//! (1, 1, 1) looking toward the origin with (1, 0, -1)/sqrt 2 right and (-1, 2, -1)/sqrt 6 up.
//! Image rows run top to bottom; pixel (x, y) has its centre at (x + 0.5, y + 0.5).
//!
//! Choices worth knowing. The cage fill shows only the front-most cage layer (no depth peeling),
//! and only where that layer lies in front of the mesh, so mesh parts poking out of the cage show
//! unblended. A wire is drawn at full strength where it is the first thing the eye meets (nothing
//! of the mesh, and no cage face other than one touching the wire, lies in front of it within a
//! pixel of the wire) and at `hidden_wire_alpha` elsewhere (0 hides them). The camera is fitted to
//! the union of the cage's and the mesh's bounding boxes (the cage's box when the cage encloses
//! the mesh), so a cage that fails to enclose still shows the whole mesh. Surfaces take one
//! sample per pixel centre (their silhouettes are not anti-aliased; only wires are). Triangles
//! of zero projected area draw nothing, so degenerate triangles are skipped and a zero-size
//! scene gives a background-only picture; a mesh and cage without any triangle is
//! [`RenderError::EmptyScene`]. Memory is about 30 bytes per pixel, 16 per vertex (40 with smooth
//! shading) and 4 per triangle; a 1.3M-triangle mesh renders at 1024x768 in about 0.1 s on two
//! cores.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::{DVec2, DVec3};
use rayon::prelude::*;
use serde::Deserialize;

use crate::mesh::TriMesh;

/// Largest accepted image width or height in pixels; keeps fixed-point edge functions far from
/// overflow.
pub const MAX_SIZE: u32 = 8192;

/// Sub-pixel steps per pixel of the fixed-point raster grid (vertices snap to 1/256 pixel).
const SUB: i64 = 256;
const HALF: i64 = SUB / 2;
/// Rows per parallel strip.
const STRIP: usize = 16;
/// Triangles per binning chunk.
const CHUNK: usize = 1 << 15;
/// Triangle id meaning "no triangle here".
const NONE: u32 = u32::MAX;

/// A viewing direction. See the module documentation for the exact camera frames. Deserialized
/// from its name in snake case (`"front"`, `"iso"`, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum View {
    /// Camera on +Z looking toward -Z; +X right, +Y up.
    Front,
    /// Camera on +X looking toward -X; -Z right, +Y up.
    Side,
    /// Camera on +Y looking down; +X right, -Z up.
    Top,
    /// Camera on (1, 1, 1) looking toward the origin; world +Y points up on screen.
    Iso,
}

impl View {
    /// The four views in the order of the 2x2 layout: front, side (top row), top, iso (bottom
    /// row).
    pub const ALL: [View; 4] = [View::Front, View::Side, View::Top, View::Iso];

    /// The camera frame `(right, up, back)`: orthonormal, right-handed (`right x up = back`),
    /// `back` pointing from the scene toward the camera.
    pub fn axes(self) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let s2 = std::f64::consts::FRAC_1_SQRT_2;
        let s3 = 1.0 / 3f64.sqrt();
        let s6 = 1.0 / 6f64.sqrt();
        match self {
            View::Front => ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
            View::Side => ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),
            View::Top => ([1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]),
            View::Iso => ([s2, 0.0, -s2], [-s6, 2.0 * s6, -s6], [s3, s3, s3]),
        }
    }
}

/// How 3D points map to the image plane. Deserialized as `"orthographic"` or
/// `{"perspective": {"fov_y_degrees": 40}}`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Projection {
    /// Parallel projection: the projected bounding box of the scene is scaled uniformly to fill
    /// the panel less its margins.
    Orthographic,
    /// Pinhole camera with the given vertical field of view in degrees (in `[1, 170]`), placed so
    /// that the bounding sphere of the scene's box fits the panel less its margins.
    Perspective {
        /// Vertical field of view in degrees.
        fov_y_degrees: f64,
    },
}

/// Options of [`render`] and [`coverage_masks`]. Build them from [`RenderOptions::default`] with
/// the `with_*` methods, or deserialize them (every field is optional there; unknown fields are
/// refused).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct RenderOptions {
    /// Image width in pixels, `1..=MAX_SIZE` (at least 2 for the 2x2 layout). Default value: 1024.
    pub width: u32,
    /// Image height in pixels, `1..=MAX_SIZE` (at least 2 for the 2x2 layout). Default value: 768.
    pub height: u32,
    /// One view for a single picture, or four for a 2x2 layout (order: top-left, top-right,
    /// bottom-left, bottom-right; [`View::ALL`] is the usual choice). In the layout all panels
    /// share one scale, so sizes compare across panels. Default value: `vec![View::Iso]`.
    pub views: Vec<View>,
    /// Projection. Default value: [`Projection::Orthographic`].
    pub projection: Projection,
    /// Smooth shading with area-weighted vertex normals instead of flat face normals. Default
    /// value: `false`.
    pub smooth: bool,
    /// Opacity of the cage fill in `[0, 1]`; 0 draws no fill. Default value: 0.25.
    pub cage_alpha: f64,
    /// Draw the cage's edges. Default value: `true`.
    pub wire: bool,
    /// Wire width in pixels, in `[0.5, 16]`. Default value: 1.5.
    pub wire_width: f64,
    /// Opacity in `[0, 1]` of wire pieces hidden behind the mesh or the cage's front faces; 0
    /// does not draw them. Default value: 0.2.
    pub hidden_wire_alpha: f64,
    /// Empty border on each side of a panel, as a fraction of its width or height, in
    /// `[0, 0.45]`. Default value: 0.05.
    pub margin: f64,
    /// Background colour. Default value: `[245, 245, 245]` (light grey).
    pub background: [u8; 3],
    /// Mesh base colour. Default value: `[180, 190, 205]`.
    pub mesh_color: [u8; 3],
    /// Cage fill colour. Default value: `[235, 125, 35]`.
    pub cage_color: [u8; 3],
    /// Wire colour. Default value: `[80, 35, 10]`.
    pub wire_color: [u8; 3],
}

impl RenderOptions {
    /// The defaults listed on each field.
    pub fn new() -> Self {
        RenderOptions {
            width: 1024,
            height: 768,
            views: vec![View::Iso],
            projection: Projection::Orthographic,
            smooth: false,
            cage_alpha: 0.25,
            wire: true,
            wire_width: 1.5,
            hidden_wire_alpha: 0.2,
            margin: 0.05,
            background: [245, 245, 245],
            mesh_color: [180, 190, 205],
            cage_color: [235, 125, 35],
            wire_color: [80, 35, 10],
        }
    }

    /// Sets the image size.
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// Sets a single view.
    pub fn with_view(mut self, view: View) -> Self {
        self.views = vec![view];
        self
    }

    /// Sets the 2x2 layout of [`View::ALL`].
    pub fn with_all_views(mut self) -> Self {
        self.views = View::ALL.to_vec();
        self
    }

    /// Sets the projection.
    pub fn with_projection(mut self, projection: Projection) -> Self {
        self.projection = projection;
        self
    }

    /// Sets smooth (`true`) or flat shading.
    pub fn with_smooth(mut self, smooth: bool) -> Self {
        self.smooth = smooth;
        self
    }

    /// Sets the cage fill opacity.
    pub fn with_cage_alpha(mut self, alpha: f64) -> Self {
        self.cage_alpha = alpha;
        self
    }

    /// Turns the wireframe on or off.
    pub fn with_wire(mut self, wire: bool) -> Self {
        self.wire = wire;
        self
    }

    fn validate(&self) -> Result<(), RenderError> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || w > MAX_SIZE || h > MAX_SIZE {
            return Err(RenderError::BadSize {
                width: w,
                height: h,
            });
        }
        match self.views.len() {
            1 => {}
            4 if w >= 2 && h >= 2 => {}
            4 => {
                return Err(RenderError::BadSize {
                    width: w,
                    height: h,
                })
            }
            n => return Err(RenderError::BadViewCount { count: n }),
        }
        let in_range = |v: f64, lo: f64, hi: f64| v >= lo && v <= hi;
        let checks = [
            ("cage_alpha", in_range(self.cage_alpha, 0.0, 1.0)),
            ("wire_width", in_range(self.wire_width, 0.5, 16.0)),
            (
                "hidden_wire_alpha",
                in_range(self.hidden_wire_alpha, 0.0, 1.0),
            ),
            ("margin", in_range(self.margin, 0.0, 0.45)),
            (
                "projection",
                match self.projection {
                    Projection::Orthographic => true,
                    Projection::Perspective { fov_y_degrees } => {
                        in_range(fov_y_degrees, 1.0, 170.0)
                    }
                },
            ),
        ];
        for (name, ok) in checks {
            if !ok {
                return Err(RenderError::BadOption { name });
            }
        }
        Ok(())
    }
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self::new()
    }
}

/// Which input a validation error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The dense mesh.
    Mesh,
    /// The cage.
    Cage,
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Role::Mesh => "mesh",
            Role::Cage => "cage",
        })
    }
}

/// Why a picture could not be made or saved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// Image size zero, above [`MAX_SIZE`], or below 2x2 for the 2x2 layout.
    #[error(
        "image size {width}x{height} is not allowed (1..={MAX_SIZE}, at least 2x2 for four views)"
    )]
    BadSize {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// `views` holds neither 1 nor 4 views.
    #[error("{count} views given; give 1 (one picture) or 4 (2x2 layout)")]
    BadViewCount {
        /// Number of views given.
        count: usize,
    },
    /// A numeric option is out of its documented range (or NaN).
    #[error("render option `{name}` is out of range")]
    BadOption {
        /// Field name in [`RenderOptions`].
        name: &'static str,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error("{role} triangle {triangle} refers to vertex {vertex}, but there are {vertex_count} vertices")]
    IndexOutOfRange {
        /// Mesh or cage.
        role: Role,
        /// Triangle index.
        triangle: usize,
        /// The offending vertex index.
        vertex: u32,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// A vertex used by a triangle has a NaN or infinite coordinate.
    #[error("{role} vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// Mesh or cage.
        role: Role,
        /// Vertex index.
        vertex: u32,
    },
    /// More triangles than fit in the 32-bit triangle ids of the depth buffer.
    #[error("{role} has {count} triangles, more than the renderer's limit of 2^32 - 1")]
    TooManyTriangles {
        /// Mesh or cage.
        role: Role,
        /// Number of triangles.
        count: usize,
    },
    /// Neither the mesh nor the cage has a triangle.
    #[error("nothing to draw: neither the mesh nor the cage has a triangle")]
    EmptyScene,
    /// An [`Image`] whose `data` length is not `3 * width * height`.
    #[error("image of {width}x{height} pixels holds {len} bytes instead of 3 per pixel")]
    BadImage {
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Length of `data`.
        len: usize,
    },
    /// The file system refused (missing folder, permissions, full disk, ...).
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("cannot encode PNG {path}: {source}")]
    Png {
        /// Target file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: png::EncodingError,
    },
}

/// An RGB8 picture.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `3 * width * height` bytes: rows from top to bottom, pixels left to right, R, G, B.
    pub data: Vec<u8>,
}

impl Image {
    fn filled(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let n = width as usize * height as usize;
        let mut data = Vec::with_capacity(3 * n);
        for _ in 0..n {
            data.extend_from_slice(&rgb);
        }
        Image {
            width,
            height,
            data,
        }
    }

    /// The colour of pixel (x, y), or `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let k = 3 * (y as usize * self.width as usize + x as usize);
        let p = self.data.get(k..k + 3)?;
        Some([p[0], p[1], p[2]])
    }

    /// Writes the image as an 8-bit RGB PNG through [`crate::io::write_atomic`]: the bytes go to
    /// a temporary file in the target's folder, which is flushed to disk and then renamed over
    /// `path`, so `path` either keeps its old content or gets the whole new picture; on any
    /// failure the temporary file is removed. A missing folder is an error
    /// ([`RenderError::Io`]); no folder is created. Errors name `path`.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<(), RenderError> {
        let path = path.as_ref();
        let expected = 3 * self.width as usize * self.height as usize;
        if self.data.len() != expected || self.width == 0 || self.height == 0 {
            return Err(RenderError::BadImage {
                width: self.width,
                height: self.height,
                len: self.data.len(),
            });
        }
        // The encoder's own error is kept aside: write_atomic carries I/O error kinds only.
        let mut png_error = None;
        let written = crate::io::write_atomic(path, |w| {
            self.write_png(w).map_err(|e| {
                let io = std::io::Error::other("PNG encoding failed");
                png_error = Some(e);
                io
            })
        });
        match (written, png_error) {
            (Ok(()), _) => Ok(()),
            (Err(_), Some(source)) => Err(RenderError::Png {
                path: path.to_path_buf(),
                source,
            }),
            (Err(e), None) => Err(RenderError::Io {
                path: path.to_path_buf(),
                source: match e.kind {
                    crate::io::IoErrorKind::Write { kind } => kind.into(),
                    other => std::io::Error::other(other.to_string()),
                },
            }),
        }
    }

    fn write_png(&self, w: &mut dyn Write) -> Result<(), png::EncodingError> {
        let mut encoder = png::Encoder::new(w, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&self.data)?;
        writer.finish()
    }
}

/// Pixels covered by the mesh and by the cage's silhouette, as seen by [`render`] with the same
/// options and a single view.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CoverageMasks {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// `width * height` flags, row-major from the top: a mesh triangle covers the pixel centre.
    pub mesh: Vec<bool>,
    /// Same for the cage's triangles (all false without a cage).
    pub cage: Vec<bool>,
}

/// Renders `mesh` (and `cage`, if given) with `opts`.
///
/// An empty mesh with a cage draws the cage alone; a mesh and cage with no triangle at all give
/// [`RenderError::EmptyScene`]. Triangles of zero projected area (degenerate ones, or all of them
/// when the scene has zero size) draw nothing, so a zero-size scene gives a background-only
/// image. Unreferenced vertices are ignored (not checked, not part of the bounding box).
pub fn render(
    mesh: &TriMesh,
    cage: Option<&TriMesh>,
    opts: &RenderOptions,
) -> Result<Image, RenderError> {
    opts.validate()?;
    let scene = Scene::new(mesh, cage)?;
    let panels = layout(opts);
    let cams = fit_cameras(&scene.frame, &panels, opts);
    let edges = match (opts.wire, cage) {
        (true, Some(c)) => unique_edges(&c.triangles),
        _ => Vec::new(),
    };
    let vnormals = if opts.smooth {
        Some(vertex_normals(mesh, &scene.frame))
    } else {
        None
    };
    let mut img = Image::filled(opts.width, opts.height, opts.background);
    let stride = opts.width as usize * 3;
    for (panel, cam) in panels.iter().zip(&cams) {
        let ctx = PanelCtx {
            scene: &scene,
            cam: *cam,
            w: panel.w,
            h: panel.h,
            opts,
            vnormals: vnormals.as_deref(),
            edges: &edges,
        };
        let rgb = ctx.render();
        for y in 0..panel.h {
            let dst = (panel.y0 + y) * stride + panel.x0 * 3;
            img.data[dst..dst + panel.w * 3]
                .copy_from_slice(&rgb[y * panel.w * 3..(y + 1) * panel.w * 3]);
        }
    }
    Ok(img)
}

/// Which pixels of a single-view render of size `opts.width x opts.height` (projection and
/// margin from `opts`; `opts.views` is ignored in favour of `view`) the mesh covers and the cage's
/// silhouette covers. Same camera and rasterizer as [`render`]; errors as for [`render`].
pub fn coverage_masks(
    mesh: &TriMesh,
    cage: Option<&TriMesh>,
    view: View,
    opts: &RenderOptions,
) -> Result<CoverageMasks, RenderError> {
    let opts = opts.clone().with_view(view);
    opts.validate()?;
    let scene = Scene::new(mesh, cage)?;
    let panels = layout(&opts);
    let cams = fit_cameras(&scene.frame, &panels, &opts);
    let (w, h) = (panels[0].w, panels[0].h);
    let mesh_sv = project_all(&mesh.positions, &scene.frame, &cams[0]);
    let mesh_r = rasterize(&mesh_sv, &mesh.triangles, w, h);
    let cage_cov = match cage {
        Some(c) => {
            let sv = project_all(&c.positions, &scene.frame, &cams[0]);
            rasterize(&sv, &c.triangles, w, h)
                .id
                .iter()
                .map(|&i| i != NONE)
                .collect()
        }
        None => vec![false; w * h],
    };
    Ok(CoverageMasks {
        width: opts.width,
        height: opts.height,
        mesh: mesh_r.id.iter().map(|&i| i != NONE).collect(),
        cage: cage_cov,
    })
}

// ---------------------------------------------------------------------------------------------
// Scene: validation and the normalizing frame.

/// Maps world points into a frame centred on the scene's box with half-diagonal 1, so that all
/// later arithmetic works on numbers of order one whatever the input's units.
#[derive(Clone, Copy, Debug)]
struct Frame {
    half_center: DVec3,
    scale: f64,
    /// Half-extents of the box in the normalized frame.
    half_ext: DVec3,
}

impl Frame {
    fn from_box(lo: DVec3, hi: DVec3) -> Frame {
        // Halving before subtracting keeps the arithmetic finite for coordinates near f64::MAX.
        let center = lo * 0.5 + hi * 0.5;
        let half = hi * 0.5 - lo * 0.5;
        let m = half.max_element();
        let radius = if m > 0.0 {
            m * (half / m).length()
        } else {
            0.0
        };
        let scale = 1.0 / radius;
        if radius > 0.0 && scale.is_finite() {
            Frame {
                half_center: center * 0.5,
                scale: 2.0 * scale,
                half_ext: half * scale,
            }
        } else {
            Frame {
                half_center: center * 0.5,
                scale: 2.0,
                half_ext: DVec3::ZERO,
            }
        }
    }

    #[inline]
    fn norm(&self, p: [f64; 3]) -> DVec3 {
        (DVec3::from(p) * 0.5 - self.half_center) * self.scale
    }
}

struct Scene<'a> {
    mesh: &'a TriMesh,
    cage: Option<&'a TriMesh>,
    frame: Frame,
}

impl<'a> Scene<'a> {
    fn new(mesh: &'a TriMesh, cage: Option<&'a TriMesh>) -> Result<Scene<'a>, RenderError> {
        let mut bounds = check_mesh(mesh, Role::Mesh)?;
        if let Some(c) = cage {
            if let Some((lo, hi)) = check_mesh(c, Role::Cage)? {
                bounds = Some(match bounds {
                    Some((l, h)) => (l.min(lo), h.max(hi)),
                    None => (lo, hi),
                });
            }
        }
        let (lo, hi) = bounds.ok_or(RenderError::EmptyScene)?;
        Ok(Scene {
            mesh,
            cage,
            frame: Frame::from_box(lo, hi),
        })
    }
}

/// Checks indices and referenced coordinates; returns the box of the referenced vertices (None
/// without triangles). Reports the first bad triangle in index order.
fn check_mesh(m: &TriMesh, role: Role) -> Result<Option<(DVec3, DVec3)>, RenderError> {
    if m.triangles.len() >= NONE as usize {
        return Err(RenderError::TooManyTriangles {
            role,
            count: m.triangles.len(),
        });
    }
    let n = m.positions.len();
    let parts: Vec<Result<Option<(DVec3, DVec3)>, RenderError>> = m
        .triangles
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(ci, chunk)| {
            let mut lo = DVec3::INFINITY;
            let mut hi = DVec3::NEG_INFINITY;
            for (k, t) in chunk.iter().enumerate() {
                for &v in t {
                    let p = m
                        .positions
                        .get(v as usize)
                        .ok_or(RenderError::IndexOutOfRange {
                            role,
                            triangle: ci * CHUNK + k,
                            vertex: v,
                            vertex_count: n,
                        })?;
                    let p = DVec3::from(*p);
                    if !p.is_finite() {
                        return Err(RenderError::NonFinite { role, vertex: v });
                    }
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
            Ok((!chunk.is_empty()).then_some((lo, hi)))
        })
        .collect();
    let mut bounds: Option<(DVec3, DVec3)> = None;
    for part in parts {
        if let Some((lo, hi)) = part? {
            bounds = Some(match bounds {
                Some((l, h)) => (l.min(lo), h.max(hi)),
                None => (lo, hi),
            });
        }
    }
    Ok(bounds)
}

/// Area-weighted vertex normals in the frame's normalized coordinates.
fn vertex_normals(mesh: &TriMesh, frame: &Frame) -> Vec<DVec3> {
    crate::mesh::vertex_normals(
        mesh.positions.len(),
        &mesh.triangles,
        |v| frame.norm(mesh.positions[v as usize]),
        crate::mesh::NormalWeights::Area,
    )
}

/// Undirected edges of a triangle list, each once, sorted; zero-length index pairs dropped.
fn unique_edges(tris: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut keys: Vec<u64> = tris
        .par_iter()
        .flat_map_iter(|t| {
            [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]
                .into_iter()
                .filter(|(a, b)| a != b)
                .map(|(a, b)| ((a.min(b) as u64) << 32) | a.max(b) as u64)
        })
        .collect();
    keys.par_sort_unstable();
    keys.dedup();
    keys.iter().map(|&k| [(k >> 32) as u32, k as u32]).collect()
}

// ---------------------------------------------------------------------------------------------
// Cameras and layout.

#[derive(Clone, Copy, Debug)]
struct Panel {
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
    view: View,
}

fn layout(opts: &RenderOptions) -> Vec<Panel> {
    let (w, h) = (opts.width as usize, opts.height as usize);
    if opts.views.len() == 1 {
        return vec![Panel {
            x0: 0,
            y0: 0,
            w,
            h,
            view: opts.views[0],
        }];
    }
    let (wl, ht) = (w / 2, h / 2);
    opts.views
        .iter()
        .enumerate()
        .map(|(k, &view)| {
            let (col, row) = (k % 2, k / 2);
            Panel {
                x0: col * wl,
                y0: row * ht,
                w: if col == 0 { wl } else { w - wl },
                h: if row == 0 { ht } else { h - ht },
                view,
            }
        })
        .collect()
}

#[derive(Clone, Copy, Debug)]
enum CamKind {
    /// Pixels per normalized unit, and the projected box centre in the view plane.
    Ortho { scale: f64, ox: f64, oy: f64 },
    /// Distance from the scene centre (normalized units) and focal length in pixels.
    Persp { dist: f64, focal: f64 },
}

#[derive(Clone, Copy, Debug)]
struct Camera {
    right: DVec3,
    up: DVec3,
    back: DVec3,
    cx: f64,
    cy: f64,
    kind: CamKind,
}

/// A projected vertex: fixed-point pixel position (1/256 pixel), depth key (smaller is nearer,
/// affine in screen space for both projections) and 1/w for perspective-correct interpolation.
#[derive(Clone, Copy, Debug)]
struct SVert {
    fx: i32,
    fy: i32,
    z: f32,
    inv_w: f32,
}

#[inline]
fn to_fixed(v: f64) -> i32 {
    // Coordinates stay inside the panel by construction; the clamp only guards the i64 edge
    // arithmetic against absurd input. `as` maps NaN to 0.
    (v * SUB as f64)
        .round()
        .clamp(-268_435_456.0, 268_435_456.0) as i32
}

impl Camera {
    fn new(view: View, w: usize, h: usize, kind: CamKind) -> Camera {
        let (r, u, b) = view.axes();
        Camera {
            right: DVec3::from(r),
            up: DVec3::from(u),
            back: DVec3::from(b),
            cx: w as f64 * 0.5,
            cy: h as f64 * 0.5,
            kind,
        }
    }

    /// Screen position (pixels), depth key and 1/w of a normalized point.
    #[inline]
    fn project_f(&self, q: DVec3) -> (f64, f64, f64, f64) {
        let (xe, ye, ze) = (q.dot(self.right), q.dot(self.up), q.dot(self.back));
        match self.kind {
            CamKind::Ortho { scale, ox, oy } => (
                self.cx + (xe - ox) * scale,
                self.cy - (ye - oy) * scale,
                -ze * scale,
                1.0,
            ),
            CamKind::Persp { dist, focal } => {
                let d = dist - ze;
                let k = focal / d;
                (self.cx + xe * k, self.cy - ye * k, -1.0 / d, 1.0 / d)
            }
        }
    }

    #[inline]
    fn project(&self, q: DVec3) -> SVert {
        let (x, y, z, iw) = self.project_f(q);
        SVert {
            fx: to_fixed(x),
            fy: to_fixed(y),
            z: z as f32,
            inv_w: iw as f32,
        }
    }

    /// Unit direction from normalized point `q` toward the eye.
    #[inline]
    fn toward_eye(&self, q: DVec3) -> DVec3 {
        match self.kind {
            CamKind::Ortho { .. } => self.back,
            CamKind::Persp { dist, .. } => (self.back * dist - q).normalize_or(self.back),
        }
    }

    /// Depth-key tolerance for wire visibility: 0.2% of the scene's half-diagonal.
    #[inline]
    fn depth_eps(&self, inv_w: f64) -> f64 {
        match self.kind {
            CamKind::Ortho { scale, .. } => 2e-3 * scale,
            CamKind::Persp { .. } => 2e-3 * inv_w * inv_w,
        }
    }
}

fn fit_cameras(frame: &Frame, panels: &[Panel], opts: &RenderOptions) -> Vec<Camera> {
    let m = opts.margin;
    match opts.projection {
        Projection::Orthographic => {
            let e = frame.half_ext;
            let mut scale = f64::INFINITY;
            let mut centers = Vec::with_capacity(panels.len());
            for p in panels {
                let (r, u, _) = p.view.axes();
                let (right, up) = (DVec3::from(r), DVec3::from(u));
                let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
                for k in 0..8 {
                    let s = |bit: usize| if k & bit != 0 { 1.0 } else { -1.0 };
                    let c = DVec3::new(s(1) * e.x, s(2) * e.y, s(4) * e.z);
                    let (x, y) = (c.dot(right), c.dot(up));
                    (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
                }
                let sx = p.w as f64 * (1.0 - 2.0 * m) / (x1 - x0);
                let sy = p.h as f64 * (1.0 - 2.0 * m) / (y1 - y0);
                scale = scale.min(sx.min(sy));
                centers.push((0.5 * (x0 + x1), 0.5 * (y0 + y1)));
            }
            if !(scale.is_finite() && scale > 0.0) {
                // Zero-size scene: any scale works, nothing has area.
                scale = 1.0;
            }
            panels
                .iter()
                .zip(centers)
                .map(|(p, (ox, oy))| {
                    Camera::new(p.view, p.w, p.h, CamKind::Ortho { scale, ox, oy })
                })
                .collect()
        }
        Projection::Perspective { fov_y_degrees } => {
            let half_fov = fov_y_degrees.to_radians() * 0.5;
            // One distance for all panels keeps their scales equal; the tightest panel decides.
            let mut dist: f64 = 1.0;
            let mut focals = Vec::with_capacity(panels.len());
            for p in panels {
                let focal = p.h as f64 * 0.5 / half_fov.tan();
                let avail = 0.5 * p.w.min(p.h) as f64 * (1.0 - 2.0 * m);
                let theta = (avail / focal).atan();
                // The unit bounding sphere seen from distance d spans asin(1/d).
                dist = dist.max(1.0 / theta.sin().max(1e-9));
                focals.push(focal);
            }
            let dist = dist.max(1.0 + 1e-6);
            panels
                .iter()
                .zip(focals)
                .map(|(p, focal)| Camera::new(p.view, p.w, p.h, CamKind::Persp { dist, focal }))
                .collect()
        }
    }
}

fn project_all(positions: &[[f64; 3]], frame: &Frame, cam: &Camera) -> Vec<SVert> {
    positions
        .par_iter()
        .map(|&p| cam.project(frame.norm(p)))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Rasterization.

/// Per-pixel depth key and front-most triangle id (`NONE` where empty).
struct Raster {
    depth: Vec<f32>,
    id: Vec<u32>,
}

#[inline]
fn floor_div(a: i64, b: i64) -> i64 {
    a.div_euclid(b)
}

#[inline]
fn ceil_div(a: i64, b: i64) -> i64 {
    -(-a).div_euclid(b)
}

/// Range of pixel indices whose centres lie in `[lo, hi]` (fixed point), clipped to `[0, n)`.
#[inline]
fn pixel_span(lo: i64, hi: i64, n: usize) -> (i64, i64) {
    (
        ceil_div(lo - HALF, SUB).max(0),
        floor_div(hi - HALF, SUB).min(n as i64 - 1),
    )
}

#[inline]
fn edge(ax: i64, ay: i64, bx: i64, by: i64, px: i64, py: i64) -> i64 {
    (bx - ax) * (py - ay) - (by - ay) * (px - ax)
}

/// Rows `[j0, j1]` a triangle may cover (empty for zero area or off-screen).
#[inline]
fn tri_rows(v: [SVert; 3], w: usize, h: usize) -> Option<(usize, usize)> {
    let [a, b, c] = v.map(|s| (s.fx as i64, s.fy as i64));
    if edge(a.0, a.1, b.0, b.1, c.0, c.1) == 0 {
        return None;
    }
    let (i0, i1) = pixel_span(a.0.min(b.0).min(c.0), a.0.max(b.0).max(c.0), w);
    let (j0, j1) = pixel_span(a.1.min(b.1).min(c.1), a.1.max(b.1).max(c.1), h);
    (i0 <= i1 && j0 <= j1).then_some((j0 as usize, j1 as usize))
}

/// Calls `emit(x, y, depth)` for every pixel centre in rows `[y_lo, y_hi)` and columns `[0, w)`
/// that the triangle covers under the top-left rule: a centre on an edge belongs to the
/// triangle only if that edge is a top edge (horizontal, interior below) or a left edge.
#[inline]
fn raster_tri<F: FnMut(usize, usize, f32)>(
    v: [SVert; 3],
    w: usize,
    y_lo: usize,
    y_hi: usize,
    mut emit: F,
) {
    let [a, mut b, mut c] = v;
    let mut area = edge(
        a.fx as i64,
        a.fy as i64,
        b.fx as i64,
        b.fy as i64,
        c.fx as i64,
        c.fy as i64,
    );
    if area == 0 {
        return;
    }
    if area < 0 {
        // Make the interior lie on the positive side of every edge function.
        std::mem::swap(&mut b, &mut c);
        area = -area;
    }
    let (ax, ay, bx, by, cx, cy) = (
        a.fx as i64,
        a.fy as i64,
        b.fx as i64,
        b.fy as i64,
        c.fx as i64,
        c.fy as i64,
    );
    let (i0, i1) = pixel_span(ax.min(bx).min(cx), ax.max(bx).max(cx), w);
    let (j0, j1) = pixel_span(ay.min(by).min(cy), ay.max(by).max(cy), y_hi);
    let j0 = j0.max(y_lo as i64);
    if i0 > i1 || j0 > j1 {
        return;
    }
    let sx0 = i0 * SUB + HALF;
    let sy0 = j0 * SUB + HALF;
    // Edge p->q at the first sample, biased by -1 unless top-left so that `>= 0` is the rule,
    // and its steps per pixel in x and y.
    let setup = |px: i64, py: i64, qx: i64, qy: i64| {
        let (dx, dy) = (qx - px, qy - py);
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        let bias = if top_left { 0 } else { -1 };
        (edge(px, py, qx, qy, sx0, sy0) + bias, -dy * SUB, dx * SUB)
    };
    let (mut ra, sxa, sya) = setup(bx, by, cx, cy);
    let (mut rb, sxb, syb) = setup(cx, cy, ax, ay);
    let (mut rc, sxc, syc) = setup(ax, ay, bx, by);
    let inv = 1.0 / area as f64;
    let za = a.z as f64;
    let kb = (b.z as f64 - za) * inv;
    let kc = (c.z as f64 - za) * inv;
    for j in j0..=j1 {
        let (mut ea, mut eb, mut ec) = (ra, rb, rc);
        for i in i0..=i1 {
            if (ea | eb | ec) >= 0 {
                emit(
                    i as usize,
                    j as usize,
                    (za + eb as f64 * kb + ec as f64 * kc) as f32,
                );
            }
            ea += sxa;
            eb += sxb;
            ec += sxc;
        }
        ra += sya;
        rb += syb;
        rc += syc;
    }
}

/// Triangle indices of one chunk, sorted by strip (counting sort): strip `s` owns
/// `items[offsets[s]..offsets[s + 1]]`.
struct Bin {
    offsets: Vec<u32>,
    items: Vec<u32>,
}

fn rasterize(sv: &[SVert], tris: &[[u32; 3]], w: usize, h: usize) -> Raster {
    let n = w * h;
    let mut depth = vec![f32::INFINITY; n];
    let mut id = vec![NONE; n];
    if tris.is_empty() {
        return Raster { depth, id };
    }
    let nstrips = h.div_ceil(STRIP);
    let corners = |t: &[u32; 3]| t.map(|v| sv[v as usize]);
    let bins: Vec<Bin> = tris
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(ci, chunk)| {
            let mut offsets = vec![0u32; nstrips + 1];
            for t in chunk {
                if let Some((j0, j1)) = tri_rows(corners(t), w, h) {
                    for s in j0 / STRIP..=j1 / STRIP {
                        offsets[s + 1] += 1;
                    }
                }
            }
            for s in 0..nstrips {
                offsets[s + 1] += offsets[s];
            }
            let mut cursor = offsets.clone();
            let mut items = vec![0u32; offsets[nstrips] as usize];
            for (k, t) in chunk.iter().enumerate() {
                if let Some((j0, j1)) = tri_rows(corners(t), w, h) {
                    for s in j0 / STRIP..=j1 / STRIP {
                        items[cursor[s] as usize] = (ci * CHUNK + k) as u32;
                        cursor[s] += 1;
                    }
                }
            }
            Bin { offsets, items }
        })
        .collect();
    depth
        .par_chunks_mut(w * STRIP)
        .zip(id.par_chunks_mut(w * STRIP))
        .enumerate()
        .for_each(|(s, (dchunk, ichunk))| {
            let y_lo = s * STRIP;
            let y_hi = (y_lo + STRIP).min(h);
            // Chunks in order, triangles in order within each: the nearer triangle wins and the
            // lower index wins ties, whatever the thread count.
            for bin in &bins {
                let range = bin.offsets[s] as usize..bin.offsets[s + 1] as usize;
                for &t in &bin.items[range] {
                    raster_tri(corners(&tris[t as usize]), w, y_lo, y_hi, |x, y, z| {
                        let k = (y - y_lo) * w + x;
                        if z < dchunk[k] {
                            dchunk[k] = z;
                            ichunk[k] = t;
                        }
                    });
                }
            }
        });
    Raster { depth, id }
}

// ---------------------------------------------------------------------------------------------
// One panel: rasterize, wires, shade and composite.

struct PanelCtx<'a> {
    scene: &'a Scene<'a>,
    cam: Camera,
    w: usize,
    h: usize,
    opts: &'a RenderOptions,
    vnormals: Option<&'a [DVec3]>,
    edges: &'a [[u32; 2]],
}

fn rgb_f(c: [u8; 3]) -> DVec3 {
    DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) / 255.0
}

impl PanelCtx<'_> {
    fn render(&self) -> Vec<u8> {
        let (w, h) = (self.w, self.h);
        let frame = &self.scene.frame;
        let mesh = self.scene.mesh;
        let mesh_sv = project_all(&mesh.positions, frame, &self.cam);
        let mesh_r = rasterize(&mesh_sv, &mesh.triangles, w, h);
        let cage = self.scene.cage.map(|c| {
            let sv = project_all(&c.positions, frame, &self.cam);
            let r = rasterize(&sv, &c.triangles, w, h);
            (c, sv, r)
        });
        let mut vis = Vec::new();
        let mut hid = Vec::new();
        if let Some((c, sv, cr)) = &cage {
            if !self.edges.is_empty() {
                vis = vec![0f32; w * h];
                hid = vec![0f32; w * h];
                self.draw_wires(c, sv, &mesh_r, cr, &mut vis, &mut hid);
            }
        }

        let o = self.opts;
        let bg = rgb_f(o.background);
        let base = rgb_f(o.mesh_color);
        let cage_col = rgb_f(o.cage_color);
        let wire_col = rgb_f(o.wire_color);
        let cam = &self.cam;
        let key = (-0.45 * cam.right + 0.65 * cam.up + 0.6 * cam.back).normalize();
        let half = (key + cam.back).normalize();
        let mut out = vec![0u8; w * h * 3];
        out.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
            for x in 0..w {
                let k = y * w + x;
                let mut col = bg;
                let mid = mesh_r.id[k];
                if mid != NONE {
                    let n = self.mesh_normal(mid, &mesh_sv, x, y);
                    let diffuse =
                        0.15 + 0.55 * n.dot(cam.back).max(0.0) + 0.4 * n.dot(key).max(0.0);
                    let spec = 0.25 * n.dot(half).max(0.0).powi(40);
                    col = base * diffuse + DVec3::splat(spec);
                }
                if let Some((c, _, cr)) = &cage {
                    let cid = cr.id[k];
                    if cid != NONE && o.cage_alpha > 0.0 && cr.depth[k] < mesh_r.depth[k] {
                        let t =
                            c.triangles[cid as usize].map(|v| frame.norm(c.positions[v as usize]));
                        let nf = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
                        let shade = 0.6 + 0.4 * nf.dot(cam.toward_eye(t[0])).abs();
                        col = col.lerp(cage_col * shade, o.cage_alpha);
                    }
                }
                if !vis.is_empty() {
                    col = col.lerp(wire_col, hid[k] as f64 * o.hidden_wire_alpha);
                    col = col.lerp(wire_col, vis[k] as f64);
                }
                let px = &mut row[3 * x..3 * x + 3];
                for (dst, v) in px.iter_mut().zip(col.to_array()) {
                    *dst = (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
                }
            }
        });
        out
    }

    /// Unit shading normal of mesh triangle `t` at pixel (x, y), turned toward the eye.
    fn mesh_normal(&self, t: u32, sv: &[SVert], x: usize, y: usize) -> DVec3 {
        let mesh = self.scene.mesh;
        let tri = mesh.triangles[t as usize];
        let q = tri.map(|v| self.scene.frame.norm(mesh.positions[v as usize]));
        let nf = (q[1] - q[0]).cross(q[2] - q[0]);
        let toward = self.cam.toward_eye(q[0]);
        let sign = if nf.dot(toward) >= 0.0 { 1.0 } else { -1.0 };
        let n = match self.vnormals {
            Some(vn) => {
                let s = tri.map(|v| sv[v as usize]);
                let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5) * SUB as f64;
                let pt = |k: usize| DVec2::new(s[k].fx as f64, s[k].fy as f64);
                let e = |a: DVec2, b: DVec2| (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
                let l = [
                    e(pt(1), pt(2)) * s[0].inv_w as f64,
                    e(pt(2), pt(0)) * s[1].inv_w as f64,
                    e(pt(0), pt(1)) * s[2].inv_w as f64,
                ];
                let sum = l[0] + l[1] + l[2];
                let n = (vn[tri[0] as usize] * l[0]
                    + vn[tri[1] as usize] * l[1]
                    + vn[tri[2] as usize] * l[2])
                    / sum;
                n.try_normalize().unwrap_or(nf.normalize_or_zero())
            }
            None => nf.normalize_or_zero(),
        };
        n * sign
    }

    /// Accumulates wire coverage (max over wires) into `vis` and `hid`.
    fn draw_wires(
        &self,
        cage: &TriMesh,
        sv: &[SVert],
        mesh_r: &Raster,
        cage_r: &Raster,
        vis: &mut [f32],
        hid: &mut [f32],
    ) {
        let hw = 0.5 * self.opts.wire_width;
        let wires = Wires {
            w: self.w,
            h: self.h,
            rad: hw + 0.5,
            cage,
            mesh_r,
            cage_r,
            cam: &self.cam,
        };
        for &[a, b] in self.edges {
            wires.draw(sv, a, b, vis, hid);
        }
    }
}

/// What drawing the cage's wires reads: the panel size, the capsule radius of a wire (half its
/// width plus half a pixel of antialiasing) and the rasters that can hide it.
struct Wires<'a> {
    w: usize,
    h: usize,
    rad: f64,
    cage: &'a TriMesh,
    mesh_r: &'a Raster,
    cage_r: &'a Raster,
    cam: &'a Camera,
}

/// One wire on screen: its end in pixels, its direction and squared length, and its ends'
/// depths and inverse w, to interpolate along it.
struct Segment {
    a: u32,
    b: u32,
    p0: DVec2,
    d: DVec2,
    len2: f64,
    z0: f64,
    z1: f64,
    iw0: f64,
    iw1: f64,
}

impl Wires<'_> {
    /// Covers the pixels of wire (`a`, `b`) (with projected vertices `sv`) into `vis`, or
    /// `hid` where it is hidden.
    fn draw(&self, sv: &[SVert], a: u32, b: u32, vis: &mut [f32], hid: &mut [f32]) {
        let (w, h, rad) = (self.w, self.h, self.rad);
        let (sa, sb) = (sv[a as usize], sv[b as usize]);
        let p0 = DVec2::new(sa.fx as f64, sa.fy as f64) / SUB as f64;
        let p1 = DVec2::new(sb.fx as f64, sb.fy as f64) / SUB as f64;
        let d = p1 - p0;
        let len2 = d.length_squared();
        if len2 < 1e-12 {
            return;
        }
        let seg = Segment {
            a,
            b,
            p0,
            d,
            len2,
            z0: sa.z as f64,
            z1: sb.z as f64,
            iw0: sa.inv_w as f64,
            iw1: sb.inv_w as f64,
        };
        // Walk the major axis; across it, cover the band the capsule can reach.
        let x_major = d.x.abs() >= d.y.abs();
        let (u0, u1, v0, dv) = if x_major {
            (p0.x, p1.x, p0.y, d.y / d.x)
        } else {
            (p0.y, p1.y, p0.x, d.x / d.y)
        };
        let band = rad * (1.0 + (1.0 + dv * dv).sqrt());
        let lo = (u0.min(u1) - rad).floor() as i64;
        let hi = (u0.max(u1) + rad).floor() as i64;
        let limit = if x_major { w } else { h } as i64;
        for m in lo.max(0)..=hi.min(limit - 1) {
            let um = m as f64 + 0.5;
            let vl = v0 + (um - u0) * dv;
            for n in ((vl - band).floor() as i64)..=((vl + band).floor() as i64) {
                if x_major {
                    self.visit(&seg, m, n, vis, hid);
                } else {
                    self.visit(&seg, n, m, vis, hid);
                }
            }
        }
    }

    /// Adds the wire's coverage of pixel (i, j), if on the panel, to `vis` or `hid`.
    fn visit(&self, seg: &Segment, i: i64, j: i64, vis: &mut [f32], hid: &mut [f32]) {
        let (w, h) = (self.w, self.h);
        if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 {
            return;
        }
        let (i, j) = (i as usize, j as usize);
        let (p0, d) = (seg.p0, seg.d);
        let c = DVec2::new(i as f64 + 0.5, j as f64 + 0.5);
        let t = ((c - p0).dot(d) / seg.len2).clamp(0.0, 1.0);
        let q = p0 + d * t;
        let cov = (self.rad - c.distance(q)).clamp(0.0, 1.0) as f32;
        if cov <= 0.0 {
            return;
        }
        let zw = seg.z0 + (seg.z1 - seg.z0) * t;
        let eps = self.cam.depth_eps(seg.iw0 + (seg.iw1 - seg.iw0) * t);
        // Judge visibility on the wire itself, leniently over the 3x3 pixels around it,
        // so depth discontinuities next to the wire (silhouettes) do not hide it.
        let (qi, qj) = (
            (q.x.floor() as i64).clamp(0, w as i64 - 1),
            (q.y.floor() as i64).clamp(0, h as i64 - 1),
        );
        let mut seen = false;
        'outer: for nj in (qj - 1).max(0)..=(qj + 1).min(h as i64 - 1) {
            for ni in (qi - 1).max(0)..=(qi + 1).min(w as i64 - 1) {
                if self.through(ni as usize, nj as usize, zw, eps, seg.a, seg.b) {
                    seen = true;
                    break 'outer;
                }
            }
        }
        let k = j * w + i;
        let buf = if seen { &mut vis[k] } else { &mut hid[k] };
        *buf = buf.max(cov);
    }

    /// Is wire (a, b) at depth `zw` the first thing seen at pixel (i, j)?
    fn through(&self, i: usize, j: usize, zw: f64, eps: f64, a: u32, b: u32) -> bool {
        let k = j * self.w + i;
        if (self.mesh_r.depth[k] as f64) < zw - eps {
            return false;
        }
        let cid = self.cage_r.id[k];
        if cid == NONE || (self.cage_r.depth[k] as f64) >= zw - eps {
            return true;
        }
        // The face under the wire itself is always at the wire's depth, whatever its slope.
        self.cage.triangles[cid as usize]
            .iter()
            .any(|&v| v == a || v == b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_deserialize_over_the_defaults_and_refuse_unknown_fields() {
        let all = r#"{"views": ["front", "side", "top", "iso"]}"#;
        let o: RenderOptions = serde_json::from_str(all).unwrap();
        assert_eq!(o, RenderOptions::default().with_all_views());
        let perspective = r#"{"projection": {"perspective": {"fov_y_degrees": 40.0}}}"#;
        let o: RenderOptions = serde_json::from_str(perspective).unwrap();
        let fov_40 = Projection::Perspective {
            fov_y_degrees: 40.0,
        };
        assert_eq!(o, RenderOptions::default().with_projection(fov_40));
        let e = serde_json::from_str::<RenderOptions>(r#"{"view": "top"}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `view`"), "{e}");
    }

    fn sv(x: f64, y: f64) -> SVert {
        SVert {
            fx: to_fixed(x),
            fy: to_fixed(y),
            z: 0.0,
            inv_w: 1.0,
        }
    }

    /// A fan and a strip of triangles tiling a polygon, with vertices off the pixel grid and
    /// some exactly on pixel centres: every pixel centre inside is hit exactly once (no gaps, no
    /// double hits along shared edges), and the hit count matches a direct point-in-polygon
    /// count with the half-open rule.
    #[test]
    fn shared_edges_cover_each_pixel_once() {
        let (w, h) = (64usize, 48usize);
        let pts = [
            (3.5, 2.5),
            (40.25, 4.5),
            (60.5, 20.0),
            (50.1, 45.5),
            (20.5, 40.5),
            (2.7, 30.3),
        ];
        let centre = (30.5, 22.5);
        let mut counts = vec![0u32; w * h];
        for k in 0..pts.len() {
            let (a, b) = (pts[k], pts[(k + 1) % pts.len()]);
            let tri = [sv(centre.0, centre.1), sv(a.0, a.1), sv(b.0, b.1)];
            raster_tri(tri, w, 0, h, |x, y, _| counts[y * w + x] += 1);
        }
        assert!(counts.iter().all(|&c| c <= 1), "a pixel was covered twice");
        let covered = counts.iter().filter(|&&c| c == 1).count();
        // Independent reference: a pixel centre strictly inside the convex polygon is covered.
        let mut strictly_inside = 0;
        for y in 0..h {
            for x in 0..w {
                let p = (x as f64 + 0.5, y as f64 + 0.5);
                let inside = (0..pts.len()).all(|k| {
                    let (a, b) = (pts[k], pts[(k + 1) % pts.len()]);
                    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0) > 0.0
                });
                if inside {
                    strictly_inside += 1;
                    assert_eq!(counts[y * w + x], 1, "gap at ({x}, {y})");
                }
            }
        }
        assert!(covered >= strictly_inside && covered <= strictly_inside + 2 * (w + h));
    }

    /// Two triangles sharing the diagonal of a square whose corners are pixel centres: centres on
    /// the left and top sides are in, those on the right and bottom sides are out.
    #[test]
    fn top_left_rule_on_a_square() {
        let (w, h) = (16usize, 16usize);
        let (a, b, c, d) = (sv(2.5, 3.5), sv(10.5, 3.5), sv(10.5, 9.5), sv(2.5, 9.5));
        let mut counts = vec![0u32; w * h];
        raster_tri([a, b, c], w, 0, h, |x, y, _| counts[y * w + x] += 1);
        raster_tri([a, c, d], w, 0, h, |x, y, _| counts[y * w + x] += 1);
        for y in 0..h {
            for x in 0..w {
                let want = (2..10).contains(&x) && (3..9).contains(&y);
                assert_eq!(counts[y * w + x], want as u32, "pixel ({x}, {y})");
            }
        }
    }
}
