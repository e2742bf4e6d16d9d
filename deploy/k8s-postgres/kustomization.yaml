# The scale-out variant: the job store in PostgreSQL, the server as a Deployment with several
# replicas on it, one ReadWriteMany volume for the files, workers as in ../k8s.
#
#   kubectl create secret generic comvs-tokens ...           (as in ../k8s/secret.example.yaml)
#   kubectl create secret generic comvs-database \
#     --from-literal=url="postgres://comvs:PASSWORD@postgres.example.internal:5432/comvs"
#   kubectl apply -k deploy/k8s-postgres -n NAMESPACE
#
# Use a managed or operator-run PostgreSQL (the database must exist; the server applies its
# migrations at start-up). The volume needs a storage class that offers ReadWriteMany (NFS,
# CephFS, EFS, Filestore): every replica reads and writes the same job files.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../k8s      # the base: ConfigMaps, the server's Service, workers
  - server.yaml # the server as a Deployment, and the shared volume
# The base's single-replica StatefulSet (and its headless Service) are not used here.
patches:
  - patch: |-
      $patch: delete
      apiVersion: apps/v1
      kind: StatefulSet
      metadata:
        name: comvs-server
  - patch: |-
      $patch: delete
      apiVersion: v1
      kind: Service
      metadata:
        name: comvs-server-headless
images:
  - name: registry.example.com/comvs/comvs-server
    newTag: 0.1.0
  - name: registry.example.com/comvs/comvs-worker
    newTag: 0.1.0
