#!/usr/bin/env bash
# One full-length default scenario=real session against `fesrl emulate`, the operator's go-ahead and threshold marks
# answered by a script (fesrl.session.scripted_operator). Exits with the session's exit code.
#
#   outputs/realtime_sessions/run_default.sh [RUN_DIR] [extra fesrl overrides...]
#
# The emulated person is the nominal one (stimulator.emulator.person=nominal): its recruitment starts at 10 mA at
# 300 us and grows linearly up to 40 mA (its reference channel, person.stimulus); the script marks the first visible
# contraction at 12 mA and tolerates the configured ceiling (40 mA): range 12-36 mA.
# PROTOCOL=rehastim2 for the RehaStim 2; MOTOR_MA / TOLERATED_MA to mark elsewhere; EMULATOR_OVERRIDES for `fesrl
# emulate` (e.g. "stimulator.emulator.person=population stimulator.emulator.person_seed=1001"). Default rests (session.rest_s=120)
# make a full session about 15 min longer than the ~20 min of stimulation and learning.
set -u
cd "$(dirname "$0")/../.."
PROTOCOL=${PROTOCOL:-rehastim1}
RUN_DIR=${1:-outputs/realtime_sessions/default_$(date +%Y-%m-%d_%H-%M-%S)_${PROTOCOL}}
shift || true
PY=${PYTHON:-python}
LOG=$(mktemp)
# shellcheck disable=SC2086  # separate words
"$PY" -m fesrl.cli emulate "stimulator=$PROTOCOL" ${EMULATOR_OVERRIDES:-} > "$LOG" 2>&1 &
EMULATOR=$!
stop_emulator() { kill "$EMULATOR" 2>/dev/null; wait "$EMULATOR" 2>/dev/null; mkdir -p "$RUN_DIR"; mv "$LOG" "$RUN_DIR/emulator.log"; }
trap stop_emulator EXIT
for _ in $(seq 1 300); do
  grep -q '^overrides: ' "$LOG" && break
  kill -0 "$EMULATOR" 2>/dev/null || { cat "$LOG" >&2; exit 1; }
  sleep 0.1
done
OVERRIDES=$(grep '^overrides: ' "$LOG" | head -n 1 | cut -d' ' -f2-)
[ -n "$OVERRIDES" ] || { echo "run_default.sh: the emulator printed no overrides" >&2; cat "$LOG" >&2; exit 1; }
# shellcheck disable=SC2086  # the overrides are separate words
"$PY" -m fesrl.session.scripted_operator --motor-ma "${MOTOR_MA:-12}" --tolerated-ma "${TOLERATED_MA:-40}" -- \
  "$PY" -m fesrl.cli run scenario=real "stimulator=$PROTOCOL" $OVERRIDES session.go_ahead=stdin \
  session.subject.id=EMU01 session.subject.arm=right session.subject.operator=script \
  "session.subject.electrode_type='self-adhesive hydrogel'" "session.subject.electrode_size='50x50 mm'" \
  "session.subject.placement='biceps: motor point and distal third'" \
  "session.subject.notes='fesrl emulate ${EMULATOR_OVERRIDES:-nominal person}'" "hydra.run.dir=$RUN_DIR" "$@"
STATUS=$?
echo "run_default.sh: session exit code $STATUS; outputs in $RUN_DIR"
exit $STATUS
