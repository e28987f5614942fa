#!/usr/bin/env bash
# Installs the external reference tools the tests compare against, locally in the repo:
#   .venv/         Python packages from tests/requirements.txt (usd-core, OpenEXR, openjd-cli, ...)
#   node_modules/  npm packages from package.json / package-lock.json (gltf-validator)
# Idempotent: a second run only checks that what is there matches the requirement files.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ -s tests/requirements.txt ]; then
    stamp=.venv/.requirements.sha256
    want=$(sha256sum tests/requirements.txt | cut -d' ' -f1)
    if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
        echo "== installing Python test tools into .venv"
        python3 -m venv .venv
        .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
        .venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt
        echo "$want" > "$stamp"
    fi
fi

if [ -f package.json ]; then
    stamp=node_modules/.package-lock.sha256
    want=$(cat package.json package-lock.json 2>/dev/null | sha256sum | cut -d' ' -f1)
    if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
        echo "== installing npm test tools into node_modules"
        if [ -f package-lock.json ]; then npm ci --no-audit --no-fund --loglevel=error; else npm install --no-audit --no-fund --loglevel=error; fi
        echo "$want" > "$stamp"
    fi
fi
