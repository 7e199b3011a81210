#!/usr/bin/env bash
# Who may publish the estimates: the daemon (user uhp) in its private
# iceoryx2 root against a second local user (uhp-intruder) who knows the
# service name and can list /dev/shm. As root, with the uhp user present
# (the Debian package):
#   tests/packaging/second-user.sh [UHP_DAEMON]    (default: /usr/bin/uhp-daemon)
# 1. the intruder cannot take the private root before the daemon (no
#    publisher, no files there);
# 2. the daemon starts; a controller (user uhp) receives estimates, all
#    published by the daemon's pid; the daemon's shared memory is uhp's, 0600;
# 3. the intruder, running its own publisher of simulated estimates on the
#    same service name, cannot read the root's iceoryx2.toml, subscribe, or
#    publish there;
# 4. the intruder pre-creates in /dev/shm every name the daemon used (seen
#    with ls): the restarted daemon starts anyway (a fresh prefix) and the
#    controller receives from it again;
# 5. a second publisher of the daemon's own user in the same root is refused
#    with a line naming the live daemon (pid, command, user), and so is a
#    second publisher on the service in iceoryx2's shared root.
# Not reproducible here: another user squatting iceoryx2's shared /tmp root,
# because root's tests own /tmp/iceoryx2 on this machine (another user cannot
# even create a node there); the private root makes that attack moot.
set -euo pipefail
BIN=${1:-/usr/bin/uhp-daemon}
fail() { echo "second-user: FAILED: $*" >&2; exit 1; }
[ "$(id -u)" -eq 0 ] || fail "needs root (a second user)"
getent passwd uhp >/dev/null || fail "no user uhp (install the package first)"
INTRUDER=uhp-intruder
created_user=0
if ! getent passwd "$INTRUDER" >/dev/null; then
  useradd --system --no-create-home --shell /usr/sbin/nologin "$INTRUDER"
  created_user=1
fi
work=$(mktemp -d /tmp/uhp-second-user.XXXXXX)
chmod 755 "$work"
runtime=/run/uhp-second-user.$$  # stands for the unit's RuntimeDirectory
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  rm -rf "$work" "$runtime"
  if [ "$created_user" = 1 ]; then userdel "$INTRUDER" 2>/dev/null || true; fi
}
trap cleanup EXIT
install -d -o uhp -g uhp -m 0750 "$runtime"
dbc=$(dirname "$(readlink -f "$0")")/../../config/uhp.dbc
cp "$dbc" "$work/uhp.dbc"
svc="uhp-second-user/$$-$(date +%s%N)"
config() { # file root(or empty)
  {
    printf '[source]\nkind = "sim"\npacing = "realtime"\n[bus]\ndbc = "uhp.dbc"\n'
    printf '[outputs]\nservice = "%s"\nmcap = false\nstatus_ms = 0\n' "$svc"
    [ -z "$2" ] || printf 'iceoryx2_root = "%s"\n' "$2"
  } >"$1"
  chmod 644 "$1"
}
config "$work/shared.toml" ""
config "$work/private.toml" "$runtime/iceoryx2"
cd "$work"

start_daemon() { # log
  runuser -u uhp -- "$BIN" run --config private.toml --duration 300 -q 2>"$work/$1" &
  daemon=$!
  pids+=("$daemon")
}
controller() { # tag: 200 estimates as uhp, all from the daemon's pid
  # Until the daemon has written this start's iceoryx2.toml and created the service.
  local i
  for i in $(seq 60); do
    if runuser -u uhp -- "$BIN" echo --config private.toml -n 200 --timeout 30 >"$work/echo-$1.out" 2>"$work/echo-$1.err"; then
      break
    fi
    [ "$i" -lt 60 ] || fail "the controller receives nothing ($1): $(cat "$work"/daemon*.err "$work/echo-$1.err")"
    kill -0 "$daemon" 2>/dev/null || fail "the daemon stopped ($1): $(cat "$work"/daemon*.err)"
    sleep 0.5
  done
  daemon_pid=$(pgrep -u uhp -f "run --config private.toml" | head -1)
  [ "$(grep -c '^seq ' "$work/echo-$1.out")" -eq 200 ] || fail "the controller received $(grep -c '^seq ' "$work/echo-$1.out") of 200 ($1)"
  grep -q "is published by pid $daemon_pid (uhp-daemon, user uhp)$" "$work/echo-$1.err" \
    || fail "the controller's publisher is not the daemon, pid $daemon_pid ($1): $(cat "$work/echo-$1.err")"
}

# 1. The intruder first.
if runuser -u "$INTRUDER" -- "$BIN" run --config private.toml --duration 2 -q 2>"$work/intruder-first.err"; then
  fail "the intruder published in the daemon's private root"
fi
if runuser -u "$INTRUDER" -- mkdir "$runtime/iceoryx2" 2>/dev/null; then fail "the intruder created the private root"; fi
echo "second-user: before the daemon, the intruder can neither publish in nor create the private root ($(tail -1 "$work/intruder-first.err" | cut -c1-120))"

# 2. The daemon and a controller.
start_daemon daemon.err
controller first
echo "second-user: the daemon started; a controller (uhp) received 200 estimates, $(grep -o 'published by.*' "$work/echo-first.err")"
ls -ld "$runtime/iceoryx2" "$runtime/iceoryx2/iceoryx2.toml" | awk '{print "second-user:   " $1, $3":"$4, $NF}'
prefix=$(sed -n 's/^prefix = "\(.*\)"/\1/p' "$runtime/iceoryx2/iceoryx2.toml")
[ -n "$prefix" ] || fail "no prefix in iceoryx2.toml"
names=$(cd /dev/shm && ls -d "${prefix}"* 2>/dev/null || true)
[ -n "$names" ] || fail "no /dev/shm object with the daemon's prefix $prefix"
others=$(find /dev/shm -maxdepth 1 -name "${prefix}*" ! -user uhp)
[ -z "$others" ] || fail "shared memory of the daemon's prefix owned by another user: $others"
open=$(find /dev/shm -maxdepth 1 -name "${prefix}*" -perm /077 ! -name '*global_mgmt')
[ -z "$open" ] || fail "the daemon's shared memory is open to group or others: $open"
echo "second-user:   prefix $prefix: $(wc -l <<<"$names") objects in /dev/shm, all uhp's, mode 0600 (iceoryx2's global_mgmt counter aside)"

# 3. The intruder's own publisher, then its attempts on the private root.
mkdir -p "$work/intruder" && chown "$INTRUDER" "$work/intruder"
config "$work/intruder.toml" "$work/intruder/iceoryx2"
runuser -u "$INTRUDER" -- "$BIN" run --config intruder.toml --duration 300 -q 2>"$work/squatter.err" &
pids+=("$!")
for i in $(seq 60); do
  runuser -u "$INTRUDER" -- "$BIN" echo --config intruder.toml -n 5 --timeout 30 >/dev/null 2>"$work/squat-echo.err" && break
  [ "$i" -lt 60 ] || fail "the intruder's own publisher does not publish: $(cat "$work/squatter.err" "$work/squat-echo.err")"
  sleep 0.5
done
if runuser -u "$INTRUDER" -- cat "$runtime/iceoryx2/iceoryx2.toml" >/dev/null 2>&1; then fail "the intruder reads iceoryx2.toml"; fi
if runuser -u "$INTRUDER" -- "$BIN" echo --config private.toml -n 1 --timeout 3 >/dev/null 2>"$work/intruder-echo.err"; then
  fail "the intruder subscribes in the private root"
fi
if runuser -u "$INTRUDER" -- "$BIN" run --config private.toml --duration 2 -q 2>"$work/intruder-run.err"; then
  fail "the intruder publishes in the private root"
fi
controller squatted
echo "second-user: with the intruder publishing on \`$svc\` in a root of its own, it cannot read iceoryx2.toml, subscribe ($(tail -1 "$work/intruder-echo.err" | cut -c1-100)...) or publish ($(tail -1 "$work/intruder-run.err" | cut -c1-100)...); the controller still receives only the daemon"

# 4. The intruder pre-creates the names it saw; the daemon restarts.
kill "$daemon"; wait "$daemon" 2>/dev/null || true
for n in $names; do runuser -u "$INTRUDER" -- touch "/dev/shm/$n" 2>/dev/null || true; done
planted=$(find /dev/shm -maxdepth 1 -name "${prefix}*" -user "$INTRUDER" | wc -l)
[ "$planted" -gt 0 ] || fail "the intruder could not plant any name in /dev/shm (the attack did not run)"
start_daemon daemon-restarted.err
controller restarted
new_prefix=$(sed -n 's/^prefix = "\(.*\)"/\1/p' "$runtime/iceoryx2/iceoryx2.toml")
[ "$new_prefix" != "$prefix" ] || fail "the restarted daemon reused the prefix"
find /dev/shm -maxdepth 1 -name "${prefix}*" -user "$INTRUDER" -delete
echo "second-user: the intruder planted $planted of the daemon's /dev/shm names; the restarted daemon (prefix $new_prefix) started and the controller received 200 estimates from it"

# 5. A second publisher of uhp in the same root, and one in the shared root.
if runuser -u uhp -- "$BIN" run --config private.toml --duration 2 -q 2>"$work/second.err"; then
  fail "a second daemon published in the same private root"
fi
daemon_pid=$(pgrep -u uhp -f "run --config private.toml" | head -1)
grep -q "held by pid $daemon_pid (uhp-daemon, user uhp)" "$work/second.err" \
  || fail "the second daemon's refusal does not name the first (pid $daemon_pid): $(cat "$work/second.err")"
echo "second-user: a second daemon in the root is refused: $(grep -o 'refusing.*' "$work/second.err" | cut -c1-160)"
"$BIN" run --config shared.toml --duration 300 -q 2>"$work/shared-first.err" &
first=$!
pids+=("$first")
"$BIN" echo --config shared.toml -n 5 --timeout 30 >/dev/null 2>&1 || fail "no publisher in the shared root: $(cat "$work/shared-first.err")"
if "$BIN" run --config shared.toml --duration 2 -q 2>"$work/shared-second.err"; then
  fail "a second publisher joined the service in the shared root"
fi
grep -q "held by pid $first (uhp-daemon, user root)" "$work/shared-second.err" \
  || fail "the refusal in the shared root does not name pid $first: $(cat "$work/shared-second.err")"
echo "second-user: in the shared root too: $(grep -o 'refusing.*' "$work/shared-second.err" | cut -c1-200)"
echo "second-user: ok"
