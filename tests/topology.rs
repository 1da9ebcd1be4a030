//! Topology by default (issue 18): the default cage has the mesh's genus, tunnels narrower
//! than `min_tunnel` are left out and reported, open sheets get one shell. Hard cases built in
//! code: drilled plates, a chain of rings, a sphere with handles, an open sheet.

mod common;
use cagegen::{cage, check, facts, CageOptions, CheckOptions, GenusSource, Limit, TriMesh};

/// The cage's total genus, after checking that it is valid for the mesh.
fn valid_genus(mesh: &TriMesh, c: &cagegen::Cage) -> i64 {
    let r = check(mesh, &c.mesh, &CheckOptions::default());
    assert!(r.valid, "invalid cage: {:?}", r.failures);
    facts(&c.mesh)
        .per_component
        .iter()
        .map(|p| p.genus.expect("manifold cage"))
        .sum()
}

#[test]
fn the_generators_build_what_they_say() {
    let plate = common::drilled_plate(30, 20, 2.0, &common::spread_holes(30, 20, 6));
    let f = facts(&plate);
    assert!(f.watertight && f.manifold && f.oriented, "{f:?}");
    assert_eq!((f.components, f.genus), (1, Some(6)));
    let chain = facts(&common::ring_chain(4, 1.0, 0.15));
    assert!(chain.watertight && chain.oriented);
    assert_eq!(chain.components, 4);
    assert!(chain.per_component.iter().all(|p| p.genus == Some(1)));
    let handles = common::sphere_with_handles(5, 0.4, 0.08);
    assert!(handles.signed_volume() > 0.0, "the parts face outward");
    assert_eq!(facts(&handles).components, 6);
}

#[test]
fn the_default_cage_of_a_drilled_plate_has_a_handle_per_hole() {
    // Holes of 1/30 of the plate's length: well above the default half percent.
    let plate = common::drilled_plate(30, 20, 2.0, &common::spread_holes(30, 20, 6));
    let c = cage(&plate, &CageOptions::default()).unwrap();
    assert_eq!(valid_genus(&plate, &c), 6, "{:?}", c.report.topology);
    assert!(c.report.topology_matches && c.report.tunnels.closed.is_empty());
    assert!(
        c.report.resolution > 16,
        "the default searched: {:?}",
        c.report.resolutions_tried
    );
    // The paper's plain voxel cage, asked for, closes them.
    let plain = cage(&plate, &CageOptions::default().with_homeomorphic(false)).unwrap();
    assert_eq!(plain.report.resolutions_tried, [16]);
    assert!(valid_genus(&plate, &plain) < 6);
    assert_eq!(plain.report.tunnels.limited_by, Limit::Plain);
}

#[test]
fn tunnels_narrower_than_min_tunnel_are_left_closed_and_reported() {
    let plate = common::drilled_plate(30, 20, 2.0, &common::spread_holes(30, 20, 6));
    // One cell is 2.8 % of the diagonal (about 36); asking only for tunnels of 10 % leaves the
    // holes out.
    let opts = CageOptions::default().with_min_tunnel(0.1);
    let c = cage(&plate, &opts).unwrap();
    let g = valid_genus(&plate, &c);
    let t = &c.report.tunnels;
    assert!(g < 6, "genus {g}");
    assert_eq!(t.limited_by, Limit::MinTunnel);
    assert!((t.required_width - 0.1 * t.diagonal).abs() < 1e-12 * t.diagonal);
    let closed: i64 = t.closed.iter().map(|c| c.count).sum();
    assert_eq!(closed, 6 - g, "{t:?}");
    // The holes (one unit wide) are narrower than what the ceiling is sure to open, the ceiling
    // opens every tunnel as wide as asked, and the report says where: the closed component's
    // box holds the plate.
    assert!(
        t.ceiling_width > 1.0 && t.ceiling_width <= t.required_width,
        "{t:?}"
    );
    assert!(t.opened_width >= t.ceiling_width, "{t:?}");
    let b = t.closed[0].bounds;
    assert!(
        b[0][0] <= 0.0 && b[1][0] >= 30.0 && b[0][1] <= 0.0 && b[1][1] >= 20.0,
        "{b:?}"
    );
    // The search stopped at the ceiling the width sets, and returned the coarsest cage that
    // was as near the genus.
    assert!(c.report.resolutions_tried.iter().all(|&n| n <= t.ceiling));
    assert!(!c.report.topology_matches);
}

