# The Zenoh router every island, worker and the coordinator connect to (islandgp router: a
# Zenoh session in router mode). With users it also turns on Zenoh access control: only
# the user `coordinator` may send control messages and assignments.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: router
  namespace: islandgp
  labels:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: router
    app.kubernetes.io/part-of: islandgp
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: islandgp
      app.kubernetes.io/component: router
  template:
    metadata:
      labels:
        app.kubernetes.io/name: islandgp
        app.kubernetes.io/component: router
        app.kubernetes.io/part-of: islandgp
    spec:
      automountServiceAccountToken: false
      # no SERVICE_HOST/PORT variables: every ISLANDGP_* variable is a flag to islandgp
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: router
          image: islandgp:latest
          # `latest` would default to Always: a side-loaded image (kind load) has no registry
          imagePullPolicy: IfNotPresent
          command: ["islandgp"]
          args: ["router", "--listen", "tcp/0.0.0.0:7447"]
          env:
            - name: COORDINATOR_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: islandgp-coordinator
                  key: zenoh-password
            - name: WORKER_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: islandgp-worker
                  key: zenoh-password
            # Kubernetes expands $(VAR) from the variables above: the value never sits here
            - name: ISLANDGP_ZENOH_USERS
              value: "coordinator:$(COORDINATOR_PASSWORD),worker:$(WORKER_PASSWORD)"
          ports:
            - name: zenoh
              containerPort: 7447
              protocol: TCP
          readinessProbe:
            tcpSocket:
              port: zenoh
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: zenoh
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
