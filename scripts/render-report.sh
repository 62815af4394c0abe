#!/usr/bin/env bash
# Renders an `experiment paper` report to a PNG with headless Chromium, to look at the page as a
# reader at 1400 px would. Usage: scripts/render-report.sh OUT_DIR [HEIGHT_PX] [SECTION]
# Writes OUT_DIR/report.png; with SECTION (table2, table3, table4, table5, adapt) only that
# section, OUT_DIR/report_SECTION.png (a full page is often too tall to view in one image).
# Needs Chromium: on Debian/Ubuntu `apt-get install -y chromium` (the package is `chromium`;
# `chromium-browser` on older Ubuntu); SECTION also needs python3.
set -euo pipefail
dir="${1:?usage: $0 OUT_DIR [HEIGHT_PX] [SECTION]}"
height="${2:-6000}"
section="${3:-}"
browser="$(command -v chromium || command -v chromium-browser || true)"
if [ -z "$browser" ]; then
    echo "chromium not found: install it with 'apt-get install -y chromium'" >&2
    exit 2
fi
[ -f "$dir/report.html" ] || { echo "$dir/report.html not found: run 'tcpromp experiment paper --out $dir' first" >&2; exit 2; }
page="report.html"
png="$dir/report.png"
if [ -n "$section" ]; then
    command -v python3 >/dev/null || { echo "python3 not found: needed to cut out a section" >&2; exit 2; }
    page="report_$section.html"
    png="$dir/report_$section.png"
    # The page's head, then only <section><h2>SECTION</h2>…</section>.
    python3 - "$dir/report.html" "$dir/$page" "$section" <<'PY' || exit 2
import sys
html = open(sys.argv[1], encoding="utf-8").read()
head, _, rest = html.partition("<section>")
parts = ["<section>" + p for p in rest.split("<section>")]
want = [p for p in parts if p.startswith("<section><h2>" + sys.argv[3] + "</h2>")]
if not want:
    sys.exit("section %s not found in %s" % (sys.argv[3], sys.argv[1]))
body = want[0].removesuffix("</body></html>")
open(sys.argv[2], "w", encoding="utf-8").write(head + body + "</body></html>")
PY
fi
profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
"$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --screenshot="$png" --window-size=1400,"$height" \
    "file://$(cd "$dir" && pwd)/$page" 2>/dev/null
[ -n "$section" ] && rm -f "$dir/$page"
echo "wrote $png"
