# The coordinator: REST API and dashboard on 8080, a Zenoh client of the router (user
# `coordinator`), its SQLite file on the PersistentVolumeClaim at /data. One replica only,
# replaced with Recreate: two coordinators must never share the file. A restarted
# coordinator backfills what it missed from the workers (README: The coordinator).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: coordinator
  namespace: islandgp
  labels:
    app.kubernetes.io/name: islandgp
    app.kubernetes.io/component: coordinator
    app.kubernetes.io/part-of: islandgp
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: islandgp
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: islandgp
        app.kubernetes.io/component: coordinator
        app.kubernetes.io/part-of: islandgp
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # the volume is made writable by the image's user (uid 10001), and nobody else's
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      initContainers:
        # wait for the router, so the coordinator's Zenoh client finds it at start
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
        - name: coordinator
          image: islandgp:latest
          imagePullPolicy: IfNotPresent
          command: ["islandgp"]
          args: ["coordinator", "--host", "0.0.0.0", "--port", "8080", "--db", "/data/islandgp.db",
                 "--connect", "tcp/router:7447", "--user", "coordinator"]
          env:
            # the REST token: submit and cancel need it (it refuses a weak one)
            - name: ISLANDGP_TOKEN
              valueFrom:
                secretKeyRef:
                  name: islandgp-coordinator
                  key: token
            # its Zenoh password (user coordinator)
            - name: ISLANDGP_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: islandgp-coordinator
                  key: zenoh-password
            # to make every read need the token too, uncomment:
            # - name: ISLANDGP_CLOSED_READS
            #   value: "1"
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          volumeMounts:
            - name: data
              mountPath: /data
          # /health: the store writable and Zenoh reachable (503 otherwise)
          startupProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 5
            timeoutSeconds: 5
          # lenient: a router restart should not restart the coordinator too
          livenessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: coordinator-data
