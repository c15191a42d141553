#!/usr/bin/env bash
# First contact, as a new user meets it: from a cold target directory (the crates already
# downloaded), the main run in release, again, the test build, the bench build, the dev-profile
# build and run, and the release run once more; prints each command's wall time. Slow (about
# 25 minutes on a 2-core machine); it uses its own target directory and removes it first.
# Usage: benches/first-contact.sh [TARGET_DIR=$HOME/.cache/fcps-first-contact]
set -u
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${1:-$HOME/.cache/fcps-first-contact}"
# It is removed first: refuse anything that is not a cargo target directory (one cargo wrote:
# CACHEDIR.TAG, or a profile's .fingerprint), so a mistyped argument cannot delete a directory
# of yours.
is_target() {
  [ -f "$1/CACHEDIR.TAG" ] || [ -d "$1/release/.fingerprint" ] || [ -d "$1/debug/.fingerprint" ]
}
if [ -e "$CARGO_TARGET_DIR" ] && ! is_target "$CARGO_TARGET_DIR"; then
  echo "$CARGO_TARGET_DIR exists and is not a cargo target directory: refusing to remove it" >&2
  exit 2
fi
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
