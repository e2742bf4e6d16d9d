# kubectl apply -k deploy/k8s -n NAMESPACE   (create the comvs-tokens Secret first:
# see secret.example.yaml). The manifests carry no namespace.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - configmap.yaml
  - server.yaml
  - worker.yaml
images:
  - name: registry.example.com/comvs/comvs-server
    newTag: 0.1.0
  - name: registry.example.com/comvs/comvs-worker
    newTag: 0.1.0
