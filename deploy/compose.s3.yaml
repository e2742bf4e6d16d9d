# Files in an S3-compatible object store, on top of the PostgreSQL variant: captures,
# checkpoints and results live in a bucket, so the two server replicas share no volume (each
# keeps a scratch data directory of its own).
#
#   cd deploy
#   cp .env.example .env          # tokens, COMVS_DB_PASSWORD and the COMVS_ARTIFACTS/AWS_* lines
#   docker compose -f compose.yaml -f compose.postgres.yaml -f compose.s3.yaml up -d --build
#
# Any S3-compatible store works (AWS S3, MinIO, Ceph RGW, Garage, Cloudflare R2); the bucket
# must exist. Give it a lifecycle rule that aborts incomplete multipart uploads after a day
# (a server killed mid-upload leaves one behind, never visible as an object).
x-object-store: &object-store
  COMVS_ARTIFACTS: ${COMVS_ARTIFACTS:?set COMVS_ARTIFACTS=s3://BUCKET[/PREFIX] in deploy/.env}
  AWS_ENDPOINT_URL: ${AWS_ENDPOINT_URL:?set AWS_ENDPOINT_URL in deploy/.env}
  AWS_REGION: ${AWS_REGION:-us-east-1}
  AWS_ACCESS_KEY_ID: ${AWS_ACCESS_KEY_ID:?set AWS_ACCESS_KEY_ID in deploy/.env}
  AWS_SECRET_ACCESS_KEY: ${AWS_SECRET_ACCESS_KEY:?set AWS_SECRET_ACCESS_KEY in deploy/.env}

services:
  server:
    environment:
      <<: *object-store

  server-2:
    environment:
      <<: *object-store
    volumes: !override
      - comvs-scratch-2:/data

volumes:
  comvs-scratch-2:
