#!/usr/bin/env python3
"""The test build reuses every dependency the release build compiled.

Cargo compiles a package once per set of features. When the dev-dependencies (criterion,
proptest) turn on a feature of a package the binary also uses, `cargo test` recompiles that
package and everything above it, after `cargo build` had just built them. This compares, for
every package of the normal graph, its features without and with the dev-dependencies, for the
default build and for `--no-default-features`, and fails naming each package whose features
differ; and it fails if the bench profile sets anything the release profile does not. Run from the repository's root: `python3 tests/features-unified.py` (needs only cargo;
works offline once the crates are downloaded).
"""

import re
import subprocess
import sys

LINE = re.compile(r"^(\S+ v\S+)(?: \([^)]*\))?(?: \(\*\))? \[(.*)\]$")


def features(edges, extra):
    out = subprocess.run(
        ["cargo", "tree", "--locked", "-e", edges, "-f", "{p} [{f}]", "--prefix", "none", *extra],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    found = {}
    for line in out.splitlines():
        m = LINE.match(line.strip())
        if m:
            found.setdefault(m.group(1), set()).add(m.group(2))
    return found


def bench_profile_problems():
    """`cargo bench` reuses the release build only if the bench profile sets nothing the release
    profile does not (it inherits the rest)."""
    import tomllib

    with open("Cargo.toml", "rb") as f:
        profiles = tomllib.load(f).get("profile", {})
    release, bench = profiles.get("release", {}), profiles.get("bench", {})
    return [
        f"[profile.bench] {k} = {v!r} where [profile.release] has {release.get(k)!r}"
        for k, v in bench.items()
        if release.get(k) != v
    ]


def main():
    bad = bench_profile_problems()
    for extra in ([], ["--no-default-features"]):
        normal = features("normal,build", extra)
        with_dev = features("normal,build,dev", extra)
        for package, sets in sorted(normal.items()):
            if with_dev.get(package) != sets:
                bad.append(
                    f"{package} {' '.join(extra) or '(default features)'}: "
                    f"{sorted(sets)} in the build, {sorted(with_dev.get(package, []))} in the tests"
                )
        print(f"{len(normal)} packages compared{' with ' + ' '.join(extra) if extra else ''}")
    if bad:
        print("the test build recompiles these dependencies with other features:", file=sys.stderr)
        for b in bad:
            print("  " + b, file=sys.stderr)
        print(
            "pin the missing features in Cargo.toml's [dependencies] (see the comment there)",
            file=sys.stderr,
        )
        return 1
    print("the test build reuses every dependency of the release build")
    return 0


if __name__ == "__main__":
    sys.exit(main())
