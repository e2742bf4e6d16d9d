# The scale-out variant with files in an S3-compatible object store: as ../k8s-postgres (the
# job store in PostgreSQL, the server as a Deployment with several replicas), but captures,
# checkpoints and results live in a bucket, so the replicas need no shared volume: each has
# a small scratch volume of its own (a commit's capture check reads a copy there).
#
#   kubectl create secret generic comvs-tokens ...           (as in ../k8s/secret.example.yaml)
#   kubectl create secret generic comvs-database \
#     --from-literal=url="postgres://comvs:PASSWORD@postgres.example.internal:5432/comvs"
#   kubectl create secret generic comvs-object-store \
#     --from-literal=artifacts="s3://comvs-jobs" \
#     --from-literal=endpoint="https://s3.eu-central-1.amazonaws.com" \
#     --from-literal=region="eu-central-1" \
#     --from-literal=access-key-id="..." --from-literal=secret-access-key="..."
#   kubectl apply -k deploy/k8s-s3 -n NAMESPACE
#
# Any S3-compatible store works (AWS S3, MinIO, Ceph RGW, Garage, Cloudflare R2): the bucket
# must exist, and the key needs Get/Put/Delete/List on it and multipart uploads. Give the
# bucket a lifecycle rule that aborts incomplete multipart uploads after a day: a server
# killed mid-upload leaves one behind (never visible as an object).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../k8s-postgres
patches:
  # No shared volume: the files are in the bucket.
  - patch: |-
      $patch: delete
      apiVersion: v1
      kind: PersistentVolumeClaim
      metadata:
        name: comvs-data
  - target:
      kind: Deployment
      name: comvs-server
    patch: |-
      - op: replace
        path: /spec/template/spec/volumes/0
        value:
          name: data
          emptyDir:
            sizeLimit: 20Gi
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: COMVS_ARTIFACTS
          valueFrom: {secretKeyRef: {name: comvs-object-store, key: artifacts}}
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: AWS_ENDPOINT_URL
          valueFrom: {secretKeyRef: {name: comvs-object-store, key: endpoint}}
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: AWS_REGION
          valueFrom: {secretKeyRef: {name: comvs-object-store, key: region}}
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: AWS_ACCESS_KEY_ID
          valueFrom: {secretKeyRef: {name: comvs-object-store, key: access-key-id}}
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: AWS_SECRET_ACCESS_KEY
          valueFrom: {secretKeyRef: {name: comvs-object-store, key: secret-access-key}}
