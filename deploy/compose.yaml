# CoMVS-GS on one host with Docker Compose (or `podman compose`): the server and GPU workers.
#
#   cd deploy
#   cp .env.example .env          # then put real tokens in .env
#   docker compose up -d --build  # server + worker-0 (GPU 0)
#   docker compose --profile multi-gpu up -d   # + worker-1 (GPU 1)
#
# GPU workers need the NVIDIA Container Toolkit (`nvidia-ctk runtime configure`). For
# AMD/Intel GPUs replace the `deploy.resources` block with `devices: ["/dev/dri:/dev/dri"]`
# and `group_add: ["<gid of the host's render group>"]`.
name: comvs

x-worker: &worker
  build:
    context: ..
    dockerfile: deploy/Containerfile
    target: worker
  image: comvs-worker:latest
  restart: unless-stopped
  depends_on:
    server:
      condition: service_healthy
  stop_grace_period: 10s

services:
  server:
    build:
      context: ..
      dockerfile: deploy/Containerfile
      target: server
    image: comvs-server:latest
    restart: unless-stopped
    environment:
      COMVS_DATA: /data
      COMVS_LISTEN: 0.0.0.0:8080
      COMVS_CLIENT_TOKEN: ${COMVS_CLIENT_TOKEN:?set COMVS_CLIENT_TOKEN in deploy/.env}
      COMVS_WORKER_TOKEN: ${COMVS_WORKER_TOKEN:?set COMVS_WORKER_TOKEN in deploy/.env}
      COMVS_LEASE_TTL_S: ${COMVS_LEASE_TTL_S:-60}
      COMVS_MAX_ATTEMPTS: ${COMVS_MAX_ATTEMPTS:-3}
      COMVS_RETRY_BACKOFF_S: ${COMVS_RETRY_BACKOFF_S:-10}
      COMVS_MAX_FILE_SIZE: ${COMVS_MAX_FILE_SIZE:-17179869184}
      COMVS_MAX_FILES: ${COMVS_MAX_FILES:-100000}
      RUST_LOG: ${RUST_LOG:-info,sqlx=warn}
    ports:
      - "${COMVS_PORT:-8080}:8080"
    volumes:
      # comvs.db + jobs/: everything the server keeps.
      - comvs-data:/data
    healthcheck:
      test: ["CMD", "curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/readyz"]
      interval: 15s
      timeout: 5s
      start_period: 10s
      retries: 3
    stop_grace_period: 30s

  worker-0:
    <<: *worker
    environment:
      COMVS_SERVER: http://server:8080
      COMVS_TOKEN: ${COMVS_WORKER_TOKEN:?set COMVS_WORKER_TOKEN in deploy/.env}
      COMVS_WORKER_NAME: ${COMVS_WORKER_NAME_PREFIX:-compose}-gpu0
      COMVS_WORK_DIR: /work
      RUST_LOG: ${RUST_LOG_WORKER:-info}
    volumes:
      - worker-0-work:/work
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              device_ids: ["0"]
              capabilities: [gpu, graphics, compute, utility]

  worker-1:
    <<: *worker
    profiles: [multi-gpu]
    environment:
      COMVS_SERVER: http://server:8080
      COMVS_TOKEN: ${COMVS_WORKER_TOKEN:?set COMVS_WORKER_TOKEN in deploy/.env}
      COMVS_WORKER_NAME: ${COMVS_WORKER_NAME_PREFIX:-compose}-gpu1
      COMVS_WORK_DIR: /work
      RUST_LOG: ${RUST_LOG_WORKER:-info}
    volumes:
      - worker-1-work:/work
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              device_ids: ["1"]
              capabilities: [gpu, graphics, compute, utility]

volumes:
  comvs-data:
  worker-0-work:
  worker-1-work:
