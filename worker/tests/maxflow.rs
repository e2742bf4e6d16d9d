//! Boykov–Kolmogorov max-flow against petgraph's Dinic on random graphs, and the cut it returns
//! against its own flow value.

use comvs_core::testing::Rng;
use comvs_worker::mesh::maxflow::{MaxFlow, Segment};
use petgraph::graph::{DiGraph, NodeIndex};

struct Case {
    n: usize,
    edges: Vec<(u32, u32, u32, u32)>,
    terminals: Vec<(u32, u32)>,
}

fn random_case(rng: &mut Rng, n: usize, degree: usize) -> Case {
    let mut edges = Vec::new();
    for u in 0..n as u32 {
        for _ in 0..degree {
            let v = (rng.next_u64() % n as u64) as u32;
            if v != u {
                edges.push((
                    u,
                    v,
                    (rng.next_u64() % 10) as u32,
                    (rng.next_u64() % 10) as u32,
                ));
            }
        }
    }
    let terminals = (0..n).map(|_| {
        let r = rng.next_u64() % 4;
        match r {
            0 => ((rng.next_u64() % 20) as u32, 0),
            1 => (0, (rng.next_u64() % 20) as u32),
            2 => ((rng.next_u64() % 20) as u32, (rng.next_u64() % 20) as u32),
            _ => (0, 0),
        }
    });
    Case {
        n,
        edges,
        terminals: terminals.collect(),
    }
}

fn reference_flow(c: &Case) -> u64 {
    let mut g = DiGraph::<(), u64>::new();
    let nodes: Vec<NodeIndex> = (0..c.n + 2).map(|_| g.add_node(())).collect();
    let (s, t) = (nodes[c.n], nodes[c.n + 1]);
    for &(u, v, uv, vu) in &c.edges {
        g.add_edge(nodes[u as usize], nodes[v as usize], uv as u64);
        g.add_edge(nodes[v as usize], nodes[u as usize], vu as u64);
    }
    for (u, &(cs, ct)) in c.terminals.iter().enumerate() {
        g.add_edge(s, nodes[u], cs as u64);
        g.add_edge(nodes[u], t, ct as u64);
    }
    petgraph::algo::dinics(&g, s, t).0
}

fn solve(c: &Case) -> MaxFlow {
    let mut mf = MaxFlow::new(c.n, c.edges.len());
    for &(u, v, uv, vu) in &c.edges {
        mf.add_edge(u, v, uv as f32, vu as f32);
    }
    for (u, &(cs, ct)) in c.terminals.iter().enumerate() {
        mf.add_terminal(u as u32, cs as f32, ct as f32);
    }
    mf.solve();
    mf
}

/// Capacity of the cut the solver's segmentation defines.
fn cut_capacity(c: &Case, mf: &MaxFlow) -> u64 {
    let side = |u: u32| mf.segment(u);
    let mut cap = 0u64;
    for &(u, v, uv, vu) in &c.edges {
        match (side(u), side(v)) {
            (Segment::Source, Segment::Sink) => cap += uv as u64,
            (Segment::Sink, Segment::Source) => cap += vu as u64,
            _ => {}
        }
    }
    for (u, &(cs, ct)) in c.terminals.iter().enumerate() {
        cap += match side(u as u32) {
            Segment::Source => ct as u64,
            Segment::Sink => cs as u64,
        };
    }
    cap
}

#[test]
fn matches_dinic_on_random_graphs() {
    let mut rng = Rng::new(12);
    for (k, (n, degree)) in [
        (1, 0),
        (2, 1),
        (5, 2),
        (20, 3),
        (100, 4),
        (500, 4),
        (2000, 3),
    ]
    .into_iter()
    .enumerate()
    {
        for rep in 0..4 {
            let c = random_case(&mut rng, n, degree);
            let mf = solve(&c);
            let want = reference_flow(&c);
            assert_eq!(mf.flow() as u64, want, "case {k}.{rep} ({n} nodes)");
            assert_eq!(
                cut_capacity(&c, &mf),
                want,
                "case {k}.{rep}: the cut is a minimum cut"
            );
        }
    }
}

#[test]
fn grid_segmentation_separates_two_seeds() {
    // A 30×30 grid with strong links except along a vertical seam of weak links.
    let n = 30u32;
    let mut mf = MaxFlow::new((n * n) as usize, (2 * n * n) as usize);
    let id = |x: u32, y: u32| y * n + x;
    for y in 0..n {
        for x in 0..n {
            if x + 1 < n {
                let w = if x == 14 { 1.0 } else { 100.0 };
                mf.add_edge(id(x, y), id(x + 1, y), w, w);
            }
            if y + 1 < n {
                mf.add_edge(id(x, y), id(x, y + 1), 100.0, 100.0);
            }
        }
    }
    mf.add_terminal(id(0, 15), 1e6, 0.0);
    mf.add_terminal(id(29, 15), 0.0, 1e6);
    let flow = mf.solve();
    assert_eq!(flow, 30.0);
    for y in 0..n {
        for x in 0..n {
            let want = if x <= 14 {
                Segment::Source
            } else {
                Segment::Sink
            };
            assert_eq!(mf.segment(id(x, y)), want, "({x}, {y})");
        }
    }
}
