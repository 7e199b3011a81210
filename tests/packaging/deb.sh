#!/usr/bin/env bash
# The uhp-daemon Debian package as an administrator installs it (as root;
# changes this machine: installs the package, creates the `uhp` user, and
# removes and purges the package again at the end):
#   tests/packaging/deb.sh PATH/TO/uhp-daemon_VERSION_amd64.deb
# 1. lintian reports no error;
# 2. dpkg -i: files, owners, modes, conffiles, the `uhp` user and
#    /var/lib/uhp-daemon, nothing enabled; `uhp-daemon --version` and
#    `check-config /etc/uhp/uhp.toml`;
# 3. the shipped units (uhp-daemon, uhp-bridge): `systemd-analyze verify`
#    accepts them and `systemd-analyze security --offline=yes` rates each
#    2.0 or below;
# 4. an edited conffile survives a reinstall;
# 5. dpkg -r leaves the configuration and the logs; dpkg --purge removes the
#    configuration and keeps the logs; UHP_PURGE_LOGS=yes removes them too.
# The daemon's private iceoryx2 root against a second local user is
# tests/packaging/second-user.sh, run here while the package is installed.
set -euo pipefail
cd "$(dirname "$0")/../.."
DEB=${1:?usage: tests/packaging/deb.sh PACKAGE.deb}
DEB=$(readlink -f "$DEB")
fail() { echo "deb: FAILED: $*" >&2; exit 1; }
[ "$(id -u)" -eq 0 ] || fail "needs root (dpkg -i)"
version=$(sed -n '/^\[workspace.package\]/,/^\[/s/^version = "\(.*\)"/\1/p' Cargo.toml)
deb_version=$(dpkg-deb -f "$DEB" Version)
[[ $deb_version == "$version" || $deb_version == "$version-"* ]] || fail "package version $deb_version, workspace $version"
top=$(head -1 packaging/debian/changelog | sed -n 's/^uhp-daemon (\(.*\)).*/\1/p')
[ "$top" = "$deb_version" ] || fail "packaging/debian/changelog's top entry is $top, the package $deb_version: add an entry"
echo "deb: $(basename "$DEB"), $(( $(stat -c %s "$DEB") / 1024 )) KiB, version $deb_version"

# 1. lintian: no errors (warnings are printed).
lint=$(lintian --fail-on error --tag-display-limit 0 "$DEB" 2>&1) || fail "lintian reports errors:\n$lint"
echo "deb: lintian: no errors${lint:+; it says:}"
[ -z "$lint" ] || sed 's/^/  /' <<<"$lint"

# A package left by an interrupted earlier run goes first.
if dpkg -s uhp-daemon >/dev/null 2>&1; then dpkg --purge uhp-daemon >/dev/null; fi

