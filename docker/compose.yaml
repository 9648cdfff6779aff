# The SITL, a Zenoh router and the ground-station logger (docker compose -f docker/compose.yaml up).
# The logger writes docker/logs/flight.tlog (MAVLink) and flight.zenoh.jsonl (the Zenoh key space).
services:
  zenoh:
    image: eclipse/zenoh:latest
    ports:
      - "7447:7447/tcp"
  sitl:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["--speedup", "1", "--zenoh-config", "/etc/bicopter/zenoh-sitl.json5"]
    volumes:
      - ./zenoh-sitl.json5:/etc/bicopter/zenoh-sitl.json5:ro
    ports:
      - "14580:14580/udp"
      - "18570:18570/udp"
    depends_on:
      - zenoh
  logger:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    entrypoint: ["bicopter-gcs"]
    command: ["log", "--connect", "udpout:sitl:18570", "--out", "/logs/flight.tlog", "--zenoh", "tcp/zenoh:7447"]
    volumes:
      - ./logs:/logs
    depends_on:
      - sitl
      - zenoh
