# The SITL, a Zenoh router and the ground-station logger (docker compose -f docker/compose.yaml up).
# The logger writes docker/logs/flight.tlog (MAVLink) and flight.zenoh.jsonl (the Zenoh key space).
# A Dask scheduler and two workers on the project image run sweeps: on the host,
#   bicopter-sweep SPEC.toml --scheduler tcp://localhost:8786
# (`docker compose up dask-scheduler dask-worker` alone starts just them; `--scale dask-worker=N` for more).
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
  dask-scheduler:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    entrypoint: ["dask"]
    command: ["scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    ports:
      - "8786:8786/tcp"
  dask-worker:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    entrypoint: ["dask"]
    command: ["worker", "tcp://dask-scheduler:8786", "--nthreads", "1", "--no-dashboard"]
    deploy:
      replicas: 2
    depends_on:
      - dask-scheduler
