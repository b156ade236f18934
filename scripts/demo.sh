#!/usr/bin/env bash
# make demo: mock ArduPlane-like vehicles + the GCS flying a paper scenario faster than real time.
# Starts uavplan-mock and uavplan-gcs, prints the GCS's progress, ends with the summary and
# where the figures and the mission record are. Stops everything it started, also on Ctrl-C.
# The GCS serves the live dashboard (uavplan-gcs --web); its URL is printed first.
# Knobs (environment): DEMO_SPEEDUP (25), DEMO_DURATION_S (2400), DEMO_OUT (out/demo),
# DEMO_FLEET (configs/fleet.yaml), DEMO_SCENARIO (the fleet's mission),
# DEMO_WEB (127.0.0.1:8080, the dashboard's [HOST:]PORT).
set -euo pipefail
cd "$(dirname "$0")/.."

BIN=.venv/bin
WEB=${DEMO_WEB:-127.0.0.1:8080}
case "$WEB" in *:*) WEB_URL="http://$WEB/" ;; *) WEB_URL="http://127.0.0.1:$WEB/" ;; esac
echo "demo: live dashboard on $WEB_URL (open it in a browser; it fills in once the GCS starts)"
SPEEDUP=${DEMO_SPEEDUP:-25}
DURATION=${DEMO_DURATION_S:-2400}
OUT=${DEMO_OUT:-out/demo}
FLEET=${DEMO_FLEET:-configs/fleet.yaml}
SCENARIO=${DEMO_SCENARIO:-$("$BIN/python" -c "from link.config import load_fleet; import sys; print(load_fleet(sys.argv[1]).mission)" "$FLEET")}

rm -rf "$OUT"
mkdir -p "$OUT"
MOCK_PID=""
GCS_PID=""

stop_all() {
    trap - EXIT INT TERM
    if [ -n "$GCS_PID" ] && kill -0 "$GCS_PID" 2>/dev/null; then
        kill -INT "$GCS_PID" 2>/dev/null || true   # clean stop: LOITER/RTL, record, summary
        for _ in $(seq 1 100); do kill -0 "$GCS_PID" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$GCS_PID" 2>/dev/null || true
    fi
    if [ -n "$MOCK_PID" ] && kill -0 "$MOCK_PID" 2>/dev/null; then
        kill -TERM "$MOCK_PID" 2>/dev/null || true
        for _ in $(seq 1 50); do kill -0 "$MOCK_PID" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$MOCK_PID" 2>/dev/null || true
    fi
    wait 2>/dev/null || true
}
trap 'echo; echo "demo: interrupted, stopping"; stop_all; exit 130' INT TERM
trap stop_all EXIT

echo "demo: uavplan-mock on $(basename "$SCENARIO") at ${SPEEDUP}x real time (trace: $OUT/mock-trace.jsonl)"
"$BIN/uavplan-mock" --scenario "$SCENARIO" --speedup "$SPEEDUP" --trace "$OUT/mock-trace.jsonl" \
    >"$OUT/mock.log" 2>&1 &
MOCK_PID=$!
sleep 1
if ! kill -0 "$MOCK_PID" 2>/dev/null; then
    echo "demo: uavplan-mock failed to start:" >&2
    cat "$OUT/mock.log" >&2
    exit 1
fi

echo "demo: uavplan-gcs --fleet $FLEET --duration $DURATION --log-dir $OUT --web $WEB"
"$BIN/uavplan-gcs" --fleet "$FLEET" --duration "$DURATION" --log-dir "$OUT" --web "$WEB" &
GCS_PID=$!
set +e
wait "$GCS_PID"
RC=$?
set -e
GCS_PID=""
if [ "$RC" -ne 0 ]; then
    echo "demo: uavplan-gcs exited with status $RC" >&2
    exit "$RC"
fi

echo
echo "demo: summary ($OUT/summary.json):"
cat "$OUT/summary.json"
echo
echo "demo: figures:        $(ls "$OUT"/*.png 2>/dev/null | tr '\n' ' ')"
echo "demo: mission record: $OUT/mission.sqlite (schema: docs/missionlog.md)"
echo "demo: telemetry logs: $(ls "$OUT"/*.tlog 2>/dev/null | tr '\n' ' ')"
echo "demo: replay it:      $BIN/uavplan-replay $OUT"
