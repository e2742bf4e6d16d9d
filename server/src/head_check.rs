//! Request heads that hyper refuses by itself, with an empty body that is not our JSON error
//! (a `Content-Length` that is not a byte count: 400; `u64::MAX`: 431; a head beyond its
//! buffer: 431), are answered here instead, before the connection reaches hyper: each new
//! connection's first request head is read without consuming it (`peek`) and checked.
//! Later requests on a kept-alive connection are not screened (hyper's own answers apply).

use std::net::SocketAddr;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;

/// Heads larger than this are refused with 431 (hyper's own limit is ~400 KiB).
pub const MAX_HEAD: usize = 64 << 10;
/// How long a client may take to send its first head before it is handed on unscreened
/// (hyper's own timeouts apply from there).
const HEAD_WAIT: Duration = Duration::from_secs(10);

/// A listener whose connections have had their first request head checked.
pub struct ScreenedListener {
    rx: mpsc::Receiver<(TcpStream, SocketAddr)>,
    addr: SocketAddr,
    accept: tokio::task::JoinHandle<()>,
}

impl ScreenedListener {
    pub fn new(listener: TcpListener) -> std::io::Result<Self> {
        let addr = listener.local_addr()?;
        let (tx, rx) = mpsc::channel(256);
        let accept = tokio::spawn(async move {
            loop {
                match listener.accept().await {
                    Ok((stream, peer)) => {
                        let tx = tx.clone();
                        // Screened on their own task: a slow client holds up no one else.
                        tokio::spawn(async move {
                            if let Some(stream) = screen(stream).await {
                                let _ = tx.send((stream, peer)).await;
                            }
                        });
                    }
                    // Out of file descriptors and the like: wait, as axum's own loop does.
                    Err(e) => {
                        tracing::debug!("accept: {e}");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                }
            }
        });
        Ok(Self { rx, addr, accept })
    }
}

impl Drop for ScreenedListener {
    fn drop(&mut self) {
        self.accept.abort();
    }
}

impl axum::serve::Listener for ScreenedListener {
    type Io = TcpStream;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (TcpStream, SocketAddr) {
        match self.rx.recv().await {
            Some(c) => c,
            // The accept task only ends when the listener is dropped.
            None => std::future::pending().await,
        }
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        Ok(self.addr)
    }
}

/// What is wrong with a request head, as (status line, error code, message).
pub fn check_head(head: &[u8]) -> Option<(&'static str, &'static str, String)> {
    let text = String::from_utf8_lossy(head);
    for line in text.split("\r\n").skip(1) {
        let Some((name, value)) = line.split_once(':') else {
            continue;
        };
        if !name.trim().eq_ignore_ascii_case("content-length") {
            continue;
        }
        let value = value.trim();
        let parsed = (!value.is_empty() && value.bytes().all(|b| b.is_ascii_digit()))
            .then(|| value.parse::<u64>().ok())
            .flatten();
        return match parsed {
            None if value.bytes().all(|b| b.is_ascii_digit()) && !value.is_empty() => Some((
                "413 Payload Too Large",
                "too_large",
                format!("Content-Length: {value} bytes is beyond any limit"),
            )),
            None => Some((
                "400 Bad Request",
                "bad_request",
                format!("Content-Length: {value:?} is not a byte count"),
            )),
            // hyper keeps u64::MAX for itself.
            Some(u64::MAX) => Some((
                "413 Payload Too Large",
                "too_large",
                format!("Content-Length: {value} bytes is beyond any limit"),
            )),
            Some(_) => continue,
        };
    }
    None
}

/// Waits for the first head; answers and drops the connection when it is malformed.
async fn screen(stream: TcpStream) -> Option<TcpStream> {
    let mut buf = vec![0u8; MAX_HEAD];
    let start = tokio::time::Instant::now();
    let mut seen = 0;
    loop {
        let n = match tokio::time::timeout(HEAD_WAIT, stream.peek(&mut buf)).await {
            Ok(Ok(n)) => n,
            // Closed, reset or silent: hyper deals with it.
            _ => return Some(stream),
        };
        if n == 0 {
            return Some(stream);
        }
        if let Some(end) = buf[..n].windows(4).position(|w| w == b"\r\n\r\n") {
            return match check_head(&buf[..end]) {
                None => Some(stream),
                Some((status, code, message)) => {
                    refuse(stream, status, code, &message).await;
                    None
                }
            };
        }
        if n == MAX_HEAD {
            refuse(
                stream,
                "431 Request Header Fields Too Large",
                "headers_too_large",
                &format!("the request head is larger than {} KiB", MAX_HEAD >> 10),
            )
            .await;
            return None;
        }
        if start.elapsed() > HEAD_WAIT {
            return Some(stream);
        }
        // More of the head is on its way: peek sees the same bytes until it arrives.
        if n == seen {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        seen = n;
    }
}

async fn refuse(mut stream: TcpStream, status: &str, code: &str, message: &str) {
    tracing::info!(status, "refused a malformed request head: {message}");
    // Read what the client sent (the head and whatever follows within a moment): closing a
    // socket with unread data resets it, and the client might lose the answer.
    let mut sink = vec![0u8; 16 << 10];
    let mut drained = 0;
    while drained < 4 * MAX_HEAD {
        match tokio::time::timeout(Duration::from_millis(200), stream.read(&mut sink)).await {
            Ok(Ok(n)) if n > 0 => drained += n,
            _ => break,
        }
    }
    let body = serde_json::json!({"error": {"code": code, "message": message}}).to_string();
    let answer = format!(
        "HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\
         connection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = stream.write_all(answer.as_bytes()).await;
    let _ = stream.shutdown().await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn content_lengths_are_byte_counts() {
        let head = |v: &str| format!("PUT /x HTTP/1.1\r\nHost: h\r\nContent-Length: {v}");
        assert!(check_head(head("0").as_bytes()).is_none());
        assert!(check_head(head("18446744073709551614").as_bytes()).is_none());
        assert!(check_head(b"GET / HTTP/1.1\r\nHost: h").is_none());
        for (v, code) in [
            ("-1", "bad_request"),
            ("", "bad_request"),
            ("12a", "bad_request"),
            ("1 2", "bad_request"),
            ("18446744073709551615", "too_large"),
            ("99999999999999999999999", "too_large"),
        ] {
            let got = check_head(head(v).as_bytes()).map(|r| r.1);
            assert_eq!(got, Some(code), "{v:?}");
        }
    }
}
