# The coordinator's SQLite file (jobs, reports, and the assignment secrets: keep it
# private). ReadWriteOnce: one coordinator writes it, so the Deployment has one replica.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: coordinator-data
  namespace: islandgp
  labels:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: coordinator
    app.kubernetes.io/part-of: islandgp
spec:
  accessModes: ["ReadWriteOnce"]
  # storageClassName: the cluster's default; name one here to choose
  resources:
    requests:
      storage: 2Gi
