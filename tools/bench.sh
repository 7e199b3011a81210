#!/usr/bin/env bash
# The performance run of docs/performance.md, in one command:
#   tools/bench.sh            (about 15 min on the 2-core machine, plus the builds;
#                              UHP_BENCH_QUICK=1: about 5 min)
# Rust benches (criterion) built with -C target-cpu=native, as the CasADi C is
# compiled with -march=native; callgrind instruction counts on a portable
# build (valgrind cannot run AVX-512); the peers in a venv; the table at the end.
# Env: UHP_BENCH_DIR (results, default target/bench), UHP_BENCH_VENV,
# UHP_BENCH_CYCLES (100000), UHP_BENCH_QUICK=1 (short runs),
# UHP_BENCH_REINSTALL=0 (keep the venv's uhp-py).
set -euo pipefail
# numpy's OpenBLAS threads spin after each call and steal the second core.
export OPENBLAS_NUM_THREADS=1
cd "$(dirname "$0")/.."
ROOT=$(pwd)
OUT=${UHP_BENCH_DIR:-$ROOT/target/bench}
VENV=${UHP_BENCH_VENV:-$OUT/venv}
QUICK=${UHP_BENCH_QUICK:-0}
# The quick run (~5 min plus the builds): shorter criterion runs, fewer
# cycles and passes, a shorter replay, fewer peer repetitions.
if [ "$QUICK" = 1 ]; then CYCLES=${UHP_BENCH_CYCLES:-20000}; SHORT=3000; PASSES=11; REPLAY_S=10; export UHP_PEER_REPS=${UHP_PEER_REPS:-8}
else CYCLES=${UHP_BENCH_CYCLES:-100000}; SHORT=10000; PASSES=31; REPLAY_S=30; fi
PORTABLE=${CARGO_TARGET_DIR:-$ROOT/target}
NATIVE=$PORTABLE/native
RES=$OUT/results
mkdir -p "$RES"
rm -f "$RES"/*.jsonl
CRIT_ARGS=()
if [ "$QUICK" = 1 ]; then CRIT_ARGS=(--warm-up-time 1 --measurement-time 3); fi

{ echo "date: $(date -Is)"; echo "uptime: $(uptime)"; lscpu | grep -E 'Model name|^CPU\(s\)|Thread|MHz|L2|L3|Hypervisor'; \
  rustc --version; gcc --version | head -1; } > "$RES/machine.txt"
cat "$RES/machine.txt"

echo "== build (native for timing, portable for callgrind)"
RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR=$NATIVE cargo bench --bench model --bench daemon --bench pipeline --no-run
CARGO_TARGET_DIR=$PORTABLE cargo bench --bench pipeline --no-run
CARGO_TARGET_DIR=$PORTABLE cargo build --release -p uhp-daemon
pipeline() { RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR=$NATIVE cargo bench -q --bench pipeline -- "$@"; }

echo "== reference tables for the peers"
pipeline reference "$OUT/ref"

echo "== criterion: model functions, stateless core, Estimator step; daemon pieces"
RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR=$NATIVE cargo bench --bench model -- "${CRIT_ARGS[@]}"
RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR=$NATIVE cargo bench --bench daemon -- "${CRIT_ARGS[@]}"

echo "== per-call thread CPU time (the time descheduled left out), $PASSES passes"
for f in stateless_core contact_force_estimate dynamics_terms estimator_step; do pipeline cpu $f 200000 $PASSES; done | tee "$RES/cpu.jsonl"

echo "== daemon: per-cycle path and frame-to-subscriber latency over $CYCLES cycles at 1 kHz"
pipeline cycles "$CYCLES" | tee "$RES/cycles.jsonl"
pipeline cycles $SHORT no-mcap | tee "$RES/cycles_no_mcap.jsonl"
echo "== the same with no notification and a busy-polling subscriber (a controller on its own core)"
pipeline cycles $SHORT poll | tee "$RES/cycles_poll.jsonl"
pipeline cycles $SHORT no-mcap poll | tee "$RES/cycles_no_mcap_poll.jsonl"
echo "== daemon: replay with logging"
pipeline replay $REPLAY_S | tee "$RES/replay.jsonl"

echo "== daemon RSS: 10 s on the simulated robot in real time"
cfg=$OUT/rss.toml
printf '[source]\nkind = "sim"\n\n[bus]\ndbc = "%s"\n\n[outputs]\nservice = "uhp-bench/rss/%s"\nmcap_dir = "%s"\nstatus_ms = 0\n' \
  "$ROOT/config/uhp.dbc" "$$" "$OUT/rss-logs" > "$cfg"
"$PORTABLE/release/uhp-daemon" run --config "$cfg" --duration 10 --quiet & pid=$!
sleep 9
hwm=$(awk '/VmHWM/ {print $2}' /proc/$pid/status); rss=$(awk '/VmRSS/ {print $2}' /proc/$pid/status)
wait $pid
echo "{\"what\": \"daemon_rss\", \"vmhwm_kib\": $hwm, \"vmrss_kib\": $rss}" | tee "$RES/rss.jsonl"
rm -rf "$OUT/rss-logs"

if command -v valgrind >/dev/null; then
  echo "== callgrind instructions per call (portable build)"
  BIN=$(ls -t "$PORTABLE"/release/deps/pipeline-* | grep -v '\.d$' | head -1)
  ir() { valgrind --tool=callgrind --callgrind-out-file=/dev/null "$BIN" count "$1" "$2" 2>&1 | awk '/Collected/ {print $4}'; }
  for f in stateless_core contact_force_estimate dynamics_terms pose estimator_step; do
    a=$(ir $f 0); b=$(ir $f 20000)
    echo "{\"what\": \"instructions_$f\", \"per_call\": $(( (b - a) / 20000 ))}"
  done | tee "$RES/callgrind.jsonl"
fi

echo "== Python peers (venv $VENV)"
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
"$VENV/bin/pip" install -q numpy casadi
# Always the current source (UHP_BENCH_REINSTALL=0 keeps an installed one),
# built in its own target dir so that a rerun is incremental.
if [ "${UHP_BENCH_REINSTALL:-1}" = 1 ] || ! "$VENV/bin/python" -c "import uhp" 2>/dev/null; then
  CARGO_TARGET_DIR=$PORTABLE/py "$VENV/bin/pip" install -q --force-reinstall --no-deps ./crates/uhp-py \
    || { echo "!!! uhp-py did not install: the peers read their parameters from uhp.Params()"; exit 1; }
fi
cd tools/peers
"$VENV/bin/python" casadi_core.py "$OUT/ref" "$OUT/casadi" | tee "$RES/casadi.jsonl"
if command -v valgrind >/dev/null; then
  # The generated C's instruction count, built portable like the Rust count.
  (cd "$OUT/casadi" && gcc -O3 -o casadi_core_portable driver.c uhp_core.c -lm)
  ir() { valgrind --tool=callgrind --callgrind-out-file=/dev/null "$OUT/casadi/casadi_core_portable" \
    "$OUT/ref/core_in.f64" /dev/null 8192 "$1" 2>&1 | awk '/Collected/ {print $4}'; }
  a=$(ir 1); b=$(ir 3)
  echo "{\"what\": \"instructions_casadi_c_core\", \"per_call\": $(( (b - a) / (2 * 8192) ))}" | tee "$RES/callgrind_casadi.jsonl"
fi
"$VENV/bin/python" core_peers.py "$OUT/ref" | tee "$RES/core_peers.jsonl"
"$VENV/bin/python" estimator_loop.py "$OUT/ref" | tee "$RES/estimator_loop.jsonl"
"$VENV/bin/python" uhp_py_bench.py "$OUT/ref" | tee "$RES/uhp_py.jsonl" || true
echo "uptime at the end: $(uptime)" | tee -a "$RES/machine.txt"
"$VENV/bin/python" run_all.py "$RES" "$NATIVE/criterion" | tee "$RES/table.md"
