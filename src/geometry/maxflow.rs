//! Minimum s-t cuts by the Boykov–Kolmogorov max-flow algorithm (Y. Boykov and V.
//! Kolmogorov, "An Experimental Comparison of Min-Cut/Max-Flow Algorithms for Energy
//! Minimization in Vision", IEEE TPAMI 26(9), 2004), the solver of choice for the sparse,
//! grid-shaped graphs of image segmentation: two search trees (from the source and from the
//! sink) grow towards each other, every path found is augmented, and the nodes cut off from
//! their tree are re-attached (adopted) or freed. No maintained Rust crate implements it, so
//! it is written here; the tests check it against an exhaustive minimum cut and against a
//! plain augmenting-path max-flow.
//!
//! Terminal links are stored as one signed residual per node (positive: from the source,
//! negative: to the sink), as in the authors' reference description.

use std::collections::VecDeque;

const NONE: u32 = u32::MAX;
/// The parent of a node attached directly to its terminal.
const TERMINAL: u32 = u32::MAX - 1;
/// The parent of a node that lost its way to its terminal.
const ORPHAN: u32 = u32::MAX - 2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tree {
    Free,
    Source,
    Sink,
}

/// A graph with capacities; [`Graph::maxflow`] computes the flow and the cut.
#[derive(Debug, Clone)]
pub struct Graph {
    // Per node.
    first: Vec<u32>,
    tr_cap: Vec<f64>,
    tree: Vec<Tree>,
    parent: Vec<u32>,
    timestamp: Vec<u64>,
    dist: Vec<u32>,
    active: Vec<bool>,
    // Per arc (arcs come in pairs: 2k and 2k+1 are each other's reverse).
    head: Vec<u32>,
    next: Vec<u32>,
    r_cap: Vec<f64>,
    flow: f64,
}

impl Graph {
    /// A graph of `nodes` nodes; `edges_hint` edges are reserved.
    pub fn new(nodes: usize, edges_hint: usize) -> Self {
        Self {
            first: vec![NONE; nodes],
            tr_cap: vec![0.0; nodes],
            tree: vec![Tree::Free; nodes],
            parent: vec![NONE; nodes],
            timestamp: vec![0; nodes],
            dist: vec![0; nodes],
            active: vec![false; nodes],
            head: Vec::with_capacity(2 * edges_hint),
            next: Vec::with_capacity(2 * edges_hint),
            r_cap: Vec::with_capacity(2 * edges_hint),
            flow: 0.0,
        }
    }

    pub fn nodes(&self) -> usize {
        self.first.len()
    }

    /// Adds capacity from the source to `i` and from `i` to the sink. Both may be given; only
    /// their difference matters for the cut, the smaller one is counted as flow at once.
    pub fn add_terminal(&mut self, i: usize, source: f64, sink: f64) {
        debug_assert!(source >= 0.0 && sink >= 0.0);
        self.flow += source.min(sink);
        self.tr_cap[i] += source - sink;
    }

    /// Adds an edge with capacity `cap` from `i` to `j` and `rev` from `j` to `i`.
    pub fn add_edge(&mut self, i: usize, j: usize, cap: f64, rev: f64) {
        debug_assert!(i != j && cap >= 0.0 && rev >= 0.0);
        let a = self.head.len() as u32;
        self.head.push(j as u32);
        self.next.push(self.first[i]);
        self.r_cap.push(cap);
        self.first[i] = a;
        self.head.push(i as u32);
        self.next.push(self.first[j]);
        self.r_cap.push(rev);
        self.first[j] = a + 1;
    }

    /// After [`Graph::maxflow`]: whether `i` is on the source side of the minimum cut (the
    /// nodes reachable from the source in the residual graph).
    pub fn is_source_side(&self, i: usize) -> bool {
        self.tree[i] == Tree::Source
    }

    #[inline]
    fn sister(a: u32) -> u32 {
        a ^ 1
    }

