# Workers on another machine, joining a coordinator's router elsewhere (the worker
# password is the stack's ISLANDGP_WORKER_PASSWORD), one island per container:
#   ISLANDGP_ROUTER=tcp/10.0.0.5:7447 ISLANDGP_WORKER_PASSWORD=... \
#     docker-compose -f docker/worker-only.yml up -d --scale island=4
# or one container of 4 slots (4 islands at once): ISLANDGP_SLOTS=4 ... up -d
services:
  island:
    image: ${ISLANDGP_IMAGE:-islandgp:latest}
    command: ["worker", "--connect", "${ISLANDGP_ROUTER:?set ISLANDGP_ROUTER to tcp/HOST:7447}",
              "--user", "worker"]
    environment:
      ISLANDGP_PASSWORD: ${ISLANDGP_WORKER_PASSWORD:?set ISLANDGP_WORKER_PASSWORD}
      ISLANDGP_SLOTS: ${ISLANDGP_SLOTS:-1}
    restart: unless-stopped
