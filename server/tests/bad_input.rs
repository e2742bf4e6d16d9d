//! The bad-input corpus (hardening issue, deliverable 5): named hostile or broken inputs sent
//! to a real server. Each is answered with a 4xx JSON error whose code is the documented one
//! and whose message (or capture problem) names the file or field at fault, and the store and
//! the data directory are unchanged except for what the request may do (a refused commit
//! leaves the job `uploading` with its files; a refused creation creates nothing).

mod common;

use std::path::Path;

use common::*;
use comvs_core::checksum::sha256_file;
use comvs_core::testing::{copy_capture, edit_line, line_of_id, png_header_only, sample};
use comvs_core::wire::api::{CreateJob, FileSpec};
use serde_json::{Value, json};

/// Every file under `root`, declared as is (no validation: the server is the judge).
fn raw_request(root: &Path) -> CreateJob {
    fn walk(dir: &Path, root: &Path, out: &mut Vec<FileSpec>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().collect();
        entries.sort_by_key(|e| e.path());
        for e in entries {
            let p = e.path();
            if p.is_dir() {
                walk(&p, root, out);
            } else {
                out.push(FileSpec {
                    path: p
                        .strip_prefix(root)
                        .unwrap()
                        .to_string_lossy()
                        .replace('\\', "/"),
                    size: std::fs::metadata(&p).unwrap().len(),
                    sha256: sha256_file(&p).unwrap(),
                });
            }
        }
    }
    let mut files = Vec::new();
    walk(root, root, &mut files);
    CreateJob {
        name: Some("bad input".into()),
        options: serde_json::from_value(sample_options()).unwrap(),
        files,
        max_attempts: None,
    }
}

fn images_txt(root: &Path) -> std::path::PathBuf {
    root.join("sparse/0/images.txt")
}

fn cameras_txt(root: &Path) -> std::path::PathBuf {
    root.join("sparse/0/cameras.txt")
}

/// Replaces field `k` (0-based) of image `id`'s first line in images.txt.
fn set_image_field(root: &Path, id: &str, k: usize, value: &str) {
    let path = images_txt(root);
    let line = line_of_id(&path, id);
    edit_line(&path, line, |l| {
        let mut f: Vec<String> = l.split_whitespace().map(str::to_owned).collect();
        f[k] = value.to_owned();
        f.join(" ")
    });
}

/// A capture case: how to break a copy of the sample, the problem code expected in the 422,
/// and a text the problem must name (file or field).
struct CaptureCase {
    name: &'static str,
    breaks: fn(&Path),
    code: &'static str,
    names: &'static str,
}