    /// Computes the maximum flow (equal to the minimum cut's capacity).
    pub fn maxflow(&mut self) -> f64 {
        let mut queue: VecDeque<u32> = VecDeque::new();
        let mut orphans: VecDeque<u32> = VecDeque::new();
        for i in 0..self.nodes() {
            let t = self.tr_cap[i];
            if t != 0.0 {
                self.tree[i] = if t > 0.0 { Tree::Source } else { Tree::Sink };
                self.parent[i] = TERMINAL;
                self.dist[i] = 1;
                self.active[i] = true;
                queue.push_back(i as u32);
            }
        }
        let mut time = 0u64;
        while let Some(i) = queue.pop_front() {
            let i = i as usize;
            self.active[i] = false;
            if self.tree[i] == Tree::Free || self.parent[i] == NONE {
                continue;
            }
            // Growth: until this node's tree meets the other one.
            let Some(bridge) = self.grow(i, &mut queue) else {
                continue;
            };
            // The node may still have arcs to grow from.
            if !self.active[i] {
                self.active[i] = true;
                queue.push_front(i as u32);
            }
            time += 1;
            self.augment(bridge, &mut orphans);
            while let Some(o) = orphans.pop_front() {
                self.adopt(o as usize, time, &mut queue, &mut orphans);
            }
        }
        self.flow
    }

    /// Grows the tree of `i` over its residual arcs; returns the arc from the source tree to
    /// the sink tree when the trees meet.
    fn grow(&mut self, i: usize, queue: &mut VecDeque<u32>) -> Option<u32> {
        let from_source = self.tree[i] == Tree::Source;
        let mut a = self.first[i];
        while a != NONE {
            let j = self.head[a as usize] as usize;
            // The residual in the direction of the flow: out of a source-tree node, into a
            // sink-tree node.
            let residual = if from_source {
                self.r_cap[a as usize]
            } else {
                self.r_cap[Self::sister(a) as usize]
            };
            if residual > 0.0 {
                match self.tree[j] {
                    Tree::Free => {
                        self.tree[j] = self.tree[i];
                        self.parent[j] = Self::sister(a);
                        self.timestamp[j] = self.timestamp[i];
                        self.dist[j] = self.dist[i] + 1;
                        if !self.active[j] {
                            self.active[j] = true;
                            queue.push_back(j as u32);
                        }
                    }
                    t if t != self.tree[i] => {
                        return Some(if from_source { a } else { Self::sister(a) });
                    }
                    _ => {}
                }
            }
            a = self.next[a as usize];
        }
        None
    }

    /// Pushes the bottleneck along source → ... → bridge → ... → sink.
    fn augment(&mut self, bridge: u32, orphans: &mut VecDeque<u32>) {
        let s_end = self.head[Self::sister(bridge) as usize] as usize;
        let t_end = self.head[bridge as usize] as usize;
        let mut f = self.r_cap[bridge as usize];
        // The source side: arcs parent → node carry the flow.
        let mut x = s_end;
        loop {
            let p = self.parent[x];
            if p == TERMINAL {
                f = f.min(self.tr_cap[x]);
                break;
            }
            f = f.min(self.r_cap[Self::sister(p) as usize]);
            x = self.head[p as usize] as usize;
        }
        // The sink side: arcs node → parent carry the flow.
        let mut y = t_end;
        loop {
            let p = self.parent[y];
            if p == TERMINAL {
                f = f.min(-self.tr_cap[y]);
                break;
            }
            f = f.min(self.r_cap[p as usize]);
            y = self.head[p as usize] as usize;
        }
        self.r_cap[bridge as usize] -= f;
        self.r_cap[Self::sister(bridge) as usize] += f;
        let mut x = s_end;
        loop {
            let p = self.parent[x];
            if p == TERMINAL {
                self.tr_cap[x] -= f;
                if self.tr_cap[x] <= 0.0 {
                    self.tr_cap[x] = 0.0;
                    self.parent[x] = ORPHAN;
                    orphans.push_front(x as u32);
                }
                break;
            }
            let down = Self::sister(p) as usize;
            self.r_cap[down] -= f;
            self.r_cap[p as usize] += f;
            let up = self.head[p as usize] as usize;
            if self.r_cap[down] <= 0.0 {
                self.r_cap[down] = 0.0;
                self.parent[x] = ORPHAN;
                orphans.push_front(x as u32);
            }
            x = up;
        }
        let mut y = t_end;
        loop {
            let p = self.parent[y];
            if p == TERMINAL {
                self.tr_cap[y] += f;
                if self.tr_cap[y] >= 0.0 {
                    self.tr_cap[y] = 0.0;
                    self.parent[y] = ORPHAN;
                    orphans.push_front(y as u32);
                }
                break;
            }
            self.r_cap[p as usize] -= f;
            self.r_cap[Self::sister(p) as usize] += f;
            let up = self.head[p as usize] as usize;
            if self.r_cap[p as usize] <= 0.0 {
                self.r_cap[p as usize] = 0.0;
                self.parent[y] = ORPHAN;
                orphans.push_front(y as u32);
            }
            y = up;
        }
        self.flow += f;
    }

