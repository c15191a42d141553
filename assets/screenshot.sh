#!/usr/bin/env bash
# Takes assets/viewer.png: the main run recorded, opened in the Rerun viewer under a virtual X
# display with a fresh profile (so no layout saved by an earlier session overrides the one the
# recording carries), captured by the viewer's own --screenshot-to at 1280x800 logical pixels
# and scaled to 1280x800.
#
# Needs: xvfb-run (Debian xvfb), Mesa's software Vulkan (mesa-vulkan-drivers), ImageMagick's
# `convert`, and `rerun` 0.36.3 on the PATH (pip install rerun-sdk==0.36.3).
# Usage: assets/screenshot.sh [OUT.png]   (from the repository's root)
set -euo pipefail
out="${1:-assets/viewer.png}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cargo run --release --locked -- --world random --seed 3 --out "$work/runs" --save "$work/run.rrd" --quiet
HOME="$work/home" XDG_DATA_HOME="$work/home/data" XDG_CONFIG_HOME="$work/home/config" \
  xvfb-run -s "-screen 0 1280x800x24" \
  rerun "$work/run.rrd" --screenshot-to "$work/shot.png" --window-size 1280x800 \
  >"$work/rerun.log" 2>&1 || true   # 0.36.3 panics on its way out after saving the screenshot
[ -s "$work/shot.png" ] || { cat "$work/rerun.log"; echo "no screenshot taken" >&2; exit 1; }
convert "$work/shot.png" -resize 1280x800 "$out"
echo "wrote $out"
