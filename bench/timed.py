"""``python -m bench.timed --name TARGET [--dir build/bench/times] -- CMD ...``: run CMD, record its
wall time.

Writes ``DIR/TARGET.json`` = ``{"target", "seconds", "exit_code", "commit", "dirty"}`` after CMD
ends (also when it fails: ``exit_code`` says so) and exits with CMD's exit code. ``commit`` is
``git rev-parse HEAD`` of the working tree (None outside a repository) and ``dirty`` whether the
tree had changes then, so ``python -m bench merge`` can tell a time of this commit from a stale one.
The Makefile wraps ``make demo`` and every part of ``make test`` in it; nothing here re-runs them.
Under ``make -n`` (which still runs recipe lines naming ``$(MAKE)``) nothing is recorded.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from codegen.files import write_json

REPO = Path(__file__).resolve().parent.parent
DEFAULT_DIR = REPO / "build" / "bench" / "times"
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def git_state(repo: Path = REPO) -> tuple[str | None, bool]:
    """(HEAD commit, working tree has changes) of ``repo``; (None, False) without git."""
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(repo), "status", "--porcelain",
                                 "--untracked-files=no"], capture_output=True, text=True,
                                check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None, False
    return head, bool(status.strip())


def dry_run(makeflags: str) -> bool:
    """``make -n`` (its flags' first word, without a dash, holds ``n``): run, record nothing."""
    first = makeflags.split()[0] if makeflags.split() else ""
    return not first.startswith("-") and "n" in first


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        print("python -m bench.timed: error: the command goes after `--`", file=sys.stderr)
        return 2
    split = argv.index("--")
    p = argparse.ArgumentParser(prog="python -m bench.timed", description=__doc__.split("\n")[0])
    p.add_argument("--name", required=True, help="target name: the file is DIR/NAME.json")
    p.add_argument("--dir", type=Path, default=DEFAULT_DIR, help="default build/bench/times")
    args = p.parse_args(argv[:split])
    command = argv[split + 1:]
    if not NAME.match(args.name):
        p.error(f"--name: letters, digits, '.', '_', '-' only, got {args.name!r}")
    if not command:
        p.error("no command after `--`")
    commit, dirty = git_state()
    start = time.monotonic()
    try:
        code = subprocess.call(command)
    except OSError as exc:
        print(f"python -m bench.timed: error: {command[0]}: {exc}", file=sys.stderr)
        return 127
    seconds = time.monotonic() - start
    code = 128 - code if code < 0 else code      # killed by signal n: the shell's 128 + n
    if dry_run(os.environ.get("MAKEFLAGS", "")):
        return code
    write_json(args.dir / f"{args.name}.json",
               {"target": args.name, "seconds": round(seconds, 3), "exit_code": code,
                "commit": commit, "dirty": dirty})
    return code


if __name__ == "__main__":
    sys.exit(main())
