# Three companions tracking one target together over MQTT, against the emulator.
#
#   cd docker && docker compose up --build
#
# Services: mosquitto (password file + ACL: each UAV writes only its own topics),
# emulator (paper-5.4: three vehicles, vehicle i on UDP 14550 + i - 1, real time),
# uav1..uav3 (one `companion run` each, config in companion/uavN.toml, broker
# password from the secret secrets/uavN.password - change those files first).
# Watch the swarm from the host:
#   mosquitto_sub -h 127.0.0.1 -u uav1 -P "$(cat secrets/uav1.password)" -t 'companion/v1/#' -v
name: companion-swarm

x-companion: &companion
  build:
    context: ..
    dockerfile: docker/companion.Dockerfile
  image: companion:latest
  depends_on:
    mosquitto:
      condition: service_started
    emulator:
      condition: service_started
  restart: unless-stopped

services:
  mosquitto:
    image: eclipse-mosquitto:2
    entrypoint: ["/bin/sh", "/mosquitto/config/start.sh"]
    volumes:
      - ./mosquitto:/mosquitto/config:ro
    secrets: [uav1_password, uav2_password, uav3_password]
    ports:
      - "127.0.0.1:1883:1883"
    restart: unless-stopped

  emulator:
    build:
      context: ..
      dockerfile: docker/emulator.Dockerfile
    image: sim-bridge:latest
    command: ["--scenario", "paper-5.4", "--vehicles", "3",
              "--listen", "udpin://0.0.0.0:14550", "--log-level", "INFO"]
    restart: unless-stopped

  uav1:
    <<: *companion
    command: ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
    volumes:
      - ./companion/uav1.toml:/etc/companion/companion.toml:ro
    secrets: [uav1_password]

  uav2:
    <<: *companion
    command: ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
    volumes:
      - ./companion/uav2.toml:/etc/companion/companion.toml:ro
    secrets: [uav2_password]

  uav3:
    <<: *companion
    command: ["--config", "/etc/companion/companion.toml", "--wait-for-link"]
    volumes:
      - ./companion/uav3.toml:/etc/companion/companion.toml:ro
    secrets: [uav3_password]

secrets:
  uav1_password:
    file: ./secrets/uav1.password
  uav2_password:
    file: ./secrets/uav2.password
  uav3_password:
    file: ./secrets/uav3.password
