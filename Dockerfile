# islandgp image: coordinator, worker and router in one image (the command picks).
#   docker build -t islandgp .                               (from PyPI, standard base)
#   docker build --build-arg BASE_IMAGE=islandgp-base:bookworm -t islandgp .
# With wheels in docker/wheels/ (`make wheels`) the build needs no network at all.
ARG BASE_IMAGE=python:3.11-slim-bookworm

FROM ${BASE_IMAGE} AS build
# dependencies first, from pyproject.toml alone, so code changes reuse this layer
COPY docker/wheels/ /wheels/
COPY pyproject.toml /src/pyproject.toml
RUN python3 -m venv /opt/islandgp \
 && python3 -c "import tomllib; print(chr(10).join(tomllib.load(open('/src/pyproject.toml', 'rb'))['project']['dependencies']))" > /tmp/requirements.txt \
 && if ls /wheels/*.whl >/dev/null 2>&1; then FIND="--no-index --find-links /wheels"; else FIND=""; fi \
 && /opt/islandgp/bin/pip install --no-cache-dir $FIND -r /tmp/requirements.txt setuptools wheel
COPY README.md /src/
COPY islandgp /src/islandgp
COPY common /src/common
COPY wire /src/wire
COPY island /src/island
COPY coordinator /src/coordinator
COPY rooms /src/rooms
COPY dashboards /src/dashboards
RUN /opt/islandgp/bin/pip install --no-cache-dir --no-deps --no-build-isolation /src \
 && /opt/islandgp/bin/pip uninstall -y -q setuptools wheel

FROM ${BASE_IMAGE}
RUN (getent passwd islandgp >/dev/null || useradd --create-home --uid 10001 islandgp) \
 && mkdir -p /data /opt/numba-cache && chown islandgp /data /opt/numba-cache
COPY --from=build /opt/islandgp /opt/islandgp
# the real buildings' rooms (`make buildings`): containers reach no network to make them
COPY docker/buildings/ /opt/islandgp-cache/
# numba's cache lives in the image: the kernels are compiled once, here, and every
# container loads them (a host whose CPU differs compiles once into the same folder)
ENV PATH=/opt/islandgp/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/opt/numba-cache \
    ISLANDGP_CACHE=/opt/islandgp-cache
USER islandgp
RUN islandgp compile
WORKDIR /home/islandgp
# A worker or router has no HTTP port: the default check is that islandgp answers;
# the compose file gives the coordinator and the router sharper checks.
HEALTHCHECK --interval=5s --timeout=5s --retries=12 CMD ["islandgp", "--version"]
ENTRYPOINT ["islandgp"]
CMD ["--help"]
