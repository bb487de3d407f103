# TLS between every process and the router, over docker-compose.yml:
#   make up TLS=1 ISLANDS=5        (makes certificates in .islandgp-tls/ if none are there)
# or by hand:
#   deploy/compose/make-certs.sh .islandgp-tls 10.0.0.5     (names the workers connect to)
#   ISLANDGP_TLS_USER=$(id -u):$(id -g) ISLANDGP_TOKEN=... ... \
#     docker-compose -f docker-compose.yml -f deploy/compose/tls.yml up -d --scale island=5
# The router listens on tls/ only (plain tcp/ to 7447 does not connect) and runs as the
# owner of router.key (ISLANDGP_TLS_USER), so the key stays private to that owner on the
# host; the coordinator and the workers trust ca.pem. User/password and the access
# control of docker-compose.yml stay as they are, now inside TLS. Workers on other
# machines: docker/worker-only.yml with deploy/compose/worker-tls.yml.
x-tls-dir: &tls-dir "${ISLANDGP_TLS_DIR:-./.islandgp-tls}:/tls:ro"

services:
  router:
    command: ["router", "--listen", "tls/0.0.0.0:7447"]
    user: "${ISLANDGP_TLS_USER:?set ISLANDGP_TLS_USER to the uid:gid that owns router.key (make up TLS=1 does)}"
    environment:
      ISLANDGP_TLS_CERT: /tls/router.pem
      ISLANDGP_TLS_KEY: /tls/router.key
      HOME: /tmp
    volumes:
      - *tls-dir

  coordinator:
    command: ["coordinator", "--host", "0.0.0.0", "--port", "8080", "--db", "/data/islandgp.db",
              "--connect", "tls/router:7447", "--user", "coordinator"]
    environment:
      ISLANDGP_TLS_ROOT_CA: /tls/ca.pem
    volumes:
      - *tls-dir

  island:
    command: ["worker", "--connect", "tls/router:7447", "--user", "worker"]
    environment:
      ISLANDGP_TLS_ROOT_CA: /tls/ca.pem
    volumes:
      - *tls-dir
