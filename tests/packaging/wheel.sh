#!/usr/bin/env bash
# The uhp-py wheel as a user installs it:
#   tests/packaging/wheel.sh WHEEL_DIR
# WHEEL_DIR holds what tools/build-wheel.sh made (one wheel, one sdist).
# Checks the wheel's tags (abi3, CPython >= 3.9, manylinux x86_64) and that
# auditwheel finds no library outside that manylinux policy, lists what it
# holds, installs it into a fresh venv whose PATH has no Rust toolchain, and
# runs the Python suite's import, model, estimator and MCAP-reading tests
# there (tests/python/test_py_{model,estimator,daemon_io}.py, with `uhp`
# imported from the venv, not from the checkout). Needs: UHP_DAEMON_BIN (a built daemon,
# which writes the logs the MCAP tests read), UHP_RUST_REFERENCE (the JSON of
# crates/uhp-py/examples/reference_values.rs, made while Rust was at hand),
# $PYTHON (python3) and auditwheel in $AUDITWHEEL (or on PATH).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
DIR=${1:?usage: tests/packaging/wheel.sh WHEEL_DIR}
PY=${PYTHON:-python3}
AUDITWHEEL=${AUDITWHEEL:-auditwheel}
fail() { echo "wheel: FAILED: $*" >&2; exit 1; }
# A command that fails under `set -e` names itself (the caller shows only
# this script's "wheel:" lines).
trap 'echo "wheel: FAILED: line $LINENO exited $?: $BASH_COMMAND" >&2' ERR

: "${UHP_DAEMON_BIN:?set UHP_DAEMON_BIN to a built uhp-daemon}"
: "${UHP_RUST_REFERENCE:?set UHP_RUST_REFERENCE to the reference_values.json}"
version=$(sed -n '/^\[workspace.package\]/,/^\[/s/^version = "\(.*\)"/\1/p' Cargo.toml)
[ -n "$version" ] || fail "no workspace version in Cargo.toml"

