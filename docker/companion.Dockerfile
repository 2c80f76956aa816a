# The onboard companion: `companion run --config ...` (see README "Swarm (MQTT)").
# Build from the repository root:  docker build -f docker/companion.Dockerfile -t companion .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 MPLBACKEND=Agg

WORKDIR /opt/companion
COPY pyproject.toml README.md ./
COPY companion ./companion
COPY sim_bridge ./sim_bridge
COPY tracking_dialect ./tracking_dialect
RUN pip install . && companion --help >/dev/null

# Not root: the daemon needs no privilege beyond its sockets (and a serial
# device on a real aircraft: add the container user to the device's group).
RUN useradd --system --uid 10001 --home-dir /var/lib/companion --create-home companion
USER companion
WORKDIR /var/lib/companion

ENTRYPOINT ["companion", "run"]
CMD ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
