#!/usr/bin/env bash
# Build the wheel and the sdist; install the wheel (with the train extra) non-editable into a
# clean venv outside the checkout and run .ci/smoke_installed.py and the fourws command from
# another directory (both envs make, reset and step; the presets and the shipped agent load;
# fourws --help, fourws benchmark --help, a tiny fourws train, a bad input's exit code); check
# that the sdist builds a wheel with the same files.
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
grep -q "agents/pretrained/es_residual_multicar_sedan/policy.npz" "$WORK/wheel.txt" || { echo "wheel lacks the shipped agent"; exit 1; }
grep -q "agents/cli.py" "$WORK/wheel.txt" || { echo "wheel lacks the agents package"; exit 1; }

"$PYTHON" -m venv "$WORK/venv"
mkdir -p "$WORK/elsewhere"
echo "== wheel_smoke.sh: pip install <wheel>[train] (non-editable)"
# torch first and pinned: the CPU build on disk (a bare torch requirement can pull a CUDA build)
"$WORK/venv/bin/pip" install --quiet --no-compile torch==2.13.0
whl=$(ls "$WORK"/dist/*.whl)
"$WORK/venv/bin/pip" install --quiet --no-compile "$whl[train]"
(cd "$WORK/elsewhere" && "$WORK/venv/bin/python" "$ROOT/.ci/smoke_installed.py")

echo "== wheel_smoke.sh: the fourws command from the wheel, outside the checkout"
cat > "$WORK/elsewhere/tiny_es.yaml" <<'YAML'
algo: es
total_timesteps: 2000
residual_scale: 0.5
eval_interval: 100000
eval_seeds: [0]
eval_episodes: 2
env_kwargs: {vehicle: sedan, scenario: random, curriculum: {episode_duration: 2.5}}
algo_kwargs: {hidden: 4, pairs: 1, episodes: 2, stats_episodes: 2}
YAML
(
  cd "$WORK/elsewhere"
  "$WORK/venv/bin/fourws" --help > /dev/null
  "$WORK/venv/bin/fourws" benchmark --help | head -n 3
  "$WORK/venv/bin/fourws" train --config tiny_es.yaml --out runs --no-progress-bar
  ls runs/FourWS-v0__es__0__*/final/policy.npz
  if "$WORK/venv/bin/fourws" train --config no_such.yaml 2> err.txt; then echo "bad input did not fail"; exit 1; fi
  grep -q "^error: " err.txt
)

echo "== wheel_smoke.sh: the sdist builds a wheel with the same files"
# what pip would install from the sdist is the wheel it builds from it: the same file list as
# the wheel tested above means the same installed package
"$WORK/venv/bin/pip" wheel --quiet --no-deps --no-build-isolation --wheel-dir "$WORK/from_sdist" "$WORK"/dist/*.tar.gz \
  || "$WORK/venv/bin/pip" wheel --quiet --no-deps --wheel-dir "$WORK/from_sdist" "$WORK"/dist/*.tar.gz
unzip -Z1 "$WORK"/from_sdist/*.whl | grep -v '\.dist-info/' | sort > "$WORK/sdist_files.txt"
unzip -Z1 "$whl" | grep -v '\.dist-info/' | sort > "$WORK/wheel_files.txt"
diff "$WORK/wheel_files.txt" "$WORK/sdist_files.txt" || { echo "the sdist's wheel differs from the wheel"; exit 1; }
echo "== wheel_smoke.sh: OK"
