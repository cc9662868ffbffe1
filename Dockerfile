# ddc: simulator, job API (port 8000) and live dashboard (port 8080) in one image.
#   docker build -t ddc .
#   docker run --rm -p 8000:8000 -p 8080:8080 -v ddc-data:/data ddc
#   docker run --rm ddc ddc simulate --plant hydraulic --w4 75 --json
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/var/cache/ddc/numba \
    OPENBLAS_NUM_THREADS=1 \
    DDC_DATA_DIR=/data

# One BLAS thread per process: simulations run one per worker process, and threaded
# BLAS on small matrices only oversubscribes the cores.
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
EXPOSE 8000 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/v1/health', timeout=4)"
CMD ["ddc", "serve", "--host", "0.0.0.0"]
