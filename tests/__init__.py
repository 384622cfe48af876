"""Test suites. A package, so that suites import their helpers as ``tests.<suite>.<module>``."""
