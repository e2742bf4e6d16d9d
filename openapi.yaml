openapi: 3.1.0
info:
  title: CoMVS-GS job-queue service
  version: "1"
  summary: Submit multi-view captures, follow reconstruction jobs, download outputs; GPU workers lease and run the jobs.
  description: |
    The HTTP API of `comvs-server`. Clients create a job, upload its capture, commit it and
    follow it; GPU workers (`comvs-worker`) lease queued jobs, report progress, upload
    artifacts and complete or fail them.

    ## Authentication

    Every `/v1` route needs `Authorization: Bearer TOKEN`. Tokens have one of two scopes:

    * **client** (`clientToken`): the `/v1/jobs…` routes;
    * **worker** (`workerToken`): `/v1/workers…` and `/v1/leases…`.

    A missing, malformed or unknown token is `401 unauthorized`; a valid token of the other
    scope is `403 forbidden`. Tokens come from `--client-token` / `--worker-token`
    (`COMVS_CLIENT_TOKEN`, `COMVS_WORKER_TOKEN`) or from `comvs-server token create --scope
    client|worker` (stored hashed; usable at once, even while the server runs).
    `/healthz`, `/readyz`, `/metrics` and `/openapi.yaml` need no token.

    ## Job state machine

    `uploading → queued → running → succeeded | failed | canceled`

    * `uploading`: created, files being uploaded. `POST …/commit` → `queued`.
    * `queued`: waiting for a worker; a worker's lease → `running`.
    * `running`: a worker holds a lease and heartbeats. Complete → `succeeded`; a failure →
      `queued` again when it is retryable and attempts remain (after a backoff that doubles
      per attempt, at most 1 h), else `failed`. A lease that stops heartbeating for the
      lease TTL expires the same way (error code `lease_expired` in the job's `error`).
    * `uploading`, `queued` and `running` jobs can be canceled → `canceled` (a running
      worker learns it from its next heartbeat reply, `cancel: true`).
    * `failed` and `canceled` jobs can be retried → `queued`, with a fresh round of attempts;
      a checkpoint the job saved is kept, so work resumes after it. Succeeded jobs cannot
      be retried; jobs that were never committed cannot be retried.
    * A state change a state does not accept is `409 invalid_transition`.

    ## Upload protocol

    1. `POST /v1/jobs` declares every capture file with its `size` and lower-case hex
       `sha256` (optionally with an `Idempotency-Key`, so a retried create returns the same job).
    2. `PUT /v1/jobs/{id}/files/{path}` streams each file (`application/octet-stream`). The
       body is the whole file, or with `Content-Range: bytes START-END/TOTAL` the part from
       byte START. Bytes the server already has are skipped, so re-sending from 0 completes
       a file rather than duplicating it. When the last byte arrives the SHA-256 is checked
       (a mismatch discards the file: `422 checksum_mismatch`).
    3. An interrupted upload is resumed: `HEAD /v1/jobs/{id}/files/{path}` answers
       `Upload-Offset` (bytes on the server), `Upload-Length` and `Upload-Complete`; send the
       rest with `Content-Range: bytes OFFSET-END/TOTAL`. One request at a time per file: a
       request waits up to 3 s for an earlier one on the same file (e.g. one just cut off)
       to end, then answers `409 upload_in_progress`.
    4. `POST /v1/jobs/{id}/commit` checks that every declared file is complete
       (`409 upload_incomplete`) and that the capture is valid (`422 invalid_capture` with
       `problems`), then queues the job.

    ## Errors

    Every error is JSON `{"error": {"code", "message", "problems"?}}` with a real HTTP
    status; `code` is one of the `ErrorCode` values. Unknown routes are `404 not_found`,
    a known route with another method is `405 method_not_allowed`. Request-body rejections
    (malformed JSON `400`, missing `Content-Type: application/json` `415`, wrong JSON shape
    `422`) carry code `bad_request`; a JSON body over 2 MiB (16 MiB for job creation) is
    `413 too_large`. Heartbeat and failure messages are stored cut to 4 KiB; a completion's
    metrics over 4 MiB are `413 too_large`.
  license:
    name: Apache-2.0
    identifier: Apache-2.0
servers:
  - url: http://127.0.0.1:8080
    description: Default `--listen` address
tags:
  - name: ops
    description: Health, readiness, metrics and this document (no auth).
  - name: jobs
    description: Client routes (client-scope token).
  - name: workers
    description: Worker routes (worker-scope token).
  - name: dashboard
    description: The browser dashboard's pages, and what it reads beyond the job routes (client-scope token).

components:
  securitySchemes:
    clientToken:
      type: http
      scheme: bearer
      description: A client-scope token (`--client-token`, or `comvs-server token create --scope client`).
    workerToken:
      type: http
      scheme: bearer
      description: A worker-scope token (`--worker-token`, or `comvs-server token create --scope worker`).

  parameters:
    JobId:
      name: id
      in: path
      required: true
      description: Job id (32 lower-case hex digits).
      schema:
        type: string
    WorkerId:
      name: id
      in: path
      required: true
      description: Worker id from `POST /v1/workers` (`w_` + 24 hex digits).
      schema:
        type: string
    LeaseId:
      name: lease
      in: path
      required: true
      description: Lease id from the lease reply (`l_` + 24 hex digits).
      schema:
        type: string
    FilePath:
      name: path
      in: path
      required: true
      description: |
        File path relative to the capture (or artifact) root. It may contain `/`
        (e.g. `images/0001.png`; the route matches the rest of the URL). At most 512 bytes,
        no empty, `.` or `..` components, no leading `/`, no backslashes or control
        characters, components of at most 255 bytes (else `400 bad_path`).
      schema:
        type: string
        minLength: 1
        maxLength: 512
        pattern: '^(?:[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,254}|\.[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,253}|\.\.[^/\\\u0000-\u001f\u007f-\u009f]{1,253})(?:/(?:[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,254}|\.[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,253}|\.\.[^/\\\u0000-\u001f\u007f-\u009f]{1,253}))*$'
      example: images/0001.png
    Range:
      name: Range
      in: header
      required: false
      description: A byte range (`bytes=START-END`, `bytes=START-`, `bytes=-SUFFIX`); answered with `206`.
      schema:
        type: string
      example: bytes=0-1048575
    IfRange:
      name: If-Range
      in: header
      required: false
      description: Serve the range only when the file is unchanged (`Last-Modified` date).
      schema:
        type: string
    IfModifiedSince:
      name: If-Modified-Since
      in: header
      required: false
      schema:
        type: string
    IfUnmodifiedSince:
      name: If-Unmodified-Since
      in: header
      required: false
      schema:
        type: string

  headers:
    UploadOffset:
      description: Bytes of the file the server holds; resume from here.
      schema:
        type: integer
        format: int64
        minimum: 0
    UploadLength:
      description: Declared size of the file in bytes.
      schema:
        type: integer
        format: int64
        minimum: 0
    UploadComplete:
      description: Whether the whole file arrived and its SHA-256 matched.
      schema:
        type: string
        enum: ["true", "false"]
    AcceptRanges:
      description: "`bytes`"
      schema:
        type: string
    ContentRange:
      description: The range served, `bytes START-END/SIZE` (on 416, `bytes */SIZE`).
      schema:
        type: string
    LastModified:
      schema:
        type: string

  responses:
    BadRequest:
      description: "Bad request: codes `bad_request` (a malformed body, query or header), `bad_path` (an unacceptable file path, or a file declared inside another), `invalid_option` (job creation: an unknown option, or a value of the wrong type or out of range)."
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    Unauthorized:
      description: Missing, malformed or unknown bearer token (`unauthorized`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    TooManyAuthFailures:
      description: >-
        `too_many_auth_failures`: this address presented more unknown tokens in a minute than
        `--auth-failures-per-minute` allows; every request from it is refused until the minute
        is over (`Retry-After` gives the seconds left).
      headers:
        Retry-After:
          schema: {type: integer, minimum: 1}
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    Forbidden:
      description: >-
        The token has the other scope, or (worker and lease routes) the worker or the lease
        belongs to a worker registered with another worker token (`forbidden`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    NotFound:
      description: No such job, file, artifact or worker (`not_found`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    MethodNotAllowed:
      description: The route exists but not with this method (`method_not_allowed`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    InvalidTransition:
      description: The job's state does not allow this (`invalid_transition`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    LeaseLost:
      description: |
        The lease is no longer the job's current one, or the job is no longer running
        (it expired, was canceled, completed or handed to another worker): `lease_lost`.
        Stop working on the job.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    InsufficientStorage:
      description: |
        `insufficient_storage`: the server's disk is full, or (creating a job) its declared
        files do not fit into the data directory's quota (`--max-disk-gb`; nothing is created).
        An upload keeps and records what reached the disk (resume from `Upload-Offset` once
        there is room); deleting jobs frees space and works on a full disk.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    JsonTooLarge:
      description: The JSON body is larger than 2 MiB, 16 MiB for job creation (`too_large`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    UnsupportedMediaType:
      description: "The body is not `Content-Type: application/json` (`bad_request`)."
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    JsonShape:
      description: The JSON does not have the expected shape, e.g. a required field is missing (`bad_request`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    Internal:
      description: Job store or file store failure (`internal`).
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    RangeNotSatisfiable:
      description: |
        The Range lies outside the file: `range_not_satisfiable`, with `Content-Range: bytes
        */SIZE`. (A multi-range request, or a suffix range longer than the file, is answered
        with the whole file, as RFC 9110 allows.)
      headers:
        Content-Range: {$ref: "#/components/headers/ContentRange"}
      content:
        application/json:
          schema: {$ref: "#/components/schemas/ErrorBody"}
    NotModified:
      description: Not modified since `If-Modified-Since` (no body).
    PreconditionFailed:
      description: Modified since `If-Unmodified-Since` (no body).

  schemas:
    JobState:
      type: string
      enum: [uploading, queued, running, succeeded, failed, canceled]
      description: "`uploading → queued → running → succeeded | failed | canceled`; see the state machine above."

    JobOptions:
      type: object
      description: |
        Pipeline options, the keys of `comvs reconstruct --option KEY=VALUE`, e.g.
        `{"preset": "fast", "max_size": 384, "mvs.iterations": 3}`. Names must be non-empty,
        without `=` or whitespace.
      additionalProperties: true
      propertyNames:
        minLength: 1

    FileSpec:
      type: object
      description: One file of a capture (or one artifact).
      required: [path, size, sha256]
      properties:
        path:
          type: string
          description: |
            Path relative to the capture root with `/` separators, e.g. `images/0001.png`: at
            most 512 bytes, components of at most 255, no empty, `.` or `..` components, no
            backslashes or control characters (else `400 bad_path`).
          minLength: 1
          maxLength: 512
          pattern: '^(?:[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,254}|\.[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,253}|\.\.[^/\\\u0000-\u001f\u007f-\u009f]{1,253})(?:/(?:[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,254}|\.[^./\\\u0000-\u001f\u007f-\u009f][^/\\\u0000-\u001f\u007f-\u009f]{0,253}|\.\.[^/\\\u0000-\u001f\u007f-\u009f]{1,253}))*$'
        size:
          type: integer
          format: int64
          minimum: 0
          description: Size in bytes (at most `--max-file-size`, else `413`).
        sha256:
          type: string
          pattern: "^[0-9a-f]{64}$"
          description: Lower-case hex SHA-256 of the whole file.

    CreateJob:
      type: object
      required: [files]
      properties:
        name:
          type: [string, "null"]
          description: A label for the job.
        options:
          $ref: "#/components/schemas/JobOptions"
          description: Pipeline options (default `{}`).
        files:
          type: array
          minItems: 1
          description: Every file of the capture (at most `--max-files`, else `413`); paths must be unique.
          items: {$ref: "#/components/schemas/FileSpec"}
        max_attempts:
          type: [integer, "null"]
          minimum: 1
          description: Attempts before the job fails for good; 1 up to the server's `--max-attempts` (its default).

    UploadSummary:
      type: object
      required: [files, files_complete, bytes, bytes_received]
      properties:
        files: {type: integer, format: int64, minimum: 0, description: Declared files.}
        files_complete: {type: integer, format: int64, minimum: 0, description: Files fully uploaded and verified.}
        bytes: {type: integer, format: int64, minimum: 0, description: Declared bytes.}
        bytes_received: {type: integer, format: int64, minimum: 0, description: Bytes received (as of the last finished upload request).}

    Artifact:
      type: object
      required: [path, size, sha256, url]
      properties:
        path: {type: string}
        size: {type: integer, format: int64, minimum: 0}
        sha256: {type: string, pattern: "^[0-9a-f]{64}$"}
        url:
          type: string
          description: Download path, `/v1/jobs/{id}/artifacts/{path}`.

    Problem:
      type: object
      description: One capture problem found by validation.
      required: [code, file, message]
      properties:
        code:
          type: string
          description: e.g. `empty_capture`, `parse_error`, `duplicate_id`, `missing_image_file`, `unreadable_image`, `image_too_large`, `image_size_mismatch`, `mask_size_mismatch`, `bad_pose`, `unknown_camera`, `bad_intrinsics`, `track_unknown_image`, `too_few_images`.
        file: {type: string, description: File relative to the capture root.}
        message: {type: string}

    ErrorDetail:
      type: object
      description: |
        Error detail. In error responses `code` is an `ErrorCode`; in a job's `error` it is
        the failure's code (`lease_expired`, or the code a worker reported).
      required: [code, message]
      properties:
        code: {type: string}
        message: {type: string}
        problems:
          type: array
          description: Capture problems (only for `invalid_capture`; absent otherwise).
          items: {$ref: "#/components/schemas/Problem"}

    ErrorCode:
      type: string
      description: |
        Codes of error responses:
        `unauthorized` (401), `forbidden` (403), `not_found` (404), `method_not_allowed` (405),
        `bad_request` (400; also 413/415/422 for rejected JSON bodies), `bad_path` (400),
        `invalid_option` (400: an option key or value the pipeline refuses; the message names
        the key as `options.KEY`), `size_mismatch` (400: Content-Range total ≠ declared size),
        `upload_interrupted` (400: the body broke off; what arrived is kept),
        `too_large` (413), `invalid_transition` (409), `upload_in_progress` (409),
        `offset_mismatch` (409: the upload starts beyond `Upload-Offset`),
        `upload_incomplete` (409), `idempotency_conflict` (409), `lease_lost` (409),
        `checksum_mismatch` (422), `invalid_capture` (422, with `problems`),
        `range_not_satisfiable` (416), `too_many_auth_failures` (429), `headers_too_large` (431:
        a request head over 64 KiB),
        `insufficient_storage` (507), `not_ready` (503), `internal` (500).
      enum:
        - range_not_satisfiable
        - too_many_auth_failures
        - headers_too_large
        - unauthorized
        - forbidden
        - not_found
        - method_not_allowed
        - bad_request
        - bad_path
        - invalid_option
        - size_mismatch
        - too_large
        - invalid_transition
        - upload_in_progress
        - offset_mismatch
        - checksum_mismatch
        - upload_interrupted
        - upload_incomplete
        - invalid_capture
        - idempotency_conflict
        - lease_lost
        - not_ready
        - internal

    ErrorBody:
      type: object
      description: "Every error response: `{\"error\": {\"code\", \"message\", \"problems\"?}}`."
      required: [error]
      properties:
        error:
          allOf:
            - $ref: "#/components/schemas/ErrorDetail"
            - type: object
              properties:
                code: {$ref: "#/components/schemas/ErrorCode"}
      example:
        error:
          code: not_found
          message: no job "0123456789abcdef0123456789abcdef"

    Job:
      type: object
      description: A job as clients see it. Every property is always present; the nullable ones are `null` when unset.
      required:
        - id
        - name
        - state
        - stage
        - progress
        - message
        - attempt
        - max_attempts
        - queue_position
        - checkpoint
        - error
        - options
        - upload
        - outputs
        - metrics
        - created_at
        - updated_at
        - started_at
        - finished_at
      properties:
        id: {type: string}
        name: {type: [string, "null"]}
        state: {$ref: "#/components/schemas/JobState"}
        stage:
          type: [string, "null"]
          description: Pipeline stage being run (or last run), e.g. `mvs`, `mesh`; `done` once succeeded.
        progress:
          type: number
          minimum: 0
          maximum: 1
          description: Fraction of the whole job done (1 once succeeded).
        message: {type: [string, "null"], description: The worker's last progress message.}
        attempt:
          type: integer
          minimum: 0
          description: Attempts started so far in this round (1 on the first run; 0 before it and after a retry).
        max_attempts: {type: integer, minimum: 1}
        queue_position:
          type: [integer, "null"]
          minimum: 0
          description: Jobs ahead of this one in the queue (0 = next), while queued; else null.
        checkpoint:
          type: [string, "null"]
          description: Last stage whose results are checkpointed; a retry resumes after it.
        error:
          description: Why the last attempt failed (`lease_expired`, or the worker's code); cleared by a retry.
          oneOf:
            - {$ref: "#/components/schemas/ErrorDetail"}
            - {type: "null"}
        options: {$ref: "#/components/schemas/JobOptions"}
        upload: {$ref: "#/components/schemas/UploadSummary"}
        outputs:
          type: array
          description: The job's outputs (once succeeded).
          items: {$ref: "#/components/schemas/Artifact"}
        metrics:
          description: Metrics the worker reported on completion (any JSON value), or null.
        created_at: {type: string, format: date-time, description: "RFC 3339 UTC, millisecond precision."}
        updated_at: {type: string, format: date-time}
        started_at: {type: [string, "null"], format: date-time}
        finished_at: {type: [string, "null"], format: date-time}

    WorkerList:
      type: object
      required: [workers]
      additionalProperties: false
      properties:
        workers:
          type: array
          items:
            type: object
            required: [id, name, version, gpu, registered_at, last_seen_at, job_id, stage]
            additionalProperties: false
            properties:
              id: {type: string}
              name: {type: string}
              version: {type: [string, "null"]}
              gpu: {type: [string, "null"], description: The adapter the worker reported.}
              registered_at: {type: string, format: date-time}
              last_seen_at: {type: string, format: date-time, description: Its last lease request or heartbeat.}
              job_id: {type: [string, "null"], description: The job it runs now.}
              stage: {type: [string, "null"]}
    JobList:
      type: object
      required: [jobs, next_cursor]
      properties:
        jobs:
          type: array
          description: Newest first. `outputs` is filled in only for succeeded jobs.
          items: {$ref: "#/components/schemas/Job"}
        next_cursor:
          type: [string, "null"]
          description: Pass as `cursor` for the next page; null when this page is shorter than `limit`.

    FileStatus:
      type: object
      description: Upload state of one declared file.
      required: [path, size, sha256, received, complete]
      properties:
        path: {type: string}
        size: {type: integer, format: int64, minimum: 0}
        sha256: {type: string, pattern: "^[0-9a-f]{64}$"}
        received: {type: integer, format: int64, minimum: 0, description: Bytes the server holds.}
        complete: {type: boolean, description: Whole file received and its SHA-256 verified.}

    RegisterWorker:
      type: object
      required: [name]
      properties:
        name: {type: string, minLength: 1, maxLength: 200, description: "Shown in logs (1–200 bytes)."}
        version: {type: [string, "null"]}
        gpu: {type: [string, "null"], description: The GPU adapter the worker runs on.}

    Worker:
      type: object
      required: [id]
      properties:
        id: {type: string, description: "`w_` + 24 hex digits."}

    Checkpoint:
      type: object
      description: A stage's results saved on the server, to resume from.
      required: [stage, files]
      properties:
        stage:
          type: string
          description: >-
            The last finished stage (resume after it); empty when only a partial checkpoint
            of the first stage exists.
        files:
          type: array
          description: Artifacts holding the stage's results (fetch from `/v1/leases/{lease}/artifacts/{path}`).
          items: {$ref: "#/components/schemas/FileSpec"}

    Lease:
      type: object
      required: [lease_id, job_id, attempt, options, files, checkpoint, ttl_s, heartbeat_s]
      properties:
        lease_id: {type: string}
        job_id: {type: string}
        attempt: {type: integer, minimum: 1}
        options: {$ref: "#/components/schemas/JobOptions"}
        files:
          type: array
          description: The capture's files (fetch from `/v1/leases/{lease}/files/{path}`).
          items: {$ref: "#/components/schemas/FileSpec"}
        checkpoint:
          description: Where to resume from, or null.
          oneOf:
            - {$ref: "#/components/schemas/Checkpoint"}
            - {type: "null"}
        ttl_s: {type: number, description: The lease expires this many seconds after the last heartbeat.}
        heartbeat_s: {type: number, description: Send heartbeats at least this often (ttl_s / 4).}

    Heartbeat:
      type: object
      required: [stage, progress]
      properties:
        stage: {type: string}
        progress: {type: number, minimum: 0, maximum: 1, description: Fraction of the whole job done.}
        message: {type: [string, "null"]}

    HeartbeatReply:
      type: object
      required: [cancel, ttl_s]
      properties:
        cancel: {type: boolean, description: "The job was canceled: stop working on it (nothing more needs reporting)."}
        ttl_s: {type: number}

    CheckpointRequest:
      type: object
      required: [stage, files]
      properties:
        stage: {type: string, minLength: 1, description: The finished stage (with `partial`, the running one).}
        files:
          type: array
          description: Paths of already uploaded artifacts that hold the stage's results.
          items: {type: string}
        partial:
          type: boolean
          default: false
          description: >-
            A checkpoint taken inside the running `stage`: the files are kept for a later
            attempt, which runs that stage again and continues from them; the job's finished
            stage does not change.

    Complete:
      type: object
      required: [outputs]
      properties:
        outputs:
          type: array
          description: Paths of already uploaded artifacts that are the job's outputs.
          items: {type: string}
        metrics:
          description: Any JSON value (stored and shown as the job's `metrics`), or null.

    Fail:
      type: object
      required: [code, message, retryable]
      properties:
        code: {type: string}
        message: {type: string}
        retryable: {type: boolean, description: "Whether another attempt may succeed (e.g. a crash, not invalid input)."}

paths:
  /healthz:
    get:
      operationId: healthz
      summary: Liveness probe.
      tags: [ops]
      security: []
      responses:
        "200":
          description: The process serves requests.
          content:
            text/plain:
              schema: {type: string, const: "ok\n"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}

  /readyz:
    get:
      operationId: readyz
      summary: Readiness probe (the job store answers and the data directory takes writes).
      tags: [ops]
      security: []
      responses:
        "200":
          description: Ready.
          content:
            text/plain:
              schema: {type: string, const: "ready\n"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "503":
          description: "Not ready (`not_ready`): the job store or the data directory failed."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}

  /metrics:
    get:
      operationId: metrics
      summary: Prometheus metrics (OpenMetrics text 1.0.0, which Prometheus scrapes).
      description: |
        `comvs_http_requests_total{method,route,status}` and the latency histogram
        `comvs_http_request_duration_seconds{method,route,status}` (buckets 1 ms to 33 s;
        `route` is the route template such as `/v1/jobs/{id}`, or `unmatched`); counters
        `comvs_upload_bytes_total`, `comvs_artifact_bytes_total`, `comvs_jobs_created_total`,
        `comvs_leases_granted_total`, `comvs_leases_expired_total`; gauges
        `comvs_jobs{state="…"}` and `comvs_workers_registered`.
      tags: [ops]
      security: []
      responses:
        "200":
          description: "Metrics (`Content-Type: application/openmetrics-text; version=1.0.0; charset=utf-8`)."
          content:
            application/openmetrics-text:
              schema: {type: string}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /openapi.yaml:
    get:
      operationId: openapi
      summary: This document.
      tags: [ops]
      security: []
      responses:
        "200":
          description: The OpenAPI document.
          content:
            application/yaml:
              schema: {description: This document, an OpenAPI 3.1 object.}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}

  /:
    get:
      operationId: dashboard
      summary: The dashboard (served by the server itself; signs in with a client token).
      tags: [dashboard]
      security: []
      responses:
        "200":
          description: The dashboard page, with a strict Content-Security-Policy.
          content:
            text/html:
              schema: {type: string}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}

  /ui/{file}:
    parameters:
      - name: file
        in: path
        required: true
        schema: {type: string}
        description: One of the dashboard's files (app.js, app.css, viewer.js, upload.js, sha256.js, index.html).
    get:
      operationId: dashboardFile
      summary: A script or stylesheet of the dashboard.
      tags: [dashboard]
      security: []
      responses:
        "200":
          description: The file.
          content:
            text/javascript:
              schema: {type: string}
            text/css:
              schema: {type: string}
            text/html:
              schema: {type: string}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}

  /v1/events:
    get:
      operationId: allJobEvents
      summary: Follow every job (server-sent events).
      description: |
        A `text/event-stream` that never ends: `event: job` with the `Job` JSON whenever any
        job changes (created, uploaded to, committed, leased, heartbeat, finished…),
        `event: deleted` with `{"id"}` when a job is deleted, and `event: resync` when this
        stream fell behind and changes were missed (reload what you show). Keep-alive
        comments every 15 s. One stream serves a whole page of jobs.
      tags: [dashboard]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The event stream.
          content:
            text/event-stream:
              schema:
                description: "One event: `job` (data: the Job), `deleted` (data: {\"id\"}) or `resync` (data: {})."
                type: object
                required: [event, data]
                properties:
                  event: {enum: [job, deleted, resync]}
                  data: {type: string, contentMediaType: application/json}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/jobs:
    post:
      operationId: createJob
      summary: Create a job, declaring every capture file (state `uploading`).
      tags: [jobs]
      security: [{clientToken: []}]
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: |
            1–256 visible ASCII characters. A create repeated with the same key and the same
            body returns the job the first one made (`200`); the same key with a different
            body is `409 idempotency_conflict`.
          schema: {type: string, minLength: 1, maxLength: 256}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/CreateJob"}
      responses:
        "201":
          description: Created.
          headers:
            Location:
              description: "`/v1/jobs/{id}`"
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
          links:
            GetJob:
              operationId: getJob
              parameters: {id: "$response.body#/id"}
            UploadFile:
              operationId: uploadJobFile
              parameters: {id: "$response.body#/id"}
            FileStatus:
              operationId: jobFileStatus
              parameters: {id: "$response.body#/id"}
            ListFiles:
              operationId: listJobFiles
              parameters: {id: "$response.body#/id"}
            Commit:
              operationId: commitJob
              parameters: {id: "$response.body#/id"}
            Cancel:
              operationId: cancelJob
              parameters: {id: "$response.body#/id"}
            Events:
              operationId: jobEvents
              parameters: {id: "$response.body#/id"}
            Log:
              operationId: jobLog
              parameters: {id: "$response.body#/id"}
            Delete:
              operationId: deleteJob
              parameters: {id: "$response.body#/id"}
        "200":
          description: The job an earlier request with this `Idempotency-Key` created.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409":
          description: "`idempotency_conflict`: the key was used for a different request."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "413":
          description: "`too_large`: more files than `--max-files`, or a file over `--max-file-size`; or a JSON body over 16 MiB."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/JsonShape"}
        "500": {$ref: "#/components/responses/Internal"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
    get:
      operationId: listJobs
      summary: List jobs, newest first, one page at a time.
      tags: [jobs]
      security: [{clientToken: []}]
      parameters:
        - name: state
          in: query
          required: false
          description: Comma-separated states to include (default all), e.g. `queued,running`.
          schema: {type: string, pattern: '^(?:(?:uploading|queued|running|succeeded|failed|canceled)(?:,(?:uploading|queued|running|succeeded|failed|canceled))*)?$'}
          example: queued,running
        - name: limit
          in: query
          required: false
          description: Page size, 1–500.
          schema: {type: integer, minimum: 1, maximum: 500, default: 50}
        - name: cursor
          in: query
          required: false
          description: The `next_cursor` of the previous page.
          schema: {type: string, pattern: '^[0-9]{1,18}-[0-9a-f]{32}$'}
      responses:
        "200":
          description: One page.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobList"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/jobs/{id}:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      operationId: getJob
      summary: Get a job.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
    delete:
      operationId: deleteJob
      summary: Delete a job (in any state) with its files.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "204":
          description: Deleted.
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}

  /v1/jobs/{id}/files:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      operationId: listJobFiles
      summary: Upload state of every declared file.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: One entry per declared file.
          content:
            application/json:
              schema:
                type: array
                items: {$ref: "#/components/schemas/FileStatus"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/jobs/{id}/files/{path}:
    parameters:
      - $ref: "#/components/parameters/JobId"
      - $ref: "#/components/parameters/FilePath"
    put:
      operationId: uploadJobFile
      summary: Upload (part of) a declared capture file, resumably.
      description: |
        Without `Content-Range` the body is the whole file; with `Content-Range: bytes
        START-END/TOTAL` it is the file from byte START (TOTAL must be the declared size;
        `bytes */TOTAL` means START = TOTAL). START may be below `Upload-Offset` (the bytes
        the server has are skipped) but not above it. A body that ends before the file is
        complete is kept (`200`, `complete: false`). When the last byte arrives the SHA-256
        is checked. A file that is already complete answers `200` at once (the body is not read).
      tags: [jobs]
      security: [{clientToken: []}]
      parameters:
        - name: Content-Range
          in: header
          required: false
          description: "`bytes START-END/TOTAL` (END is not checked), or `bytes */TOTAL`."
          schema: {type: string}
          example: bytes 1048576-2097151/5000000
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema: {type: string, contentMediaType: application/octet-stream}
      responses:
        "200":
          description: The file's upload state after this request.
          headers:
            Upload-Offset: {$ref: "#/components/headers/UploadOffset"}
            Upload-Length: {$ref: "#/components/headers/UploadLength"}
            Upload-Complete: {$ref: "#/components/headers/UploadComplete"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/FileStatus"}
        "400":
          description: |
            `bad_path`; `bad_request` (a malformed `Content-Range`); `size_mismatch`
            (`Content-Range` total ≠ declared size); `upload_interrupted` (the body broke off;
            the bytes that arrived are kept, resume from `Upload-Offset`).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404":
          description: No such job, or the job declares no such file (`not_found`).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409":
          description: |
            `invalid_transition` (the job is no longer `uploading`); `upload_in_progress`
            (another request is uploading this file); `offset_mismatch` (START is beyond the
            bytes the server has: resume from `Upload-Offset`).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "413":
          description: "`too_large`: the body holds more than the declared size (the extra part is discarded)."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "422":
          description: "`checksum_mismatch`: the complete file's SHA-256 differs from the declared one; the file was discarded, upload it again."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "500": {$ref: "#/components/responses/Internal"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
    head:
      operationId: jobFileStatus
      summary: Where to resume a file's upload (Upload-Offset).
      description: Answers in any job state. As with every HEAD response, error responses carry no body.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The upload state, in headers.
          headers:
            Upload-Offset: {$ref: "#/components/headers/UploadOffset"}
            Upload-Length: {$ref: "#/components/headers/UploadLength"}
            Upload-Complete: {$ref: "#/components/headers/UploadComplete"}
        "400":
          description: "`bad_path` (no body)."
        "401":
          description: "`unauthorized` (no body)."
        "403":
          description: "`forbidden` (no body)."
        "404":
          description: No such job or declared file (no body).
        "405":
          description: "`method_not_allowed` (no body)."
        "429":
          description: "`too_many_auth_failures` (no body; `Retry-After`)."
        "500":
          description: "`internal` (no body)."

  /v1/jobs/{id}/commit:
    parameters:
      - $ref: "#/components/parameters/JobId"
    post:
      operationId: commitJob
      summary: Check the uploaded capture and queue the job (uploading → queued).
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The queued job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409":
          description: "`invalid_transition` (the job is not `uploading`); `upload_incomplete` (declared files not fully uploaded, named in the message)."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "422":
          description: "`invalid_capture`: the capture is not valid; `error.problems` lists why (files relative to the capture)."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
              example:
                error:
                  code: invalid_capture
                  message: the capture has 1 problem(s)
                  problems:
                    - code: missing_image_file
                      file: sparse/0/images.txt
                      message: "image 0003.png: no such file in images/"
        "500": {$ref: "#/components/responses/Internal"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}

  /v1/jobs/{id}/cancel:
    parameters:
      - $ref: "#/components/parameters/JobId"
    post:
      operationId: cancelJob
      summary: Cancel an uploading, queued or running job.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The canceled job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/InvalidTransition"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/jobs/{id}/retry:
    parameters:
      - $ref: "#/components/parameters/JobId"
    post:
      operationId: retryJob
      summary: Queue a failed or canceled job again, with a new round of attempts.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The queued job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409":
          description: "`invalid_transition`: the job is not failed or canceled, or was never committed."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/jobs/{id}/events:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      operationId: jobEvents
      summary: Follow a job (server-sent events).
      description: |
        A `text/event-stream`: first the job as it is, then one event on every change, each
        `event: job` with `data:` the `Job` JSON. The stream ends after the job reaches
        `succeeded`, `failed` or `canceled`, or when the job is deleted. Keep-alive comments
        every 15 s.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The event stream.
          content:
            text/event-stream:
              schema:
                description: One event (OpenAPI 3.1 describes each event of a stream).
                type: object
                required: [event, data]
                properties:
                  event: {const: job}
                  data:
                    type: string
                    contentMediaType: application/json
                    contentSchema: {$ref: "#/components/schemas/Job"}
              example: |
                event: job
                data: {"id":"0123456789abcdef0123456789abcdef","state":"running", ...}

        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/jobs/{id}/log:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      operationId: jobLog
      summary: What happened to the job, one line per event.
      tags: [jobs]
      security: [{clientToken: []}]
      responses:
        "200":
          description: "Lines `RFC3339-TIME MESSAGE` (`text/plain; charset=utf-8`)."
          content:
            text/plain:
              schema: {type: string}
              example: |
                2026-12-12T14:00:01.123Z uploading -> queued: committed
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/jobs/{id}/artifacts/{path}:
    parameters:
      - $ref: "#/components/parameters/JobId"
      - $ref: "#/components/parameters/FilePath"
    get:
      operationId: downloadArtifact
      summary: Download one of a job's artifacts (Range supported).
      description: The `url` of each entry of a job's `outputs`. `Content-Type` is guessed from the file extension.
      tags: [jobs]
      security: [{clientToken: []}]
      parameters:
        - $ref: "#/components/parameters/Range"
        - $ref: "#/components/parameters/IfRange"
        - $ref: "#/components/parameters/IfModifiedSince"
        - $ref: "#/components/parameters/IfUnmodifiedSince"
      responses:
        "200":
          description: The whole file.
          headers:
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
          content:
            "*/*":
              schema: {description: "The file's bytes; Content-Type guessed from its extension."}
        "206":
          description: The requested range.
          headers:
            Content-Range: {$ref: "#/components/headers/ContentRange"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
          content:
            "*/*":
              schema: {description: "The file's bytes; Content-Type guessed from its extension."}
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "412": {$ref: "#/components/responses/PreconditionFailed"}
        "416": {$ref: "#/components/responses/RangeNotSatisfiable"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/workers:
    get:
      operationId: listWorkers
      summary: Registered workers, most recently seen first (at most 500), with the job each runs.
      tags: [dashboard]
      security: [{clientToken: []}]
      responses:
        "200":
          description: The workers.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/WorkerList"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
    post:
      operationId: registerWorker
      summary: Register a worker process; returns its id.
      tags: [workers]
      security: [{workerToken: []}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/RegisterWorker"}
      responses:
        "201":
          description: Registered.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Worker"}
          links:
            Lease:
              operationId: leaseJob
              parameters: {id: "$response.body#/id"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "413": {$ref: "#/components/responses/JsonTooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/JsonShape"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/workers/{id}/lease:
    parameters:
      - $ref: "#/components/parameters/WorkerId"
    post:
      operationId: leaseJob
      summary: Take the next queued job (long poll).
      description: |
        Hands out the oldest queued job whose retry backoff is over, moving it to `running`
        under a new lease. Waits up to `wait_s` seconds for one. The lease lasts `ttl_s`
        seconds past each heartbeat.
      tags: [workers]
      security: [{workerToken: []}]
      parameters:
        - name: wait_s
          in: query
          required: false
          description: Seconds to wait for a job (0 answers at once; negative values count as 0); capped at the server's limit (60 s).
          schema: {type: number, default: 30}
      responses:
        "200":
          description: A lease on a job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Lease"}
          links:
            Heartbeat:
              operationId: heartbeat
              parameters: {lease: "$response.body#/lease_id"}
            Checkpoint:
              operationId: checkpoint
              parameters: {lease: "$response.body#/lease_id"}
            Complete:
              operationId: completeJob
              parameters: {lease: "$response.body#/lease_id"}
            Fail:
              operationId: failJob
              parameters: {lease: "$response.body#/lease_id"}
        "204":
          description: No job came within `wait_s`.
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404":
          description: "No such worker (`not_found`): register first."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/leases/{lease}/heartbeat:
    parameters:
      - $ref: "#/components/parameters/LeaseId"
    post:
      operationId: heartbeat
      summary: Extend the lease and report progress; the reply says whether the job was canceled.
      tags: [workers]
      security: [{workerToken: []}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/Heartbeat"}
      responses:
        "200":
          description: "Lease extended (`cancel: false`), or the job was canceled (`cancel: true`)."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/HeartbeatReply"}
        "400":
          description: "`bad_request`: `progress` outside 0–1, or malformed JSON."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/LeaseLost"}
        "413": {$ref: "#/components/responses/JsonTooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/JsonShape"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/leases/{lease}/files/{path}:
    parameters:
      - $ref: "#/components/parameters/LeaseId"
      - $ref: "#/components/parameters/FilePath"
    get:
      operationId: fetchInput
      summary: Download one of the leased job's capture files (Range supported).
      tags: [workers]
      security: [{workerToken: []}]
      parameters:
        - $ref: "#/components/parameters/Range"
        - $ref: "#/components/parameters/IfRange"
        - $ref: "#/components/parameters/IfModifiedSince"
        - $ref: "#/components/parameters/IfUnmodifiedSince"
      responses:
        "200":
          description: The whole file.
          headers:
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
          content:
            "*/*":
              schema: {description: "The file's bytes; Content-Type guessed from its extension."}
        "206":
          description: The requested range.
          headers:
            Content-Range: {$ref: "#/components/headers/ContentRange"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
          content:
            "*/*":
              schema: {description: "The file's bytes; Content-Type guessed from its extension."}
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/LeaseLost"}
        "412": {$ref: "#/components/responses/PreconditionFailed"}
        "416": {$ref: "#/components/responses/RangeNotSatisfiable"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/leases/{lease}/artifacts/{path}:
    parameters:
      - $ref: "#/components/parameters/LeaseId"
      - $ref: "#/components/parameters/FilePath"
    put:
      operationId: uploadArtifact
      summary: Upload an artifact (checked against X-Content-Sha256, then put in place).
      description: |
        The body streams to a temporary file; only when its SHA-256 matches and the lease is
        still held does it replace the artifact at `path`. Name the artifact later in
        `checkpoint` or `complete`.
      tags: [workers]
      security: [{workerToken: []}]
      parameters:
        - name: X-Content-Sha256
          in: header
          required: true
          description: Lower-case hex SHA-256 of the body.
          schema: {type: string, pattern: "^[0-9a-f]{64}$"}
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema: {type: string, contentMediaType: application/octet-stream}
      responses:
        "201":
          description: Stored.
        "400":
          description: "`bad_request` (missing or malformed `X-Content-Sha256`); `bad_path`; `upload_interrupted` (the body broke off; nothing is kept)."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/LeaseLost"}
        "413":
          description: "`too_large`: the body is larger than `--max-file-size`."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "422":
          description: "`checksum_mismatch`: the body's SHA-256 differs from `X-Content-Sha256`."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "500": {$ref: "#/components/responses/Internal"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
    get:
      operationId: fetchArtifact
      summary: Download one of the leased job's artifacts, e.g. a checkpoint file (Range supported).
      tags: [workers]
      security: [{workerToken: []}]
      parameters:
        - $ref: "#/components/parameters/Range"
        - $ref: "#/components/parameters/IfRange"
        - $ref: "#/components/parameters/IfModifiedSince"
        - $ref: "#/components/parameters/IfUnmodifiedSince"
      responses:
        "200":
          description: The whole file.
          headers:
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
          content:
            "*/*":
              schema: {description: "The file's bytes; Content-Type guessed from its extension."}
        "206":
          description: The requested range.
          headers:
            Content-Range: {$ref: "#/components/headers/ContentRange"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
          content:
            "*/*":
              schema: {description: "The file's bytes; Content-Type guessed from its extension."}
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/LeaseLost"}
        "412": {$ref: "#/components/responses/PreconditionFailed"}
        "416": {$ref: "#/components/responses/RangeNotSatisfiable"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/leases/{lease}/checkpoint:
    parameters:
      - $ref: "#/components/parameters/LeaseId"
    post:
      operationId: checkpoint
      summary: Record that a stage finished and which uploaded artifacts hold its results.
      tags: [workers]
      security: [{workerToken: []}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/CheckpointRequest"}
      responses:
        "204":
          description: Checkpoint saved; a later attempt resumes after this stage.
        "400":
          description: "`bad_request`: empty `stage`, files not uploaded, or malformed JSON."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/LeaseLost"}
        "413": {$ref: "#/components/responses/JsonTooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/JsonShape"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/leases/{lease}/complete:
    parameters:
      - $ref: "#/components/parameters/LeaseId"
    post:
      operationId: completeJob
      summary: Finish the job (running → succeeded) naming its outputs.
      tags: [workers]
      security: [{workerToken: []}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/Complete"}
      responses:
        "200":
          description: The succeeded job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400":
          description: "`bad_request`: outputs not uploaded, or malformed JSON."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ErrorBody"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/LeaseLost"}
        "413": {$ref: "#/components/responses/JsonTooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/JsonShape"}
        "500": {$ref: "#/components/responses/Internal"}

  /v1/leases/{lease}/fail:
    parameters:
      - $ref: "#/components/parameters/LeaseId"
    post:
      operationId: failJob
      summary: Report the attempt failed (→ queued when retryable and attempts remain, else failed).
      tags: [workers]
      security: [{workerToken: []}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/Fail"}
      responses:
        "200":
          description: The job after the failure (`queued` for a retry after the backoff, or `failed`).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "429": {$ref: "#/components/responses/TooManyAuthFailures"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/LeaseLost"}
        "413": {$ref: "#/components/responses/JsonTooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/JsonShape"}
        "500": {$ref: "#/components/responses/Internal"}
