#!/usr/bin/env bash
# One full-length default session (run_default.sh) with a Foxglove-protocol client watching its live view throughout.
#   outputs/realtime_sessions/run_watched.sh N PORT [extra fesrl overrides, e.g. controller=pid]
set -u
cd "$(dirname "$0")/../.."
N=$1; PORT=$2
shift 2
DIR=outputs/realtime_sessions/session_$N
mkdir -p "$DIR"
python scripts/live_watch.py --port "$PORT" --out "$DIR/live_watch.json" > "$DIR/live_watch.log" 2>&1 &
WATCH=$!
START=$(date +%s)
outputs/realtime_sessions/run_default.sh "$DIR/run" "live.port=$PORT" "$@" > "$DIR/session.log" 2>&1
STATUS=$?
echo "exit $STATUS, wall $(( $(date +%s) - START )) s" > "$DIR/result.txt"
sleep 3; kill -TERM "$WATCH" 2>/dev/null; wait "$WATCH"
exit $STATUS
