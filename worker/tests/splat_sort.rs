//! The rasterizer's GPU exclusive scan and stable radix sort against their CPU twins on sizes
//! 0, 1, one below / at / one past a block of 256, and one needing more than 65,535
//! workgroups (the folded 2-D launch); scratch buffers poisoned beforehand. Both kernel sets
//! (workgroup memory, and subgroup broadcasts on a CPU device) scan and sort every case.

mod splat_scene;

use comvs_core::testing::Rng;
use comvs_worker::gpu::lanes::broadcast_lanes;
use comvs_worker::gpu::scan::{Scan, exclusive_scan_cpu};
use comvs_worker::gpu::sort::{RadixSort, key_bits, sort_pairs_cpu};
use splat_scene::gpu;

const POISON: u32 = 0xDEAD_BEEF;
/// 256 × 65,535 + 1: one element more than 65,535 workgroups of 256 can hold.
const PAST_WORKGROUP_LIMIT: usize = 256 * 65_535 + 1;

#[test]
fn scan_matches_cpu_on_awkward_sizes() {
    for (scan, _) in kernel_sets() {
        scan_cases(&scan);
    }
}

fn scan_cases(scan: &Scan) {
    let gpu = gpu();
    let mut rng = Rng::new(21);
    for n in [0usize, 1, 255, 256, 257, 65_537, PAST_WORKGROUP_LIMIT] {
        let values: Vec<u32> = (0..n).map(|_| (rng.next_u64() % 17) as u32).collect();
        let buf = gpu.upload("scan values", &values).unwrap();
        let plan = scan.plan(gpu, n as u32).unwrap();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        scan.record(gpu, &mut enc, &plan, &buf).unwrap();
        gpu.queue.submit([enc.finish()]);
        let got = gpu.read_back(&buf).unwrap();
        let want = exclusive_scan_cpu(&values);
        assert_eq!(got.len(), want.len());
        if let Some(i) = (0..n).find(|&i| got[i] != want[i]) {
            panic!("n = {n}: index {i}: gpu {} cpu {}", got[i], want[i]);
        }
    }
}

fn sort_case(sort: &RadixSort, scan: &Scan, rng: &mut Rng, n: usize, bits: u32, key_range: u64) {
    let gpu = gpu();
    let keys: Vec<u32> = (0..n)
        .map(|_| (rng.next_u64() % key_range) as u32)
        .collect();
    let values: Vec<u32> = (0..n as u32).collect();
    let k = gpu.upload("keys", &keys).unwrap();
    let v = gpu.upload("values", &values).unwrap();
    let tk = gpu.upload("tmp keys", &vec![POISON; n]).unwrap();
    let tv = gpu.upload("tmp values", &vec![POISON; n]).unwrap();
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    sort.record(gpu, scan, &mut enc, n as u32, bits, &k, &v, &tk, &tv)
        .unwrap();
    gpu.queue.submit([enc.finish()]);
    let (want_k, want_v) = sort_pairs_cpu(&keys, &values, bits);
    let got_k = gpu.read_back(&k).unwrap();
    let got_v = gpu.read_back(&v).unwrap();
    if let Some(i) = (0..n).find(|&i| got_k[i] != want_k[i] || got_v[i] != want_v[i]) {
        panic!(
            "n = {n}, bits = {bits}: index {i}: gpu ({}, {}) cpu ({}, {})",
            got_k[i], got_v[i], want_k[i], want_v[i]
        );
    }
}

/// The scans and sorts to check: the workgroup kernels, and the subgroup kernels where the
/// device uses them (every CPU device with subgroups, lavapipe included, must).
fn kernel_sets() -> Vec<(Scan, RadixSort)> {
    let gpu = gpu();
    let lanes = broadcast_lanes(gpu);
    if gpu.is_cpu() && gpu.features.contains(wgpu::Features::SUBGROUP) {
        assert!(
            lanes.is_some(),
            "a CPU device with subgroups uses the subgroup kernels"
        );
    }
    let set = |lanes| {
        (
            Scan::with_subgroup_blocks(gpu, lanes).unwrap(),
            RadixSort::with_subgroup_kernels(gpu, lanes).unwrap(),
        )
    };
    let mut out = vec![set(None)];
    if lanes.is_some() {
        out.push(set(lanes));
    }
    out
}

#[test]
fn radix_sort_is_stable_and_matches_cpu() {
    for (scan, sort) in kernel_sets() {
        let mut rng = Rng::new(22);
        // Full 32-bit keys (the depth pass) with many duplicates to exercise stability, and
        // an odd number of passes (10-bit tile ids → 3 passes, result copied back).
        for n in [0usize, 1, 2, 7, 8, 9, 255, 256, 257, 5_000] {
            sort_case(&sort, &scan, &mut rng, n, 32, 1 << 32);
            sort_case(&sort, &scan, &mut rng, n, 32, 7);
            sort_case(&sort, &scan, &mut rng, n, 32, 1);
            sort_case(&sort, &scan, &mut rng, n, key_bits(768), 768);
        }
    }
}

#[test]
fn radix_sort_past_the_workgroup_limit() {
    for (scan, sort) in kernel_sets() {
        let mut rng = Rng::new(23);
        // Tile-id sized keys (two passes) over 16.8 M pairs.
        sort_case(&sort, &scan, &mut rng, PAST_WORKGROUP_LIMIT, 8, 256);
    }
}

#[test]
fn key_bits_cover_the_range() {
    assert_eq!(key_bits(0), 0);
    assert_eq!(key_bits(1), 0);
    assert_eq!(key_bits(2), 1);
    assert_eq!(key_bits(768), 10);
    assert_eq!(key_bits(1024), 10);
    assert_eq!(key_bits(1025), 11);
}
