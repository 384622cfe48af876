"""Design pipeline: vehicle file -> H-infinity controller -> proven fixed-point C tables."""

# First, before anything loads NumPy: the floating point every design runs on (codegen.numerics).
from codegen import numerics as _numerics

_numerics.pin()
