#!/usr/bin/env bash
# Renders an `experiment paper` report to a PNG with headless Chromium, to look at the page as a
# reader at 1400 px would. Usage: scripts/render-report.sh OUT_DIR [HEIGHT_PX]
# Needs Chromium: on Debian/Ubuntu `apt-get install -y chromium` (the package is `chromium`;
# `chromium-browser` on older Ubuntu). Writes OUT_DIR/report.png.
set -euo pipefail
dir="${1:?usage: $0 OUT_DIR [HEIGHT_PX]}"
height="${2:-6000}"
browser="$(command -v chromium || command -v chromium-browser || true)"
if [ -z "$browser" ]; then
    echo "chromium not found: install it with 'apt-get install -y chromium'" >&2
    exit 2
fi
[ -f "$dir/report.html" ] || { echo "$dir/report.html not found: run 'tcpromp experiment paper --out $dir' first" >&2; exit 2; }
profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
"$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --screenshot="$dir/report.png" --window-size=1400,"$height" \
    "file://$(cd "$dir" && pwd)/report.html" 2>/dev/null
echo "wrote $dir/report.png"
