//! `comvs-worker`: the GPU worker process of the CoMVS-GS service.
//!
//! `comvs-worker --server URL --token T` pulls jobs from the server and runs them; several
//! workers on several machines may serve one server.

fn main() -> std::process::ExitCode {
    // SAFETY: first thing in main; no other thread exists yet.
    unsafe { comvs_worker::gpu::device::quiet_headless_vulkan() };
    comvs_worker::agent::cli::main()
}
