#!/usr/bin/env bash
# Debian's chromium and its chromedriver, for the labelling page's browser test (tests/e2e/test_label_ui.py).
# Selenium drives this system browser; nothing is downloaded outside the package manager.
set -euo pipefail
if command -v chromium >/dev/null && command -v chromedriver >/dev/null; then
  exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
  echo "deploy/install_browser.sh: install Debian's chromium and chromium-driver (as root: apt-get install chromium chromium-driver)" >&2
  exit 1
fi
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null
