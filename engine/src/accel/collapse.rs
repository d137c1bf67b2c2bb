//! BVH2 to 8-wide BVH (CWBVH layout) by greedy collapse, as wide builders do it (Wald et al.
//! 2008; Embree opens children the same way): each wide node starts from a BVH2 node's two
//! children and repeatedly replaces the child with the largest surface area by its own two
//! children until eight slots are used or only subtrees of at most `max_leaf` triangles are left,
//! each of which becomes a leaf child. Such a subtree is not opened further: its triangles are
//! tested at once in lanes ([`super::leaf`]), which costs about what one triangle does, while
//! opening it spends node slots and leaves the lanes part empty (on the 1M sphere: 155k nodes,
//! 7.6 nodes and 2.5 triangles per primary ray, against 157k, 7.6 and 2.1 opening them).
//! obvhs's converter finds the SAH-optimal collapse by dynamic programming over seven cases per
//! BVH2 node: on the 1M-triangle sphere it took as long as the PLOC build itself (about 400 ms
//! on one core, 112 MB of decision table), and its tree traced primary rays in 1-3% fewer
//! instructions than the greedy one (callgrind, packets and single rays, before the lanes),
//! which is made on every core.
//!
//! Only the topology is made here (child slots, leaf ranges, the primitive order); the node
//! origins, scales and quantised child boxes are set afterwards from the exact triangles
//! (`requantise` in [`super::bvh`]).

use glam::Vec3A;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::node::CwBvhNode;

/// Children of one wide node.
const WIDTH: usize = 8;

/// The wide BVH of `bvh2` (whose leaves hold one primitive each, as PLOC builds them), leaves
/// of at most `max_leaf` (1 to 3) primitives. Large subtrees are collapsed in parallel.
#[must_use]
pub fn collapse(bvh2: &Bvh2, max_leaf: u32) -> CwBvh {
    let max_leaf = max_leaf.clamp(1, 3);
    if bvh2.nodes.is_empty() {
        return CwBvh::default();
    }
    let tree = subtree(bvh2, 0, max_leaf, 0);
    CwBvh {
        nodes: breadth_first(&tree.nodes),
        primitive_indices: tree.primitives,
        total_aabb: *bvh2.nodes[0].aabb(),
        exact_node_aabbs: None,
        uses_spatial_splits: bvh2.uses_spatial_splits,
    }
}

/// `nodes` (a tree whose internal children sit in consecutive blocks) reordered breadth first:
/// each level is one range of indices, below those of the level above, so a bottom-up pass can
/// work level by level in parallel (see [`levels`]).
fn breadth_first(nodes: &[CwBvhNode]) -> Vec<CwBvhNode> {
    let mut out = Vec::with_capacity(nodes.len());
    let mut order = Vec::with_capacity(nodes.len());
    order.push(0u32);
    for k in 0.. {
        let Some(&old) = order.get(k) else { break };
        let mut node = nodes[old as usize];
        let internal = node.imask.count_ones();
        let first = order.len() as u32;
        order.extend((0..internal).map(|r| node.child_base_idx + r));
        node.child_base_idx = first;
        out.push(node);
    }
    out
}

/// The index ranges of each level of a breadth-first wide tree, root first.
#[must_use]
pub fn levels(nodes: &[CwBvhNode]) -> Vec<std::ops::Range<usize>> {
    let mut levels = Vec::new();
    let mut level = 0..nodes.len().min(1);
    while !level.is_empty() {
        // The next level runs from the first internal child of this level's first node with
        // any, to past the last one's.
        let next_start = level.end;
        let next_end = nodes[level.clone()]
            .iter()
            .rev()
            .find(|n| n.imask != 0)
            .map_or(next_start, |n| {
                n.child_base_idx as usize + n.imask.count_ones() as usize
            });
        levels.push(level);
        level = next_start..next_end;
    }
    levels
}

/// Levels of wide nodes whose subtrees are collapsed as parallel tasks (8^3 tasks at most).
const PARALLEL_LEVELS: u32 = 3;

/// A collapsed subtree: its root first, then (depth first) each node's internal children in
/// one consecutive block followed by their subtrees; indices relative to this vector.
struct Subtree {
    nodes: Vec<CwBvhNode>,
    primitives: Vec<u32>,
}

