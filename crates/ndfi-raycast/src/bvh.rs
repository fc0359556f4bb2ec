//! Bounding volume hierarchy over spheres: top-down object-median splits on
//! the longest centroid axis, built in parallel. Leaves hold up to
//! [`LEAF`] spheres and split sizes are rounded to multiples of it, so almost
//! every leaf is full and the node count is a fixed function of `n`
//! (which lets both halves be built in parallel into preassigned slots).

use rayon::join;

pub(crate) const LEAF: usize = 8;
const LEAF_FLAG: u32 = 1 << 31;
/// Subtrees smaller than this are built on the current thread.
const PAR_MIN: usize = 1 << 14;

/// 32 bytes. Interior: `a` = offset of the right child from this node (left is the next
/// node). Leaf: `a` = first sphere, `b` = count | LEAF_FLAG.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C)]
pub(crate) struct Node {
    pub lo: [f32; 3],
    pub a: u32,
    pub hi: [f32; 3],
    pub b: u32,
}

impl Node {
    #[inline]
    pub fn leaf(&self) -> Option<(usize, usize)> {
        (self.b & LEAF_FLAG != 0).then_some((self.a as usize, (self.b & !LEAF_FLAG) as usize))
    }
}

/// Maps an f32 to a u32 whose order is `f32::total_cmp`'s (so `-0.0 < +0.0`:
/// fold `-0.0` into `+0.0` first where equal values must compare equal).
#[inline(always)]
pub(crate) fn order_bits(x: f32) -> u32 {
    let b = x.to_bits();
    if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Number of spheres in the left child of a node over `n > LEAF` spheres.
#[inline]
fn left_size(n: usize) -> usize {
    (n / 2).div_ceil(LEAF) * LEAF
}

/// Nodes in a subtree over `n` spheres.
fn node_count(n: usize) -> usize {
    if n <= LEAF {
        1
    } else {
        let l = left_size(n);
        1 + node_count(l) + node_count(n - l)
    }
}

/// One sphere relative to the frame centre, with the particle it came from.
/// 20 bytes: the tree reorders these in place, no separate index array.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub(crate) struct Prim {
    pub c: [f32; 3],
    pub r: f32,
    pub id: u32,
}

/// A subtree of at most a given number of spheres: its box and its
/// contiguous sphere slots `first..end`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cluster {
    pub lo: [f32; 3],
    pub hi: [f32; 3],
    pub first: u32,
    pub end: u32,
}

/// The largest subtrees of at most `max` spheres, in slot order: they tile
/// the sphere array, and each is spatially compact.
pub(crate) fn clusters(nodes: &[Node], n: usize, max: usize) -> Vec<Cluster> {
    let mut out = Vec::with_capacity(n.div_ceil(max / 2).max(1));
    if nodes.is_empty() {
        return out;
    }
    // (node, first slot, sphere count), left subtree first.
    let mut stack = vec![(0usize, 0usize, n)];
    while let Some((ni, first, count)) = stack.pop() {
        let node = &nodes[ni];
        if count <= max || node.leaf().is_some() {
            out.push(Cluster {
                lo: node.lo,
                hi: node.hi,
                first: first as u32,
                end: (first + count) as u32,
            });
        } else {
            let l = left_size(count);
            stack.push((ni + node.a as usize, first + l, count - l));
            stack.push((ni + 1, first, l));
        }
    }
    out
}

/// Builds the tree over `prims`, reordering them in place. Returns the
/// nodes, root first.
pub(crate) fn build(prims: &mut [Prim]) -> Vec<Node> {
    if prims.is_empty() {
        return Vec::new();
    }
    let mut nodes = vec![Node::default(); node_count(prims.len())];
    build_rec(prims, 0, &mut nodes);
    nodes
}

