#!/bin/sh
# The Debian package of the browser that tests/test_plot3d.py drives (headless Chromium loads the
# page written by `gfopt plot -o FILE.html` with the network refused and takes a screenshot).
# Idempotent and quiet: installs only when missing, then checks the browser starts.
set -eu
PACKAGE=chromium
if ! dpkg-query -W -f='${Status}' "$PACKAGE" 2>/dev/null | grep -q "install ok installed"; then
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq >/dev/null
    $SUDO apt-get install -y -qq --no-install-recommends "$PACKAGE" >/dev/null
fi
command -v chromium >/dev/null 2>&1 || { echo ".ci/install-browser.sh: chromium not found after installing $PACKAGE" >&2; exit 1; }
chromium --headless --no-sandbox --version >/dev/null 2>&1 || chromium --version >/dev/null ||
    { echo ".ci/install-browser.sh: chromium does not start" >&2; exit 1; }