/// Collapses the BVH2 subtree under `binary` (not a small one, unless it is the root).
fn subtree(bvh2: &Bvh2, binary: u32, max_leaf: u32, level: u32) -> Subtree {
    let mut tree = Subtree {
        nodes: vec![CwBvhNode::default()],
        primitives: Vec::new(),
    };
    let inner = wide_node(bvh2, binary, max_leaf, &mut tree, 0);
    if level < PARALLEL_LEVELS {
        use rayon::prelude::*;
        let parts: Vec<Subtree> = inner
            .par_iter()
            .map(|&(_, child)| subtree(bvh2, child, max_leaf, level + 1))
            .collect();
        for (&(slot, _), part) in inner.iter().zip(parts) {
            graft(&mut tree, slot, part);
        }
    } else {
        let mut stack: Vec<(usize, u32)> = inner.into_iter().rev().collect();
        while let Some((slot, child)) = stack.pop() {
            let below = wide_node(bvh2, child, max_leaf, &mut tree, slot);
            stack.extend(below.into_iter().rev());
        }
    }
    tree
}

/// Makes wide node `slot` of `tree` from BVH2 node `binary`: appends its leaf primitives and
/// a block of placeholder nodes for its internal children, and returns each of those
/// (placeholder index, BVH2 node) to be made next.
fn wide_node(
    bvh2: &Bvh2,
    binary: u32,
    max_leaf: u32,
    tree: &mut Subtree,
    slot: usize,
) -> Vec<(usize, u32)> {
    let mut children = open(bvh2, binary, max_leaf);
    order_by_octant(bvh2, binary, &mut children);
    let mut node = CwBvhNode {
        child_base_idx: tree.nodes.len() as u32,
        primitive_base_idx: tree.primitives.len() as u32,
        ..CwBvhNode::default()
    };
    let mut inner = Vec::new();
    let mut offset = 0u8;
    for (c, child) in children.iter().enumerate() {
        let Some((child, leaf)) = *child else {
            continue;
        };
        if leaf {
            let before = tree.primitives.len();
            collect(bvh2, child, &mut tree.primitives);
            let count = (tree.primitives.len() - before) as u8;
            node.child_meta[c] = (((1u8 << count) - 1) << 5) | offset;
            offset += count;
        } else {
            node.imask |= 1 << c;
            node.child_meta[c] = (24 + c as u8) | 0b0010_0000;
            inner.push((tree.nodes.len(), child));
            tree.nodes.push(CwBvhNode::default());
        }
    }
    tree.nodes[slot] = node;
    inner
}

/// Puts `part` into `tree`: its root at placeholder `slot`, the rest appended, every child
/// and primitive index moved by where they landed.
fn graft(tree: &mut Subtree, slot: usize, part: Subtree) {
    // Part index j >= 1 lands at base + j - 1; index 0 (its root) at `slot`.
    let base = tree.nodes.len() as u32;
    let primitives = tree.primitives.len() as u32;
    let moved = |mut n: CwBvhNode| {
        n.child_base_idx = base + n.child_base_idx - 1;
        n.primitive_base_idx += primitives;
        n
    };
    let mut nodes = part.nodes.into_iter();
    let root = nodes.next().expect("a subtree has its root");
    tree.nodes[slot] = moved(root);
    tree.nodes.extend(nodes.map(moved));
    tree.primitives.extend_from_slice(&part.primitives);
}

/// The children of wide node made from BVH2 node `binary`: its two children, then the
/// largest-area internal child opened while slots are free. A lone leaf root is its own
/// child. Each child comes with whether it is small enough to be one leaf child (what the
/// opening found out anyway; asking again cost a tenth of the collapse).
///
/// # Panics
/// On a BVH2 leaf of more than `max_leaf` primitives (PLOC's leaves hold one): it could never
/// become a leaf child, nor be opened.
fn open(bvh2: &Bvh2, binary: u32, max_leaf: u32) -> [Option<(u32, bool)>; WIDTH] {
    let mut children = [None; WIDTH];
    let root = &bvh2.nodes[binary as usize];
    assert!(
        !root.is_leaf() || root.prim_count <= max_leaf,
        "a BVH2 leaf of {} primitives (at most {max_leaf})",
        root.prim_count
    );
    if root.is_leaf() || binary == 0 && small(bvh2, binary, max_leaf) {
        children[0] = Some((binary, true));
        return children;
    }
    // Surface area of each child still to be opened (-1: a BVH2 leaf, which cannot, or a
    // subtree small enough to be one leaf child).
    let mut area = [-1.0f32; WIDTH];
    let put =
        |children: &mut [Option<(u32, bool)>; WIDTH], area: &mut [f32; WIDTH], slot, i: u32| {
            let node = &bvh2.nodes[i as usize];
            // (`small` is false for a BVH2 leaf over `max_leaf`: opening it then asserts.)
            let leaf = small(bvh2, i, max_leaf);
            children[slot] = Some((i, leaf));
            area[slot] = if leaf { -1.0 } else { node.aabb().half_area() };
        };
    put(&mut children, &mut area, 0, root.first_index);
    put(&mut children, &mut area, 1, root.first_index + 1);
    for used in 2..WIDTH {
        let (slot, largest) =
            area[..used].iter().enumerate().fold(
                (0, -1.0),
                |best, (s, &a)| if a > best.1 { (s, a) } else { best },
            );
        if largest < 0.0 {
            break;
        }
        let first = bvh2.nodes[children[slot].expect("filled").0 as usize].first_index;
        put(&mut children, &mut area, slot, first);
        put(&mut children, &mut area, used, first + 1);
    }
    children
}

/// Whether the subtree under `i` holds at most `max_leaf` primitives. Such a subtree has at
/// most `2 max_leaf - 1` nodes, so the walk gives up past that many (a left-deep chain of
/// identical triangles would otherwise be walked, and recursed, to its full depth).
fn small(bvh2: &Bvh2, i: u32, max_leaf: u32) -> bool {
    let budget = 2 * max_leaf as usize - 1;
    let mut stack = [0u32; 8];
    let (mut len, mut visited, mut count) = (1usize, 0usize, 0u32);
    stack[0] = i;
    while len > 0 {
        len -= 1;
        visited += 1;
        if visited > budget {
            return false;
        }
        let node = &bvh2.nodes[stack[len] as usize];
        if node.is_leaf() {
            count += node.prim_count;
            if count > max_leaf {
                return false;
            }
        } else {
            // At most `budget + 1 <= 6` entries are ever pending.
            stack[len] = node.first_index;
            stack[len + 1] = node.first_index + 1;
            len += 2;
        }
    }
    true
}

/// Appends the primitives under `i` to `out`.
fn collect(bvh2: &Bvh2, i: u32, out: &mut Vec<u32>) {
    let node = &bvh2.nodes[i as usize];
    if node.is_leaf() {
        let first = node.first_index as usize;
        out.extend_from_slice(&bvh2.primitive_indices[first..first + node.prim_count as usize]);
    } else {
        collect(bvh2, node.first_index, out);
        collect(bvh2, node.first_index + 1, out);
    }
}

/// Puts each child in the slot of the octant direction it lies furthest against (greedy
/// assignment on `d_s . (c - p)`, Ylitie et al. 2017), so that the traversal's octant-based
/// slot order visits children roughly near to far.
fn order_by_octant(bvh2: &Bvh2, parent: u32, children: &mut [Option<(u32, bool)>; WIDTH]) {
    let p = bvh2.nodes[parent as usize].aabb().center();
    let direction = |s: usize| {
        Vec3A::new(
            if s & 0b100 != 0 { -1.0 } else { 1.0 },
            if s & 0b010 != 0 { -1.0 } else { 1.0 },
            if s & 0b001 != 0 { -1.0 } else { 1.0 },
        )
    };
    let mut cost = [[f32::MAX; WIDTH]; WIDTH];
    let mut present = 0u32;
    for (c, child) in children.iter().enumerate() {
        if let Some((child, _)) = child {
            present |= 1 << c;
            let v = bvh2.nodes[*child as usize].aabb().center() - p;
            for (s, cost) in cost[c].iter_mut().enumerate() {
                *cost = direction(s).dot(v);
            }
        }
    }
    let assigned = assign_slots(&cost, present);
    let original = std::mem::replace(children, [None; WIDTH]);
    for (c, slot) in assigned.iter().enumerate() {
        if let Some(s) = slot {
            children[*s] = original[c];
        }
    }
}

