#!/usr/bin/env bash
# Render a `quadsim analyze` report.html in headless Chromium and check that the screenshot is
# there and not blank (a page whose figures or styles failed to load shows as near-white).
# By hand, for a screenshot to look at; the test suite's check of the report in a browser (every
# figure decoded, every table, no console error) is test/test_report_browser.py.
#
#   scripts/check_report_chromium.sh REPORT.html [SCREENSHOT.png]
#
# Exit status: 0 rendered and not blank; 1 the screenshot is missing or blank (or the report does
# not exist); 77 Chromium is not installed (skipped: `apt-get install -y chromium`).
# Environment: CHROMIUM (default /usr/bin/chromium), PYTHON (default: the project's .venv python,
# else python3; it needs Pillow, which matplotlib brings), WINDOW (default 1280,6000).
set -euo pipefail

report=${1:?usage: $0 REPORT.html [SCREENSHOT.png]}
chromium=${CHROMIUM:-/usr/bin/chromium}
here=$(cd "$(dirname "$0")/.." && pwd)
python=${PYTHON:-$here/.venv/bin/python}
[ -x "$python" ] || python=python3
window=${WINDOW:-1280,6000}

if [ ! -f "$report" ]; then
    echo "check_report_chromium: $report: no such file" >&2
    exit 1
fi
if [ ! -x "$chromium" ]; then
    echo "check_report_chromium: SKIP: $chromium not found (install it: apt-get install -y chromium)" >&2
    exit 77
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
shot=${2:-$work/screenshot.png}
rm -f "$shot"
url="file://$(cd "$(dirname "$report")" && pwd)/$(basename "$report")"

# --no-sandbox: the sandbox refuses to run as root (containers); no network is needed (the
# report is self-contained), so every request other than the file itself is blocked.
timeout 120 "$chromium" --headless --no-sandbox --disable-gpu --disable-dev-shm-usage --disable-quic \
    --no-first-run --disable-background-networking --disable-component-update --disable-sync \
    --hide-scrollbars --user-data-dir="$work/profile" --window-size="$window" \
    --host-resolver-rules="MAP * ~NOTFOUND" --screenshot="$shot" "$url" \
    >"$work/chromium.log" 2>&1 || {
    echo "check_report_chromium: chromium failed:" >&2
    tail -n 20 "$work/chromium.log" >&2
    exit 1
}
if [ ! -s "$shot" ]; then
    echo "check_report_chromium: no screenshot written ($shot)" >&2
    tail -n 20 "$work/chromium.log" >&2
    exit 1
fi

"$python" - "$shot" <<'PY'
import sys

from PIL import Image

path = sys.argv[1]
img = Image.open(path).convert("L")
w, h = img.size
hist = img.histogram()
total = w * h
dark = sum(hist[:200]) / total  # pixels visibly darker than the white page
colours = sum(1 for n in hist if n)
print(f"check_report_chromium: {path}: {w}x{h}, {dark:.1%} of the pixels drawn, {colours} grey levels")
if w < 100 or h < 100 or dark < 0.01 or colours < 16:
    print("check_report_chromium: the screenshot is blank", file=sys.stderr)
    sys.exit(1)
PY
