#!/usr/bin/env bash
# Set up a virtual environment and run the main job or the tests.
#   deploy/dev.sh setup   create .venv and install the project with its test tools, the labelling page, the Foxglove view and Ray
#   deploy/dev.sh test    setup and the browser for the labelling page's test (deploy/install_browser.sh), then the whole test suite
#   deploy/dev.sh run     setup, then the main job on the embedded default bus
# Needs only Python 3.11+ and pip. SPLC_VENV overrides the environment's location.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${SPLC_VENV:-.venv}"
PY="${PYTHON:-python3}"

setup() {
  if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
  fi
  "$VENV/bin/python" -m pip install --quiet --upgrade pip
  "$VENV/bin/python" -m pip install --quiet -e '.[test,label-ui,view,cluster]'
}

case "${1:-}" in
  setup) setup ;;
  test) setup; ./deploy/install_browser.sh || true; shift; exec "$VENV/bin/python" -m pytest "$@" ;;
  run) setup; shift; exec "$VENV/bin/splc" pipeline --size quick "$@" ;;
  *) echo "usage: deploy/dev.sh {setup|test|run} [args...]" >&2; exit 2 ;;
esac
