# Override: the official Zenoh router image instead of the islandgp router. It needs the
# same users: put them in docker/zenoh-users.txt (coordinator:PASSWORD and
# worker:PASSWORD lines) first.
#   docker-compose -f docker-compose.yml -f docker/zenohd.yml up -d --scale island=5
services:
  router:
    image: eclipse/zenoh:1.10.2
    build: !reset null
    environment: !reset {}
    command: ["--listen", "tcp/0.0.0.0:7447", "--rest-http-port", "none",
              "--cfg", "transport/auth/usrpwd/dictionary_file:\"/zenoh-users.txt\""]
    volumes:
      - ./zenoh-users.txt:/zenoh-users.txt:ro
    healthcheck:
      test: ["NONE"]
