//! Streaming a request body to a file: written as it arrives through a 1 MiB buffer (memory
//! stays flat whatever the file size), size-limited, optionally hashed on the way.

use std::sync::atomic::{AtomicU64, Ordering};

use axum::body::Body;
use comvs_core::checksum::Sha256Hasher;
use futures_util::StreamExt;
use tokio::io::AsyncWriteExt;

#[derive(Debug)]
pub enum StreamError {
    /// The body holds more than `limit` bytes (after the skipped prefix).
    TooLarge,
    /// The client went away or sent a broken body.
    Body(String),
    Io(std::io::Error),
}

/// Appends `body` to `file`, dropping its first `skip` bytes (already on disk), writing at
/// most `limit` bytes; feeds what it writes to `hasher`. Returns the bytes written. The
/// file is flushed and synced to disk even when the body breaks off, so a resumed upload
/// continues from what is really there.
pub async fn append_body(
    body: Body,
    file: tokio::fs::File,
    mut skip: u64,
    limit: u64,
    mut hasher: Option<&mut Sha256Hasher>,
    counter: &AtomicU64,
) -> (u64, Result<(), StreamError>) {
    let mut out = tokio::io::BufWriter::with_capacity(1 << 20, file);
    let mut written = 0u64;
    let mut stream = body.into_data_stream();
    let mut result = Ok(());
    while let Some(chunk) = stream.next().await {
        let chunk = match chunk {
            Ok(c) => c,
            Err(e) => {
                result = Err(StreamError::Body(e.to_string()));
                break;
            }
        };
        let mut bytes = &chunk[..];
        if skip > 0 {
            let n = skip.min(bytes.len() as u64) as usize;
            bytes = &bytes[n..];
            skip -= n as u64;
        }
        if bytes.is_empty() {
            continue;
        }
        if written + bytes.len() as u64 > limit {
            result = Err(StreamError::TooLarge);
            break;
        }
        if let Some(h) = hasher.as_deref_mut() {
            h.update(bytes);
        }
        if let Err(e) = out.write_all(bytes).await {
            result = Err(StreamError::Io(e));
            break;
        }
        written += bytes.len() as u64;
        counter.fetch_add(bytes.len() as u64, Ordering::Relaxed);
    }
    let sync = async {
        out.flush().await?;
        out.get_ref().sync_data().await
    };
    if let Err(e) = sync.await
        && result.is_ok()
    {
        result = Err(StreamError::Io(e));
    }
    (written, result)
}
