#!/bin/sh
# Loads each study's report.html in headless Chromium (Debian's `chromium`): every <img> must
# decode (checked by a script injected into a copy of the report), the browser must log no
# console message, and a screenshot is saved as report.png next to the report.
# Usage: browser_check.sh REPORT_DIR...
set -eu
browser=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$browser" ]; then
  echo "browser_check: chromium is not installed (scripts/setup-deps installs it)" >&2
  exit 1
fi
status=0
for dir in "$@"; do
  report="$dir/report.html"
  if [ ! -f "$report" ]; then echo "browser_check: $report is missing" >&2; status=1; continue; fi
  ok=1
  rm -f "$dir/report.png"
  profile=$(mktemp -d)
  probe="$dir/.report_probe.html"
  # The probe: the report plus a script that writes how many images decoded into the DOM.
  sed 's|</body></html>|<script>window.addEventListener("load",function(){var i=document.images,n=0;for(var k=0;k<i.length;k++)if(i[k].complete\&\&i[k].naturalWidth>0)n++;var d=document.createElement("div");d.id="probe";d.textContent="IMAGES "+n+" OF "+i.length;document.body.appendChild(d);});</script></body></html>|' \
    "$report" > "$probe"
  flags="--headless --no-sandbox --disable-gpu --disable-background-networking --disable-component-update --no-first-run --user-data-dir=$profile --enable-logging=stderr --v=0"
  # shellcheck disable=SC2086
  dom=$("$browser" $flags --virtual-time-budget=5000 --dump-dom "file://$(realpath "$probe")" 2>"$dir/.browser_log.txt" || true)
  line=$(printf '%s' "$dom" | grep -o 'IMAGES [0-9]* OF [0-9]*' || true)
  n=$(echo "$line" | awk '{print $2}')
  total=$(echo "$line" | awk '{print $4}')
  if [ -z "$line" ] || [ "$n" != "$total" ] || [ "$total" = "0" ]; then
    echo "browser_check: $report: images decoded: ${line:-no probe result}" >&2
    ok=0
  fi
  # Console messages of the page (the probe logs nothing; the report has no other script).
  if grep -q 'CONSOLE' "$dir/.browser_log.txt"; then
    echo "browser_check: $report: console messages:" >&2
    grep 'CONSOLE' "$dir/.browser_log.txt" >&2
    ok=0
  fi
  # shellcheck disable=SC2086
  "$browser" $flags --window-size=1200,2400 --screenshot="$dir/report.png" "file://$(realpath "$report")" 2>/dev/null || true
  if [ ! -s "$dir/report.png" ]; then echo "browser_check: no screenshot for $report" >&2; ok=0; fi
  rm -rf "$profile" "$probe" "$dir/.browser_log.txt"
  if [ $ok -eq 1 ]; then
    echo "browser_check: $report: $line, no console messages, screenshot $dir/report.png"
  else
    status=1
  fi
done
exit $status
