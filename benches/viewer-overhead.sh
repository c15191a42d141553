#!/usr/bin/env bash
# The viewer's cost on the main run: N interleaved pairs of `fcps --world random --seed 3` with
# `--no-record` and with the default file sink (posterior images every 10 episodes), then the
# same without posterior images; prints the median wall time of each and the ratio.
# Usage: benches/viewer-overhead.sh [N=30]   (builds the release binary first; oracle cached)
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-30}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/fcps-target}"
cargo build --release --locked --quiet
bin="$CARGO_TARGET_DIR/release/fcps"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
run=("$bin" --world random --seed 3 --quiet --out "$out")
"${run[@]}" >/dev/null # computes and caches the oracle
ms() { local s e; s=$(date +%s%N); "$@" >/dev/null 2>&1; e=$(date +%s%N); echo $(( (e - s) / 1000000 )); }
median() { sort -n | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }
: >"$out/off"; : >"$out/file"; : >"$out/noposterior"
for _ in $(seq "$n"); do
  ms "${run[@]}" --no-record >>"$out/off"
  ms "${run[@]}" >>"$out/file"
  ms "${run[@]}" --posterior-every 0 >>"$out/noposterior"
done
off=$(median <"$out/off"); file=$(median <"$out/file"); nop=$(median <"$out/noposterior")
echo "median over $n interleaved runs: --no-record $off ms; file sink $file ms; file sink, --posterior-every 0: $nop ms"
awk -v a="$off" -v b="$file" 'BEGIN {printf "overhead of the default recording: %+.1f %%\n", (b / a - 1) * 100}'