wheels=("$DIR"/uhp_py-*.whl)
sdists=("$DIR"/uhp_py-*.tar.gz)
[ ${#wheels[@]} -eq 1 ] && [ -f "${wheels[0]}" ] || fail "expected one wheel in $DIR: ${wheels[*]}"
[ ${#sdists[@]} -eq 1 ] && [ -f "${sdists[0]}" ] || fail "expected one sdist in $DIR: ${sdists[*]}"
whl=${wheels[0]}
name=$(basename "$whl")
echo "wheel: $name, $(( $(stat -c %s "$whl") / 1024 )) KiB; sdist: $(basename "${sdists[0]}"), $(( $(stat -c %s "${sdists[0]}") / 1024 )) KiB"

# 1. Name and WHEEL tags: the workspace version, one abi3 wheel for
# CPython >= 3.9, a manylinux x86_64 platform.
[[ $name =~ ^uhp_py-${version//./\\.}-cp39-abi3-manylinux_2_([0-9]+)_x86_64(\.manylinux[0-9_]+_x86_64)?\.whl$ ]] \
  || fail "unexpected wheel name $name (version $version, cp39-abi3-manylinux_2_N_x86_64)"
glibc_minor=${BASH_REMATCH[1]}
meta=$("$PY" - "$whl" <<'EOF'
import sys, zipfile
z = zipfile.ZipFile(sys.argv[1])
print(z.read(next(n for n in z.namelist() if n.endswith(".dist-info/WHEEL"))).decode())
print(z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))).decode().split("\n\n")[0])
EOF
)
grep -qx "Tag: cp39-abi3-manylinux_2_${glibc_minor}_x86_64" <<<"$meta" || fail "WHEEL has no Tag cp39-abi3-manylinux_2_${glibc_minor}_x86_64:\n$meta"
grep -qx "Root-Is-Purelib: false" <<<"$meta" || fail "WHEEL is not a platform wheel"
grep -qx "Requires-Python: >=3.9" <<<"$meta" || fail "METADATA lacks Requires-Python: >=3.9"
grep -qx "Version: $version" <<<"$meta" || fail "METADATA version is not $version"
echo "wheel: tags cp39-abi3-manylinux_2_${glibc_minor}_x86_64, Requires-Python >=3.9, version $version"

# 2. auditwheel: every library the extension links is inside the policy of
# the wheel's tag (libc, libm, libgcc_s, ... only), nothing to graft.
audit=$("$AUDITWHEEL" show "$whl" 2>&1) || fail "auditwheel show failed:\n$audit"
echo "$audit" | tr '\n' ' ' | grep -q "consistent with the following platform tag: \"manylinux_2_${glibc_minor}_x86_64\"" \
  || fail "auditwheel does not confirm manylinux_2_${glibc_minor}_x86_64:\n$audit"
if tr "\n" " " <<<"$audit" | grep -qi "external shared libraries are required\|would need to be grafted\|not consistent"; then
  fail "auditwheel finds libraries outside the policy:\n$audit"
fi
echo "wheel: auditwheel: consistent with manylinux_2_${glibc_minor}_x86_64, no library outside the policy"

# 3. Contents: only what `import uhp` needs.
contents=$("$PY" -c 'import sys, zipfile; [print(n) for n in zipfile.ZipFile(sys.argv[1]).namelist()]' "$whl")
unexpected=$(grep -v -E '^uhp/[a-z_]+\.py$|^uhp/_uhp\.pyi$|^uhp/py\.typed$|^uhp/_uhp\.abi3\.so$|^uhp_py-[^/]+\.dist-info/' <<<"$contents" || true)
[ -z "$unexpected" ] || fail "unexpected files in the wheel:\n$unexpected"
grep -qx 'uhp/_uhp.abi3.so' <<<"$contents" || fail "no uhp/_uhp.abi3.so in the wheel"
echo "wheel: $(wc -l <<<"$contents") files: uhp/*.py, the stubs, py.typed, uhp/_uhp.abi3.so, dist-info"

# The sdist builds the same package from source: it carries the workspace
# crates it needs and the lock file.
sdist_list=$(tar tzf "${sdists[0]}")
for f in pyproject.toml Cargo.lock crates/uhp-py/Cargo.toml crates/uhp-kin/Cargo.toml crates/uhp-dyn/Cargo.toml crates/uhp-daemon/Cargo.toml; do
  grep -q "^uhp_py-$version/$f$" <<<"$sdist_list" || fail "sdist lacks $f"
done
echo "wheel: sdist holds pyproject.toml, Cargo.lock and the uhp-kin, uhp-dyn, uhp-daemon, uhp-py crates"

# 4. A fresh venv, no Rust toolchain on PATH: the wheel must not build.
work=$(mktemp -d /tmp/uhp-wheel-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$PY" -m venv "$work/venv"
# The same pip as the suite's venv, and patience with the index: a
# download that times out is retried, not the end of the check.
"$work/venv/bin/python" -m pip install -q --retries 10 --timeout 60 --upgrade pip
"$work/venv/bin/python" -m pip install -q --retries 10 --timeout 60 -r tests/python/requirements-py.txt
clean_path="$work/venv/bin:/usr/sbin:/usr/bin:/sbin:/bin"
for tool in cargo rustc maturin; do
  if PATH=$clean_path command -v "$tool" >/dev/null; then fail "$tool is on the test's PATH ($(PATH=$clean_path command -v "$tool"))"; fi
done
t0=$(date +%s.%N)
env -i HOME="$HOME" PATH="$clean_path" "$work/venv/bin/python" -m pip install -q --no-index --no-deps "$whl"
t1=$(date +%s.%N)
echo "wheel: pip install of the wheel (no Rust on PATH): $(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.1f", b - a}') s"
got=$(cd "$work" && env -i HOME="$HOME" PATH="$clean_path" "$work/venv/bin/python" -c 'import uhp, importlib.metadata as m; print(uhp.__version__, m.version("uhp-py"), uhp.__file__)')
read -r v_mod v_dist file <<<"$got"
[ "$v_mod" = "$version" ] && [ "$v_dist" = "$version" ] || fail "uhp.__version__ $v_mod, dist $v_dist, workspace $version"
[[ $file == "$work/venv/"* ]] || fail "uhp imported from $file, not from the venv"
echo "wheel: uhp.__version__ = $v_mod (the workspace version), imported from the venv"

# 5. The tests, with the venv's interpreter: `uhp` comes from the venv
# (tests/python has no uhp package; the source tree's is under crates/).
env -i HOME="$HOME" PATH="$clean_path" UHP_DAEMON_BIN="$UHP_DAEMON_BIN" UHP_RUST_REFERENCE="$UHP_RUST_REFERENCE" \
  "$work/venv/bin/python" -m pytest -q -p no:cacheprovider \
  tests/python/test_py_model.py tests/python/test_py_estimator.py tests/python/test_py_daemon_io.py \
  || fail "pytest against the installed wheel"
echo "wheel: ok"
