"""``python -m report``: the paper's evaluation reproduced and extended, in docs/results.md."""

# Before anything loads NumPy: the floating point the designs run on (codegen.numerics).
import codegen  # noqa: F401