fn capture_cases() -> Vec<CaptureCase> {
    vec![
        CaptureCase {
            name: "truncated image",
            breaks: |r| {
                let f = r.join("images/0008.png");
                let b = std::fs::read(&f).unwrap();
                std::fs::write(&f, &b[..b.len() / 3]).unwrap();
            },
            code: "unreadable_image",
            names: "images/0008.png",
        },
        CaptureCase {
            name: "a text file as an image",
            breaks: |r| std::fs::write(r.join("images/0008.png"), b"not a picture").unwrap(),
            code: "unreadable_image",
            names: "images/0008.png",
        },
        CaptureCase {
            name: "a 0-byte image",
            breaks: |r| std::fs::write(r.join("images/0012.png"), b"").unwrap(),
            code: "unreadable_image",
            names: "images/0012.png",
        },
        CaptureCase {
            name: "NaN quaternion",
            breaks: |r| set_image_field(r, "5", 1, "nan"),
            code: "bad_pose",
            names: "images.txt",
        },
        CaptureCase {
            name: "zero quaternion",
            breaks: |r| {
                for k in 1..5 {
                    set_image_field(r, "5", k, "0");
                }
            },
            code: "bad_pose",
            names: "images.txt",
        },
        CaptureCase {
            name: "infinite translation",
            breaks: |r| set_image_field(r, "9", 6, "inf"),
            code: "bad_pose",
            names: "images.txt",
        },
        CaptureCase {
            name: "zero focal length",
            breaks: |r| {
                let p = cameras_txt(r);
                let line = line_of_id(&p, "1");
                edit_line(&p, line, |_| "1 PINHOLE 256 192 0 0 128 96".into());
            },
            code: "bad_intrinsics",
            names: "cameras.txt",
        },
        CaptureCase {
            name: "image size differs from the camera",
            breaks: |r| {
                let p = cameras_txt(r);
                let line = line_of_id(&p, "1");
                edit_line(&p, line, |_| "1 PINHOLE 320 240 230.4 230.4 160 120".into());
            },
            code: "image_size_mismatch",
            names: "images/",
        },
        CaptureCase {
            name: "mask size differs from its image",
            breaks: |r| {
                image::GrayImage::new(10, 10)
                    .save(r.join("masks/0016.png"))
                    .unwrap();
            },
            code: "mask_size_mismatch",
            names: "masks/0016.png",
        },
        CaptureCase {
            name: "an image name with ..",
            breaks: |r| set_image_field(r, "13", 9, "../../../../etc/passwd"),
            code: "unsafe_image_name",
            names: "images.txt",
        },
        CaptureCase {
            name: "an absolute image name",
            breaks: |r| set_image_field(r, "13", 9, "/etc/passwd"),
            code: "unsafe_image_name",
            names: "images.txt",
        },
        CaptureCase {
            name: "duplicate image names",
            breaks: |r| set_image_field(r, "17", 9, "0000.png"),
            code: "duplicate_id",
            names: "images.txt",
        },
        CaptureCase {
            name: "an image naming an unknown camera",
            breaks: |r| set_image_field(r, "21", 8, "7"),
            code: "unknown_camera",
            names: "images.txt",
        },
        CaptureCase {
            name: "a model naming a file that was not uploaded",
            breaks: |r| set_image_field(r, "25", 9, "never-uploaded.png"),
            code: "missing_image_file",
            names: "never-uploaded.png",
        },
        CaptureCase {
            name: "a malformed images.txt line",
            breaks: |r| {
                let p = images_txt(r);
                let line = line_of_id(&p, "29");
                edit_line(&p, line, |_| "29 0.5 0.5".into());
            },
            code: "parse_error",
            names: "images.txt",
        },
        CaptureCase {
            name: "an unknown camera model",
            breaks: |r| {
                let p = cameras_txt(r);
                let line = line_of_id(&p, "1");
                edit_line(&p, line, |_| "1 FISHEYE_9000 256 192 230.4 128 96".into());
            },
            code: "parse_error",
            names: "cameras.txt",
        },
        CaptureCase {
            name: "a model with no images",
            breaks: |r| {
                std::fs::write(images_txt(r), "# no images\n").unwrap();
                std::fs::write(r.join("sparse/0/points3D.txt"), "").unwrap();
            },
            code: "empty_capture",
            names: "sparse/0",
        },
        CaptureCase {
            name: "a 16000x16000 PNG header",
            breaks: |r| {
                // The server must refuse it from the header, without decoding 768 MB.
                std::fs::write(r.join("images/0020.png"), png_header_only(16_000, 16_000)).unwrap();
            },
            code: "image_too_large",
            names: "images/0020.png",
        },
        CaptureCase {
            name: "transforms.json with a bad top-level key",
            breaks: |r| {
                let (model, _) = comvs_core::scene::colmap_text::read_model(&r.join("sparse/0"));
                let path = r.join("transforms.json");
                comvs_core::scene::nerfstudio::write_transforms(&path, &model).unwrap();
                let mut doc: Value =
                    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
                doc["camera_model"] = json!("EQUIRECTANGULAR");
                std::fs::write(&path, doc.to_string()).unwrap();
                std::fs::remove_dir_all(r.join("sparse")).unwrap();
            },
            code: "parse_error",
            names: "transforms.json",
        },
    ]
}