#[test]
fn a_target_keeps_every_hole_at_an_exact_count() {
    let plate = common::drilled_plate(30, 20, 2.0, &common::spread_holes(30, 20, 6));
    let c = cage(&plate, &CageOptions::default().with_target_vertices(120)).unwrap();
    assert_eq!(c.mesh.positions.len(), 120);
    assert_eq!(valid_genus(&plate, &c), 6);
}

#[test]
fn a_chain_of_rings_keeps_every_ring() {
    let chain = common::ring_chain(4, 1.0, 0.15);
    let c = cage(&chain, &CageOptions::default()).unwrap();
    assert!(c.report.topology_matches, "{:?}", c.report.topology);
    assert_eq!(valid_genus(&chain, &c), 4);
}

#[test]
fn a_sphere_with_handles_keeps_every_handle() {
    let m = common::sphere_with_handles(5, 0.4, 0.08);
    let c = cage(&m, &CageOptions::default()).unwrap();
    assert!(c.report.topology_matches, "{:?}", c.report.topology);
    assert_eq!(valid_genus(&m, &c), 5);
}

/// An open hemisphere: a sheet with one boundary loop.
fn hemisphere() -> TriMesh {
    let s = common::sphere([0.0; 3], 1.0, 24);
    let keep: Vec<[u32; 3]> = s
        .triangles
        .iter()
        .copied()
        .filter(|t| t.iter().all(|&i| s.positions[i as usize][2] > -0.05))
        .collect();
    TriMesh::new(s.positions, keep)
}

#[test]
fn an_open_sheet_gets_one_shell_of_the_coarse_solids_genus() {
    let sheet = hemisphere();
    let f = facts(&sheet);
    assert!(!f.watertight && f.boundary_loops == 1, "{f:?}");
    for opts in [
        CageOptions::default(),
        CageOptions::default().with_target_vertices(100),
    ] {
        let c = cage(&sheet, &opts).unwrap();
        assert_eq!(facts(&c.mesh).components, 1);
        assert_eq!(
            valid_genus(&sheet, &c),
            0,
            "{:?}",
            c.report.resolutions_tried
        );
        assert_eq!(c.report.topology[0].genus_from, GenusSource::CoarseSolid);
        assert!(c.report.topology_matches);
    }
}

#[test]
fn the_damaged_bunny_gets_genus_zero_cages_at_250_vertices() {
    let Some(dir) = common::shared_meshes() else {
        return;
    };
    let mesh = cagegen::io::read_mesh(&dir.join("bunny.ply")).unwrap();
    assert_eq!(
        facts(&mesh).genus,
        None,
        "non-manifold: no genus of its own"
    );
    let c = cage(&mesh, &CageOptions::default().with_target_vertices(250)).unwrap();
    assert_eq!(c.mesh.positions.len(), 250);
    assert_eq!(
        valid_genus(&mesh, &c),
        0,
        "{:?}",
        c.report.resolutions_tried
    );
    assert_eq!(facts(&c.mesh).components, 1);
}

/// Issue 18's part: two dozen through-holes of 1 % of the part's length (genus 24). Its
/// default cage refines the grid of resolution 74 only in slabs across the holes: a uniform
/// grid opened them at resolution 260, with 94,740 cage vertices in 5.5 s (session 13).
#[test]
fn a_part_with_two_dozen_small_holes_gets_all_of_them_by_local_refinement() {
    let plate = common::drilled_plate(100, 60, 5.0, &common::spread_holes(100, 60, 24));
    assert_eq!(facts(&plate).genus, Some(24));
    let c = cage(&plate, &CageOptions::default()).unwrap();
    assert_eq!(
        valid_genus(&plate, &c),
        24,
        "{:?}",
        c.report.resolutions_tried
    );
    assert!(c.report.topology_matches);
    let l = c.report.local_refinement.as_ref().expect("refined locally");
    assert!(
        c.report.resolution < 100 && l.effective_resolution > 260,
        "{l:?}"
    );
    assert!(l.tunnels >= 24, "{l:?}");
    // The voxels grow with the slabs, not with the finest resolution's cube.
    assert!(10 * l.voxels < l.uniform_voxels as usize, "{l:?}");
    assert!(
        c.mesh.positions.len() < 40_000,
        "{}",
        c.mesh.positions.len()
    );
}