/// The slot of each child in `present` (a bit per child) by the greedy assignment on
/// `cost[child][slot]`: the cheapest (child, slot) pair left, the first child and then the
/// first slot of equal costs. Each child's cheapest free slot is kept and found again only
/// when that slot is taken: the same pairs as rescanning every pair each time, which took
/// half the collapse.
fn assign_slots(cost: &[[f32; WIDTH]; WIDTH], present: u32) -> [Option<usize>; WIDTH] {
    let cheapest = |c: usize, filled: u32| {
        let mut best = WIDTH;
        for s in (0..WIDTH).filter(|s| filled & (1 << s) == 0) {
            if best == WIDTH || cost[c][s] < cost[c][best] {
                best = s;
            }
        }
        best
    };
    let mut filled = 0u32;
    let mut slot = [WIDTH; WIDTH];
    for (c, slot) in slot.iter_mut().enumerate() {
        if present & (1 << c) != 0 {
            *slot = cheapest(c, filled);
        }
    }
    let mut assigned = [None; WIDTH];
    let mut pending = present;
    while pending != 0 {
        let mut pick = WIDTH;
        for c in (0..WIDTH).filter(|c| pending & (1 << c) != 0) {
            if pick == WIDTH || cost[c][slot[c]] < cost[pick][slot[pick]] {
                pick = c;
            }
        }
        let s = slot[pick];
        assigned[pick] = Some(s);
        filled |= 1 << s;
        pending &= !(1 << pick);
        for c in (0..WIDTH).filter(|c| pending & (1 << c) != 0) {
            if slot[c] == s {
                slot[c] = cheapest(c, filled);
            }
        }
    }
    assigned
}