/// Every file under a job's input directory with its size.
fn input_files(data: &Path, job: &str) -> Vec<(String, u64)> {
    let root = data.join("jobs").join(job).join("input");
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            if e.path().is_dir() {
                stack.push(e.path());
            } else {
                out.push((
                    e.path().strip_prefix(&root).unwrap().display().to_string(),
                    e.metadata().unwrap().len(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn broken_captures_are_refused_at_commit_naming_the_file_and_field() {
    let data = tempfile::tempdir().unwrap();
    let s = TestServer::start(data.path());
    let h = s.http();
    let cases = capture_cases();
    for case in &cases {
        let dir = copy_capture(&sample());
        (case.breaks)(dir.path());
        let req = raw_request(dir.path());
        let job = h.create(&req);
        for f in &req.files {
            let r = h.upload(
                &job.id,
                &f.path,
                std::fs::read(dir.path().join(&f.path)).unwrap(),
            );
            assert_eq!(
                r.status,
                200,
                "{}: upload {}: {}",
                case.name,
                f.path,
                r.text()
            );
        }
        let before = input_files(data.path(), &job.id);
        let r = h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}));
        assert_eq!(
            (r.status, r.error_code().as_str()),
            (422, "invalid_capture"),
            "{}: {}",
            case.name,
            r.text()
        );
        let problems = r.json()["error"]["problems"].as_array().unwrap().clone();
        assert!(
            problems.iter().any(|p| p["code"] == case.code
                && (p["file"].as_str().unwrap().contains(case.names)
                    || p["message"].as_str().unwrap().contains(case.names))),
            "{}: expected a {} problem naming {:?}, got {problems:#?}",
            case.name,
            case.code,
            case.names
        );
        // Nothing of the server's own disk leaks into the answer.
        assert!(
            !r.text().contains(data.path().to_str().unwrap()),
            "{}",
            case.name
        );
        assert_eq!(h.job(&job.id).state.as_str(), "uploading", "{}", case.name);
        assert_eq!(input_files(data.path(), &job.id), before, "{}", case.name);
    }
    assert!(cases.len() >= 19);
}

/// A request case: method, path, token, headers, body; the status and error code expected,
/// and a text the message must contain.
struct RequestCase {
    name: &'static str,
    method: &'static str,
    path: String,
    token: Option<&'static str>,
    content_type: Option<&'static str>,
    body: Vec<u8>,
    status: u16,
    code: &'static str,
    names: String,
}

#[test]
fn bad_requests_are_refused_with_the_documented_code_and_change_nothing() {
    let data = tempfile::tempdir().unwrap();
    let s = TestServer::start(data.path());
    let h = s.http();
    let root = sample();
    let good = capture_request(&root, sample_options());
    let with_files = |edit: &dyn Fn(&mut Vec<FileSpec>)| {
        let mut req = good.clone();
        edit(&mut req.files);
        serde_json::to_vec(&req).unwrap()
    };
    let with_options = |options: Value| {
        let mut v = serde_json::to_value(&good).unwrap();
        v["options"] = options;
        serde_json::to_vec(&v).unwrap()
    };
    // A job to upload into, and one already committed.
    let open = h.create(&good);
    let committed = h.upload_capture(&root, sample_options());
    assert_eq!(
        h.post(
            &format!("/v1/jobs/{}/commit", committed.id),
            CLIENT,
            &json!({})
        )
        .status,
        200
    );
    let img = good
        .files
        .iter()
        .find(|f| f.path.starts_with("images/"))
        .unwrap();
    let img_bytes = std::fs::read(root.join(&img.path)).unwrap();
    let post = |path: &str, body: Vec<u8>, status, code, names: &str, name| RequestCase {
        name,
        method: "POST",
        path: path.to_owned(),
        token: Some(CLIENT),
        content_type: Some("application/json"),
        body,
        status,
        code,
        names: names.to_owned(),
    };
    let cases = vec![
        post(
            "/v1/jobs",
            b"{\"files\": [".to_vec(),
            400,
            "bad_request",
            "",
            "malformed JSON",
        ),
        RequestCase {
            content_type: Some("text/plain"),
            ..post(
                "/v1/jobs",
                serde_json::to_vec(&good).unwrap(),
                415,
                "bad_request",
                "",
                "wrong Content-Type",
            )
        },
        post(
            "/v1/jobs",
            with_options(json!({"colour": "red"})),
            400,
            "invalid_option",
            "options.colour",
            "unknown option",
        ),
        post(
            "/v1/jobs",
            with_options(json!({"preset": "bogus"})),
            400,
            "invalid_option",
            "options.preset",
            "bad preset",
        ),
        post(
            "/v1/jobs",
            with_options(json!({"max_size": -5})),
            400,
            "invalid_option",
            "options.max_size",
            "negative max_size",
        ),
        post(
            "/v1/jobs",
            with_options(json!({"mvs.iterations": 1e12})),
            400,
            "invalid_option",
            "options.mvs.iterations",
            "out-of-range iterations",
        ),
        post(
            "/v1/jobs",
            with_files(&|f| f[0].path = "../../etc/passwd".into()),
            400,
            "bad_path",
            "../../etc/passwd",
            "a .. path",
        ),
        post(
            "/v1/jobs",
            with_files(&|f| f[0].path = "/etc/passwd".into()),
            400,
            "bad_path",
            "/etc/passwd",
            "an absolute path",
        ),
        post(
            "/v1/jobs",
            with_files(&|f| f[0].path = format!("images/{}.png", "n".repeat(300))),
            400,
            "bad_path",
            "nnnn",
            "an over-long name",
        ),
        post(
            "/v1/jobs",
            with_files(&|f| {
                let d = f[0].clone();
                f.push(d)
            }),
            400,
            "bad_request",
            "declared twice",
            "a file declared twice",
        ),
        post(
            "/v1/jobs",
            with_files(&|f| {
                let mut d = f[0].clone();
                d.path = format!("{}/inner.png", f[0].path);
                f.push(d)
            }),
            400,
            "bad_path",
            "",
            "a file declared inside another",
        ),
        post(
            "/v1/jobs",
            with_files(&|f| f[0].sha256 = "xyz".into()),
            400,
            "bad_request",
            "sha256",
            "a malformed checksum",
        ),
        RequestCase {
            token: None,
            ..post(
                "/v1/jobs",
                serde_json::to_vec(&good).unwrap(),
                401,
                "unauthorized",
                "",
                "no token",
            )
        },
        RequestCase {
            token: Some(WORKER),
            ..post(
                "/v1/jobs",
                serde_json::to_vec(&good).unwrap(),
                403,
                "forbidden",
                "",
                "a worker token on a client route",
            )
        },
        RequestCase {
            token: Some("not-a-token"),
            ..post(
                "/v1/jobs",
                serde_json::to_vec(&good).unwrap(),
                401,
                "unauthorized",
                "",
                "an unknown token",
            )
        },
        RequestCase {
            token: Some(CLIENT),
            ..post(
                "/v1/workers",
                serde_json::to_vec(&json!({"name": "w"})).unwrap(),
                403,
                "forbidden",
                "",
                "a client token on a worker route",
            )
        },
        post(
            "/v1/jobs/0123456789abcdef0123456789abcdef/commit",
            b"{}".to_vec(),
            404,
            "not_found",
            "0123456789abcdef",
            "commit of an unknown job",
        ),
        post(
            &format!("/v1/jobs/{}/commit", committed.id),
            b"{}".to_vec(),
            409,
            "invalid_transition",
            "",
            "a double commit",
        ),
        post(
            &format!("/v1/jobs/{}/commit", open.id),
            b"{}".to_vec(),
            409,
            "upload_incomplete",
            "images/",
            "commit before the uploads",
        ),
        RequestCase {
            method: "PUT",
            content_type: None,
            body: vec![0u8; img_bytes.len() + 10],
            ..post(
                &format!("/v1/jobs/{}/files/{}", open.id, img.path),
                vec![],
                413,
                "too_large",
                &img.path,
                "more bytes than declared",
            )
        },
        RequestCase {
            method: "PUT",
            content_type: None,
            body: vec![0u8; img_bytes.len()],
            ..post(
                &format!("/v1/jobs/{}/files/{}", open.id, img.path),
                vec![],
                422,
                "checksum_mismatch",
                &img.path,
                "a wrong checksum",
            )
        },
        RequestCase {
            method: "PUT",
            content_type: None,
            body: b"x".to_vec(),
            ..post(
                &format!("/v1/jobs/{}/files/images/undeclared.png", open.id),
                vec![],
                404,
                "not_found",
                "undeclared.png",
                "an undeclared file",
            )
        },
        RequestCase {
            method: "GET",
            content_type: None,
            ..post(
                "/v1/jobs?state=bogus",
                vec![],
                400,
                "bad_request",
                "bogus",
                "an unknown state filter",
            )
        },
        RequestCase {
            method: "GET",
            content_type: None,
            ..post(
                "/v1/jobs/unknown-id",
                vec![],
                404,
                "not_found",
                "unknown-id",
                "an unknown job id",
            )
        },
    ];
    let jobs_before = std::fs::read_dir(data.path().join("jobs")).unwrap().count();
    let listed_before = h.get("/v1/jobs?limit=100", CLIENT).json()["jobs"]
        .as_array()
        .unwrap()
        .len();
    let open_files = input_files(data.path(), &open.id);
    for c in &cases {
        let mut headers = Vec::new();
        if let Some(t) = c.content_type {
            headers.push(("content-type", t));
        }
        let r = h.send(c.method, &c.path, c.token, &headers, c.body.clone());
        assert_eq!(
            (r.status, r.error_code().as_str()),
            (c.status, c.code),
            "{}: {}",
            c.name,
            r.text()
        );
        let message = r.json()["error"]["message"].as_str().unwrap().to_owned();
        assert!(
            message.contains(&c.names),
            "{}: {message:?} does not name {:?}",
            c.name,
            c.names
        );
    }
    // Nothing was created, and the open job's files are as they were (the refused uploads
    // kept nothing).
    assert_eq!(
        std::fs::read_dir(data.path().join("jobs")).unwrap().count(),
        jobs_before
    );
    assert_eq!(
        h.get("/v1/jobs?limit=100", CLIENT).json()["jobs"]
            .as_array()
            .unwrap()
            .len(),
        listed_before
    );
    assert_eq!(input_files(data.path(), &open.id), open_files);
    assert_eq!(h.job(&open.id).state.as_str(), "uploading");
    assert_eq!(h.job(&committed.id).state.as_str(), "queued");
    assert!(cases.len() >= 24);
}
