#!/usr/bin/env python3
"""Fetch real robot files (the Franka Panda and the UR5 of example-robot-data) for the
`panda_reach` and `ur5_reach` scenarios, or with `--all` every robot of the package (the
every-robot-file test, tests/robot_files.rs, loads them all).

    python3 robots/tools/fetch_example_robot_data.py [--all] [--cache DIR]

Downloads the `example-robot-data` wheel from PyPI with pip (once: it is kept in the cache,
default `~/.cache/pathint`), checks its SHA-256 and unpacks the robots' URDF, SRDF and mesh
files into `robots/example-robot-data/robots/` (git-ignored). Standard library and pip only.
Running it again with the files in place does nothing.
"""

import argparse
import hashlib
import os
import subprocess
import sys
import zipfile
from pathlib import Path

VERSION = "6.0.0"
WHEEL = f"example_robot_data-{VERSION}-0-py3-none-any.whl"
SHA256 = "424092a8093411ac2cd4ccc0572382bfc6b5eb4833aa984ef5e671dd67cd0a6e"
# The package is `example-robot-data` and its URDFs name meshes as
# `package://example-robot-data/robots/...`: the unpacked tree keeps that layout, so that the
# upward package search from the URDF finds it.
PACKAGE = "cmeel.prefix/share/example-robot-data/"
PREFIX = PACKAGE + "robots/"
ROBOTS = ["panda_description", "ur_description"]
HERE = Path(__file__).resolve().parent.parent
OUT = HERE / "example-robot-data"
STAMP = OUT / ".version"


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def main():
    default_cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "pathint"
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", type=Path, default=default_cache, help="where the wheel is kept")
    ap.add_argument("--all", action="store_true",
                    help="unpack every robot folder of the package, not only the Panda and the UR")
    args = ap.parse_args()

    # The stamp reads "VERSION" for the scenarios' robots, "VERSION all" for every robot.
    want = VERSION + (" all" if args.all else "")
    have = STAMP.read_text().strip() if STAMP.is_file() else ""
    if have == want or have == VERSION + " all":
        print(f"{OUT} already holds example-robot-data {have}")
        return 0
    args.cache.mkdir(parents=True, exist_ok=True)
    wheel = args.cache / WHEEL
    if not wheel.is_file() or sha256(wheel) != SHA256:
        print(f"downloading example-robot-data {VERSION} (131 MB) into {args.cache}", flush=True)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
             "--no-deps", "--only-binary=:all:", f"example-robot-data=={VERSION}",
             "--dest", str(args.cache)],
            check=True,
        )
    digest = sha256(wheel)
    if digest != SHA256:
        print(f"error: {wheel} has SHA-256 {digest}, expected {SHA256}", file=sys.stderr)
        return 1
    with zipfile.ZipFile(wheel) as z:
        names = [n for n in z.namelist()
                 if n.startswith(PREFIX) and not n.endswith("/")
                 and (args.all or any(n.startswith(PREFIX + r + "/") for r in ROBOTS))]
        for n in names:
            target = OUT / n[len(PACKAGE):]
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(z.read(n))
    STAMP.write_text(want + "\n")
    what = "every robot" if args.all else ", ".join(ROBOTS)
    print(f"unpacked {len(names)} files of {what} into {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
