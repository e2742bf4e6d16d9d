//! `comvs-server`, built inside the end-to-end test package.
fn main() -> std::process::ExitCode {
    comvs_server::cli::main()
}
