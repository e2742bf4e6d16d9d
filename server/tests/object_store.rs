//! Files in an S3-compatible object store (`--artifacts s3://…`, scale-out issue): a client's
//! upload kept as parts until its last byte, then joined; files larger than one multipart part
//! streamed both ways; a refused artifact never replacing a good one; and a server with a data
//! directory of its own serving what another one stored. Every other API test also runs on
//! the object store when `COMVS_TEST_S3` is set (`.ci/run` starts moto's S3 server with
//! `scripts/test-s3.sh`); without it this test says so and does nothing.

mod common;

use common::*;
use comvs_core::checksum::sha256_hex;
use comvs_core::testing::sample;
use comvs_core::wire::api::FileSpec;
use comvs_server::testing::{artifacts_for, database_for, on_object_store, stored_files};
use serde_json::json;

/// `n` bytes that do not compress or repeat (xorshift64*).
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed | 1;
    (0..n)
        .map(|_| {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 56) as u8
        })
        .collect()
}

#[test]
fn files_larger_than_a_part_go_through_the_object_store_both_ways() {
    if !on_object_store() {
        eprintln!("skipped: COMVS_TEST_S3 names no object store (scripts/test-s3.sh starts one)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();

    // The sample capture plus one file of 2.5 parts, uploaded in three requests.
    let big = noise(20 << 20, 7);
    let mut req = capture_request(&sample(), sample_options());
    req.files.push(FileSpec {
        path: "extra/big.bin".into(),
        size: big.len() as u64,
        sha256: sha256_hex(&big),
    });
    let job = h.create(&req);
    for f in &req.files[..req.files.len() - 1] {
        let bytes = std::fs::read(sample().join(&f.path)).unwrap();
        assert_eq!(h.upload(&job.id, &f.path, bytes).status, 200);
    }
    let url = format!("/v1/jobs/{}/files/extra/big.bin", job.id);
    let cuts = [0, 9 << 20, 12 << 20, big.len()];
    for (i, w) in cuts.windows(2).enumerate() {
        let range = format!("bytes {}-{}/{}", w[0], w[1] - 1, big.len());
        let r = h.put(
            &url,
            CLIENT,
            &[("content-range", &range)],
            big[w[0]..w[1]].to_vec(),
        );
        assert_eq!(r.status, 200, "{}", r.text());
        let head = h.send("HEAD", &url, Some(CLIENT), &[], vec![]);
        assert_eq!(
            head.header("upload-offset"),
            Some(w[1].to_string().as_str())
        );
        let stored = stored_files(dir.path(), &job.id);
        let parts = stored.iter().filter(|k| k.starts_with("uploads/")).count();
        let joined = stored.contains(&"input/extra/big.bin".to_owned());
        if i < 2 {
            // Each request's bytes are one part until the last byte arrives.
            assert_eq!((parts, joined), (i + 1, false), "{stored:?}");
        } else {
            assert_eq!((parts, joined), (0, true), "{stored:?}");
        }
    }
    assert_eq!(
        comvs_server::testing::read_stored(dir.path(), &job.id, "input/extra/big.bin"),
        big
    );
    // Nothing of it in the data directory.
    assert!(!dir.path().join("jobs").join(&job.id).exists());
    let r = h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}));
    assert_eq!(r.status, 200, "{}", r.text());

    // The worker reads it whole and by a range across the parts' boundary.
    let worker = h.register();
    let lease = h.lease(&worker, 5.0).expect("a lease");
    let l = lease["lease_id"].as_str().unwrap().to_owned();
    let input = format!("/v1/leases/{l}/files/extra/big.bin");
    assert_eq!(h.get(&input, WORKER).body, big);
    let r = h.send(
        "GET",
        &input,
        Some(WORKER),
        &[("range", "bytes=9437180-9437189")],
        vec![],
    );
    assert_eq!(r.status, 206);
    assert_eq!(r.body, big[9_437_180..9_437_190].to_vec());

    // An artifact of several parts; a refused replacement leaves it as it was.
    let result = noise(18 << 20, 11);
    assert_eq!(h.upload_artifact(&l, "mesh.glb", &result).status, 201);
    let bad = noise(18 << 20, 12);
    let r = h.put(
        &format!("/v1/leases/{l}/artifacts/mesh.glb"),
        WORKER,
        &[("x-content-sha256", &sha256_hex(&result))],
        bad,
    );
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (422, "checksum_mismatch")
    );
    let r = h.post(
        &format!("/v1/leases/{l}/complete"),
        WORKER,
        &json!({"metrics": {}, "outputs": ["mesh.glb"]}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let download = format!("/v1/jobs/{}/artifacts/mesh.glb", job.id);
    let got = h.get(&download, CLIENT);
    assert_eq!(got.header("content-type"), Some("model/gltf-binary"));
    assert_eq!(sha256_hex(&got.body), sha256_hex(&result));
    s.stop();

    // Another server with a data directory of its own, on the same stores, serves it.
    let elsewhere = tempfile::tempdir().unwrap();
    let database = database_for(dir.path())
        .unwrap_or_else(|| format!("sqlite://{}", dir.path().join("comvs.db").display()));
    let artifacts = artifacts_for(dir.path());
    let other = TestServer::start_with(elsewhere.path(), |c| {
        c.database = Some(database);
        c.artifacts = artifacts;
    });
    let h = other.http();
    let r = h.send(
        "GET",
        &download,
        Some(CLIENT),
        &[("range", "bytes=8388600-8388615")],
        vec![],
    );
    assert_eq!(r.status, 206, "{}", r.text());
    assert_eq!(r.body, result[8_388_600..8_388_616].to_vec());
    assert_eq!(h.get(&download, CLIENT).body.len(), result.len());
    // Deleting the job removes its objects.
    let r = h.send(
        "DELETE",
        &format!("/v1/jobs/{}", job.id),
        Some(CLIENT),
        &[],
        vec![],
    );
    assert_eq!(r.status, 204);
    assert_eq!(stored_files(dir.path(), &job.id), Vec::<String>::new());
    other.stop();
}
