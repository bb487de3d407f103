# Workers of several slots each (islands at once, one core each), on top of
# docker/worker-only.yml, on a machine that joins a coordinator's router elsewhere:
#   ISLANDGP_ROUTER=tcp/MAIN:7447 ISLANDGP_WORKER_PASSWORD=... ISLANDGP_SLOTS=5 \
#     docker-compose -f docker/worker-only.yml -f deploy/compose/worker-slots.yml up -d
# The worker reads its slots from ISLANDGP_SLOTS: this passes it in.
services:
  island:
    environment:
      ISLANDGP_SLOTS: ${ISLANDGP_SLOTS:?set ISLANDGP_SLOTS to the islands this machine runs at once (one per core)}
