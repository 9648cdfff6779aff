# bicopter-sitl in a container: the MAVLink vehicle with its UDP ports and Zenoh.
# Build from the repository root:  docker build -f docker/Dockerfile -t bicopter-sitl .
FROM python:3.11-slim
WORKDIR /opt/bicopter-sitl
COPY pyproject.toml README.md ./
COPY sitl ./sitl
COPY gcs_tools ./gcs_tools
RUN pip install --no-cache-dir ".[sweep]" \
    && python -c "from sitl.model.config import load_config; from sitl.sim.vehicle import Vehicle; Vehicle(load_config()).warm_up()"
# API link (MAVSDK), GCS link (QGroundControl, MAVProxy), Zenoh.
EXPOSE 14580/udp 18570/udp 7447/tcp
ENTRYPOINT ["bicopter-sitl"]
# Clients outside the container connect with udpout to the published ports (the vehicle answers every
# peer); --out adds a fixed remote, e.g. --out udp:host.docker.internal:14550.
CMD ["--speedup", "1"]
