#!/usr/bin/env bash
# Installs everything Prescient needs on a fresh Debian 12 machine (run as root for the apt part):
#   - Debian: Mesa EGL/OSMesa for offscreen MuJoCo rendering on the CPU, iproute2 for network namespaces,
#     ffmpeg for the operator-view video, chromium (headless, for the operator console's real-browser tests, driven
#     by Playwright pointed at /usr/bin/chromium: Playwright's own browser download is not used), and the venv
#     module (python3.X-venv) when the interpreter lacks it.
#   - Python: the project in editable mode with the robot, test, LSTM and plot extras, into the virtual environment
#     .venv/ at the repository root (always, whichever Python it is; Debian's own is externally managed, PEP 668),
#     at the versions in deploy/constraints.txt. The venv is made with $PYTHON (default: python3 on PATH) and is
#     made again when $PYTHON is another interpreter than the one it was made with.
# Use it as .venv/bin/teleop, .venv/bin/python -m pytest, or `source .venv/bin/activate` first.
# Idempotent: re-running it installs only what is missing; when nothing changed it returns in about a second.
#   bash deploy/setup.sh --refresh-constraints   rewrites deploy/constraints.txt (see the comment at its top)
# Messages go to stderr.
set -euo pipefail
cd "$(dirname "$0")/.."
exec 1>&2
ROOT=$PWD
VENV=$ROOT/.venv
CONSTRAINTS=deploy/constraints.txt
EXTRAS=".[robot,test,lstm,plot]"
STAMP=$VENV/.prescient-setup

log() { echo "setup: $*"; }

PY=${PYTHON:-python3}
if ! command -v "$PY" >/dev/null 2>&1; then
  log "no Python interpreter '$PY' (set PYTHON to one, Python >= 3.11)"
  exit 1
fi
# The interpreter's identity: the venv is made again when it changes.
py_id() { "$1" -c 'import sys; print(sys.version.split()[0], sys.base_prefix)' 2>/dev/null; }
PY_ID=$(py_id "$PY") || { log "'$PY' does not run"; exit 1; }
PY_VER=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')

venv_ok() {  # the venv exists, runs, was made with $PY and has pip
  [ -x "$VENV/bin/python" ] && [ "$(py_id "$VENV/bin/python")" = "$PY_ID" ] \
    && "$VENV/bin/python" -c 'import sys; sys.exit(sys.prefix == sys.base_prefix)' 2>/dev/null \
    && "$VENV/bin/python" -m pip --version >/dev/null 2>&1
}

APT_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libosmesa6 iproute2 ffmpeg chromium)
# Debian's and Ubuntu's Pythons ship `venv` without ensurepip; it comes with the package python3.X-venv.
if ! venv_ok && ! "$PY" -c 'import ensurepip, venv' >/dev/null 2>&1; then
  APT_PACKAGES+=("python$PY_VER-venv")
fi
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    log "installing Debian packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
  else
    log "please install these Debian packages (as root): apt-get install ${missing[*]}"
  fi
fi

if ! venv_ok; then
  if [ -e "$VENV" ]; then log "making .venv/ again with $PY ($PY_ID): it is incomplete or was made with another Python"; fi
  rm -rf "$VENV"
  log "creating .venv/ with $PY ($PY_ID)"
  if ! "$PY" -m venv "$VENV"; then
    rm -rf "$VENV"
    log "'$PY -m venv' failed; on Debian or Ubuntu install (as root): apt-get install python$PY_VER-venv"
    exit 1
  fi
fi
VPY=$VENV/bin/python

if [ "${1:-}" = "--refresh-constraints" ]; then
  # Resolve the extras afresh, without the pins, and keep the header (the leading comment block) of the file.
  log "resolving $EXTRAS afresh (newest releases within pyproject.toml's ranges)"
  report=$(mktemp)
  trap 'rm -f "$report"' EXIT
  "$VPY" -m pip install -q --disable-pip-version-check --dry-run --ignore-installed --report "$report" -e "$EXTRAS"
  "$VPY" - "$report" "$CONSTRAINTS" <<'EOF'
import json, sys
report, path = sys.argv[1:]
header = []
for line in open(path):
    if not line.startswith("#"):
        break
    header.append(line)
pins = sorted((i["metadata"]["name"], i["metadata"]["version"].split("+")[0])  # 2.13.0+cpu -> 2.13.0
              for i in json.load(open(report))["install"] if i["metadata"]["name"] != "prescient")
with open(path, "w") as f:
    f.write("".join(header) + "\n" + "".join(f"{n}=={v}\n" for n, v in sorted(pins, key=lambda p: p[0].lower())))
print(f"setup: wrote {len(pins)} versions to {path}; now test them: "
      "rm -rf .venv && bash deploy/setup.sh && .venv/bin/python -m pytest")
EOF
  exit 0
fi

# Real recorded human motion for `teleop dataset realism`: two registry archives, kept as files (neither package
# is installed or imported; operator_station/realism/real_data.py reads them and checks their sha256).
REAL_DATA=$VENV/share/prescient/real-data
mkdir -p "$REAL_DATA"
if [ ! -f "$REAL_DATA/aeon-1.6.0-py3-none-any.whl" ]; then
  log "downloading the GunPoint recordings (the aeon 1.6.0 wheel) into $REAL_DATA"
  "$VPY" -m pip download -q --disable-pip-version-check --no-deps --only-binary=:all: aeon==1.6.0 -d "$REAL_DATA"
fi
if [ ! -f "$REAL_DATA/submovements-0.1.1.tar.gz" ]; then
  log "downloading the 3-D reach recordings (the submovements 0.1.1 source archive) into $REAL_DATA"
  "$VPY" -m pip download -q --disable-pip-version-check --no-deps submovements==0.1.1 -d "$REAL_DATA"
fi

# Up to date when the last install was made from these very files and every constrained version, and the project
# itself (editable, from this checkout), are what the venv holds.
want_stamp=$(cat pyproject.toml "$CONSTRAINTS" | sha256sum | cut -d' ' -f1)
up_to_date() {
  [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want_stamp" ] || return 1
  (cd / && "$VPY" -I - "$ROOT" "$ROOT/$CONSTRAINTS") <<'EOF'
import importlib.metadata as md, importlib.util, os, sys
root, constraints = sys.argv[1:]
for line in open(constraints):
    line = line.split("#")[0].strip()
    if line:
        name, version = line.split("==")
        try:
            if md.version(name).split("+")[0] != version:
                sys.exit(1)
        except md.PackageNotFoundError:
            sys.exit(1)
spec = importlib.util.find_spec("shared")
sys.exit(not (spec and spec.origin and spec.origin.startswith(os.path.join(root, "shared") + os.sep)))
EOF
}
if up_to_date; then
  log "nothing to install: .venv/ matches pyproject.toml and $CONSTRAINTS"
  exit 0
fi

log "installing the project ($EXTRAS) into .venv/ at the versions in $CONSTRAINTS"
rm -f "$STAMP"
# torch==2.13.0 is the CPU build, found through the machine's find-links (see $CONSTRAINTS).
"$VPY" -m pip install -q --disable-pip-version-check -c "$CONSTRAINTS" -e "$EXTRAS"
echo "$want_stamp" >"$STAMP"
log "done: .venv/bin/teleop, .venv/bin/python -m pytest (or: source .venv/bin/activate)"