fn build_rec(prims: &mut [Prim], first: usize, nodes: &mut [Node]) {
    let n = prims.len();
    if n <= LEAF {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for s in prims.iter() {
            for k in 0..3 {
                lo[k] = lo[k].min(s.c[k] - s.r);
                hi[k] = hi[k].max(s.c[k] + s.r);
            }
        }
        nodes[0] = Node {
            lo,
            a: first as u32,
            hi,
            b: n as u32 | LEAF_FLAG,
        };
        return;
    }
    // Longest axis of the centroid bounds. Plain compares (one `minss` /
    // `maxss` each; centres are never NaN) rather than `f32::min`'s NaN
    // handling: this pass over every level's spheres is a third of the build.
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for s in prims.iter() {
        for k in 0..3 {
            let c = s.c[k];
            lo[k] = if c < lo[k] { c } else { lo[k] };
            hi[k] = if c > hi[k] { c } else { hi[k] };
        }
    }
    let ext = [0, 1, 2].map(|k| hi[k] - lo[k]);
    let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    };
    let l = left_size(n);
    // Ties broken by particle id: the tree depends on the set only.
    // One integer key per compare: `total_cmp`'s order above the id.
    prims.select_nth_unstable_by_key(l, |p| (order_bits(p.c[axis]) as u64) << 32 | p.id as u64);

    let (root, rest) = nodes.split_first_mut().expect("node slot");
    let (left_nodes, right_nodes) = rest.split_at_mut(node_count(l));
    let (lp, rp) = prims.split_at_mut(l);
    if n >= PAR_MIN {
        join(
            || build_rec(lp, first, left_nodes),
            || build_rec(rp, first + l, right_nodes),
        );
    } else {
        build_rec(lp, first, left_nodes);
        build_rec(rp, first + l, right_nodes);
    }
    let (a, b) = (&left_nodes[0], &right_nodes[0]);
    *root = Node {
        lo: [0, 1, 2].map(|k| a.lo[k].min(b.lo[k])),
        a: (1 + left_nodes.len()) as u32,
        hi: [0, 1, 2].map(|k| a.hi[k].max(b.hi[k])),
        b: axis as u32,
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every sphere lies inside its leaf's box and every child box inside its
    /// parent's; leaves tile the sphere array exactly once.
    #[test]
    fn tree_bounds_nest_and_leaves_tile_the_spheres() {
        let mut rng = ndfi_math::SplitMix64::new(3);
        for n in [1usize, 7, 8, 9, 100, 1000, 20_000] {
            let mut prims: Vec<Prim> = (0..n)
                .map(|i| Prim {
                    c: [0; 3].map(|_| rng.next_f32() * 10.0 - 5.0),
                    r: 0.1 + rng.next_f32(),
                    id: i as u32,
                })
                .collect();
            let before = prims.clone();
            let nodes = build(&mut prims);
            assert_eq!(nodes.len(), node_count(n));
            let mut seen = vec![0u8; n];
            fn walk(
                nodes: &[Node],
                prims: &[Prim],
                i: usize,
                seen: &mut [u8],
            ) -> ([f32; 3], [f32; 3]) {
                let node = &nodes[i];
                let inside = |lo: [f32; 3], hi: [f32; 3]| {
                    (0..3).all(|k| node.lo[k] <= lo[k] && hi[k] <= node.hi[k])
                };
                if let Some((first, count)) = node.leaf() {
                    assert!((1..=LEAF).contains(&count));
                    for p in &prims[first..first + count] {
                        seen[p.id as usize] += 1;
                        assert!(inside(p.c.map(|c| c - p.r), p.c.map(|c| c + p.r)));
                    }
                } else {
                    for child in [i + 1, i + node.a as usize] {
                        let (lo, hi) = walk(nodes, prims, child, seen);
                        assert!(inside(lo, hi));
                    }
                }
                (node.lo, node.hi)
            }
            walk(&nodes, &prims, 0, &mut seen);
            assert!(seen.iter().all(|&s| s == 1));
            // Reordering keeps each sphere with its id.
            for p in &prims {
                assert_eq!(before[p.id as usize], *p);
            }
        }
    }
}
