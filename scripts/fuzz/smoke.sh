#!/usr/bin/env bash
# The 30-second loader-fuzzing smoke run for CI: every target of fuzz_loaders.py for 4 s, seed 1,
# against the dev-profile binary that `cargo test --workspace` builds anyway. Exit 0 no finding,
# 1 findings (inputs left in $OUT/findings), 2 bad usage. The full runs are in RELIABILITY.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --quiet -p tcpromp-cli
OUT="${FUZZ_OUT:-$(mktemp -d)}"
python3 scripts/fuzz/fuzz_loaders.py --bin target/debug/tcpromp --seconds-per-target 4 \
    --seed "${FUZZ_SEED:-1}" --out "$OUT"
