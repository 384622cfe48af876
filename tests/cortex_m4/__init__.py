"""Cortex-M4 cross-test: QEMU harnesses (C) and the tools that run, compare and count them."""
