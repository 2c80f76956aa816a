# Three companions tracking one target together over MQTT, against the emulator.
#
#   cd docker && docker compose up --build
#
# Services: credentials (one-shot, first start: a random broker password per UAV in
# its own named volume, and the MAVLink 2 signing passphrase the emulator and the
# companions share, kept after), mosquitto (password file + ACL: each UAV writes
# only its own topics), emulator (paper-5.4: three vehicles, vehicle i on UDP
# 14550 + i - 1, real time), uav1..uav3 (one `companion run` each, config in
# companion/uavN.toml, broker password from its credentials volume). Every service
# runs as a non-root user and has a healthcheck. Watch the swarm from the host:
#   docker compose run --rm --entrypoint cat credentials /credentials/uav1/password
#   mosquitto_sub -h 127.0.0.1 -u uav1 -P PASSWORD -t 'companion/v1/#' -v
name: companion-swarm

x-companion: &companion
  build:
    context: ..
    dockerfile: docker/companion.Dockerfile
  image: companion:0.1.0
  depends_on:
    mosquitto:
      condition: service_healthy
    emulator:
      condition: service_started
  restart: unless-stopped

services:
  credentials:
    build:
      context: ..
      dockerfile: docker/companion.Dockerfile
    image: companion:0.1.0
    entrypoint: ["/bin/sh", "/opt/companion/docker/credentials.sh"]
    command: ["/credentials", "uav1", "uav2", "uav3", "signing"]
    volumes:
      - uav1-credentials:/credentials/uav1
      - uav2-credentials:/credentials/uav2
      - uav3-credentials:/credentials/uav3
      - signing-key:/credentials/signing
    restart: "no"

  mosquitto:
    image: eclipse-mosquitto:2.0.20
    user: "1883:1883"
    entrypoint: ["/bin/sh", "/mosquitto/config/start.sh"]
    depends_on:
      credentials:
        condition: service_completed_successfully
    volumes:
      - ./mosquitto:/mosquitto/config:ro
      - uav1-credentials:/credentials/uav1:ro
      - uav2-credentials:/credentials/uav2:ro
      - uav3-credentials:/credentials/uav3:ro
      - signing-key:/credentials/signing:ro
    ports:
      - "127.0.0.1:1883:1883"
    healthcheck:
      # Authenticated subscribe acknowledged (-E: exit once subscribed).
      test: ["CMD-SHELL", "mosquitto_sub -h 127.0.0.1 -p 1883 -u uav1 -P \"$$(head -n 1 /credentials/uav1/password)\" -t companion/v1/health -E -W 3"]
      interval: 10s
      timeout: 5s
      start_period: 5s
      retries: 3
    restart: unless-stopped

  emulator:
    build:
      context: ..
      dockerfile: docker/emulator.Dockerfile
    image: sim-bridge:0.1.0
    command: ["--scenario", "paper-5.4", "--vehicles", "3",
              "--listen", "udpin://0.0.0.0:14550", "--gcs", "tcpin://0.0.0.0:5760",
              "--signing-passphrase-file", "/credentials/signing/password",
              "--log-level", "INFO"]
    depends_on:
      credentials:
        condition: service_completed_successfully
    volumes:
      - signing-key:/credentials/signing:ro
    ports:
      # A ground station on the host: vehicle i on TCP 5760 + i - 1 (as SITL's 5760), e.g.
      # QGroundControl's TCP link to 127.0.0.1:5760, or mavproxy.py --master=tcp:127.0.0.1:5760.
      # The emulator routes between a vehicle's links: the station sees the companion's
      # STATUSTEXT and heartbeat.
      - "127.0.0.1:5760-5762:5760-5762"
    healthcheck:
      # Vehicle 1's GCS link accepts a connection and streams MAVLink 2 frames.
      test: ["CMD", "python", "-c", "import socket, sys; s = socket.create_connection(('127.0.0.1', 5760), 3); s.settimeout(3); sys.exit(b'\\xfd' not in s.recv(512))"]
      interval: 10s
      timeout: 5s
      start_period: 5s
      retries: 3
    restart: unless-stopped

  uav1:
    <<: *companion
    command: ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
    volumes:
      - ./companion/uav1.toml:/etc/companion/companion.toml:ro
      - uav1-credentials:/credentials/uav1:ro
      - signing-key:/credentials/signing:ro
    ports:
      - "127.0.0.1:8321:8321"   # its live view (docs/live.md): http://127.0.0.1:8321/

  uav2:
    <<: *companion
    command: ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
    volumes:
      - ./companion/uav2.toml:/etc/companion/companion.toml:ro
      - uav2-credentials:/credentials/uav2:ro
      - signing-key:/credentials/signing:ro
    ports:
      - "127.0.0.1:8322:8321"   # its live view (docs/live.md): http://127.0.0.1:8322/

  uav3:
    <<: *companion
    command: ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
    volumes:
      - ./companion/uav3.toml:/etc/companion/companion.toml:ro
      - uav3-credentials:/credentials/uav3:ro
      - signing-key:/credentials/signing:ro
    ports:
      - "127.0.0.1:8323:8321"   # its live view (docs/live.md): http://127.0.0.1:8323/

volumes:
  signing-key:
  uav1-credentials:
  uav2-credentials:
  uav3-credentials:
