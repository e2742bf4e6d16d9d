//! `openapi.yaml` passes an OpenAPI validator (npm `@apidevtools/swagger-parser`, installed on
//! first use into the target directory; `COMVS_OPENAPI_VALIDATOR_DIR` points at an existing
//! install), documents exactly the routes the router serves, and every documented route is
//! really served (no 404/405) by a running server.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Command;

use common::TestServer;

const VALIDATOR: &str = "@apidevtools/swagger-parser@10.1.1";

fn validator_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("COMVS_OPENAPI_VALIDATOR_DIR") {
        return PathBuf::from(d);
    }
    // target/<profile>/deps/this-test → target/openapi-validator
    let exe = std::env::current_exe().unwrap();
    let dir = exe.ancestors().nth(3).unwrap().join("openapi-validator");
    if !dir
        .join("node_modules/@apidevtools/swagger-parser")
        .is_dir()
    {
        std::fs::create_dir_all(&dir).unwrap();
        let status = Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--prefix"])
            .arg(&dir)
            .arg(VALIDATOR)
            .status()
            .expect("npm (Node.js) is needed to run the OpenAPI validator");
        assert!(status.success(), "npm install {VALIDATOR} failed");
    }
    dir
}

fn documented_routes() -> BTreeSet<(String, String)> {
    let root = comvs_core::testing::repo_root();
    let out = Command::new("node")
        .arg(root.join("server/tests/openapi/validate.mjs"))
        .arg(validator_dir())
        .arg(root.join("openapi.yaml"))
        .output()
        .expect("node");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|_| panic!("validator: {}", String::from_utf8_lossy(&out.stderr)));
    assert!(
        out.status.success() && report["valid"] == true,
        "openapi.yaml is invalid: {report}"
    );
    let paths: BTreeMap<String, Vec<String>> =
        serde_json::from_value(report["paths"].clone()).unwrap();
    paths
        .into_iter()
        .flat_map(|(p, ms)| ms.into_iter().map(move |m| (m, p.clone())))
        .collect()
}

#[test]
fn the_document_is_valid_and_matches_the_router() {
    let documented = documented_routes();
    let served: BTreeSet<(String, String)> = comvs_server::api::ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    let undocumented: Vec<_> = served.difference(&documented).collect();
    let unserved: Vec<_> = documented.difference(&served).collect();
    assert!(
        undocumented.is_empty(),
        "served but not in openapi.yaml: {undocumented:?}"
    );
    assert!(
        unserved.is_empty(),
        "in openapi.yaml but not in ROUTES: {unserved:?}"
    );

    // And the router really serves each one: without a token /v1 routes answer 401 (auth
    // runs first), operations routes 200 — never 404 (no route) or 405 (wrong method).
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    for (method, path) in &served {
        let concrete = path
            .replace("{id}", "0000")
            .replace("{lease}", "l_0000")
            .replace("{path}", "images/a.png")
            .replace("{file}", "app.js");
        let r = h.send(&method.to_uppercase(), &concrete, None, &[], Vec::new());
        let want = if path.starts_with("/v1/") { 401 } else { 200 };
        assert_eq!(r.status, want, "{method} {concrete}");
    }
    // The document the server publishes is the file in the repository.
    let r = h.send("GET", "/openapi.yaml", None, &[], Vec::new());
    let file = std::fs::read(comvs_core::testing::repo_root().join("openapi.yaml")).unwrap();
    assert_eq!(r.body, file);
}