/// Issue 18's part at `--target-vertices 1000`: exactly 1000 vertices, genus 24 (from the
/// part's offset, 22 s when written): run with `cargo test --release --test topology --
/// --ignored`.
#[test]
#[ignore]
fn a_part_with_two_dozen_small_holes_keeps_them_at_1000_vertices() {
    let plate = common::drilled_plate(100, 60, 5.0, &common::spread_holes(100, 60, 24));
    let t = cage(&plate, &CageOptions::default().with_target_vertices(1000)).unwrap();
    assert_eq!(t.mesh.positions.len(), 1000);
    assert_eq!(valid_genus(&plate, &t), 24);
    let from_offset = t.report.simplification.as_ref().and_then(|s| s.offset);
    assert!(from_offset.is_some(), "{:?}", t.report.resolutions_tried);
}

/// A tunnel a uniform grid cannot open within its resolution cap: a 1-wide hole through a
/// 400 x 400 x 100 block (0.24 % of the diagonal, asked for with `min_tunnel` 0.1 %) needs cells
/// of under 0.45, about 900 across. The search refines the grid across the hole alone, to an
/// effective resolution above 900, on under a million voxels (a uniform grid of those cells:
/// over 2e8); before, the search stopped at resolution 512 with the hole closed.
#[test]
fn a_tunnel_under_a_quarter_percent_opens_at_an_effective_resolution_over_900() {
    let block = common::holed_block(400.0, 1.0, 100.0);
    assert_eq!(facts(&block).genus, Some(1));
    let opts = CageOptions::default().with_min_tunnel(0.001);
    let c = cage(&block, &opts).unwrap();
    assert_eq!(valid_genus(&block, &c), 1, "{:?}", c.report.tunnels);
    assert!(c.report.topology_matches && c.report.tunnels.closed.is_empty());
    let l = c.report.local_refinement.as_ref().expect("refined locally");
    assert!(l.effective_resolution > 900, "{l:?}");
    assert!(l.voxels < 1_000_000 && l.uniform_voxels > 2e8, "{l:?}");
    // The margin is the finest cells' everywhere (the checker held the cage to it).
    let r = &c.report;
    assert_eq!((r.voxel_size, r.margin_voxels), (l.finest_voxel, 0.05));
    assert!((r.margin - 0.05 * l.finest_voxel).abs() <= 1e-15 * r.margin);
    let e = &r.check.enclosure;
    assert!(e.min_gap >= r.margin && e.margin == r.margin, "{e:?}");
    // The coarse cells elsewhere: the cage is that of a coarse grid.
    assert!(
        c.report.resolution < 100,
        "{:?}",
        c.report.resolutions_tried
    );
    assert!(
        c.report.tunnels.opened_width > 4.0,
        "{:?}",
        c.report.tunnels
    );
    assert!(
        c.mesh.positions.len() < 40_000,
        "{}",
        c.mesh.positions.len()
    );
}

/// A hole too narrow for the finest cells allowed (0.3 wide in a 400-long block; cells of
/// 400/1024 open 0.86): the local refinement gets there and stops the search, which no uniform
/// grid could take further, and the report says why and where (before: the uniform search
/// climbed to its voxel budget, 603, and blamed it, in 10.9 s; now 0.6 s).
#[test]
fn a_hole_narrower_than_the_finest_cells_is_reported_without_a_climb_to_the_budget() {
    let block = common::holed_block(400.0, 0.3, 100.0);
    let c = cage(&block, &CageOptions::default().with_min_tunnel(0.0)).unwrap();
    assert_eq!(valid_genus(&block, &c), 0);
    let t = &c.report.tunnels;
    assert_eq!(
        (t.limited_by, t.ceiling),
        (Limit::MaxResolution, 1024),
        "{t:?}"
    );
    assert!(t.ceiling_width > 0.3 && t.ceiling_width < 1.0, "{t:?}");
    let tried = &c.report.resolutions_tried;
    assert!(tried.iter().all(|&n| n < 100), "{tried:?}");
    let [hole] = &t.located[..] else {
        panic!("{t:?}")
    };
    assert!(
        (hole.width - 0.3).abs() < 1e-9 && hole.count == 1,
        "{hole:?}"
    );
    assert!(
        hole.bounds[0][0] >= 199.8 && hole.bounds[1][0] <= 200.2,
        "{hole:?}"
    );
}

/// A cage simplified from a refined grid keeps the margin of its finest cells but stands
/// about a coarse cell off the mesh elsewhere, and its first reach is a coarse cell's: a
/// 4-wide hole through the block, refined from 96 to 288, at 300 vertices. With the reach of a
/// finest cell, 505,363 collapses were refused for 29,893 done (10.9 s of simplification).
#[test]
fn a_cage_from_a_refined_grid_simplifies_without_a_storm_of_refusals() {
    let block = common::holed_block(400.0, 4.0, 100.0);
    let c = cage(&block, &CageOptions::default().with_target_vertices(300)).unwrap();
    assert_eq!(c.mesh.positions.len(), 300);
    assert_eq!(valid_genus(&block, &c), 1, "{:?}", c.report.tunnels);
    let l = c.report.local_refinement.as_ref().expect("refined locally");
    assert!(l.effective_resolution >= 2 * l.from_resolution, "{l:?}");
    let s = c.report.simplification.as_ref().expect("simplified").stats;
    assert!(s.refused < s.collapses, "{s:?}");
}

/// The 4-wide-hole block turned 30 degrees about z and 20 about x. Its square cross-section
/// gives two equal principal moments, so the frame's axes in that plane were left to rounding
/// and the grid met the hole's walls on the slant: the refinement's slabs never opened it (a
/// cage of genus 0 at resolution 16). The frame now takes the block's own sides, and the hole
/// opens as in the block that is not turned. `min_tunnel` is a fraction of the diagonal of the
/// frame's box, the block's own (574): the world box's (823) made the default's half percent 4.1
/// and left the 4-wide hole out.
#[test]
fn a_turned_block_opens_its_hole_by_local_refinement() {
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let (c2, s2) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
    let block = common::mapped(&common::holed_block(400.0, 4.0, 100.0), |[x, y, z]| {
        let (x, y) = (c * x - s * y, s * x + c * y);
        [x, c2 * y - s2 * z, s2 * y + c2 * z]
    });
    assert_eq!(facts(&block).genus, Some(1));
    let c = cage(&block, &CageOptions::default()).unwrap();
    assert_eq!(valid_genus(&block, &c), 1, "{:?}", c.report.tunnels);
    let sides = (400f64 * 400.0 * 2.0 + 100.0 * 100.0).sqrt();
    let t = &c.report.tunnels;
    assert!((t.diagonal - sides).abs() < 1e-9 * sides, "{t:?}");
    assert!(t.required_width < 4.0, "{t:?}");
    assert!(c.report.topology_matches);
    let l = c.report.local_refinement.as_ref().expect("refined locally");
    assert!(c.report.resolution < 100 && l.tunnels == 1, "{l:?}");
    assert!(
        c.mesh.positions.len() < 40_000,
        "{}",
        c.mesh.positions.len()
    );
}

