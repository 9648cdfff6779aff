# The vehicle, a Zenoh router, the ground-station logger and a Dask cluster, all from the project's image:
#   docker compose -f docker/compose.yaml up --build        (docker-compose with Compose v1)
# On the host, as with PX4 SITL: QGroundControl (UDP 14550) and MAVSDK (udpin://0.0.0.0:14540) connect
# with their defaults, because the vehicle sends to host.docker.internal; MAVProxy and pymavlink write to
# udpout:127.0.0.1:18570, MAVSDK can also dial udpout://127.0.0.1:14580; Zenoh subscribers connect to
# tcp/127.0.0.1:7447; bicopter-sweep SPEC.toml --scheduler tcp://127.0.0.1:8786.
# The logger writes ./logs/flight.tlog and ./logs/flight.zenoh.jsonl (as the user BICOPTER_UID, 1000 unless
# set: `BICOPTER_UID=$(id -u) docker compose ... up` where your uid differs).
# Several vehicles: compose.swarm.yaml. Without registry access, BICOPTER_BASE names a local base image
# (docker/README.md).
x-image: &image
  image: bicopter-sitl:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: ${BICOPTER_BASE:-python:3.11-slim}

services:
  zenoh:
    <<: *image
    entrypoint: ["bicopter-gcs"]
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    healthcheck:
      disable: true
    ports:
      - "7447:7447/tcp"
  sitl:
    <<: *image
    command: ["--speedup", "1", "--remote", "host.docker.internal", "--zenoh-config", "/etc/bicopter/zenoh-sitl.json5"]
    extra_hosts:
      - "host.docker.internal:host-gateway"
    volumes:
      - ./zenoh-sitl.json5:/etc/bicopter/zenoh-sitl.json5:ro
      - vehicle-storage:/home/bicopter/.local/state/bicopter-sitl
    ports:
      - "14580:14580/udp"
      - "18570:18570/udp"
    stop_grace_period: 10s
    depends_on:
      - zenoh
  logger:
    <<: *image
    entrypoint: ["bicopter-gcs"]
    command: ["log", "--connect", "udpout:sitl:18570", "--out", "/logs/flight.tlog", "--zenoh", "tcp/zenoh:7447"]
    user: "${BICOPTER_UID:-1000}"
    healthcheck:
      disable: true
    volumes:
      - ./logs:/logs
    depends_on:
      - sitl
      - zenoh
  dask-scheduler:
    <<: *image
    entrypoint: ["dask"]
    command: ["scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    healthcheck:
      disable: true
    ports:
      - "8786:8786/tcp"
  dask-worker:
    <<: *image
    entrypoint: ["dask"]
    command: ["worker", "tcp://dask-scheduler:8786", "--nthreads", "1", "--no-dashboard"]
    healthcheck:
      disable: true
    deploy:
      replicas: 2
    depends_on:
      - dask-scheduler

volumes:
  vehicle-storage:
