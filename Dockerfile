# ddc: simulator, job API and live dashboard in one image.
#   docker build -t ddc .
#   docker run --rm -p 8000:8000 -p 8080:8080 -v ddc-data:/data \
#       -v "$PWD/keys.txt:/run/ddc/keys.txt:ro" -e DDC_API_KEYS=/run/ddc/keys.txt ddc
#   docker run --rm ddc ddc simulate --plant hydraulic --w4 75 --json
# The API port is one setting, DDC_PORT (build: --build-arg DDC_PORT=9000; run: -e DDC_PORT=9000),
# used by the server, EXPOSE and the HEALTHCHECK alike. The server listens on all of the
# container's interfaces, so it refuses to start without API keys (DDC_API_KEYS) unless
# DDC_ALLOW_KEYLESS=1 says the network is trusted.
#
# The base image is pinned by digest: python:3.11-slim's multi-architecture manifest as
# pinned in public Dockerfiles. It was not pulled here (no engine); check it, or take the
# current one, with `docker buildx imagetools inspect python:3.11-slim`.
FROM python:3.11-slim@sha256:a630a63cdb314e2d138a2fca3e375e319e8568346ffafac5b980f888630ac4f1

ARG DDC_PORT=8000
# NUMBA_CPU_NAME=generic, at build and at run: the kernels compiled into the image's cache
# target a generic x86-64 CPU instead of the build host's model, so a container on any
# x86-64 host loads them instead of compiling again at start. The price: no host-specific
# vector instructions, so simulations run somewhat slower (benchmarks/numba_cpu.py).
# One BLAS thread per process: simulations run one per worker process, and threaded
# BLAS on small matrices only oversubscribes the cores.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/var/cache/ddc/numba \
    NUMBA_CPU_NAME=generic \
    OPENBLAS_NUM_THREADS=1 \
    DDC_DATA_DIR=/data \
    DDC_PORT=${DDC_PORT}

WORKDIR /src
# Every dependency ships a manylinux wheel for CPython 3.11 (llvmlite carries its own
# LLVM), so the slim image needs no compiler.
COPY . .
RUN pip install . -c constraints.txt \
    && useradd --create-home --uid 10001 ddc \
    && mkdir -p "$NUMBA_CACHE_DIR" /data \
    && chown -R ddc:ddc /var/cache/ddc /data

USER ddc
WORKDIR /home/ddc
# Compile every numba kernel the server, the dashboard and `ddc simulate` use (both plants,
# the fused PID+FSA loops, the exact MPC solver) into the image's cache, so that no
# container compiles at start.
RUN ddc warmup

VOLUME ["/data"]
EXPOSE ${DDC_PORT} 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s \
    CMD python -c "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ['DDC_PORT'] + '/v1/health', timeout=4)"
# exec: ddc is PID 1, so `docker stop`'s SIGTERM reaches it and it stops cleanly (exit 143).
CMD ["sh", "-c", "exec ddc serve --host 0.0.0.0 --port \"$DDC_PORT\""]