/// Far from the origin: the 4-wide-hole block moved by 1e12 opens its hole by refinement as at
/// the origin (its finest cells' margin, about 0.07, is above the 0.01 its coordinates resolve,
/// 1e-14 of them). Moved by 2e13, grids up to 88 resolve and finer ones do not: the search ends
/// there, as at a ceiling, with the hole left closed and the precision named as the limit
/// (before, the whole run was refused). Moved by 1e15 not even the first grid's margin resolves,
/// and the run is refused with `TooSmallForPosition`, not a cage that cannot be checked.
#[test]
fn a_refined_grid_far_from_the_origin_keeps_a_margin_it_can_resolve_or_says_why() {
    let moved = |d: f64| {
        common::mapped(&common::holed_block(400.0, 4.0, 100.0), |[x, y, z]| {
            [x + d, y, z]
        })
    };
    let near = moved(1e12);
    let c = cage(&near, &CageOptions::default()).unwrap();
    assert_eq!(valid_genus(&near, &c), 1, "{:?}", c.report.tunnels);
    assert!(c.report.local_refinement.is_some(), "{:?}", c.report);
    let between = moved(2e13);
    let c = cage(&between, &CageOptions::default()).unwrap();
    assert_eq!(valid_genus(&between, &c), 0);
    let t = &c.report.tunnels;
    assert_eq!(t.limited_by, Limit::Precision, "{t:?}");
    assert!(t.ceiling > 16 && t.ceiling < 1024, "{t:?}");
    assert_eq!(t.closed.iter().map(|k| k.count).sum::<i64>(), 1, "{t:?}");
    match cage(&moved(1e15), &CageOptions::default()) {
        Err(cagegen::Error::TooSmallForPosition { margin, magnitude }) => {
            assert!(margin < 1e-14 * magnitude, "{margin} {magnitude}")
        }
        other => panic!("{:?}", other.map(|c| c.report)),
    }
}

/// Past `max_resolution` 1024: a 0.5-wide hole in the same block (0.09 % of the diagonal)
/// needs cells of under 0.23, an effective resolution of about 1800; with `max_resolution`
/// 2048 the refinement gets there.
#[test]
fn a_hole_under_a_tenth_of_a_percent_opens_at_an_effective_resolution_over_1024() {
    let block = common::holed_block(400.0, 0.5, 100.0);
    let opts = CageOptions::default()
        .with_min_tunnel(0.0005)
        .with_max_resolution(2048);
    let c = cage(&block, &opts).unwrap();
    assert_eq!(valid_genus(&block, &c), 1, "{:?}", c.report.tunnels);
    let l = c.report.local_refinement.as_ref().expect("refined locally");
    assert!(
        l.effective_resolution > 1024 && l.effective_resolution <= 2048,
        "{l:?}"
    );
    assert!(l.voxels < 1_000_000, "{l:?}");
}

/// Issue 18's 24-hole part on a grid of 128, where its cells are wider than the holes: the
/// report says where each hole it closes is. Each located tunnel's walls lie in one hole, no
/// hole twice, one unit wide (the holes' width), and nearly all the closed holes are found (21
/// of 22 when this was written). (The search starts there: from a coarser start, the local
/// refinement finds no finer cells allowed and the coarsest cage as near is kept.)
#[test]
fn the_holes_a_capped_search_closes_are_located_one_by_one() {
    let holes = common::spread_holes(100, 60, 24);
    let plate = common::drilled_plate(100, 60, 5.0, &holes);
    let opts = CageOptions::default()
        .with_max_resolution(128)
        .with_resolution(128);
    let c = cage(&plate, &opts).unwrap();
    let t = &c.report.tunnels;
    let closed: i64 = t.closed.iter().map(|c| c.count).sum();
    assert!(closed > 10, "{t:?}");
    let hole_of = |p: [f64; 3]| {
        holes.iter().position(|&(x, y)| {
            let (x, y) = (x as f64, y as f64);
            (x..=x + 1.0).contains(&p[0]) && (y..=y + 1.0).contains(&p[1])
        })
    };
    let mut found: Vec<usize> = t
        .located
        .iter()
        .map(|l| {
            let h = hole_of(l.bounds[0]).expect("walls in a hole");
            assert_eq!(hole_of(l.bounds[1]), Some(h), "{l:?}");
            assert_eq!((l.width, l.count), (1.0, 1), "{l:?}");
            h
        })
        .collect();
    found.sort_unstable();
    found.dedup();
    assert_eq!(found.len(), t.located.len(), "a hole found twice");
    assert!(
        10 * found.len() as i64 >= 9 * closed,
        "{} of {closed} located",
        found.len()
    );
}

/// The tunnels located one by one never add up to more than the cage closes, though taking a
/// group out of the solid may open more (it can cut through parts thinner than a cell: the
/// fertility capped at resolution 20 had one group that opened 5 where the cage closes 1).
#[test]
fn the_located_tunnels_never_outnumber_the_closed_ones() {
    let mut cases = vec![(
        "handles",
        common::sphere_with_handles(5, 0.4, 0.08),
        CageOptions::default().with_max_resolution(16),
    )];
    if let Some(dir) = common::shared_meshes() {
        let fertility = cagegen::io::read_mesh(&dir.join("fertility.off")).unwrap();
        for n in [16, 20] {
            let opts = CageOptions::default().with_max_resolution(n);
            cases.push(("fertility", fertility.clone(), opts));
        }
    }
    for (name, mesh, opts) in cases {
        let c = cage(&mesh, &opts).unwrap();
        let t = &c.report.tunnels;
        let closed: i64 = t.closed.iter().map(|c| c.count).sum();
        let located: i64 = t.located.iter().map(|l| l.count).sum();
        assert!(closed > 0, "{name}: {t:?}");
        assert!(
            located <= closed,
            "{name}: {located} located of {closed}: {t:?}"
        );
        assert!(t.located.iter().all(|l| l.count > 0 && l.width >= 0.0));
    }
}

#[test]
fn max_resolution_caps_the_search_and_the_report_says_so() {
    let plate = common::drilled_plate(30, 20, 2.0, &common::spread_holes(30, 20, 6));
    let c = cage(&plate, &CageOptions::default().with_max_resolution(20)).unwrap();
    let g = valid_genus(&plate, &c);
    let t = &c.report.tunnels;
    assert_eq!(
        (t.limited_by, t.ceiling),
        (Limit::MaxResolution, 20),
        "{t:?}"
    );
    assert!(c.report.resolutions_tried.iter().all(|&n| n <= 20));
    assert!(g < 6);
    assert_eq!(t.closed.iter().map(|c| c.count).sum::<i64>(), 6 - g);
}

/// A tunnel the mesh's own faces shut (issue 18, item 3): a torus whose hole holds a sphere
/// that crosses the tube opens at no resolution, and the report counts the crossing face pairs
/// in the part that closes it. A torus whose hole is merely narrower than the ceiling's cells
/// has none.
#[test]
fn a_tunnel_shut_by_the_meshs_own_faces_is_reported_with_its_crossings() {
    let torus = common::torus(2.0, 0.7, 72, 36);
    let plugged = common::concat(&torus, &common::sphere([0.0; 3], 1.5, 24));
    let f = facts(&plugged);
    assert!(f.watertight && f.manifold && f.oriented, "{f:?}");
    let opts = CageOptions::default().with_max_resolution(48);
    let c = cage(&plugged, &opts).unwrap();
    let t = &c.report.tunnels;
    assert_eq!(t.closed.len(), 1, "{t:?}");
    assert_eq!(t.closed[0].count, 1);
    // The sphere meets the tube's inner side along two circles, 72 faces around each.
    assert!(t.closed[0].crossings >= Some(2 * 72), "{t:?}");
    assert_eq!(valid_genus(&plugged, &c), 0);

    let thick = common::torus(2.0, 1.6, 72, 36);
    let c = cage(&thick, &CageOptions::default().with_max_resolution(8)).unwrap();
    let t = &c.report.tunnels;
    assert_eq!(t.closed.len(), 1, "the hole is narrower than a cell: {t:?}");
    assert_eq!(t.closed[0].crossings, Some(0));
}

/// A sphere with a dozen small handles (tori of radii 0.06 and 0.015 half sunk into a unit
/// sphere: holes about 0.06 across, 1.6 % of the diagonal). Every handle is kept. At
/// resolution 74 eight holes are narrower than a cell and found as such; the other four,
/// closed where both walls' feature voxels meet, are found with twice the reach in the second
/// round (session 13: 50,930 vertices at an effective 221, against 67,122 at uniform 126).
#[test]
fn a_sphere_with_a_dozen_small_handles_keeps_every_one() {
    let m = common::sphere_with_handles(12, 0.06, 0.015);
    let c = cage(&m, &CageOptions::default()).unwrap();
    assert!(c.report.topology_matches, "{:?}", c.report.tunnels);
    assert_eq!(valid_genus(&m, &c), 12);
    let l = c.report.local_refinement.as_ref().expect("refined locally");
    assert!(l.rounds >= 2 && c.report.resolution < 100, "{l:?}");
}
