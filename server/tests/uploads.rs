//! Capture uploads against a real server: resume, idempotence, checksums, size limits,
//! `Content-Range` (including `bytes */TOTAL`), a body cut off mid-way, overflowing lengths.

mod common;

use std::time::Duration;

use common::*;
use comvs_core::testing::sample;
use comvs_server::testing::read_stored;
use serde_json::json;

#[test]
fn uploads_resume_and_are_idempotent_checksummed_and_limited() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start_with(dir.path(), |c| c.max_file_size = 1 << 20);
    let h = s.http();
    let root = sample();
    let req = capture_request(&root, sample_options());
    let job = h.create(&req);
    assert_eq!(job.state.as_str(), "uploading");
    let f = req
        .files
        .iter()
        .find(|f| f.path.starts_with("images/"))
        .unwrap();
    let bytes = std::fs::read(root.join(&f.path)).unwrap();
    let url = format!("/v1/jobs/{}/files/{}", job.id, f.path);

    // First half with Content-Range, then HEAD says where to resume.
    let half = bytes.len() / 2;
    let range = format!("bytes 0-{}/{}", half - 1, bytes.len());
    let r = h.put(
        &url,
        CLIENT,
        &[("content-range", &range)],
        bytes[..half].to_vec(),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["complete"], false);
    let head = h.send("HEAD", &url, Some(CLIENT), &[], vec![]);
    assert_eq!(
        head.header("upload-offset"),
        Some(half.to_string().as_str())
    );
    assert_eq!(head.header("upload-complete"), Some("false"));

    // A gap is refused; the whole file again completes it without duplicating bytes.
    let gap = format!("bytes {}-{}/{}", half + 10, bytes.len() - 1, bytes.len());
    let r = h.put(
        &url,
        CLIENT,
        &[("content-range", &gap)],
        bytes[half + 10..].to_vec(),
    );
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (409, "offset_mismatch")
    );
    let r = h.put(&url, CLIENT, &[], bytes.clone());
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["complete"], true);
    let stored = format!("input/{}", f.path);
    assert_eq!(read_stored(&s.data, &job.id, &stored), bytes);
    // Re-sending a complete file changes nothing.
    assert_eq!(h.put(&url, CLIENT, &[], bytes.clone()).status, 200);
    assert_eq!(read_stored(&s.data, &job.id, &stored), bytes);

    // Wrong bytes of the right size: 422, and the partial file is discarded.
    let g = req
        .files
        .iter()
        .find(|g| g.path.ends_with("cameras.txt"))
        .unwrap();
    let gurl = format!("/v1/jobs/{}/files/{}", job.id, g.path);
    let r = h.put(&gurl, CLIENT, &[], vec![b'x'; g.size as usize]);
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (422, "checksum_mismatch")
    );
    let head = h.send("HEAD", &gurl, Some(CLIENT), &[], vec![]);
    assert_eq!(head.header("upload-offset"), Some("0"));
    // More bytes than declared: 413, nothing kept.
    let r = h.put(&gurl, CLIENT, &[], vec![b'x'; g.size as usize + 5]);
    assert_eq!((r.status, r.error_code().as_str()), (413, "too_large"));
    assert_eq!(
        h.send("HEAD", &gurl, Some(CLIENT), &[], vec![])
            .header("upload-offset"),
        Some("0")
    );
    // Undeclared file, bad paths.
    let r = h.upload(&job.id, "images/other.png", vec![1, 2, 3]);
    assert_eq!((r.status, r.error_code().as_str()), (404, "not_found"));
    for bad in [
        "..%2F..%2Fetc%2Fpasswd",
        "images/..%2F..%2Fx",
        "%2Fetc%2Fpasswd",
        "a%5Cb",
    ] {
        let r = h.upload(&job.id, bad, vec![1]);
        assert_eq!(
            (r.status, r.error_code().as_str()),
            (400, "bad_path"),
            "{bad}"
        );
    }
    assert!(!s.data.join("etc").exists() && !s.data.join("jobs").join("x").exists());

    // Declaration-time limits and checks.
    let mut big = req.clone();
    big.files[0].size = 2 << 20;
    let r = h.post("/v1/jobs", CLIENT, &serde_json::to_value(&big).unwrap());
    assert_eq!((r.status, r.error_code().as_str()), (413, "too_large"));
    let mut dotdot = req.clone();
    dotdot.files[0].path = "../../x".into();
    let r = h.post("/v1/jobs", CLIENT, &serde_json::to_value(&dotdot).unwrap());
    assert_eq!((r.status, r.error_code().as_str()), (400, "bad_path"));
    let mut dup = req.clone();
    dup.files.push(dup.files[0].clone());
    assert_eq!(
        h.post("/v1/jobs", CLIENT, &serde_json::to_value(&dup).unwrap())
            .status,
        400
    );
    let job = h.job(&job.id);
    assert_eq!(job.upload.files_complete, 1);
    assert_eq!(job.upload.files, req.files.len() as u64);
}

