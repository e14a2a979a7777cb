#!/usr/bin/env bash
# Set up humocap on a fresh Debian/Ubuntu machine: the system libraries it needs and a
# virtual environment in .venv with humocap installed in editable mode.
#
#   bash scripts/setup.sh                   # the app: humocap + video, rendering, notebook extras
#   bash scripts/setup.sh --test            # the above + everything the test suite needs
#                                           #   (including `humocap models install`)
#   bash scripts/setup.sh --latest [--test] # the newest versions pyproject.toml's bounds allow
#
# By default the Python packages come from the lock for this Python, exactly as tested:
# requirements/app-py3.X.lock (or test-py3.X.lock with --test), installed with
# `pip install --require-hashes` (every file checked against its sha256), then humocap itself
# with `pip install -e . --no-deps`. --latest resolves afresh with pip from the bounds in
# pyproject.toml instead (what `pip install humocap[...]` would give today); so does a Python
# that has no lock (with a warning). scripts/update-lock.sh moves the locks forward.
# .venv/installed.txt lists what was installed (pip freeze).
#
# Needs only the package registries (Debian, PyPI). Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

mode=app
latest=0
for arg in "$@"; do
  case "$arg" in
    --test) mode=test ;;
    --latest) latest=1 ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) echo "setup: unknown option $arg (options: --test, --latest)" >&2; exit 2 ;;
  esac
done

# Off-screen OpenGL for PyVista/VTK through EGL (Mesa llvmpipe; no display, no GPU).
apt_pkgs=(libegl1 libgl1-mesa-dri libglib2.0-0)
# The tests also use real clients and validators of what humocap writes:
#   blender (+ numpy for its glTF importer), view3dscene's tovrmlx3d (X3D/VRML),
#   chromium (the browser test, driven by Playwright), node (Khronos glTF validator).
[[ $mode == test ]] && apt_pkgs+=(blender python3-numpy view3dscene chromium)
command -v node >/dev/null 2>&1 || { [[ $mode == test ]] && apt_pkgs+=(nodejs npm); }
missing=()
for p in "${apt_pkgs[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [[ $(id -u) -eq 0 ]] || sudo=sudo
  echo "setup: installing Debian packages: ${missing[*]}"
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

pyver=$(python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')
if ! python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "setup: humocap needs Python >= 3.11 (python3 is $pyver)" >&2
  exit 1
fi
python3 -m venv .venv
extra=all
lock_name=app
[[ $mode == test ]] && { extra=test; lock_name=test; }
lock=requirements/$lock_name-py$pyver.lock
if ((latest == 0)) && [[ ! -f $lock ]]; then
  echo "setup: WARNING: no lock for Python $pyver ($(ls requirements/*.lock 2>/dev/null | tr '\n' ' '))"
  echo "setup: WARNING: resolving from pyproject.toml's bounds instead, as --latest would (untested versions)"
  latest=1
fi

# (this machine's pip config may list local wheel folders that do not exist: drop that noise)
quiet_pip() { .venv/bin/python -m pip "$@" 2>&1 | { grep -v "^WARNING: Location" || true; }; return "${PIPESTATUS[0]}"; }
if ((latest)); then
  echo "setup: installing humocap[$extra] into .venv, newest versions within pyproject.toml's bounds"
  quiet_pip install -q --upgrade --upgrade-strategy eager -e ".[$extra]"
else
  echo "setup: installing $lock into .venv (hash-checked), then humocap (editable, no deps)"
  quiet_pip install -q --require-hashes -r "$lock"
  quiet_pip install -q --no-deps -e .
fi
.venv/bin/python -m pip freeze --exclude-editable > .venv/installed.txt 2>/dev/null
if [[ -f $lock ]]; then
  # from the lock: the venv must hold what it says (a leftover of an older --latest run is
  # reported); with --latest: which versions differ from the tested ones, or that none do
  .venv/bin/python - "$lock" "$latest" <<'EOF'
import re, sys
def pins(path):   # names compared as PEP 503 says: case, "-", "_" and "." alike (backports.strenum)
    return {re.sub(r"[-_.]+", "-", m[1]).lower(): m[2]
            for m in re.finditer(r"^([A-Za-z0-9._-]+)==(\S+)", open(path).read(), re.M)}
lock, latest = sys.argv[1:3]
want, have = pins(lock), pins(".venv/installed.txt")
wrong = [f"{n} {have.get(n, 'not installed')} (lock: {v})" for n, v in sorted(want.items()) if have.get(n) != v]
extra = sorted(set(have) - set(want) - {"pip", "setuptools", "wheel"})
if latest == "1":
    if wrong or extra:
        print(f"setup: --latest: {len(wrong) + len(extra)} versions differ from {lock} (untested): "
              + ", ".join(wrong + [f"{n} {have[n]} (not in the lock)" for n in extra]))
        print("setup: --latest: run the tests on them; scripts/update-lock.sh moves the lock on purpose")
    else:
        print(f"setup: --latest installed exactly what {lock} pins: the lock is up to date")
    sys.exit(0)
if wrong:
    sys.exit("setup: .venv does not match the lock: " + ", ".join(wrong))
if extra:
    print("setup: note: .venv also holds packages outside the lock (from an earlier run): " + " ".join(extra))
EOF
fi
if [[ $mode == test ]]; then
  echo "setup: installing the glTF validator (npm, tests/package-lock.json)"
  npm ci --prefix tests --no-audit --no-fund --loglevel=error >/dev/null
  # the detector's tests run the real models: the same command a user runs (PyPI; kept in the
  # user's cache, or $HUMOCAP_MODELS_DIR, between runs; digests checked)
  .venv/bin/humocap models install | sed 's/^/setup: /'
fi
.venv/bin/python -c "import humocap; print('setup: humocap', humocap.__version__, 'ready')"
.venv/bin/python -m humocap.doctor --versions | sed 's/^/setup: /'
