//! Per-kernel timing (`Gpu::profile_kernels`): every pass of a profiled device is counted under
//! its kernel's name with a positive time, results are unchanged, passes beyond the query set
//! are counted as unprofiled rather than failing, and a device that was never asked records
//! nothing.

use comvs_worker::gpu::Gpu;
use comvs_worker::gpu::profile::PROFILED_PASSES;
use comvs_worker::gpu::scan::{Scan, exclusive_scan_cpu};

fn scan_once(gpu: &Gpu, scan: &Scan, values: &[u32]) -> Vec<u32> {
    let buf = gpu.upload("scan values", values).unwrap();
    let plan = scan.plan(gpu, values.len() as u32).unwrap();
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    scan.record(gpu, &mut enc, &plan, &buf).unwrap();
    gpu.queue.submit([enc.finish()]);
    gpu.read_back(&buf).unwrap()
}

#[test]
fn profiled_passes_are_timed_per_kernel() {
    let gpu = Gpu::new().unwrap();
    if !gpu.features.contains(wgpu::Features::TIMESTAMP_QUERY) {
        // Refused with a clear error, never a silent empty profile.
        assert!(gpu.profile_kernels().is_err());
        panic!(
            "{} has no timestamp queries: nothing to test",
            gpu.adapter.name
        );
    }
    let scan = Scan::new(&gpu).unwrap();
    let values: Vec<u32> = (0..100_000).map(|i| i % 7).collect();
    // Not profiling: nothing recorded.
    assert_eq!(scan_once(&gpu, &scan, &values), exclusive_scan_cpu(&values));
    gpu.collect_kernel_times().unwrap();
    assert_eq!(gpu.take_kernel_times(), (Vec::new(), 0));

    gpu.profile_kernels().unwrap();
    assert!(gpu.profiling_kernels());
    assert_eq!(scan_once(&gpu, &scan, &values), exclusive_scan_cpu(&values));
    gpu.collect_kernel_times().unwrap();
    let (times, unprofiled) = gpu.take_kernel_times();
    assert_eq!(unprofiled, 0);
    let names: Vec<_> = times.iter().map(|t| t.kernel).collect();
    // scan_blocks.wgsl, or its subgroup twin on a CPU device.
    assert!(
        names.iter().any(|n| n.starts_with("scan_blocks")),
        "{names:?}"
    );
    assert!(
        times.iter().all(|t| t.passes > 0 && t.seconds > 0.0),
        "{times:?}"
    );
    assert!(
        times.windows(2).all(|w| w[0].seconds >= w[1].seconds),
        "not longest first"
    );

    // More passes than the query set holds before a collection: the rest run unprofiled.
    let small: Vec<u32> = vec![1; 10];
    let per_scan = {
        scan_once(&gpu, &scan, &small);
        gpu.collect_kernel_times().unwrap();
        gpu.take_kernel_times()
            .0
            .iter()
            .map(|t| t.passes)
            .sum::<u64>()
    };
    let scans = PROFILED_PASSES as u64 / per_scan + 2;
    for _ in 0..scans {
        assert_eq!(scan_once(&gpu, &scan, &small), exclusive_scan_cpu(&small));
    }
    gpu.collect_kernel_times().unwrap();
    let (times, unprofiled) = gpu.take_kernel_times();
    let profiled: u64 = times.iter().map(|t| t.passes).sum();
    assert_eq!(profiled, PROFILED_PASSES as u64);
    assert_eq!(profiled + unprofiled, scans * per_scan);

    // Discarded passes are not counted.
    scan_once(&gpu, &scan, &small);
    gpu.discard_kernel_passes();
    gpu.collect_kernel_times().unwrap();
    assert_eq!(gpu.take_kernel_times(), (Vec::new(), 0));
}
