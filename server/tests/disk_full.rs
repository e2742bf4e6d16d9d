//! A full disk (hardening issue, found 2): uploads and job creation answer 507
//! `insufficient_storage` instead of 500, what was written is kept and recorded, and DELETE
//! still works, so a user can free the space through the API. The data directory is a small
//! tmpfs; where mounting is not permitted (not root), the test says so and does nothing.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use comvs_core::checksum::sha256_hex;
use comvs_core::testing::sample;
use comvs_core::wire::api::{CreateJob, FileSpec};

/// A tmpfs of `mb` MiB at `dir`, unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, mb: u32) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mb}m"), "tmpfs"])
            .arg(dir)
            .output()
            .is_ok_and(|o| o.status.success());
        ok.then(|| Tmpfs(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn one_file_job(size: u64, bytes: &[u8]) -> CreateJob {
    let mut req = capture_request(&sample(), sample_options());
    req.files.push(FileSpec {
        path: "extra/big.bin".into(),
        size,
        sha256: sha256_hex(bytes),
    });
    req
}

#[test]
fn a_full_disk_answers_507_and_delete_frees_it() {
    if comvs_server::testing::on_object_store() {
        eprintln!("skipped on an object store: the data directory's disk holds no files");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let Some(_mount) = Tmpfs::mount(&data, 24) else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    let s = TestServer::start(&data);
    let h = s.http();
    // A 40 MiB file on a 24 MiB disk.
    let big = vec![7u8; 40 << 20];
    let job = h.create(&one_file_job(big.len() as u64, &big));
    let path = format!("/v1/jobs/{}/files/extra/big.bin", job.id);
    // The server answers before the whole body is in: send it as curl would.
    let r = h.send_refused_early("PUT", &path, CLIENT, "", big.clone());
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (507, "insufficient_storage"),
        "{}",
        r.text()
    );
    assert!(r.text().contains("delete"), "{}", r.text());
    // What arrived is kept and recorded: the upload resumes from there once there is room.
    let head = h.send("HEAD", &path, Some(CLIENT), &[], vec![]);
    let offset: u64 = head.header("upload-offset").unwrap().parse().unwrap();
    let listing = h.get(&format!("/v1/jobs/{}/files", job.id), CLIENT).text();
    assert!(
        offset > 0 && offset < big.len() as u64,
        "offset {offset} {listing}"
    );
    let on_disk = std::fs::metadata(data.join("jobs").join(&job.id).join("input/extra/big.bin"))
        .map(|m| m.len());
    if let Ok(len) = on_disk {
        assert_eq!(len, offset, "the file holds exactly what the store says");
    }
    // Creating another job on the full disk: 507 or, if SQLite still had a free page and the
    // directory fit, 201 — never 500.
    let r = h.post(
        "/v1/jobs",
        CLIENT,
        &serde_json::to_value(capture_request(&sample(), sample_options())).unwrap(),
    );
    assert!(matches!(r.status, 201 | 507), "{} {}", r.status, r.text());
    // DELETE frees the space.
    let r = h.send(
        "DELETE",
        &format!("/v1/jobs/{}", job.id),
        Some(CLIENT),
        &[],
        vec![],
    );
    assert_eq!(r.status, 204, "{}", r.text());
    assert_eq!(h.get(&format!("/v1/jobs/{}", job.id), CLIENT).status, 404);
    // And a new upload fits again.
    let small = vec![1u8; 4 << 20];
    let job = h.create(&one_file_job(small.len() as u64, &small));
    let r = h.put(
        &format!("/v1/jobs/{}/files/extra/big.bin", job.id),
        CLIENT,
        &[],
        small,
    );
    assert_eq!(r.status, 200, "{}", r.text());
}

/// The disk fills while jobs run: the job whose artifact does not fit gets 507 (nothing half
/// written is left), its worker fails it with the server's words, and another job goes on to
/// succeed; after a restart the store passes its integrity check and holds both outcomes.
#[test]
fn a_job_that_fills_the_disk_fails_clearly_and_others_go_on() {
    if comvs_server::testing::on_object_store() {
        eprintln!("skipped on an object store: the data directory's disk holds no files");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let Some(_mount) = Tmpfs::mount(&data, 24) else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    let s = TestServer::start(&data);
    let h = s.http();
    let worker = h.register();
    let (big_job, lease) = queued_and_leased(&h, &worker);
    let big_lease = lease["lease_id"].as_str().unwrap().to_owned();
    let (small_job, lease) = queued_and_leased(&h, &worker);
    let small_lease = lease["lease_id"].as_str().unwrap().to_owned();

    let big = vec![3u8; 40 << 20];
    let sha = format!("X-Content-Sha256: {}\r\n", sha256_hex(&big));
    let r = h.send_refused_early(
        "PUT",
        &format!("/v1/leases/{big_lease}/artifacts/mesh.ply"),
        WORKER,
        &sha,
        big,
    );
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (507, "insufficient_storage")
    );
    let message = r.json()["error"]["message"].as_str().unwrap().to_owned();
    let artifacts = data.join("jobs").join(&big_job).join("artifacts");
    let left: Vec<_> = std::fs::read_dir(&artifacts)
        .map(|d| d.flatten().map(|e| e.file_name()).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "half-written artifact left: {left:?}");
    // The worker reports what the server said (as comvs-worker does once its retries of
    // the upload run out).
    let r = h.post(
        &format!("/v1/leases/{big_lease}/fail"),
        WORKER,
        &serde_json::json!({"code": "upload_failed", "message": message, "retryable": false}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let failed = h.job(&big_job);
    assert_eq!(failed.state.to_string(), "failed");
    let error = failed.error.unwrap();
    assert_eq!(error.code, "upload_failed");
    assert!(error.message.contains("disk is full"), "{}", error.message);

    // The other job's outputs fit, and it succeeds.
    assert_eq!(
        h.upload_artifact(&small_lease, "mesh.glb", b"glb").status,
        201
    );
    let r = h.post(
        &format!("/v1/leases/{small_lease}/complete"),
        WORKER,
        &serde_json::json!({"outputs": ["mesh.glb"]}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    s.stop();

    // The store is sound after all that (the server checks it at start-up).
    let s = TestServer::start(&data);
    let h = s.http();
    assert_eq!(h.job(&big_job).state.to_string(), "failed");
    assert_eq!(h.job(&small_job).state.to_string(), "succeeded");
}
