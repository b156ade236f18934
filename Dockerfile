# uavplan ground-control service. Build: docker build -t uavplan .
# Run:   docker run --rm uavplan --fleet /app/configs/fleet.compose.yaml --log-dir /data
# (compose.yaml runs it beside a uavplan-mock service.)

# ---- build stage: dependencies first (cached until pyproject.toml changes), then the source
FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
COPY pyproject.toml ./
# The runtime dependencies, read from pyproject.toml, without the source.
RUN python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml','rb'))['project']['dependencies']))" > requirements.txt \
 && pip install -r requirements.txt
COPY README.md ./
COPY planner ./planner
COPY link ./link
COPY sitl_mock ./sitl_mock
RUN pip install --no-deps .

# ---- runtime stage: the venv and the configs, run as an unprivileged user
FROM python:3.11-slim AS runtime
ENV PATH=/opt/venv/bin:$PATH PYTHONUNBUFFERED=1 MPLBACKEND=Agg NUMBA_CACHE_DIR=/opt/numba-cache
RUN useradd --create-home --uid 10001 uav \
 && mkdir -p /data && chown uav:uav /data
COPY --from=build /opt/venv /opt/venv
# Compile the planner's ETA kernels once, into a cache the service user can read and extend.
RUN mkdir -p /opt/numba-cache \
 && python -m planner.geometry.warmup \
 && chown -R uav:uav /opt/numba-cache
WORKDIR /app
COPY configs ./configs
USER 10001:10001
VOLUME ["/data"]
ENTRYPOINT ["uavplan-gcs"]
CMD ["--fleet", "/app/configs/fleet.compose.yaml", "--log-dir", "/data"]
