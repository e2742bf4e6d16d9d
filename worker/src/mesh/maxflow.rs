//! Boykov–Kolmogorov max-flow / min-cut (Boykov & Kolmogorov, PAMI 2004) on a flat graph with
//! f32 capacities, as the graph cut of the meshing stage needs: millions of nodes (one per
//! tetrahedron), four arcs each, terminal weights on many nodes.
//!
//! Storage is struct-of-arrays with u32 indices: arcs come in sister pairs (`a ^ 1`), each node's
//! arcs form a singly linked list. Two search trees grow from the terminals; augmenting along a
//! found path saturates arcs whose nodes become orphans, and adoption re-attaches orphans or frees
//! them. Distances with timestamps keep adoption paths short.

use std::collections::VecDeque;

const NONE: u32 = u32::MAX;
/// `parent` of a node attached directly to its terminal.
const TERMINAL: u32 = u32::MAX - 1;
/// `parent` of a node whose path to its terminal was cut.
const ORPHAN: u32 = u32::MAX - 2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Segment {
    Source,
    Sink,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tree {
    Free,
    Source,
    Sink,
}

pub struct MaxFlow {
    first: Vec<u32>,
    next: Vec<u32>,
    head: Vec<u32>,
    residual: Vec<f32>,
    /// Residual terminal capacity: > 0 from the source, < 0 to the sink.
    terminal: Vec<f32>,
    flow: f64,
    tree: Vec<Tree>,
    parent: Vec<u32>,
    timestamp: Vec<u32>,
    dist: Vec<u32>,
    active: VecDeque<u32>,
    in_active: Vec<bool>,
    orphans: VecDeque<u32>,
    time: u32,
}

impl MaxFlow {
    pub fn new(nodes: usize, arcs_hint: usize) -> Self {
        Self {
            first: vec![NONE; nodes],
            next: Vec::with_capacity(arcs_hint * 2),
            head: Vec::with_capacity(arcs_hint * 2),
            residual: Vec::with_capacity(arcs_hint * 2),
            terminal: vec![0.0; nodes],
            flow: 0.0,
            tree: vec![Tree::Free; nodes],
            parent: vec![NONE; nodes],
            timestamp: vec![0; nodes],
            dist: vec![0; nodes],
            active: VecDeque::new(),
            in_active: vec![false; nodes],
            orphans: VecDeque::new(),
            time: 0,
        }
    }

    pub fn node_count(&self) -> usize {
        self.first.len()
    }

    /// An edge u–v with capacity `uv` from u to v and `vu` back.
    pub fn add_edge(&mut self, u: u32, v: u32, uv: f32, vu: f32) {
        debug_assert!(u != v && uv >= 0.0 && vu >= 0.0);
        let a = self.head.len() as u32;
        self.head.push(v);
        self.residual.push(uv);
        self.next.push(self.first[u as usize]);
        self.first[u as usize] = a;
        self.head.push(u);
        self.residual.push(vu);
        self.next.push(self.first[v as usize]);
        self.first[v as usize] = a + 1;
    }

    /// Adds capacity from the source and to the sink at `u`.
    pub fn add_terminal(&mut self, u: u32, source: f32, sink: f32) {
        debug_assert!(source >= 0.0 && sink >= 0.0);
        let t = &mut self.terminal[u as usize];
        let (s, k) = if *t > 0.0 {
            (*t + source, sink)
        } else {
            (source, sink - *t)
        };
        self.flow += s.min(k) as f64;
        *t = s - k;
    }

    pub fn flow(&self) -> f64 {
        self.flow
    }

    /// Which side of the minimum cut `u` is on (nodes reached by neither tree go to the sink).
    pub fn segment(&self, u: u32) -> Segment {
        if self.tree[u as usize] == Tree::Source {
            Segment::Source
        } else {
            Segment::Sink
        }
    }

    fn activate(&mut self, u: u32) {
        if !self.in_active[u as usize] {
            self.in_active[u as usize] = true;
            self.active.push_back(u);
        }
    }

    /// Runs to the maximum flow; returns its value.
    pub fn solve(&mut self) -> f64 {
        for u in 0..self.node_count() as u32 {
            let t = self.terminal[u as usize];
            if t != 0.0 {
                self.tree[u as usize] = if t > 0.0 { Tree::Source } else { Tree::Sink };
                self.parent[u as usize] = TERMINAL;
                self.dist[u as usize] = 1;
                self.activate(u);
            }
        }
        let mut current: Option<u32> = None;
        loop {
            // Pick an active node that is still in a tree.
            let u = match current.filter(|&u| self.parent[u as usize] != NONE) {
                Some(u) => u,
                None => {
                    let mut found = None;
                    while let Some(u) = self.active.pop_front() {
                        self.in_active[u as usize] = false;
                        if self.parent[u as usize] != NONE {
                            found = Some(u);
                            break;
                        }
                    }
                    match found {
                        Some(u) => u,
                        None => break,
                    }
                }
            };
            current = None;
            // Growth: look for an arc into the other tree.
            let mut bridge = NONE;
            let tree_u = self.tree[u as usize];
            let mut a = self.first[u as usize];
            while a != NONE {
                let v = self.head[a as usize];
                let cap = if tree_u == Tree::Source {
                    self.residual[a as usize]
                } else {
                    self.residual[(a ^ 1) as usize]
                };
                if cap > 0.0 {
                    match self.tree[v as usize] {
                        Tree::Free => {
                            self.tree[v as usize] = tree_u;
                            self.parent[v as usize] = a ^ 1;
                            self.timestamp[v as usize] = self.timestamp[u as usize];
                            self.dist[v as usize] = self.dist[u as usize] + 1;
                            self.activate(v);
                        }
                        t if t != tree_u => {
                            bridge = if tree_u == Tree::Source { a } else { a ^ 1 };
                            break;
                        }
                        _ => {
                            // Same tree: take the shorter path (the distance heuristic).
                            if self.timestamp[v as usize] <= self.timestamp[u as usize]
                                && self.dist[v as usize] > self.dist[u as usize]
                            {
                                self.parent[v as usize] = a ^ 1;
                                self.timestamp[v as usize] = self.timestamp[u as usize];
                                self.dist[v as usize] = self.dist[u as usize] + 1;
                            }
                        }
                    }
                }
                a = self.next[a as usize];
            }
            self.time += 1;
            if bridge != NONE {
                // Keep growing from u next time: it may have more bridges.
                self.in_active[u as usize] = true;
                self.active.push_front(u);
                self.augment(bridge);
                self.adopt();
                // u was re-queued at the front; let the loop pop it.
            }
        }
        self.flow
    }

    /// Pushes the bottleneck flow along source → … → tail(bridge) → head(bridge) → … → sink.
    fn augment(&mut self, bridge: u32) {
        let s_end = self.head[(bridge ^ 1) as usize];
        let t_end = self.head[bridge as usize];
        let mut bottleneck = self.residual[bridge as usize];
        // Source side: flow goes parent → node, on the sister of the parent arc.
        let mut u = s_end;
        loop {
            let a = self.parent[u as usize];
            if a == TERMINAL {
                bottleneck = bottleneck.min(self.terminal[u as usize]);
                break;
            }
            bottleneck = bottleneck.min(self.residual[(a ^ 1) as usize]);
            u = self.head[a as usize];
        }
        let mut u = t_end;
        loop {
            let a = self.parent[u as usize];
            if a == TERMINAL {
                bottleneck = bottleneck.min(-self.terminal[u as usize]);
                break;
            }
            bottleneck = bottleneck.min(self.residual[a as usize]);
            u = self.head[a as usize];
        }
        self.residual[bridge as usize] -= bottleneck;
        self.residual[(bridge ^ 1) as usize] += bottleneck;
        let mut u = s_end;
        loop {
            let a = self.parent[u as usize];
            if a == TERMINAL {
                self.terminal[u as usize] -= bottleneck;
                if self.terminal[u as usize] <= 0.0 {
                    self.terminal[u as usize] = 0.0;
                    self.make_orphan(u);
                }
                break;
            }
            self.residual[a as usize] += bottleneck;
            self.residual[(a ^ 1) as usize] -= bottleneck;
            if self.residual[(a ^ 1) as usize] <= 0.0 {
                self.make_orphan(u);
            }
            u = self.head[a as usize];
        }
        let mut u = t_end;
        loop {
            let a = self.parent[u as usize];
            if a == TERMINAL {
                self.terminal[u as usize] += bottleneck;
                if self.terminal[u as usize] >= 0.0 {
                    self.terminal[u as usize] = 0.0;
                    self.make_orphan(u);
                }
                break;
            }
            self.residual[(a ^ 1) as usize] += bottleneck;
            self.residual[a as usize] -= bottleneck;
            if self.residual[a as usize] <= 0.0 {
                self.make_orphan(u);
            }
            u = self.head[a as usize];
        }
        self.flow += bottleneck as f64;
    }

    fn make_orphan(&mut self, u: u32) {
        self.parent[u as usize] = ORPHAN;
        self.orphans.push_front(u);
    }

    /// Re-attaches every orphan to its tree through a node that still reaches the terminal, or
    /// frees it (and orphans its children).
    fn adopt(&mut self) {
        while let Some(u) = self.orphans.pop_front() {
            let tree_u = self.tree[u as usize];
            let mut best = NONE;
            let mut best_dist = u32::MAX;
            let mut a = self.first[u as usize];
            while a != NONE {
                let v = self.head[a as usize];
                // The arc v → u (source tree) or u → v (sink tree) must have residual capacity.
                let cap = if tree_u == Tree::Source {
                    self.residual[(a ^ 1) as usize]
                } else {
                    self.residual[a as usize]
                };
                if cap > 0.0
                    && self.tree[v as usize] == tree_u
                    && self.parent[v as usize] != NONE
                    && let Some(d) = self.origin_distance(v).filter(|&d| d < best_dist)
                {
                    best = a;
                    best_dist = d;
                }
                a = self.next[a as usize];
            }
            if best != NONE {
                self.parent[u as usize] = best;
                self.timestamp[u as usize] = self.time;
                self.dist[u as usize] = best_dist + 1;
                continue;
            }
            // No parent: free u; its children become orphans, its tree neighbours active.
            let mut a = self.first[u as usize];
            while a != NONE {
                let v = self.head[a as usize];
                if self.tree[v as usize] == tree_u {
                    let p = self.parent[v as usize];
                    if p != NONE && p != TERMINAL && p != ORPHAN && self.head[p as usize] == u {
                        self.make_orphan(v);
                    }
                    let cap = if tree_u == Tree::Source {
                        self.residual[(a ^ 1) as usize]
                    } else {
                        self.residual[a as usize]
                    };
                    if cap > 0.0 {
                        self.activate(v);
                    }
                }
                a = self.next[a as usize];
            }
            self.tree[u as usize] = Tree::Free;
            self.parent[u as usize] = NONE;
        }
    }

    /// Distance from `v` to its terminal if its parent chain reaches it, marking the chain
    /// with the current time so later queries stop early.
    fn origin_distance(&mut self, v: u32) -> Option<u32> {
        let mut d = 0u32;
        let mut w = v;
        loop {
            if self.timestamp[w as usize] == self.time {
                d += self.dist[w as usize];
                break;
            }
            let p = self.parent[w as usize];
            if p == TERMINAL {
                self.timestamp[w as usize] = self.time;
                self.dist[w as usize] = 1;
                d += 1;
                break;
            }
            if p == ORPHAN || p == NONE {
                return None;
            }
            d += 1;
            w = self.head[p as usize];
        }
        // Mark the chain.
        let mut w = v;
        let mut k = d;
        while self.timestamp[w as usize] != self.time {
            self.timestamp[w as usize] = self.time;
            self.dist[w as usize] = k;
            k -= 1;
            w = self.head[self.parent[w as usize] as usize];
        }
        Some(d)
    }
}
