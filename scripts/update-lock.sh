#!/usr/bin/env bash
# Move the pinned versions forward on purpose: re-resolve requirements/*.lock from the bounds
# in pyproject.toml, install the new test lock into .venv and run the whole test suite.
#
#   bash scripts/update-lock.sh                      # newest versions within the bounds, all packages
#   bash scripts/update-lock.sh --package trame      # move only these packages (repeatable); keep the rest
#   bash scripts/update-lock.sh --no-test            # write the locks only
#   bash scripts/update-lock.sh --check              # write nothing: list what a re-lock would move
#                                                    #   (exit 1 if any lock is behind, else 0)
#
# The locks: requirements/{app,test}-py3.X.lock, one pair per Python minor version that
# pyproject.toml allows (3.11-3.14), for Linux x86_64 (manylinux_2_28, glibc >= 2.28), with
# the sha256 of every file, so `pip install --require-hashes` installs exactly what was
# resolved. scripts/setup.sh installs the one for the Python it runs on. The suite runs here
# on this machine's Python only; the README says which one is tested.
#
# The resolver is uv's `uv pip compile`, installed from PyPI by pip (a pinned version, into a
# temporary venv that is removed afterwards). It reads uv's default index (PyPI) only, never a
# local pip or uv config (--no-config).
# After it ran: look at `git diff requirements/`, commit the locks and the README's "versions
# tested" line together with whatever the new versions needed.
# To try the newest versions without touching the locks: `bash scripts/setup.sh --latest --test`
# in a scratch clone (it lists how they differ from the lock), then the tests there.
set -euo pipefail
cd "$(dirname "$0")/.."

UV_VERSION=0.13.15
PYTHONS=(3.11 3.12 3.13 3.14)
PLATFORM=x86_64-manylinux_2_28

run_tests=1
check=0
upgrade=(--upgrade)
packages=()
while (($#)); do
  case "$1" in
    --no-test) run_tests=0 ;;
    --check) check=1; run_tests=0 ;;
    --package) shift; packages+=(--upgrade-package "${1:?--package needs a name}") ;;
    -h|--help) sed -n '2,23p' "$0"; exit 0 ;;
    *) echo "update-lock: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
((${#packages[@]})) && upgrade=("${packages[@]}")
if ((check)) && ((${#packages[@]})); then
  echo "update-lock: --check looks at every package (no --package)" >&2; exit 2
fi

tools=$(mktemp -d "${TMPDIR:-/tmp}/humocap-lock-tools.XXXXXX")
trap 'rm -rf "$tools"' EXIT
echo "update-lock: installing uv $UV_VERSION from PyPI into $tools"
python3 -m venv "$tools"
"$tools/bin/python" -m pip install -q "uv==$UV_VERSION" 2>&1 | { grep -v "^WARNING: Location" || true; }

mkdir -p requirements
for py in "${PYTHONS[@]}"; do
  for extra in app test; do
    group=$extra
    [[ $extra == app ]] && group=all
    out=requirements/$extra-py$py.lock
    ((check)) && out=$tools/$extra-py$py.lock
    echo "update-lock: $out (humocap[$group], CPython $py, $PLATFORM)"
    "$tools/bin/uv" pip compile pyproject.toml --extra "$group" "${upgrade[@]}" \
      --python-version "$py" --python-platform "$PLATFORM" --generate-hashes \
      --no-config --quiet \
      --custom-compile-command "bash scripts/update-lock.sh" -o "$out"
  done
done
if ((check)); then
  behind=0
  for lock in "$tools"/*.lock; do
    "$tools/bin/python" - "requirements/$(basename "$lock")" "$lock" <<'EOF' || behind=1
import re, sys
def pins(path):
    try:
        text = open(path).read()
    except FileNotFoundError:
        return None
    return {re.sub(r"[-_.]+", "-", m[1]).lower(): m[2]
            for m in re.finditer(r"^([A-Za-z0-9._-]+)==(\S+)", text, re.M)}
old, new = pins(sys.argv[1]), pins(sys.argv[2])
if old is None:
    sys.exit(f"update-lock: {sys.argv[1]}: missing (a re-lock writes it)")
moves = [f"{n} {old.get(n, '-')} -> {new.get(n, '-')}" for n in sorted(set(old) | set(new))
         if old.get(n) != new.get(n)]
print(f"update-lock: {sys.argv[1]}: " + ("up to date" if not moves else
      f"{len(moves)} would move: " + ", ".join(moves)))
sys.exit(1 if moves else 0)
EOF
  done
  exit "$behind"
fi
git --no-pager diff --stat -- requirements/ || true

if ((run_tests)); then
  echo "update-lock: installing the new test lock and running the whole suite"
  bash scripts/setup.sh --test
  .venv/bin/python -m pytest
fi
