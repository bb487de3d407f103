apiVersion: v1
kind: Namespace
metadata:
  name: islandgp
  labels:
    app.kubernetes.io/part-of: islandgp
    # the pods run as a non-root user with no privileges: the restricted profile fits
    pod-security.kubernetes.io/enforce: restricted
