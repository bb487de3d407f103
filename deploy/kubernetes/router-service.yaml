# tcp/router:7447 inside the namespace (tcp/router.islandgp.svc:7447 from elsewhere in the
# cluster). To let workers outside the cluster join, make it a LoadBalancer (or NodePort)
# Service and widen router-networkpolicy.yaml; Zenoh authentication is already on, and
# across untrusted networks add TLS (README: Connecting).
apiVersion: v1
kind: Service
metadata:
  name: router
  namespace: islandgp
  labels:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: router
    app.kubernetes.io/part-of: islandgp
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: router
  ports:
    - name: zenoh
      port: 7447
      targetPort: zenoh
      protocol: TCP