    /// Finds a new parent for orphan `i` in its own tree, or frees it.
    fn adopt(
        &mut self,
        i: usize,
        time: u64,
        queue: &mut VecDeque<u32>,
        orphans: &mut VecDeque<u32>,
    ) {
        let in_source = self.tree[i] == Tree::Source;
        let mut best: Option<(u32, u32)> = None; // (arc i → new parent, distance)
        let mut a = self.first[i];
        while a != NONE {
            let j = self.head[a as usize] as usize;
            // A parent must be able to send flow on: j → i in the source tree, i → j in the
            // sink tree.
            let residual = if in_source {
                self.r_cap[Self::sister(a) as usize]
            } else {
                self.r_cap[a as usize]
            };
            if residual > 0.0 && self.tree[j] == self.tree[i] && self.parent[j] != NONE {
                if let Some(d) = self.distance_to_terminal(j, time) {
                    if best.is_none_or(|(_, bd)| d < bd) {
                        best = Some((a, d));
                    }
                }
            }
            a = self.next[a as usize];
        }
        if let Some((a, d)) = best {
            self.parent[i] = a;
            self.timestamp[i] = time;
            self.dist[i] = d + 1;
            return;
        }
        // No parent: i leaves its tree; its children become orphans and the neighbours that
        // could reach it become active again.
        self.tree[i] = Tree::Free;
        self.parent[i] = NONE;
        let mut a = self.first[i];
        while a != NONE {
            let j = self.head[a as usize] as usize;
            if self.tree[j] == if in_source { Tree::Source } else { Tree::Sink } {
                let residual = if in_source {
                    self.r_cap[Self::sister(a) as usize]
                } else {
                    self.r_cap[a as usize]
                };
                if residual > 0.0 && !self.active[j] {
                    self.active[j] = true;
                    queue.push_back(j as u32);
                }
                let pj = self.parent[j];
                if pj != TERMINAL
                    && pj != ORPHAN
                    && pj != NONE
                    && self.head[pj as usize] as usize == i
                {
                    self.parent[j] = ORPHAN;
                    orphans.push_back(j as u32);
                }
            }
            a = self.next[a as usize];
        }
    }

    /// The distance from `j` to its terminal through valid parents, or None when its way
    /// passes an orphan. Nodes on the way are stamped with `time` and their distance.
    fn distance_to_terminal(&mut self, j: usize, time: u64) -> Option<u32> {
        let mut d = 0u32;
        let mut x = j;
        loop {
            if self.timestamp[x] == time {
                d += self.dist[x];
                break;
            }
            let p = self.parent[x];
            d += 1;
            if p == TERMINAL {
                self.timestamp[x] = time;
                self.dist[x] = 1;
                break;
            }
            if p == ORPHAN || p == NONE {
                return None;
            }
            x = self.head[p as usize] as usize;
        }
        // Stamp the way.
        let total = d;
        let mut x = j;
        let mut left = total;
        while self.timestamp[x] != time {
            self.timestamp[x] = time;
            self.dist[x] = left;
            left -= 1;
            x = self.head[self.parent[x] as usize] as usize;
        }
        Some(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rng;

    /// A random graph as (terminal capacities, edges).
    type Spec = (Vec<(f64, f64)>, Vec<(usize, usize, f64, f64)>);

    /// Integral capacities (many ties) for even seeds, fractional ones for odd seeds.
    fn random(n: usize, m: usize, seed: u64) -> Spec {
        let mut rng = Rng::new(seed);
        let mut value = |scale: f64| {
            let v = rng.f64() * scale;
            if seed.is_multiple_of(2) {
                v.round()
            } else {
                v
            }
        };
        let t = (0..n)
            .map(|_| {
                let s = value(20.0) - 10.0;
                let k = value(20.0) - 10.0;
                (s.max(0.0), k.max(0.0))
            })
            .collect();
        let mut e = Vec::new();
        let mut rng = Rng::new(seed ^ 0xabc);
        while e.len() < m {
            let (i, j) = (rng.below(n), rng.below(n));
            if i != j {
                e.push((i, j, (rng.f64() * 8.0).round(), rng.f64() * 8.0));
            }
        }
        (t, e)
    }

    fn build((t, e): &Spec) -> Graph {
        let mut g = Graph::new(t.len(), e.len());
        for (i, (s, k)) in t.iter().enumerate() {
            g.add_terminal(i, *s, *k);
        }
        for &(i, j, c, r) in e {
            g.add_edge(i, j, c, r);
        }
        g
    }

    /// The capacity of the cut that puts `source_side` with the source.
    fn cut_value((t, e): &Spec, source_side: &[bool]) -> f64 {
        let mut v = 0.0;
        for (i, (s, k)) in t.iter().enumerate() {
            v += if source_side[i] { *k } else { *s };
        }
        for &(i, j, c, r) in e {
            if source_side[i] && !source_side[j] {
                v += c;
            }
            if source_side[j] && !source_side[i] {
                v += r;
            }
        }
        v
    }

    #[test]
    fn equals_the_exhaustive_minimum_cut_on_small_graphs() {
        for seed in 0..300 {
            let n = 2 + (seed as usize % 9);
            let spec = random(n, 2 * n, seed);
            let mut g = build(&spec);
            let flow = g.maxflow();
            let best = (0..1u32 << n)
                .map(|bits| {
                    let side: Vec<bool> = (0..n).map(|i| bits >> i & 1 == 1).collect();
                    cut_value(&spec, &side)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                (flow - best).abs() < 1e-9,
                "seed {seed}: flow {flow}, min cut {best}"
            );
            let side: Vec<bool> = (0..n).map(|i| g.is_source_side(i)).collect();
            let got = cut_value(&spec, &side);
            assert!(
                (got - best).abs() < 1e-9,
                "seed {seed}: the cut found is {got}, not {best}"
            );
        }
    }

    /// Edmonds–Karp on an adjacency matrix: the plain reference.
    fn edmonds_karp((t, e): &Spec) -> f64 {
        let n = t.len() + 2;
        let (s, k) = (n - 2, n - 1);
        let mut cap = vec![vec![0.0f64; n]; n];
        for (i, (a, b)) in t.iter().enumerate() {
            cap[s][i] += a;
            cap[i][k] += b;
        }
        for &(i, j, c, r) in e {
            cap[i][j] += c;
            cap[j][i] += r;
        }
        let mut flow = 0.0;
        loop {
            let mut prev = vec![usize::MAX; n];
            prev[s] = s;
            let mut q = VecDeque::from([s]);
            while let Some(u) = q.pop_front() {
                for v in 0..n {
                    if prev[v] == usize::MAX && cap[u][v] > 1e-12 {
                        prev[v] = u;
                        q.push_back(v);
                    }
                }
            }
            if prev[k] == usize::MAX {
                return flow;
            }
            let mut f = f64::INFINITY;
            let mut v = k;
            while v != s {
                f = f.min(cap[prev[v]][v]);
                v = prev[v];
            }
            let mut v = k;
            while v != s {
                cap[prev[v]][v] -= f;
                cap[v][prev[v]] += f;
                v = prev[v];
            }
            flow += f;
        }
    }

    #[test]
    fn equals_augmenting_paths_on_larger_graphs() {
        for seed in 0..20 {
            let n = 150;
            let spec = random(n, 600, 1000 + seed);
            let ours = build(&spec).maxflow();
            let reference = edmonds_karp(&spec);
            assert!(
                (ours - reference).abs() < 1e-6,
                "seed {seed}: {ours} vs {reference}"
            );
        }
    }

    #[test]
    fn a_grid_splits_along_its_weakest_column() {
        // 6 x 4 grid, source on the left column, sink on the right, weak edges between
        // columns 3 and 4.
        let (w, h) = (6, 4);
        let mut g = Graph::new(w * h, 2 * w * h);
        for y in 0..h {
            g.add_terminal(y * w, 100.0, 0.0);
            g.add_terminal(y * w + w - 1, 0.0, 100.0);
            for x in 0..w - 1 {
                let c = if x == 3 { 1.0 } else { 10.0 };
                g.add_edge(y * w + x, y * w + x + 1, c, c);
            }
        }
        for y in 0..h - 1 {
            for x in 0..w {
                g.add_edge(y * w + x, (y + 1) * w + x, 10.0, 10.0);
            }
        }
        assert!((g.maxflow() - 4.0).abs() < 1e-12);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(g.is_source_side(y * w + x), x <= 3, "({x}, {y})");
            }
        }
    }
}
