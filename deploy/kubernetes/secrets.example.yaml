# The two secrets islandgp needs, as a template: NOT applied by `kubectl apply -k`.
# Create them instead from fresh random values (the token needs at least 8 characters and
# must not be a common word; the coordinator refuses weak tokens):
#
#   gen() { python3 -c "import secrets; print(secrets.token_urlsafe(24))"; }
#   kubectl apply -f deploy/kubernetes/namespace.yaml
#   kubectl -n islandgp create secret generic islandgp-coordinator \
#     --from-literal=token="$(gen)" --from-literal=zenoh-password="$(gen)"
#   kubectl -n islandgp create secret generic islandgp-worker \
#     --from-literal=zenoh-password="$(gen)"
#
# Read the token back (to submit jobs and to type into the dashboard):
#   kubectl -n islandgp get secret islandgp-coordinator -o jsonpath='{.data.token}' | base64 -d
#
# Or copy this file outside the repository, replace every REPLACE-ME value, and
# `kubectl apply -f` the copy. Never commit real values.
#
# Who reads what: the router both Zenoh passwords (it checks them); the coordinator the
# token and the coordinator password; the workers only the worker password, so a worker
# pod can neither submit, cancel nor speak as the coordinator.
apiVersion: v1
kind: Secret
metadata:
  name: islandgp-coordinator
  namespace: islandgp
  labels:
    app.kubernetes.io/part-of: islandgp
type: Opaque
stringData:
  token: REPLACE-ME-rest-token
  zenoh-password: REPLACE-ME-coordinator-zenoh-password
---
apiVersion: v1
kind: Secret
metadata:
  name: islandgp-worker
  namespace: islandgp
  labels:
    app.kubernetes.io/part-of: islandgp
type: Opaque
stringData:
  zenoh-password: REPLACE-ME-worker-zenoh-password
