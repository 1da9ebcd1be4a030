//! A bounding-volume hierarchy over axis-aligned boxes, built once and queried many times.
//!
//! The tree is a perfect binary tree stored in heap order over leaves of a few items (triangles
//! or points), so it needs no child pointers and its boxes can be refitted level by level in
//! parallel when positions change (the smoothing moves cage vertices every iteration). Each
//! node's items are split between its children at the median of their box centres along the
//! longest axis of their spread (a balanced kd split). An earlier build sorted the items along
//! a Morton curve and cut that order into equal runs: a run across one of the curve's jumps
//! holds two far-apart clusters in one box, and the point, clearance and overlap searches of a
//! 250-vertex cage were a fifth to a quarter slower on it (BENCHMARKS.md, session 16). The node
//! boxes are exact unions of the item boxes, so a query that prunes by box is conservative
//! whatever the rounding.

use glam::DVec3;
use rayon::prelude::*;

/// An axis-aligned box. An empty box has `min > max` on every axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Aabb {
    /// The box that contains nothing; the identity of [`Aabb::union`].
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    /// The smallest box holding all `points`.
    pub fn of_points(points: &[DVec3]) -> Aabb {
        points.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p))
    }

    /// This box grown to hold `p`.
    #[inline]
    pub fn grow(self, p: DVec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// The smallest box holding both.
    #[inline]
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// This box dilated by `d` on every side.
    #[inline]
    pub fn dilate(self, d: f64) -> Aabb {
        Aabb {
            min: self.min - DVec3::splat(d),
            max: self.max + DVec3::splat(d),
        }
    }

    /// Whether the two closed boxes share a point.
    #[inline]
    pub fn overlaps(&self, o: &Aabb) -> bool {
        self.min.x <= o.max.x
            && o.min.x <= self.max.x
            && self.min.y <= o.max.y
            && o.min.y <= self.max.y
            && self.min.z <= o.max.z
            && o.min.z <= self.max.z
    }

    /// Whether the closed box holds `p`.
    #[inline]
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Squared Euclidean distance from `p` to the box (zero inside).
    #[inline]
    pub fn distance_squared(&self, p: DVec3) -> f64 {
        let d = (self.min - p).max(p - self.max).max(DVec3::ZERO);
        d.length_squared()
    }

    /// Center of the box.
    #[inline]
    pub fn center(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }

    /// Whether the box holds anything.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }
}

/// Items per leaf, at most; leaves hold between `LEAF / 2` and `LEAF` items.
const LEAF: usize = 4;

/// The hierarchy. Node `k` has children `2k + 1` and `2k + 2`; the last `leaves` nodes are
/// leaves, and leaf `s` holds the items `order[start(s)..start(s + 1)]`.
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    boxes: Vec<Aabb>,
    order: Vec<u32>,
    leaves: usize,
}

impl Bvh {
    /// Builds the hierarchy over the given item boxes (item `i` is `item_boxes[i]`).
    pub fn build(item_boxes: &[Aabb]) -> Bvh {
        let n = item_boxes.len();
        if n == 0 {
            return Bvh::default();
        }
        let mut items: Vec<(DVec3, u32)> = item_boxes
            .par_iter()
            .enumerate()
            .map(|(i, b)| (b.center(), i as u32))
            .collect();
        let leaves = n.div_ceil(LEAF).next_power_of_two();
        split_at_medians(&mut items, 0, leaves, n, leaves);
        let order: Vec<u32> = items.into_iter().map(|(_, i)| i).collect();
        let mut bvh = Bvh {
            boxes: vec![Aabb::EMPTY; 2 * leaves - 1],
            order,
            leaves,
        };
        bvh.refit(item_boxes);
        bvh
    }

    /// Recomputes every node box from new item boxes (same items, moved).
    pub fn refit(&mut self, item_boxes: &[Aabb]) {
        if self.leaves == 0 {
            return;
        }
        let first_leaf = self.leaves - 1;
        let n = self.order.len();
        let leaves = self.leaves;
        let order = &self.order;
        self.boxes[first_leaf..]
            .par_iter_mut()
            .enumerate()
            .for_each(|(s, b)| {
                let (lo, hi) = (s * n / leaves, (s + 1) * n / leaves);
                *b = order[lo..hi]
                    .iter()
                    .fold(Aabb::EMPTY, |acc, &i| acc.union(item_boxes[i as usize]));
            });
        // Level by level from the leaves up: each level reads only the one below it.
        let mut level_start = first_leaf;
        while level_start > 0 {
            let parent_start = (level_start - 1) / 2;
            let (upper, lower) = self.boxes.split_at_mut(level_start);
            let parents = &mut upper[parent_start..];
            parents.par_iter_mut().enumerate().for_each(|(j, b)| {
                *b = lower[2 * j].union(lower[2 * j + 1]);
            });
            level_start = parent_start;
        }
    }

    /// Renumbers the items in leaf order: afterwards item `k` is what was item `perm[k]`, so
    /// items that share a leaf are neighbours in memory. Returns `perm`; the caller reorders its
    /// item data the same way.
    pub fn renumber_in_leaf_order(&mut self) -> Vec<u32> {
        let perm = std::mem::take(&mut self.order);
        self.order = (0..perm.len() as u32).collect();
        perm
    }

    /// The leaf slot of every item, for [`Bvh::update_item`].
    pub fn leaf_slots(&self) -> Vec<u32> {
        let n = self.order.len();
        let mut slot = vec![0u32; n];
        for s in 0..self.leaves {
            for &i in &self.order[s * n / self.leaves..(s + 1) * n / self.leaves] {
                slot[i as usize] = s as u32;
            }
        }
        slot
    }

    /// Refits the boxes above one item after it moved (or died: give it an empty box), in time
    /// logarithmic in the number of items. `slots` comes from [`Bvh::leaf_slots`].
    pub fn update_item(&mut self, item: u32, slots: &[u32], item_boxes: &[Aabb]) {
        if self.leaves == 0 {
            return;
        }
        let s = slots[item as usize] as usize;
        let mut k = s + self.leaves - 1;
        self.boxes[k] = self
            .leaf_items(k)
            .iter()
            .fold(Aabb::EMPTY, |a, &i| a.union(item_boxes[i as usize]));
        while k > 0 {
            k = (k - 1) / 2;
            self.boxes[k] = self.boxes[2 * k + 1].union(self.boxes[2 * k + 2]);
        }
    }

    /// Number of items.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether there are no items.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// The box of everything.
    pub fn root_box(&self) -> Aabb {
        self.boxes.first().copied().unwrap_or(Aabb::EMPTY)
    }

    /// The box of node `k`.
    #[inline]
    pub fn node_box(&self, k: usize) -> &Aabb {
        &self.boxes[k]
    }

    /// Whether node `k` is a leaf.
    #[inline]
    pub fn is_leaf(&self, k: usize) -> bool {
        k + 1 >= self.leaves
    }

    /// The items of leaf node `k`.
    #[inline]
    pub fn leaf_items(&self, k: usize) -> &[u32] {
        let s = k + 1 - self.leaves;
        let n = self.order.len();
        &self.order[s * n / self.leaves..(s + 1) * n / self.leaves]
    }

    /// The items under node `k` (every leaf of its subtree: a perfect binary tree in heap
    /// order puts them side by side).
    pub fn node_items(&self, k: usize) -> &[u32] {
        let level = (k + 1).ilog2();
        let span = self.leaves >> level;
        let first = (k + 1 - (1 << level)) * span;
        let n = self.order.len();
        &self.order[first * n / self.leaves..(first + span) * n / self.leaves]
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.boxes.len()
    }

    /// Visits the items of every leaf whose box passes `enter`, descending only into nodes whose
    /// box passes it. `item` returns `false` to stop the whole traversal; the function then
    /// returns `false`.
    pub fn visit(
        &self,
        mut enter: impl FnMut(&Aabb) -> bool,
        mut item: impl FnMut(u32) -> bool,
    ) -> bool {
        if self.leaves == 0 {
            return true;
        }
        let mut stack = [0usize; 64];
        let mut top = 1;
        stack[0] = 0;
        while top > 0 {
            top -= 1;
            let k = stack[top];
            if !enter(&self.boxes[k]) {
                continue;
            }
            if self.is_leaf(k) {
                for &i in self.leaf_items(k) {
                    if !item(i) {
                        return false;
                    }
                }
            } else {
                stack[top] = 2 * k + 2;
                stack[top + 1] = 2 * k + 1;
                top += 2;
            }
        }
        true
    }

    /// Visits every item of every leaf whose box overlaps `query`: a superset of the items whose
    /// own boxes overlap it, which callers filter with their exact test; see [`Bvh::visit`].
    pub fn visit_overlapping(&self, query: &Aabb, item: impl FnMut(u32) -> bool) -> bool {
        self.visit(|b| b.overlaps(query), item)
    }

    /// The item nearest to `p`, where `dist2(i)` is the squared distance from `p` to item `i`;
    /// `None` when there are no items. Nearer subtrees are searched first and a subtree is
    /// skipped when its box is no nearer than the best item found.
    pub fn nearest(&self, p: DVec3, mut dist2: impl FnMut(u32) -> f64) -> Option<(u32, f64)> {
        self.nearest_within(p, f64::INFINITY, &mut dist2)
    }

    /// Like [`Bvh::nearest`], but only items nearer than `sqrt(bound2)` are considered.
    pub fn nearest_within(
        &self,
        p: DVec3,
        bound2: f64,
        dist2: &mut impl FnMut(u32) -> f64,
    ) -> Option<(u32, f64)> {
        self.nearest_by(bound2, |b| b.distance_squared(p), dist2)
    }

    /// Branch-and-bound search for the item minimising `dist2`, where `lower(b)` is a lower
    /// bound of `dist2` over the items inside box `b`; only values below `bound2` count.
    pub fn nearest_by(
        &self,
        bound2: f64,
        lower: impl Fn(&Aabb) -> f64,
        dist2: &mut impl FnMut(u32) -> f64,
    ) -> Option<(u32, f64)> {
        if self.leaves == 0 {
            return None;
        }
        let mut best: Option<(u32, f64)> = None;
        let mut best_d2 = bound2;
        let mut stack = [(0usize, 0.0f64); 64];
        let mut top = 1;
        stack[0] = (0, lower(&self.boxes[0]));
        while top > 0 {
            top -= 1;
            let (k, d2) = stack[top];
            if d2 >= best_d2 {
                continue;
            }
            if self.is_leaf(k) {
                for &i in self.leaf_items(k) {
                    let d = dist2(i);
                    if d < best_d2 {
                        best_d2 = d;
                        best = Some((i, d));
                    }
                }
            } else {
                self.push_children(k, &lower, &mut stack, &mut top);
            }
        }
        best
    }
}

impl Bvh {
    /// For branch-and-bound searches: pushes the children of inner node `k` with their
    /// `lower` bounds on a depth-first stack, the nearer one on top so it is searched first.
    #[inline]
    pub fn push_children(
        &self,
        k: usize,
        lower: &impl Fn(&Aabb) -> f64,
        stack: &mut [(usize, f64); 64],
        top: &mut usize,
    ) {
        self.push_children_of_nodes(k, &|k| lower(&self.boxes[k]), stack, top);
    }

    /// [`Bvh::push_children`] with `lower` bounding a node given by its number, for bounds
    /// that know more of a node than its box.
    #[inline]
    pub fn push_children_of_nodes(
        &self,
        k: usize,
        lower: &impl Fn(usize) -> f64,
        stack: &mut [(usize, f64); 64],
        top: &mut usize,
    ) {
        let (a, b) = (2 * k + 1, 2 * k + 2);
        let (da, db) = (lower(a), lower(b));
        let (near, far) = if da <= db {
            ((a, da), (b, db))
        } else {
            ((b, db), (a, da))
        };
        stack[*top] = far;
        stack[*top + 1] = near;
        *top += 2;
    }
}

/// Squared distance between two boxes (zero when they overlap).
#[inline]
pub fn box_box_distance2(a: &Aabb, b: &Aabb) -> f64 {
    let d = (a.min - b.max).max(b.min - a.max).max(DVec3::ZERO);
    d.length_squared()
}

/// Items above which a node's two halves are ordered on rayon's threads: below it the tasks
/// cost more than they save.
const PARALLEL_SPLIT: usize = 4096;

