//! `comvs-worker`, built inside the end-to-end test package.
fn main() -> std::process::ExitCode {
    comvs_worker::agent::cli::main()
}
