# The MAVLink emulator (sim_bridge): vehicles, ground target, target sensor.
# Build from the repository root:  docker build -f docker/emulator.Dockerfile -t sim-bridge .
# Pinned as docker/companion.Dockerfile is: base image patch release, dependency hashes.
FROM python:3.11.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /opt/sim-bridge
COPY docker/requirements.lock ./
RUN pip install --require-hashes --no-deps -r requirements.lock
COPY pyproject.toml README.md ./
COPY companion ./companion
COPY sim_bridge ./sim_bridge
COPY tracking_dialect ./tracking_dialect
RUN pip install --no-deps . && pip check && sim-bridge --version

RUN useradd --system --uid 10002 simbridge
USER simbridge

# Vehicle i (MAVLink system i) listens on UDP 14550 + i - 1.
EXPOSE 14550-14557/udp
ENTRYPOINT ["sim-bridge"]
CMD ["--scenario", "paper-5.4", "--vehicles", "3", "--listen", "udpin://0.0.0.0:14550"]