#[test]
fn an_upload_cut_off_mid_body_keeps_what_arrived_and_resumes() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let root = sample();
    let req = capture_request(&root, sample_options());
    let job = h.create(&req);
    let f = req.files.iter().max_by_key(|f| f.size).unwrap();
    let bytes = std::fs::read(root.join(&f.path)).unwrap();
    let path = format!("/v1/jobs/{}/files/{}", job.id, f.path);
    // A raw connection that promises the whole file, sends 60 % of it and goes away.
    let cut = bytes.len() * 3 / 5;
    let addr = s.url.strip_prefix("http://").unwrap();
    let mut tcp = std::net::TcpStream::connect(addr).unwrap();
    write!(
        tcp,
        "PUT {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {CLIENT}\r\nContent-Length: {}\r\n\r\n",
        bytes.len()
    )
    .unwrap();
    tcp.write_all(&bytes[..cut]).unwrap();
    tcp.flush().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    drop(tcp);
    let offset = || {
        h.send("HEAD", &path, Some(CLIENT), &[], vec![])
            .header("upload-offset")
            .unwrap()
            .parse::<usize>()
            .unwrap()
    };
    wait_until(10.0, "the partial bytes to be on disk", || offset() == cut);
    // Resume from the offset; the result is the file, byte for byte.
    let range = format!("bytes {cut}-{}/{}", bytes.len() - 1, bytes.len());
    // The cut-off request may still be finishing (syncing what it got): 409 until then.
    let mut r = h.put(
        &path,
        CLIENT,
        &[("content-range", &range)],
        bytes[cut..].to_vec(),
    );
    for _ in 0..100 {
        if r.status != 409 {
            break;
        }
        assert_eq!(r.error_code(), "upload_in_progress");
        std::thread::sleep(Duration::from_millis(50));
        r = h.put(
            &path,
            CLIENT,
            &[("content-range", &range)],
            bytes[cut..].to_vec(),
        );
    }
    assert_eq!(r.json()["complete"], true, "{}", r.text());
    assert_eq!(
        read_stored(dir.path(), &job.id, &format!("input/{}", f.path)),
        bytes
    );
}

/// Regression (hardening issue, found 8): `start + Content-Length` wrapped around u64, so a
/// huge Content-Length after a resumed offset skipped the 413 and the server waited for a
/// body that never ends.
#[test]
fn a_content_length_that_overflows_the_offset_is_too_large() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let root = sample();
    let req = capture_request(&root, sample_options());
    let job = h.create(&req);
    let f = req.files.iter().max_by_key(|f| f.size).unwrap();
    let bytes = std::fs::read(root.join(&f.path)).unwrap();
    let path = format!("/v1/jobs/{}/files/{}", job.id, f.path);
    let n = bytes.len();
    let first = format!("bytes 0-99/{n}");
    let r = h.put(
        &path,
        CLIENT,
        &[("content-range", &first)],
        bytes[..100].to_vec(),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let addr = s.url.strip_prefix("http://").unwrap();
    let mut tcp = std::net::TcpStream::connect(addr).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        tcp,
        "PUT {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {CLIENT}\r\n\
         Content-Range: bytes 100-{}/{n}\r\nContent-Length: 18446744073709551516\r\n\r\n",
        n - 1
    )
    .unwrap();
    tcp.write_all(&bytes[100..200]).unwrap();
    let mut head = [0u8; 64];
    let got = tcp
        .read(&mut head)
        .expect("an answer, not a wait for the body");
    let status = String::from_utf8_lossy(&head[..got]);
    assert!(status.starts_with("HTTP/1.1 413"), "{status}");
}

/// `Content-Range: bytes */TOTAL` as documented (hardening issue, found 10: it was a 400): no
/// bytes, START = TOTAL — complete for a finished file, an offset mismatch for one that is not.
#[test]
fn content_range_star_total_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let root = sample();
    let req = capture_request(&root, sample_options());
    let job = h.create(&req);
    let (a, b) = (&req.files[0], &req.files[1]);
    let put = |f: &comvs_core::wire::api::FileSpec, range: &str, body: Vec<u8>| {
        h.put(
            &format!("/v1/jobs/{}/files/{}", job.id, f.path),
            CLIENT,
            &[("content-range", range)],
            body,
        )
    };
    let bytes = std::fs::read(root.join(&a.path)).unwrap();
    let whole = format!("bytes 0-{}/{}", bytes.len() - 1, bytes.len());
    assert_eq!(put(a, &whole, bytes.clone()).status, 200);
    let r = put(a, &format!("bytes */{}", a.size), vec![]);
    assert_eq!((r.status, r.json()["complete"].clone()), (200, json!(true)));
    let r = put(b, &format!("bytes */{}", b.size), vec![]);
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (409, "offset_mismatch"),
        "{}",
        r.text()
    );
}
