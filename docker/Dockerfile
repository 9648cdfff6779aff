# bicopter-sitl in a container: the MAVLink vehicle (its UDP ports and Zenoh), and the image the compose
# stack's Zenoh router, logger and Dask services run too.
#   docker build -f docker/Dockerfile -t bicopter-sitl .      (from the repository root)
#   docker run --rm --network host bicopter-sitl               (Linux: QGroundControl and MAVSDK connect as to PX4 SITL)
# BASE is any Debian-like image with Python >= 3.11 and its venv module; the tests build one from Debian's
# packages when no registry is reachable (tests/e2e/docker_engine.py).
ARG BASE=python:3.11-slim

FROM ${BASE} AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python3 -m venv /opt/bicopter-sitl
WORKDIR /src
COPY pyproject.toml README.md ./
COPY sitl ./sitl
COPY gcs_tools ./gcs_tools
# The vehicle, the ground-station tools and the sweep extra (Dask, Parquet); not the view or test extras.
# pip byte-compiles what it installs; it is then removed from the result: nothing installs at run time.
RUN /opt/bicopter-sitl/bin/pip install ".[sweep]" \
    && /opt/bicopter-sitl/bin/python -m pip uninstall -y -q pip setuptools \
    && find /opt/bicopter-sitl -name "tests" -type d -path "*site-packages/*" -prune -exec rm -rf {} +

FROM ${BASE}
ARG VERSION=0.1.0
LABEL org.opencontainers.image.title="bicopter-sitl" \
      org.opencontainers.image.description="MAVLink SITL of a tilt-rotor bicopter flown by an LQR/LQG autopilot" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.licenses="MIT"
RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin bicopter
COPY --from=build --chown=bicopter:bicopter /opt/bicopter-sitl /opt/bicopter-sitl
ENV PATH=/opt/bicopter-sitl/bin:$PATH PYTHONUNBUFFERED=1 MPLBACKEND=Agg
USER bicopter
WORKDIR /home/bicopter
# Compile the loop as the user that runs it: numba keeps its cache beside the installed modules only where
# that user may write, so a cache built by root would be passed over at run time.
RUN python -m sitl.tools.warm_up \
    && mkdir -p /home/bicopter/.local/state/bicopter-sitl
# The vehicle's storage (its ULog flight logs, FTP's root): mount a volume here to keep them.
VOLUME ["/home/bicopter/.local/state/bicopter-sitl"]
# API link (MAVSDK, udpout to 14580), GCS link (QGroundControl, MAVProxy; udpout to 18570), Zenoh.
EXPOSE 14580/udp 18570/udp 7447/tcp
# Healthy while the vehicle answers a heartbeat on its GCS port, 18570 + the instance: give the instance as
# BICOPTER_INSTANCE=N (the vehicle reads it too) rather than --instance N, so that the check asks the right port.
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
    CMD bicopter-gcs ping --connect "udpout:127.0.0.1:$((18570 + ${BICOPTER_INSTANCE:-0}))" --timeout 4 || exit 1
STOPSIGNAL SIGTERM
ENTRYPOINT ["bicopter-sitl"]
CMD ["--speedup", "1"]
