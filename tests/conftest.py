"""Every test process designs on the pinned floating point: codegen pins it (codegen.numerics)
before the test modules load NumPy."""

import codegen  # noqa: F401
