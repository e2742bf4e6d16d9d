//! `comvs-worker`: the GPU worker process of the CoMVS-GS service.
//!
//! `comvs-worker --server URL --token T` pulls jobs from the server and runs them; several
//! workers on several machines may serve one server.

fn main() -> std::process::ExitCode {
    comvs_worker::agent::cli::main()
}
