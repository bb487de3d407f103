# Workers on another machine, joining a coordinator's router elsewhere:
#   ISLANDGP_ROUTER=tcp/10.0.0.5:7447 docker-compose -f docker/worker-only.yml up -d --scale island=4
services:
  island:
    image: ${ISLANDGP_IMAGE:-islandgp:latest}
    command: ["worker", "--connect", "${ISLANDGP_ROUTER:?set ISLANDGP_ROUTER to tcp/HOST:7447}"]
    restart: unless-stopped
