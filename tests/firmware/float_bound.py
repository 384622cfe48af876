"""Print the proven |fixed − float| force bound (N) from codegen's summary.json.

``python -m tests.firmware.float_bound build/codegen/summary.json`` prints
``error_bound_N.total``: the rounding plus coefficient error that :mod:`codegen.implement.quantize`
proves for
the firmware tables, which the C golden-vector test then holds the C to. Exit 1 with a message
naming the file and key when it is missing or not a positive finite number.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m tests.firmware.float_bound SUMMARY.json", file=sys.stderr)
        return 2
    path = Path(argv[0])
    try:
        value = float(json.loads(path.read_text())["error_bound_N"]["total"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"float_bound: {path}: cannot read error_bound_N.total ({exc!r})", file=sys.stderr)
        return 1
    if not (math.isfinite(value) and value > 0):
        print(f"float_bound: {path}: error_bound_N.total must be positive, got {value}",
              file=sys.stderr)
        return 1
    print(f"{value:.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
