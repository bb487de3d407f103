# islandgp on one machine:  ISLANDGP_TOKEN=... docker-compose up -d --scale island=5
# (`docker compose` with Compose v2 takes the same file.) Workers on other machines join
# with docker/worker-only.yml; see README: "Spinning up islands across machines".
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
              "--connect", "tcp/router:7447"]
    environment:
      ISLANDGP_TOKEN: ${ISLANDGP_TOKEN:?set ISLANDGP_TOKEN to a secret of at least 8 characters}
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
    # an idle worker: it runs whichever island the coordinator assigns it (scale it)
    command: ["worker", "--connect", "tcp/router:7447"]
    depends_on:
      coordinator:
        condition: service_healthy
    restart: unless-stopped

volumes:
  islandgp-data:
