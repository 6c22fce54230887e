#!/usr/bin/env bash
# CI setup for tests/test_btcpp.py: the BehaviorTree.CPP conformance harness.
#
# Installs the toolchain where missing (cmake, ninja, g++), then builds BehaviorTree.CPP 4.10
# from ../shared/vendor/BehaviorTree.CPP-4.10.0.tar.gz (or links the install that
# SKILANG_BTCPP_PREFIX / CMAKE_PREFIX_PATH names) together with tests/btcpp/harness.cpp, into
# ${XDG_CACHE_HOME:-$HOME/.cache}/skilang-ci/btcpp/ (outside the clone). Idempotent: a second
# run only checks that the build is up to date (about a second). Without the archive or an
# install it says so and succeeds; the tests then skip with that reason.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
command -v cmake >/dev/null || need+=(cmake)
command -v ninja >/dev/null || need+=(ninja-build)
command -v c++ >/dev/null || need+=(g++)
if [ "${#need[@]}" -gt 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq && apt-get install -y -qq "${need[@]}"
fi

python3 tests/btcpp/build.py --optional
