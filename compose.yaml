# The whole loop in two containers: mock ArduPlane-like vehicles and the GCS flying them.
#   docker-compose up --build        (logs, record and figures land in ./logs/compose)
# tests/integration/test_gcs_compose.py runs both commands below as processes on loopback.
services:
  mock:
    build: .
    image: uavplan:latest
    entrypoint: ["uavplan-mock"]
    command:
      - --scenario
      - /app/configs/scenarios/scenario-2.yaml
      - --speedup
      - "20"
      - --base-port
      - "5760"
      - --bind
      - 0.0.0.0
    expose:
      - "5760"
      - "5770"
      - "5780"
  gcs:
    build: .
    image: uavplan:latest
    depends_on:
      - mock
    entrypoint: ["uavplan-gcs"]
    command:
      - --fleet
      - /app/configs/fleet.compose.yaml
      - --duration
      - "600"
      - --log-dir
      - /data
    volumes:
      - ./logs/compose:/data
