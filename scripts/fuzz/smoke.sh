#!/usr/bin/env bash
# The 30-second loader-fuzzing smoke run for CI: the first 100 inputs of seed 1 for every target of
# fuzz_loaders.py (the same inputs on every machine; 60 s at most per target),
# against the dev-profile binary that `cargo test --workspace` builds anyway. Exit 0 no finding,
# 1 findings (inputs left in $OUT/findings), 2 bad usage. The full runs are in RELIABILITY.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --quiet -p tcpromp-cli
OUT="${FUZZ_OUT:-$(mktemp -d)}"
python3 scripts/fuzz/fuzz_loaders.py --bin target/debug/tcpromp --inputs-per-target 100 --seconds-per-target 60 \
    --seed "${FUZZ_SEED:-1}" --out "$OUT"
