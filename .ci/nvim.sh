#!/usr/bin/env bash
# CI setup for tests/test_nvim_lsp.py (the language server under Neovim's LSP client):
# Debian's neovim (0.7.2 on Debian 12; its built-in LSP client is all the test needs) where
# `nvim` is missing. Idempotent: does nothing when nvim is on the PATH. Runs as root.
set -euo pipefail

if command -v nvim >/dev/null; then
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends neovim
nvim --version | head -n 1
