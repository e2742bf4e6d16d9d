# Scale-out variant of compose.yaml: the job store in PostgreSQL and two server replicas on
# it, sharing one data volume (the files), workers as before.
#
#   cd deploy
#   cp .env.example .env          # real tokens, and COMVS_DB_PASSWORD
#   docker compose -f compose.yaml -f compose.postgres.yaml up -d --build
#
# `server` answers on ${COMVS_PORT:-8080} and `server-2` on ${COMVS_PORT_2:-8081}; clients,
# dashboards and workers may use either (put a load balancer in front for one address).
# On one host this buys availability across server restarts, not capacity; across hosts
# the data volume must be a network file system both replicas mount (NFS, CephFS, EFS).
x-postgres-store: &postgres-store
  COMVS_DATABASE: postgres://comvs:${COMVS_DB_PASSWORD:?set COMVS_DB_PASSWORD in deploy/.env}@postgres:5432/comvs

services:
  postgres:
    image: docker.io/library/postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: comvs
      POSTGRES_PASSWORD: ${COMVS_DB_PASSWORD:?set COMVS_DB_PASSWORD in deploy/.env}
      POSTGRES_DB: comvs
    volumes:
      - comvs-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "comvs", "-d", "comvs"]
      interval: 5s
      timeout: 5s
      retries: 10

  server:
    environment:
      <<: *postgres-store
    depends_on:
      postgres:
        condition: service_healthy

  server-2:
    image: comvs-server:latest
    restart: unless-stopped
    environment:
      <<: *postgres-store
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
      - "${COMVS_PORT_2:-8081}:8080"
    volumes:
      - comvs-data:/data
    depends_on:
      postgres:
        condition: service_healthy
      server:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/readyz"]
      interval: 15s
      timeout: 5s
      start_period: 10s
      retries: 3
    stop_grace_period: 30s

volumes:
  comvs-postgres:
