"""CAN hardware-in-the-loop bench: plant and road simulation against the compiled firmware."""

# Before anything loads NumPy: the floating point the designs run on (codegen.numerics).
import codegen  # noqa: F401
