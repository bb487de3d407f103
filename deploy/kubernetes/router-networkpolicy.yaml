# Only islandgp's own pods (coordinator and workers, in this namespace) may reach the
# router; everything else is dropped before Zenoh authentication is even asked. (Takes
# effect where the cluster's network plugin enforces NetworkPolicy.)
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: router
  namespace: islandgp
  labels:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: router
    app.kubernetes.io/part-of: islandgp
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: islandgp
      app.kubernetes.io/component: router
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchExpressions:
              - key: app.kubernetes.io/component
                operator: In
                values: ["coordinator", "worker"]
      ports:
        - port: 7447
          protocol: TCP
