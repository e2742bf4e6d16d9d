//! What the end-to-end tests share: a child process killed on drop, and the server process.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// A child process, SIGKILLed and reaped on drop.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `e2e-server` on `listen` (`127.0.0.1:0`: any port) with one client and one worker
/// token; returns it once it listens, and its URL. A server that does not start (a store that
/// fails its integrity check, say) panics with what it printed.
pub fn server(
    data: &Path,
    listen: &str,
    (client, worker): (&str, &str),
    extra: &[&str],
) -> (Proc, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_e2e-server"))
        .arg("--data")
        .arg(data)
        .args(["--listen", listen])
        .args(["--client-token", client, "--worker-token", worker])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("the server did not start: {line:?}"))
        .to_owned();
    (Proc(child), url)
}
