# Workers on another machine joining a TLS router (deploy/compose/tls.yml), over
# docker/worker-only.yml; copy the main machine's .islandgp-tls/ca.pem here first:
#   ISLANDGP_ROUTER=tls/10.0.0.5:7447 ISLANDGP_WORKER_PASSWORD=... ISLANDGP_TLS_CA=./ca.pem \
#     docker-compose -f docker/worker-only.yml -f deploy/compose/worker-tls.yml up -d
# (the router's certificate must name 10.0.0.5: make-certs.sh DIR 10.0.0.5)
services:
  island:
    environment:
      ISLANDGP_TLS_ROOT_CA: /tls/ca.pem
    volumes:
      - "${ISLANDGP_TLS_CA:?set ISLANDGP_TLS_CA to the path of the router's ca.pem}:/tls/ca.pem:ro"