# 2. Install.
dpkg -i "$DEB" >/dev/null || fail "dpkg -i"
mode() { stat -c '%a %U:%G' "$1"; }
expect() { # path "mode owner:group"
  [ -e "$1" ] || fail "$1 is missing"
  [ "$(mode "$1")" = "$2" ] || fail "$1 is $(mode "$1"), expected $2"
}
expect /usr/bin/uhp-daemon "755 root:root"
expect /etc/uhp/uhp.toml "644 root:root"
expect /etc/uhp/uhp.dbc "644 root:root"
expect /lib/systemd/system/uhp-daemon.service "644 root:root"
expect /usr/bin/uhp-bridge "755 root:root"
expect /lib/systemd/system/uhp-bridge.service "644 root:root"
expect /usr/share/doc/uhp-daemon/ros2/uhp_msgs/msg/Estimate.msg "644 root:root"
expect /usr/share/uhp-daemon/foxglove/uhp-layout.json "644 root:root"
expect /usr/share/doc/uhp-daemon/daemon.md "644 root:root"
expect /usr/share/doc/uhp-daemon/realtime.conf "644 root:root"
expect /usr/share/doc/uhp-daemon/copyright "644 root:root"
expect /usr/share/doc/uhp-daemon/CHANGELOG.md "644 root:root"
expect /usr/share/doc/uhp-daemon/changelog.Debian.gz "644 root:root"
expect /usr/share/doc/uhp-daemon/examples/sim.toml "644 root:root"
expect /usr/share/doc/uhp-daemon/examples/uhp.dbc "644 root:root"
expect /var/lib/uhp-daemon "750 uhp:uhp"
cmp -s /etc/uhp/uhp.toml config/socketcan.toml || fail "/etc/uhp/uhp.toml is not config/socketcan.toml"
cmp -s /lib/systemd/system/uhp-daemon.service packaging/systemd/uhp-daemon.service || fail "the installed unit differs from packaging/systemd"
cmp -s /lib/systemd/system/uhp-bridge.service packaging/systemd/uhp-bridge.service || fail "the installed bridge unit differs from packaging/systemd"
conffiles=$(dpkg-query -W -f='${Conffiles}\n' uhp-daemon | awk 'NF {print $1}' | sort | tr '\n' ' ')
[ "$conffiles" = "/etc/uhp/uhp.dbc /etc/uhp/uhp.toml " ] || fail "conffiles are '$conffiles'"
IFS=: read -r _ _ uid gid _ home shell < <(getent passwd uhp) || fail "no user uhp"
[ "$uid" -lt 1000 ] || fail "uhp is not a system user (uid $uid)"
[ "$(getent group uhp | cut -d: -f3)" = "$gid" ] || fail "uhp's primary group is not uhp"
[ "$shell" = /usr/sbin/nologin ] || fail "uhp's shell is $shell"
[ "$home" = /var/lib/uhp-daemon ] || fail "uhp's home is $home"
# Debian policy for a daemon that needs its configuration first: installed,
# not enabled, not started.
if ls /etc/systemd/system/*.wants/uhp-daemon.service >/dev/null 2>&1; then fail "the package enabled the service"; fi
if ls /etc/systemd/system/*.wants/uhp-bridge.service >/dev/null 2>&1; then fail "the package enabled the bridge"; fi
echo "deb: installed: binary, conffiles /etc/uhp/uhp.toml and uhp.dbc, unit (not enabled), layout, docs; user uhp (uid $uid, nologin), /var/lib/uhp-daemon 750 uhp:uhp"
got=$(uhp-daemon --version)
[ "$got" = "uhp-daemon $version" ] || fail "uhp-daemon --version says '$got'"
# check-config checks the iceoryx2 root as run would: the unit's
# RuntimeDirectory (/run/uhp-daemon, uhp:uhp 0750) must exist, as systemd
# makes it before ExecStartPre; made here if missing, removed after.
made_runtime=0
if [ ! -d /run/uhp-daemon ]; then install -d -o uhp -g uhp -m 750 /run/uhp-daemon; made_runtime=1; fi
runuser -u uhp -- uhp-daemon check-config /etc/uhp/uhp.toml >/dev/null || fail "check-config /etc/uhp/uhp.toml (as uhp)"
runuser -u uhp -- uhp-daemon check-config /usr/share/doc/uhp-daemon/examples/sim.toml >/dev/null \
  || fail "check-config of the example /usr/share/doc/uhp-daemon/examples/sim.toml (as uhp)"
[ ! -e /run/uhp-daemon/iceoryx2 ] || fail "check-config left /run/uhp-daemon/iceoryx2"
if [ "$made_runtime" -eq 1 ]; then rmdir /run/uhp-daemon; fi
echo "deb: '$got'; check-config /etc/uhp/uhp.toml and the example sim.toml pass as the uhp user"

# 3. The unit, offline (this machine's PID 1 is not systemd: the unit is
# checked, not started).
verify=$(systemd-analyze verify /lib/systemd/system/uhp-daemon.service 2>&1) || fail "systemd-analyze verify:\n$verify"
[ -z "$verify" ] || fail "systemd-analyze verify warns:\n$verify"
security=$(systemd-analyze security --offline=yes --threshold=20 /lib/systemd/system/uhp-daemon.service 2>&1) \
  || fail "systemd-analyze security: exposure above 2.0:\n$(tail -20 <<<"$security")"
echo "deb: systemd-analyze verify: clean; security --offline=yes: $(grep -o 'exposure level.*' <<<"$security")"
verify=$(systemd-analyze verify /lib/systemd/system/uhp-bridge.service 2>&1) || fail "systemd-analyze verify (bridge):\n$verify"
[ -z "$verify" ] || fail "systemd-analyze verify warns (bridge):\n$verify"
security=$(systemd-analyze security --offline=yes --threshold=20 /lib/systemd/system/uhp-bridge.service 2>&1) \
  || fail "systemd-analyze security (bridge): exposure above 2.0:\n$(tail -20 <<<"$security")"
echo "deb: uhp-bridge unit: verify clean; security --offline=yes: $(grep -o 'exposure level.*' <<<"$security")"
mkdir -p /tmp/uhp-deb-dropin.$$/uhp-daemon.service.d
cp /lib/systemd/system/uhp-daemon.service /tmp/uhp-deb-dropin.$$/
cp /usr/share/doc/uhp-daemon/realtime.conf /tmp/uhp-deb-dropin.$$/uhp-daemon.service.d/
rt=$(systemd-analyze security --offline=yes /tmp/uhp-deb-dropin.$$/uhp-daemon.service 2>&1 | grep -o 'exposure level.*') || true
rm -rf /tmp/uhp-deb-dropin.$$
echo "deb: with the real-time drop-in: $rt"

# The private iceoryx2 root against a second user.
tests/packaging/second-user.sh || fail "second-user test"

# 4. A reinstall keeps an edited conffile.
echo "# edited by the administrator" >>/etc/uhp/uhp.toml
dpkg -i "$DEB" >/dev/null || fail "dpkg -i (reinstall)"
tail -1 /etc/uhp/uhp.toml | grep -q "edited by the administrator" || fail "the reinstall replaced the edited /etc/uhp/uhp.toml"
echo "deb: a reinstall keeps the edited /etc/uhp/uhp.toml"

# 5. Remove, purge.
install -o uhp -g uhp -m 640 /dev/null /var/lib/uhp-daemon/uhp_session.mcap
dpkg -r uhp-daemon >/dev/null || fail "dpkg -r"
[ ! -e /usr/bin/uhp-daemon ] && [ ! -e /lib/systemd/system/uhp-daemon.service ] || fail "dpkg -r left the binary or the unit"
[ -f /etc/uhp/uhp.toml ] && [ -f /var/lib/uhp-daemon/uhp_session.mcap ] || fail "dpkg -r removed the configuration or the logs"
getent passwd uhp >/dev/null || fail "dpkg -r removed the uhp user"
echo "deb: dpkg -r: binary, unit and docs gone; /etc/uhp, the logs and the uhp user kept"
dpkg --purge uhp-daemon >/dev/null 2>&1 || fail "dpkg --purge"
[ ! -e /etc/uhp ] || fail "purge left /etc/uhp: $(ls -A /etc/uhp)"
[ -f /var/lib/uhp-daemon/uhp_session.mcap ] || fail "purge removed the logs without UHP_PURGE_LOGS=yes"
echo "deb: dpkg --purge: /etc/uhp gone; the logs in /var/lib/uhp-daemon kept"
dpkg -i "$DEB" >/dev/null || fail "dpkg -i (again)"
[ -f /var/lib/uhp-daemon/uhp_session.mcap ] || fail "a new install lost the kept logs"
UHP_PURGE_LOGS=yes dpkg --purge uhp-daemon >/dev/null 2>&1 || fail "dpkg --purge with UHP_PURGE_LOGS=yes"
[ ! -e /var/lib/uhp-daemon ] || fail "UHP_PURGE_LOGS=yes left /var/lib/uhp-daemon"
echo "deb: UHP_PURGE_LOGS=yes dpkg --purge: the logs gone too"
echo "deb: ok"
