# Settings (each is a COMVS_* variable of comvs-server / comvs-worker; see deploy/README.md).
apiVersion: v1
kind: ConfigMap
metadata:
  name: comvs-server-config
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
data:
  COMVS_DATA: /data
  COMVS_LISTEN: 0.0.0.0:8080
  COMVS_LEASE_TTL_S: "60"
  COMVS_MAX_ATTEMPTS: "3"
  COMVS_RETRY_BACKOFF_S: "10"
  COMVS_MAX_FILE_SIZE: "17179869184"
  COMVS_MAX_FILES: "100000"
  RUST_LOG: info,sqlx=warn
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: comvs-worker-config
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: worker
data:
  # The server's Service, in the workers' namespace.
  COMVS_SERVER: http://comvs-server:8080
  COMVS_WORK_DIR: /work
  RUST_LOG: info
