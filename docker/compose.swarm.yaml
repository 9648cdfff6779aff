# Three vehicles (instances 0, 1, 2: system ids 1, 2, 3) and the Zenoh router they all publish through:
#   docker compose -f docker/compose.swarm.yaml up --build
# As with PX4 SITL's multi-vehicle setup: vehicle N listens on 14580+N (API) and 18570+N (GCS), sends its
# API stream to MAVSDK at 14540+N and its GCS stream to QGroundControl at 14550, where QGroundControl
# shows every vehicle. More vehicles: copy a service and give it the next BICOPTER_INSTANCE and ports.
x-image: &image
  image: bicopter-sitl:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: ${BICOPTER_BASE:-python:3.11-slim}
x-vehicle: &vehicle
  <<: *image
  command: ["--speedup", "1", "--remote", "host.docker.internal", "--zenoh-config", "/etc/bicopter/zenoh-sitl.json5"]
  extra_hosts:
    - "host.docker.internal:host-gateway"
  volumes:
    - ./zenoh-sitl.json5:/etc/bicopter/zenoh-sitl.json5:ro
  depends_on:
    - zenoh

services:
  zenoh:
    <<: *image
    entrypoint: ["bicopter-gcs"]
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    healthcheck:
      disable: true
    ports:
      - "7447:7447/tcp"
  vehicle-0:
    <<: *vehicle
    environment:
      BICOPTER_INSTANCE: "0"
    ports: ["14580:14580/udp", "18570:18570/udp"]
  vehicle-1:
    <<: *vehicle
    environment:
      BICOPTER_INSTANCE: "1"
    ports: ["14581:14581/udp", "18571:18571/udp"]
  vehicle-2:
    <<: *vehicle
    environment:
      BICOPTER_INSTANCE: "2"
    ports: ["14582:14582/udp", "18572:18572/udp"]