/// Orders `items`, the items of the leaves `a..b` of a tree of `leaves` leaves over `n` items,
/// so that each node's items are split between its two children at the median of their centres
/// along the longest axis of their spread (ties by index, so the build is deterministic).
fn split_at_medians(items: &mut [(DVec3, u32)], a: usize, b: usize, n: usize, leaves: usize) {
    if b - a <= 1 {
        return;
    }
    let m = (a + b) / 2;
    let k = m * n / leaves - a * n / leaves;
    let spread = items.iter().fold(Aabb::EMPTY, |acc, &(c, _)| acc.grow(c));
    let e = spread.max - spread.min;
    let axis = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    items.select_nth_unstable_by(k, |(p, i), (q, j)| {
        p[axis].total_cmp(&q[axis]).then(i.cmp(j))
    });
    let parallel = items.len() > PARALLEL_SPLIT;
    let (lo, hi) = items.split_at_mut(k);
    if parallel {
        rayon::join(
            || split_at_medians(lo, a, m, n, leaves),
            || split_at_medians(hi, m, b, n, leaves),
        );
    } else {
        split_at_medians(lo, a, m, n, leaves);
        split_at_medians(hi, m, b, n, leaves);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxes(n: usize) -> Vec<Aabb> {
        // A deterministic scatter of small boxes.
        (0..n)
            .map(|i| {
                let f = i as f64;
                let c = DVec3::new(
                    (f * 0.618_033_988_7).fract(),
                    (f * 0.414_213_562_3).fract(),
                    (f * 0.732_050_807_5).fract(),
                );
                Aabb::EMPTY.grow(c).dilate(0.01)
            })
            .collect()
    }

    #[test]
    fn overlap_query_matches_brute_force() {
        for n in [0, 1, 2, 3, 5, 17, 1000] {
            let b = boxes(n);
            let bvh = Bvh::build(&b);
            assert_eq!(bvh.len(), n);
            let q = Aabb {
                min: DVec3::splat(0.3),
                max: DVec3::new(0.6, 0.5, 0.9),
            };
            let mut got = vec![];
            bvh.visit_overlapping(&q, |i| {
                if b[i as usize].overlaps(&q) {
                    got.push(i);
                }
                true
            });
            got.sort();
            let want: Vec<u32> = (0..n as u32)
                .filter(|&i| b[i as usize].overlaps(&q))
                .collect();
            assert_eq!(got, want, "n = {n}");
        }
    }

    #[test]
    fn nearest_matches_brute_force() {
        let b = boxes(777);
        let bvh = Bvh::build(&b);
        for j in 0..50 {
            let p = DVec3::new(j as f64 / 50.0, 0.5, 1.0 - j as f64 / 70.0);
            let d2 = |i: u32| b[i as usize].center().distance_squared(p);
            let (_, got) = bvh.nearest(p, d2).unwrap();
            let want = (0..777u32).map(d2).fold(f64::INFINITY, f64::min);
            assert_eq!(got, want);
        }
    }

    /// The items under every node are those of the leaves of its subtree.
    #[test]
    fn node_items_are_the_leaves_below() {
        for n in [1, 2, 5, 64, 1000, 4099] {
            let bvh = Bvh::build(&boxes(n));
            for k in 0..bvh.node_count() {
                let mut want = vec![];
                let mut stack = vec![k];
                while let Some(j) = stack.pop() {
                    if bvh.is_leaf(j) {
                        want.extend_from_slice(bvh.leaf_items(j));
                    } else {
                        stack.extend([2 * j + 2, 2 * j + 1]);
                    }
                }
                assert_eq!(bvh.node_items(k), &want[..], "n = {n}, node {k}");
            }
        }
    }

    /// The items of every inner node split at a median: along some axis, no centre on the
    /// first child's side is beyond any centre on the second's, and the first child holds the
    /// share of the items its leaves are due.
    #[test]
    fn every_node_splits_its_items_at_a_median() {
        for n in [2, 3, 9, 64, 1000, 4099, 9000] {
            let b = boxes(n);
            let bvh = Bvh::build(&b);
            let items = |k: usize| -> Vec<DVec3> {
                let mut out = vec![];
                let mut stack = vec![k];
                while let Some(j) = stack.pop() {
                    if bvh.is_leaf(j) {
                        out.extend(bvh.leaf_items(j).iter().map(|&i| b[i as usize].center()));
                    } else {
                        stack.extend([2 * j + 1, 2 * j + 2]);
                    }
                }
                out
            };
            for k in 0..bvh.leaves - 1 {
                let (lo, hi) = (items(2 * k + 1), items(2 * k + 2));
                let split = (0..3).any(|a| {
                    let top = lo.iter().map(|c| c[a]).fold(f64::NEG_INFINITY, f64::max);
                    hi.iter().all(|c| c[a] >= top)
                });
                assert!(
                    split,
                    "n = {n}: node {k} does not split its items along an axis"
                );
                let (wl, wh) = (lo.len() as i64, hi.len() as i64);
                assert!(
                    (wl - wh).abs() <= 1,
                    "n = {n}: node {k} holds {wl} and {wh}"
                );
            }
        }
    }

    #[test]
    fn refit_follows_moved_items() {
        let mut b = boxes(300);
        let mut bvh = Bvh::build(&b);
        for x in b.iter_mut() {
            *x = Aabb {
                min: x.min + DVec3::X * 5.0,
                max: x.max + DVec3::X * 5.0,
            };
        }
        bvh.refit(&b);
        let all = b.iter().fold(Aabb::EMPTY, |a, x| a.union(*x));
        assert_eq!(bvh.root_box(), all);
    }
}
