# Override: the official Zenoh router image instead of the islandgp router.
#   docker-compose -f docker-compose.yml -f docker/zenohd.yml up -d --scale island=5
services:
  router:
    image: eclipse/zenoh:1.10.2
    build: !reset null
    command: ["--listen", "tcp/0.0.0.0:7447", "--rest-http-port", "none"]
    healthcheck:
      test: ["NONE"]
