//! Device time per kernel, from timestamp queries: what benchmarks print to show where an
//! iteration's time goes. Off unless [`Gpu::profile_kernels`] turns it on; then every compute
//! pass [`Kernel`](super::Kernel) records writes a timestamp at its start and end, up to
//! [`PROFILED_PASSES`] passes between two [`Gpu::collect_kernel_times`] (the passes past that
//! run unprofiled and are counted). Collecting is a read-back: call it where the caller
//! waits anyway.

use std::collections::BTreeMap;

use super::{Gpu, GpuError};

/// Passes profiled between two collections (two queries each, wgpu's query-set maximum).
pub const PROFILED_PASSES: u32 = wgpu::QUERY_SET_MAX_QUERIES / 2;

/// Device time of one kernel, summed over its passes.
#[derive(Debug, Clone, PartialEq)]
pub struct KernelTime {
    pub kernel: &'static str,
    pub passes: u64,
    pub seconds: f64,
}

pub(super) struct Profiler {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    /// The kernel of each pass recorded since the last collection: pass `i` wrote queries
    /// `2i` and `2i + 1`.
    passes: Vec<&'static str>,
    totals: BTreeMap<&'static str, (u64, f64)>,
    unprofiled: u64,
}

impl Gpu {
    /// Turns per-kernel timing on (benchmarks). Fails on an adapter without timestamp
    /// queries.
    pub fn profile_kernels(&self) -> Result<(), GpuError> {
        if !self.features.contains(wgpu::Features::TIMESTAMP_QUERY) {
            return Err(GpuError::Shader {
                name: "kernel profile".into(),
                message: format!("{} has no TIMESTAMP_QUERY", self.adapter.name),
            });
        }
        let queries = self.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("kernel profile"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * PROFILED_PASSES,
        });
        let resolved = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kernel profile resolved"),
            size: 2 * PROFILED_PASSES as u64 * 8,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        *self.profiler.lock().unwrap_or_else(|e| e.into_inner()) = Some(Profiler {
            queries,
            resolved,
            passes: Vec::new(),
            totals: BTreeMap::new(),
            unprofiled: 0,
        });
        Ok(())
    }

    pub fn profiling_kernels(&self) -> bool {
        self.profiler
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some()
    }

    /// The timestamp writes for the next pass of `kernel`, while profiling has room.
    pub(super) fn profile_pass(&self, kernel: &'static str) -> Option<(wgpu::QuerySet, u32)> {
        let mut guard = self.profiler.lock().unwrap_or_else(|e| e.into_inner());
        let p = guard.as_mut()?;
        if p.passes.len() as u32 >= PROFILED_PASSES {
            p.unprofiled += 1;
            return None;
        }
        p.passes.push(kernel);
        Some((p.queries.clone(), 2 * (p.passes.len() as u32 - 1)))
    }

    /// Adds the passes recorded since the last collection to the totals. Every pass recorded
    /// so far must have been submitted. A read-back (it waits for the queue).
    pub fn collect_kernel_times(&self) -> Result<(), GpuError> {
        let mut guard = self.profiler.lock().unwrap_or_else(|e| e.into_inner());
        let Some(p) = guard.as_mut() else {
            return Ok(());
        };
        if p.passes.is_empty() {
            return Ok(());
        }
        let n = 2 * p.passes.len() as u32;
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.resolve_query_set(&p.queries, 0..n, &p.resolved, 0);
        let ticks = self.storage::<u32>("kernel profile ticks", 2 * n as usize)?;
        enc.copy_buffer_to_buffer(&p.resolved, 0, &ticks.buffer, 0, n as u64 * 8);
        self.queue.submit([enc.finish()]);
        let words = self.read_back(&ticks)?;
        let period = self.queue.get_timestamp_period() as f64 * 1e-9;
        for (i, kernel) in p.passes.drain(..).enumerate() {
            let tick = |k: usize| words[2 * k] as u64 | (words[2 * k + 1] as u64) << 32;
            let (start, end) = (tick(2 * i), tick(2 * i + 1));
            let e = p.totals.entry(kernel).or_default();
            e.0 += 1;
            e.1 += end.saturating_sub(start) as f64 * period;
        }
        Ok(())
    }

    /// Forgets the passes recorded since the last collection, and those that found no room
    /// (work the caller does not want counted). Every pass recorded so far must have been
    /// submitted.
    pub fn discard_kernel_passes(&self) {
        if let Some(p) = self
            .profiler
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_mut()
        {
            p.passes.clear();
            p.unprofiled = 0;
        }
    }

    /// The collected totals, longest first, and how many passes ran unprofiled; resets both.
    pub fn take_kernel_times(&self) -> (Vec<KernelTime>, u64) {
        let mut guard = self.profiler.lock().unwrap_or_else(|e| e.into_inner());
        let Some(p) = guard.as_mut() else {
            return (Vec::new(), 0);
        };
        let mut times: Vec<KernelTime> = std::mem::take(&mut p.totals)
            .into_iter()
            .map(|(kernel, (passes, seconds))| KernelTime {
                kernel,
                passes,
                seconds,
            })
            .collect();
        times.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
        (times, std::mem::take(&mut p.unprofiled))
    }
}
