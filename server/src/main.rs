//! `comvs-server`: the CoMVS-GS job-queue service (see `comvs-server --help`).

fn main() -> std::process::ExitCode {
    comvs_server::cli::main()
}
