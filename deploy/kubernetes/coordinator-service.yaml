# REST API and dashboard: http://coordinator.islandgp.svc:8080/ inside the cluster. From
# your machine: kubectl -n islandgp port-forward svc/coordinator 8080:8080, then
# http://127.0.0.1:8080/. To publish it, put an Ingress with TLS in front (the token
# travels in a header, so do not serve it over plain HTTP beyond the cluster).
apiVersion: v1
kind: Service
metadata:
  name: coordinator
  namespace: islandgp
  labels:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: coordinator
    app.kubernetes.io/part-of: islandgp
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: coordinator
  ports:
    - name: http
      port: 8080
      targetPort: http
      protocol: TCP
