#!/usr/bin/env bash
# CI for the VS Code extension (editors/vscode): Node, its npm packages exactly as the lock file
# says (vscode-textmate and vscode-oniguruma for tests/test_vscode_engine.py, @vscode/vsce and
# esbuild to package), then the .vsix, which must build without a warning. Idempotent: `npm ci`
# runs only when the lock file changed since the last install; npm's cache is ~/.npm.
set -euo pipefail
cd "$(dirname "$0")/../editors/vscode"

if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq && apt-get install -y -qq nodejs npm
fi
major=$(node -p 'process.versions.node.split(".")[0]')
if [ "$major" -lt 20 ]; then
    echo "error: Node >= 20 is required for @vscode/vsce (found $(node --version))" >&2
    exit 1
fi

stamp=node_modules/.skilang-ci-lock
lock=$(sha256sum package-lock.json | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$lock" ]; then
    npm ci --no-audit --no-fund --prefer-offline
    echo "$lock" >"$stamp"
fi

# `npm run package`: vsce runs the prepublish bundle (esbuild) and writes skilang.vsix.
log=$(mktemp)
trap 'rm -f "$log"' EXIT
npm run package 2>&1 | tee "$log"
if grep -q -e WARNING -e ERROR "$log"; then
    echo "error: vsce warned while packaging the extension (see above)" >&2
    exit 1
fi
python3 -m zipfile -l skilang.vsix
