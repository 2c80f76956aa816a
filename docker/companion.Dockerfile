# The onboard companion: `companion run --config ...` (see README "Docker").
# Build from the repository root:  docker build -f docker/companion.Dockerfile -t companion .
# The base image is pinned to a patch release; the Python dependencies to the hashes in
# docker/requirements.lock (regenerate with `make lock` after changing pyproject.toml).
FROM python:3.11.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 MPLBACKEND=Agg

WORKDIR /opt/companion
COPY docker/requirements.lock ./
RUN pip install --require-hashes --no-deps -r requirements.lock
COPY pyproject.toml README.md ./
COPY companion ./companion
COPY sim_bridge ./sim_bridge
COPY tracking_dialect ./tracking_dialect
COPY docker/credentials.sh ./docker/credentials.sh
RUN pip install --no-deps . && pip check && companion --version

# Not root: the daemon needs no privilege beyond its sockets (and a serial
# device on a real aircraft: add the container user to the device's group).
# /credentials/uavN, /credentials/signing: where compose mounts each UAV's generated
# broker password and the shared MAVLink signing passphrase; made
# here, owned by the daemon's user, so a new named volume mounted there is writable
# by the one-shot `credentials` service (which runs this image as the same user).
RUN useradd --system --uid 10001 --home-dir /var/lib/companion --create-home companion && \
    for d in uav1 uav2 uav3 uav4 uav5 uav6 uav7 uav8 signing; do \
      install -d -o companion -g companion -m 0755 "/credentials/$d"; done
USER companion
WORKDIR /var/lib/companion

# Alive while the loop turns (status.alive_file, renewed every second).
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD ["python", "-c", "import os, sys, time; sys.exit(time.time() - os.stat('/tmp/companion.alive').st_mtime > 10)"]

ENTRYPOINT ["companion", "run"]
CMD ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
