# The SITL and a Zenoh router (docker compose -f docker/compose.yaml up).
# The ground-station logger joins with bicopter-gcs (issue 5).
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
