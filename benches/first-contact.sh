#!/usr/bin/env bash
# First contact, as a new user meets it: from a cold target directory (the crates already
# downloaded), the main run in release, again, the test build, the bench build, the dev-profile
# build and run, and the release run once more; prints each command's wall time. Slow (about
# 25 minutes on a 2-core machine); it uses its own target directory and removes it first.
# Usage: benches/first-contact.sh [TARGET_DIR=$HOME/.cache/fcps-first-contact]
set -u
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${1:-$HOME/.cache/fcps-first-contact}"
rm -rf "$CARGO_TARGET_DIR"
runs="$(mktemp -d)"
trap 'rm -rf "$runs"' EXIT
step() {
  local s e
  s=$(date +%s%N)
  "$@" >"$CARGO_TARGET_DIR.log" 2>&1
  local rc=$?
  e=$(date +%s%N)
  printf '%8.1f s  rc=%d  %s  (%d crates compiled)\n' "$(( (e - s) / 1000000 ))e-3" "$rc" "$*" \
    "$(grep -c '^ *Compiling' "$CARGO_TARGET_DIR.log")"
}
main=(-- --world random --seed 3 --out "$runs" --quiet)
step cargo run --release --locked "${main[@]}"
step cargo run --release --locked "${main[@]}"
step cargo test --release --locked --no-run
step cargo bench --locked --no-run
step cargo build --locked
step cargo run --locked "${main[@]}"
step cargo run --locked "${main[@]}"
step cargo run --release --locked "${main[@]}"
rm -f "$CARGO_TARGET_DIR.log"
