# islandgp on one machine (`make up` makes the three secrets for you):
#   ISLANDGP_TOKEN=... ISLANDGP_COORDINATOR_PASSWORD=... ISLANDGP_WORKER_PASSWORD=... \
#     docker-compose up -d --scale island=5
# (`docker compose` with Compose v2 takes the same file.) The router accepts only the
# coordinator and the workers, by Zenoh user/password, and only the coordinator may send
# control messages and assignments (Zenoh access control). Workers on other machines
# join with docker/worker-only.yml; see README: "Spinning up islands across machines".
x-image: &image
  image: ${ISLANDGP_IMAGE:-islandgp:latest}
  build:
    context: .
    args:
      BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim-bookworm}

services:
  router:
    <<: *image
    # the Zenoh router, run from the islandgp image (a session in router mode); use
    # docker/zenohd.yml to run the official eclipse/zenoh image instead
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    environment:
      ISLANDGP_ZENOH_USERS: "coordinator:${ISLANDGP_COORDINATOR_PASSWORD:?set ISLANDGP_COORDINATOR_PASSWORD (make up makes one)},worker:${ISLANDGP_WORKER_PASSWORD:?set ISLANDGP_WORKER_PASSWORD (make up makes one)}"
    ports:
      - "${ISLANDGP_ZENOH_PORT:-7447}:7447"
    healthcheck:
      test: ["CMD", "python3", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 2)"]
      interval: 2s
      timeout: 3s
      retries: 30
    restart: unless-stopped

  coordinator:
    <<: *image
    command: ["coordinator", "--host", "0.0.0.0", "--port", "8080", "--db", "/data/islandgp.db",
              "--connect", "tcp/router:7447", "--user", "coordinator"]
    environment:
      ISLANDGP_TOKEN: ${ISLANDGP_TOKEN:?set ISLANDGP_TOKEN to a secret of at least 8 characters}
      ISLANDGP_PASSWORD: ${ISLANDGP_COORDINATOR_PASSWORD:?set ISLANDGP_COORDINATOR_PASSWORD}
    volumes:
      - islandgp-data:/data
    ports:
      - "${ISLANDGP_PORT:-8080}:8080"
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request as u; u.urlopen('http://127.0.0.1:8080/health', timeout=3)"]
      interval: 2s
      timeout: 5s
      retries: 60
    restart: unless-stopped

  island:
    <<: *image
    # an idle worker: it runs whichever islands the coordinator assigns it, one island
    # per container by default (scale it); ISLANDGP_SLOTS=5 runs 5 at once in each
    command: ["worker", "--connect", "tcp/router:7447", "--user", "worker"]
    environment:
      ISLANDGP_PASSWORD: ${ISLANDGP_WORKER_PASSWORD:?set ISLANDGP_WORKER_PASSWORD}
      ISLANDGP_SLOTS: ${ISLANDGP_SLOTS:-1}
    depends_on:
      coordinator:
        condition: service_healthy
    restart: unless-stopped

volumes:
  islandgp-data:
