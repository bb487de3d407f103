# Idle workers: each runs the islands the coordinator assigns it, up to --slots at once
# (one island per slot, each island process one CPU). Scale them:
#   kubectl -n islandgp scale deployment/worker --replicas=50        (50 islands, 1 slot each)
# or make each pod bigger: --slots 5 with cpu "5" in requests and limits, 10 replicas.
# Keep the CPU request equal to the slots: an island is CPU-bound, and a pod that gets
# fewer cores than islands just runs every island slower.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: worker
  namespace: islandgp
  labels:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: worker
    app.kubernetes.io/part-of: islandgp
spec:
  replicas: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: islandgp
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: islandgp
        app.kubernetes.io/component: worker
        app.kubernetes.io/part-of: islandgp
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false
      # SIGTERM stops each island after its current generation; an island cut short is
      # resumed on another worker from its last checkpoint
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # spread the workers over the nodes, where the scheduler can
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: islandgp
              app.kubernetes.io/component: worker
      initContainers:
        - name: wait-for-router
          image: islandgp:latest
          imagePullPolicy: IfNotPresent
          command:
            - python3
            - -c
            - |
              import socket, time
              while True:
                  try:
                      socket.create_connection(("router", 7447), 2).close()
                      break
                  except OSError:
                      time.sleep(1)
          resources:
            requests:
              cpu: 50m
              memory: 64Mi
            limits:
              cpu: 200m
              memory: 128Mi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
      containers:
        - name: worker
          image: islandgp:latest
          imagePullPolicy: IfNotPresent
          command: ["islandgp"]
          args: ["worker", "--connect", "tcp/router:7447", "--user", "worker", "--slots", "1"]
          env:
            # the worker password only: a worker cannot submit, cancel or assign
            - name: ISLANDGP_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: islandgp-worker
                  key: zenoh-password
          # one CPU per slot (and memory for one island of a few thousand programs)
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "1"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