#[cfg(test)]
mod tests {
    use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};
    use obvhs::triangle::Triangle;

    use super::*;
    use crate::io::primitives::uv_sphere;

    fn bvh2(n_stacks: u32) -> (Bvh2, usize) {
        let m = uv_sphere(1.0, n_stacks, n_stacks + 3);
        let tris: Vec<Triangle> = m
            .indices
            .chunks_exact(3)
            .map(|t| {
                let [v0, v1, v2] = [0, 1, 2].map(|k| m.positions[t[k] as usize].into());
                Triangle { v0, v1, v2 }
            })
            .collect();
        let n = tris.len();
        let bvh = PlocBuilder::with_capacity(n).build(
            PlocSearchDistance::Minimum,
            &tris,
            (0..n as u32).collect(),
            SortPrecision::U64,
            0,
        );
        (bvh, n)
    }

    /// Walks the wide tree from the root, checking each node's slots against its layout:
    /// internal children consecutive from `child_base_idx` in slot order, leaf ranges inside
    /// the node's primitives and at most `max_leaf` long. Returns (nodes reached, primitives
    /// per input index).
    fn walk(wide: &CwBvh, n: usize, max_leaf: u32) -> (usize, Vec<u32>) {
        let mut seen = vec![0u32; n];
        let mut reached = 0;
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            reached += 1;
            let node = &wide.nodes[i];
            let mut internal = 0;
            for c in 0..8 {
                let meta = node.child_meta[c];
                if meta == 0 {
                    continue;
                }
                if node.imask & (1 << c) != 0 {
                    assert_eq!(meta, (24 + c as u8) | 0b0010_0000);
                    stack.push((node.child_base_idx + internal) as usize);
                    internal += 1;
                } else {
                    let count = (meta >> 5).count_ones();
                    assert!((1..=max_leaf).contains(&count), "leaf of {count}");
                    assert_eq!(meta >> 5, (1 << count) - 1, "unary count");
                    let start = (node.primitive_base_idx + u32::from(meta & 0b1_1111)) as usize;
                    for p in &wide.primitive_indices[start..start + count as usize] {
                        seen[*p as usize] += 1;
                    }
                }
            }
        }
        (reached, seen)
    }

    /// The kept cheapest slots give the pairs of the full rescan (every free pair each
    /// round, the first of equal costs): random costs on a coarse grid, so ties are common,
    /// and random sets of children.
    #[test]
    fn slot_assignment_is_the_full_rescan() {
        let unit = |k: u64| crate::raster::sampling::unit(crate::raster::sampling::hash64(k));
        for i in 0..20_000u64 {
            let present = (unit(i * 97) * 256.0) as u32 & 0xff;
            let mut cost = [[f32::MAX; WIDTH]; WIDTH];
            for (c, row) in cost.iter_mut().enumerate() {
                for (s, x) in row.iter_mut().enumerate() {
                    *x = (unit(i * 97 + 1 + (c * WIDTH + s) as u64) * 5.0).floor() - 2.0;
                }
            }
            let mut want = [None; WIDTH];
            let mut taken = [false; WIDTH];
            loop {
                let mut best: Option<(usize, usize)> = None;
                for c in (0..WIDTH).filter(|c| present & (1 << c) != 0 && want[*c].is_none()) {
                    for s in (0..WIDTH).filter(|s| !taken[*s]) {
                        if best.is_none_or(|(bc, bs)| cost[c][s] < cost[bc][bs]) {
                            best = Some((c, s));
                        }
                    }
                }
                let Some((c, s)) = best else { break };
                want[c] = Some(s);
                taken[s] = true;
            }
            assert_eq!(assign_slots(&cost, present), want, "case {i}");
        }
    }

    #[test]
    fn every_primitive_in_exactly_one_leaf() {
        for (stacks, max_leaf) in [(2, 3), (5, 1), (12, 2), (40, 3)] {
            let (bvh2, n) = bvh2(stacks);
            let wide = collapse(&bvh2, max_leaf);
            let (reached, seen) = walk(&wide, n, max_leaf);
            assert_eq!(reached, wide.nodes.len(), "every node reached once");
            assert!(seen.iter().all(|&s| s == 1), "{stacks} stacks: {seen:?}");
            assert_eq!(wide.primitive_indices.len(), n);
            // Breadth first: the levels tile the nodes, each node's children on the next one.
            let lv = levels(&wide.nodes);
            assert_eq!(lv.first().map(|l| l.start), Some(0));
            assert_eq!(lv.last().map(|l| l.end), Some(wide.nodes.len()));
            for (k, level) in lv.iter().enumerate() {
                for node in &wide.nodes[level.clone()] {
                    for r in 0..node.imask.count_ones() {
                        let child = (node.child_base_idx + r) as usize;
                        assert!(lv[k + 1].contains(&child), "level {k}: child {child}");
                    }
                }
            }
            // Wide nodes are filled as far as the rule allows: a node with a free slot has only
            // leaf children (an internal child would have been opened into it).
            for node in &wide.nodes {
                let children = node.child_meta.iter().filter(|m| **m != 0).count();
                assert!(
                    children == 8 || node.imask == 0,
                    "{stacks} stacks: {children} children, imask {:b}",
                    node.imask
                );
            }
        }
    }

    /// Identical triangles make PLOC chain its merges (a left-deep tree): still every primitive
    /// once, without walking the chain for each child.
    #[test]
    fn identical_triangles() {
        let t = Triangle {
            v0: Vec3A::ZERO,
            v1: Vec3A::X,
            v2: Vec3A::Y,
        };
        let n = 3000;
        let bvh2 = PlocBuilder::with_capacity(n).build(
            PlocSearchDistance::Minimum,
            &vec![t; n],
            (0..n as u32).collect(),
            SortPrecision::U64,
            0,
        );
        let wide = collapse(&bvh2, 3);
        let (reached, seen) = walk(&wide, n, 3);
        assert_eq!(reached, wide.nodes.len());
        assert!(seen.iter().all(|&s| s == 1));
    }

    #[test]
    fn one_triangle_and_empty() {
        let mut one = Bvh2::default();
        one.nodes.push(obvhs::bvh2::node::Bvh2Node::new(
            obvhs::aabb::Aabb::new(Vec3A::ZERO, Vec3A::ONE),
            1,
            0,
        ));
        one.primitive_indices.push(0);
        let wide = collapse(&one, 3);
        assert_eq!(wide.nodes.len(), 1);
        assert_eq!(wide.nodes[0].child_meta[0], 0b0010_0000);
        assert_eq!(wide.primitive_indices, vec![0]);
        assert!(collapse(&Bvh2::default(), 3).nodes.is_empty());
    }
}
