"""``make bench``: the speed and size figures of build/bench/results.json."""

# Before anything loads NumPy: the floating point the designs run on (codegen.numerics).
import codegen  # noqa: F401
