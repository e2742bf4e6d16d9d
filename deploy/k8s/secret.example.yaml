# Bearer tokens. Do not apply this file as is: create the Secret with real values, e.g.
#   kubectl create secret generic comvs-tokens \
#     --from-literal=client-token="comvs_$(openssl rand -hex 32)" \
#     --from-literal=worker-token="comvs_$(openssl rand -hex 32)"
# (Tokens made later with `comvs-server token create` are stored in the server's database
# and need no Secret change.)
apiVersion: v1
kind: Secret
metadata:
  name: comvs-tokens
  labels:
    app.kubernetes.io/name: comvs
type: Opaque
stringData:
  client-token: comvs_change-me-client
  worker-token: comvs_change-me-worker
