//! The genus a cage must have, and how far a voxel cage is from it.
//!
//! **In:** the mesh's parts (their facts, and one point inside each from the mesh index) and a
//! candidate cage. **Out:** per cage component, its genus against the genus required of the
//! mesh parts it holds ([`ComponentTopology`]), and, for the run report, which of the mesh's
//! tunnels the cage closes and why ([`TunnelReport`]; `crate::tunnels` finds where each is).
//!
//! The paper (Section 3.6) raises the resolution until the cage has the mesh's genus. Two
//! departures (docs/METHOD.md, section 7):
//! - A closed manifold part requires its own genus. An open or non-manifold part (a scan) has
//!   no closed genus: its Euler characteristic counts holes and noise handles, and a fine grid
//!   lets the flood fill in through its holes so that the cage wraps both sides of the sheet.
//!   Such a part requires the genus of the closed voxel solid at the coarse resolution (never
//!   more than its own genus when that is defined), so that a fine cage with extra handles is
//!   seen as wrong and a coarser one is searched.
//! - A tunnel narrower than a stated width is not required: the search stops at the resolution
//!   whose cells open every tunnel that wide ([`opening_width`]).

use crate::geom::winding::WindingIndex;
use crate::mesh::{face_components, facts, MeshFacts, MeshIndex, TriMesh};
use crate::tunnels::LocatedTunnel;
use serde::{Deserialize, Serialize};

/// Where the genus a cage component must have comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum GenusSource {
    /// The mesh parts inside are closed manifolds: their own genus.
    Mesh,
    /// A part inside is open or non-manifold: the closed voxel solid's genus at the coarse
    /// resolution stands for it.
    CoarseSolid,
}

/// Genus of one cage component against the mesh parts it holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct ComponentTopology {
    /// Genus of the cage component.
    pub cage_genus: Option<i64>,
    /// The genus required: the sum over the mesh parts inside it (see `genus_from`), when all
    /// are known.
    pub mesh_genus: Option<i64>,
    /// Where `mesh_genus` comes from.
    pub genus_from: GenusSource,
    /// Mesh parts inside it.
    pub mesh_parts: usize,
    /// Whether the two agree (true when the required genus is unknown).
    pub matches: bool,
}

/// The genus each mesh part requires, in the order of the mesh index's parts.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Required {
    genus: Vec<Option<i64>>,
    from: Vec<GenusSource>,
}

impl Required {
    /// Closed manifold parts require their genus; open and non-manifold ones are unknown until
    /// [`Required::fill_from_coarse_solid`] fills them in.
    pub(crate) fn from_mesh(input: &MeshFacts) -> Required {
        let closed = |p: &crate::mesh::ComponentFacts| {
            p.boundary_edges == 0 && p.nonmanifold_edges == 0 && p.nonmanifold_vertices == 0
        };
        let (genus, from) = input
            .per_component
            .iter()
            .map(|p| match (closed(p), p.genus) {
                (true, Some(g)) => (Some(g), GenusSource::Mesh),
                _ => (None, GenusSource::CoarseSolid),
            })
            .unzip();
        Required { genus, from }
    }

    /// Whether some part waits for the coarse solid's genus.
    pub(crate) fn needs_coarse_solid(&self) -> bool {
        self.genus.iter().any(Option::is_none)
    }

    /// Fills in the open and non-manifold parts from what the coarse voxel cage holds: in each
    /// of its components, what its genus has beyond the closed parts' goes to the first open
    /// part (capped by that part's own genus, when defined), zero to the others.
    pub(crate) fn fill_from_coarse_solid(&mut self, holding: &Holding, input: &MeshFacts) {
        for (c, parts) in holding.held.iter().enumerate() {
            let closed: i64 = parts.iter().filter_map(|&m| self.genus[m]).sum();
            let mut rest = (holding.genus[c].unwrap_or(0) - closed).max(0);
            for &m in parts {
                if self.genus[m].is_none() {
                    let own = input.per_component[m].genus.unwrap_or(i64::MAX);
                    let g = rest.min(own).max(0);
                    self.genus[m] = Some(g);
                    rest -= g;
                }
            }
        }
    }
}

/// Which mesh parts each cage component holds, and the components' genus.
pub(crate) struct Holding {
    genus: Vec<Option<i64>>,
    held: Vec<Vec<usize>>,
}

impl Holding {
    pub(crate) fn new(cage: &TriMesh, index: &MeshIndex) -> Holding {
        let cf = facts(cage);
        let winds: Vec<WindingIndex> = split_components(cage)
            .iter()
            .map(WindingIndex::new)
            .collect();
        let mut held: Vec<Vec<usize>> = vec![Vec::new(); winds.len()];
        for (m, &r) in index.representatives.iter().enumerate() {
            if let Some(c) = winds.iter().position(|w| w.inside(r)) {
                held[c].push(m);
            }
        }
        Holding {
            genus: cf.per_component.iter().map(|p| p.genus).collect(),
            held,
        }
    }
}

/// Each component of `cage` as a mesh of its own vertices only, so the split is linear in
/// the cage size.
fn split_components(cage: &TriMesh) -> Vec<TriMesh> {
    let (ncomp, face_comp) = face_components(cage);
    let mut parts: Vec<TriMesh> = vec![TriMesh::default(); ncomp];
    let mut local = vec![u32::MAX; cage.positions.len()];
    for (t, &c) in cage.triangles.iter().zip(&face_comp) {
        let part = &mut parts[c as usize];
        let tri = t.map(|i| {
            if local[i as usize] == u32::MAX {
                local[i as usize] = part.positions.len() as u32;
                part.positions.push(cage.positions[i as usize]);
            }
            local[i as usize]
        });
        part.triangles.push(tri);
    }
    parts
}

/// Per cage component: its genus, and the summed genus required of the mesh parts inside it.
pub(crate) fn compare_topology(
    cage: &TriMesh,
    index: &MeshIndex,
    required: &Required,
) -> Vec<ComponentTopology> {
    Holding::new(cage, index).compare(required)
}

impl Holding {
    /// Per component: its genus against the summed genus `required` of the parts it holds.
    pub(crate) fn compare(&self, required: &Required) -> Vec<ComponentTopology> {
        self.held
            .iter()
            .zip(&self.genus)
            .map(|(parts, &cage_genus)| {
                let mesh_genus: Option<i64> = parts.iter().map(|&m| required.genus[m]).sum();
                let coarse = parts
                    .iter()
                    .any(|&m| required.from[m] == GenusSource::CoarseSolid);
                let matches = match (cage_genus, mesh_genus) {
                    (Some(a), Some(b)) => a == b,
                    (None, _) => false,
                    (_, None) => true,
                };
                ComponentTopology {
                    cage_genus,
                    mesh_genus,
                    genus_from: if coarse {
                        GenusSource::CoarseSolid
                    } else {
                        GenusSource::Mesh
                    },
                    mesh_parts: parts.len(),
                    matches,
                }
            })
            .collect()
    }
}

/// How far a cage's genus is from the required one, summed over its components.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct Shortfall {
    /// Tunnels of the mesh the cage closes.
    pub(crate) closed: i64,
    /// Handles of the cage the mesh does not have (a sheet wrapped on both sides, parts
    /// joined around a gap).
    pub(crate) extra: i64,
}

impl Shortfall {
    pub(crate) fn of(topology: &[ComponentTopology]) -> Shortfall {
        let mut s = Shortfall::default();
        for c in topology {
            if let (Some(a), Some(b)) = (c.cage_genus, c.mesh_genus) {
                s.closed += (b - a).max(0);
                s.extra += (a - b).max(0);
            }
        }
        s
    }

    /// The total distance from the required genus.
    pub(crate) fn total(self) -> i64 {
        self.closed + self.extra
    }
}

/// The widest tunnel a grid of `voxel`-sized cells can still close, with the surface dilated
/// by `dilation` on both walls: any gap of at least two cells plus both dilations holds a whole
/// free column of cells, whatever the alignment, and that column opens the tunnel.
pub(crate) fn opening_width(voxel: f64, dilation: f64) -> f64 {
    2.0 * voxel + 2.0 * dilation
}

/// Why the search could not go finer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Limit {
    /// Finer cells would open only tunnels narrower than `min_tunnel`: they are not required.
    MinTunnel,
    /// `max_resolution` was reached.
    MaxResolution,
    /// A finer grid would not fit the voxel budget.
    VoxelBudget,
    /// A finer grid's margin is below what the coordinates resolve (a mesh far from the
    /// origin for its size).
    Precision,
    /// Homeomorphic mode is off (the paper's plain voxel cage).
    Plain,
}

/// The mesh's tunnels that one cage component closes.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct ClosedTunnels {
    /// The cage component.
    pub component: usize,
    /// How many (the required genus minus the component's).
    pub count: i64,
    /// Where: the component's bounding box, `[min, max]`.
    pub bounds: [[f64; 3]; 2],
    /// Face pairs of the mesh that cross each other inside `bounds` (the midpoint of their
    /// centroids in it): a tunnel the mesh's own faces shut opens at no resolution, though
    /// crossings elsewhere in the box may have nothing to do with the tunnel. `None` when not
    /// counted: an open or non-manifold mesh, or one of more than 300,000 faces, where the
    /// search costs more than a coarse cage (1.4 s of 2.1 for a closed torus of 1M faces).
    pub crossings: Option<usize>,
}

/// What the cage does with the mesh's tunnels.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct TunnelReport {
    /// The diagonal of the mesh's box in its frame (principal axes), the unit of `min_tunnel`.
    pub diagonal: f64,
    /// Tunnels narrower than this (an absolute length: `min_tunnel` times `diagonal`) are not
    /// required.
    pub required_width: f64,
    /// At the resolution used, every tunnel at least this wide is open: two voxel edges plus
    /// the dilation on both walls.
    pub opened_width: f64,
    /// The finest resolution the search could reach.
    pub ceiling: usize,
    /// Every tunnel at least this wide is open at the ceiling: the tunnels the cage closes
    /// are narrower (or shut by the mesh's own self-intersections).
    pub ceiling_width: f64,
    /// What set the ceiling.
    pub limited_by: Limit,
    /// Cage components that close some of the mesh's tunnels: those tunnels are narrower than
    /// `ceiling_width` (or shut by the mesh's own self-intersections).
    pub closed: Vec<ClosedTunnels>,
    /// The closed tunnels found one by one where the voxel solid bridges two facing walls of
    /// the mesh, with where and how wide (`crate::tunnels`). Their counts add up to at most the
    /// `closed` counts; a tunnel whose bridge is not found is only in `closed`.
    pub located: Vec<LocatedTunnel>,
    /// Handles of the cage that the mesh does not have.
    pub extra_handles: i64,
}

/// The components of `cage` that close some of the mesh's tunnels, with where they are.
pub(crate) fn closed_tunnels(cage: &TriMesh, topology: &[ComponentTopology]) -> Vec<ClosedTunnels> {
    let short: Vec<(usize, i64)> = topology
        .iter()
        .enumerate()
        .filter_map(|(c, t)| match (t.cage_genus, t.mesh_genus) {
            (Some(a), Some(b)) if b > a => Some((c, b - a)),
            _ => None,
        })
        .collect();
    if short.is_empty() {
        return Vec::new();
    }
    let parts = split_components(cage);
    short
        .into_iter()
        .map(|(component, count)| ClosedTunnels {
            component,
            count,
            bounds: bounds_of(&parts[component].positions),
            crossings: None,
        })
        .collect()
}

fn bounds_of(points: &[[f64; 3]]) -> [[f64; 3]; 2] {
    let mut b = [[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]];
    for p in points {
        for k in 0..3 {
            b[0][k] = b[0][k].min(p[k]);
            b[1][k] = b[1][k].max(p[k]);
        }
    }
    b
}
