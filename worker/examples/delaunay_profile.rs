//! Tetrahedralizes N uniform random points (for profiling: `perf record`).
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(200_000, |s| s.parse().unwrap());
    let mut rng = comvs_core::testing::Rng::new(1);
    let pts: Vec<[f64; 3]> = (0..n).map(|_| [rng.f64(), rng.f64(), rng.f64()]).collect();
    let t = std::time::Instant::now();
    let dt = comvs_worker::mesh::delaunay::Delaunay::build(&pts).unwrap();
    println!(
        "{n} points: {:.2} s, {} tets",
        t.elapsed().as_secs_f64(),
        dt.finite_count()
    );
}
