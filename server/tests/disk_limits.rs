//! `--max-disk-gb` (a quota on the data directory, enforced when a job is created) and
//! `--retain-days` (finished jobs deleted after the retention period, logged and counted).

mod common;

use std::time::Duration;

use common::{CLIENT, TestServer, wait_until};
use comvs_core::wire::api::{CreateJob, FileSpec};

fn declaring(name: &str, size: u64) -> CreateJob {
    CreateJob {
        name: Some(name.into()),
        options: Default::default(),
        files: vec![FileSpec {
            path: "images/0000.png".into(),
            size,
            sha256: "0".repeat(64),
        }],
        max_attempts: None,
    }
}

/// `n` job folders in the data directory. Not checked when the files live in an object
/// store: creating a job writes nothing there.
fn assert_job_dirs(data: &std::path::Path, n: usize) {
    if comvs_server::testing::on_object_store() {
        return;
    }
    assert_eq!(std::fs::read_dir(data.join("jobs")).unwrap().count(), n);
}

#[test]
fn a_job_beyond_the_quota_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start_with(dir.path(), |c| c.max_disk_bytes = Some(3_000_000));
    let h = server.http();
    let first = h.create(&declaring("first", 2_000_000));
    assert_job_dirs(dir.path(), 1);

    // 2 MB reserved by the first job's declared file: another 2 MB does not fit.
    let r = h.post(
        "/v1/jobs",
        CLIENT,
        &serde_json::to_value(declaring("second", 2_000_000)).unwrap(),
    );
    assert_eq!(r.status, 507, "{}", r.text());
    assert_eq!(r.error_code(), "insufficient_storage");
    let message = r.json()["error"]["message"].as_str().unwrap().to_owned();
    assert!(
        message.contains("--max-disk-gb 0.003") && message.contains("0.002 GB"),
        "{message}"
    );
    // Nothing was created: no job, no directory.
    let list = h.get("/v1/jobs", CLIENT).json();
    assert_eq!(list["jobs"].as_array().unwrap().len(), 1);
    assert_job_dirs(dir.path(), 1);

    // Deleting the first job frees its reservation.
    assert_eq!(
        h.send(
            "DELETE",
            &format!("/v1/jobs/{}", first.id),
            Some(CLIENT),
            &[],
            Vec::new()
        )
        .status,
        204
    );
    h.create(&declaring("second", 2_000_000));
    assert_job_dirs(dir.path(), 1);
    server.stop();
}

#[test]
fn uploads_stay_within_the_reservation() {
    // Uploading what was declared never needs more than the quota let in: a real capture
    // uploads completely under a quota just above its size.
    let dir = tempfile::tempdir().unwrap();
    let sample = comvs_core::testing::sample();
    let req = common::capture_request(&sample, common::sample_options());
    let capture_bytes: u64 = req.files.iter().map(|f| f.size).sum();
    let server = TestServer::start_with(dir.path(), |c| {
        c.max_disk_bytes = Some(capture_bytes + 1_500_000)
    });
    let h = server.http();
    let job = h.upload_capture(&sample, common::sample_options());
    let r = h.post(
        &format!("/v1/jobs/{}/commit", job.id),
        CLIENT,
        &serde_json::json!({}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    // A second copy does not fit.
    let r = h.post("/v1/jobs", CLIENT, &serde_json::to_value(&req).unwrap());
    assert_eq!(r.status, 507, "{}", r.text());
    server.stop();
}

#[test]
fn finished_jobs_are_deleted_after_the_retention_period() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start_with(dir.path(), |c| c.retain = Some(Duration::from_secs(2)));
    let h = server.http();
    let canceled = h.create(&declaring("canceled", 10));
    let r = h.post(
        &format!("/v1/jobs/{}/cancel", canceled.id),
        CLIENT,
        &serde_json::json!({}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    // Unfinished jobs stay, however old: one still uploading, one running.
    let uploading = h.create(&declaring("uploading", 10));
    let worker = h.register();
    let (running, _lease) = common::queued_and_leased(&h, &worker);
    assert_job_dirs(dir.path(), 3);

    wait_until(15.0, "the canceled job to be retired", || {
        h.get(&format!("/v1/jobs/{}", canceled.id), CLIENT).status == 404
    });
    assert_eq!(
        comvs_server::testing::stored_files(dir.path(), &canceled.id),
        Vec::<String>::new()
    );
    assert_eq!(h.job(&uploading.id).state.to_string(), "uploading");
    assert_eq!(h.job(&running).state.to_string(), "running");
    assert_job_dirs(dir.path(), 2);
    let metrics = h.get("/metrics", CLIENT).text();
    assert!(metrics.contains("comvs_jobs_retired_total 1"), "{metrics}");
    server.stop();
}
