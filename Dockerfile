# syntax=docker/dockerfile:1
# The CEM job service (`cem serve`), from the repo's own files.
#
#   docker build -t cem .
#   docker volume create cem-data
#   docker run --rm -v cem-data:/data cem cem token create --owner alice --data-dir /data
#   docker run -d --name cem -p 8000:8000 -v cem-data:/data cem
#   CEM_URL=http://127.0.0.1:8000 CEM_TOKEN=<token> cem submit uniaxial-type1 --wait -o t1.h5
#
# The token is printed once (only its sha256 is stored). The server refuses to listen on 0.0.0.0 until a token exists in the data volume. The job
# table, results and the Numba cache live on the volume /data; a new named volume starts
# with the cache compiled at build time (`cem warmup`), so the first job does not compile.

ARG PYTHON_IMAGE=python:3.11-slim

# -- build: a virtual environment with exactly what CI installs ('.[all]') ----------------
FROM ${PYTHON_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
COPY pyproject.toml README.md ./
COPY cem ./cem
COPY cem_core ./cem_core
COPY service ./service
COPY client ./client
RUN python -m venv /opt/cem && /opt/cem/bin/pip install --no-cache-dir '.[all]'

# -- runtime ----------------------------------------------------------------------------
FROM ${PYTHON_IMAGE}
# libgomp1: Numba's OpenMP threading layer (the fast one; TBB and workqueue are slower here).
# Not version-pinned (DL3008): Debian replaces the pinned version at each point release, and
# the base image's tag already fixes the Debian release.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 cem \
    && useradd --system --uid 10001 --gid cem --home-dir /data --no-create-home cem \
    && mkdir -p /data && chown cem:cem /data
COPY --from=build /opt/cem /opt/cem
ENV PATH=/opt/cem/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    NUMBA_THREADING_LAYER=omp \
    NUMBA_CACHE_DIR=/data/numba-cache/cli \
    CEM_DATA_DIR=/data \
    CEM_NUMBA_CACHE_ROOT=/data/numba-cache
USER 10001:10001
WORKDIR /data
# Compile what the examples use into the cache the service's workers use (one per cem
# version, under CEM_NUMBA_CACHE_ROOT; a run compiles only its scene's parts, so a case unlike
# the examples compiles its own the first time), then copy it to NUMBA_CACHE_DIR for `cem run`
# in the container; the second warmup only loads from the copy and proves it.
RUN worker_cache="$(python -c 'from cem_service.executors import worker_env; from cem_service.settings import Settings; print(worker_env(Settings.from_env())["NUMBA_CACHE_DIR"])')" \
    && NUMBA_CACHE_DIR="$worker_cache" cem warmup --quiet \
    && mkdir -p "$NUMBA_CACHE_DIR" && cp -a "$worker_cache/." "$NUMBA_CACHE_DIR/" \
    && cem warmup --quiet
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4).status != 200)"]
CMD ["cem", "serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data"]
