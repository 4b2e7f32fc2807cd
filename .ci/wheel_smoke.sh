#!/usr/bin/env bash
# Build the wheel and the sdist, install each non-editable into a clean venv outside the
# checkout, and run .ci/smoke_installed.py from another directory (both envs make, reset and
# step; the presets load; AnalyticFourWS drives a FourWS-v0 episode).
#
#   bash .ci/wheel_smoke.sh          (called by .ci/run; about 1-2 min)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PYTHON=${PYTHON:-python3}
export PIP_DISABLE_PIP_VERSION_CHECK=1
WORK=$(mktemp -d /tmp/fourws-wheel.XXXXXX)
trap 'rm -rf "$WORK"' EXIT

echo "== wheel_smoke.sh: building wheel and sdist into $WORK/dist"
.venv/bin/python -m build --wheel --sdist --outdir "$WORK/dist" . > "$WORK/build.log" 2>&1 || { cat "$WORK/build.log"; exit 1; }
ls "$WORK/dist"
# the listing goes to a file first: `unzip -l | grep -q` under pipefail fails at random when grep
# exits on the match before unzip has written the rest (SIGPIPE)
unzip -l "$WORK"/dist/*.whl > "$WORK/wheel.txt"
grep -q "fourws_gym/presets/vehicles/sedan.yaml" "$WORK/wheel.txt" || { echo "wheel lacks the presets"; exit 1; }

"$PYTHON" -m venv "$WORK/venv"
mkdir -p "$WORK/elsewhere"
echo "== wheel_smoke.sh: pip install <wheel> (non-editable)"
"$WORK/venv/bin/pip" install --quiet "$WORK"/dist/*.whl
(cd "$WORK/elsewhere" && "$WORK/venv/bin/python" "$ROOT/.ci/smoke_installed.py")

echo "== wheel_smoke.sh: pip install <sdist> (non-editable)"
"$WORK/venv/bin/pip" install --quiet --force-reinstall --no-deps "$WORK"/dist/*.tar.gz
(cd "$WORK/elsewhere" && "$WORK/venv/bin/python" "$ROOT/.ci/smoke_installed.py")
echo "== wheel_smoke.sh: OK"
