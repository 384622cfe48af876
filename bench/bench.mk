# make fragment included by the top-level Makefile: the benchmarks (bench/ package, docs/bench.md).
# Each part writes build/bench/<part>.json with its own target (bench-codegen in codegen.mk,
# bench-firmware in firmware.mk, bench-cross in cortex-m4.mk, bench-hil in hil.mk, bench-sim in
# sim.mk, bench-design here); `python -m bench merge` makes results.json their union, by part.

BENCH_DIR   := $(BUILD)/bench
BENCH_PARTS := design codegen firmware cortex-m4 hil hil-sim

.PHONY: bench bench-design

bench: $(VENV_STAMP) bench-design bench-codegen bench-firmware bench-cross bench-hil bench-sim
	$(PY) -m bench merge --dir $(BENCH_DIR) --require $(BENCH_PARTS)

bench-design: $(VENV_STAMP)
	$(PY) -m bench.design --vehicle $(VEHICLE) --out $(BENCH_DIR)/design.json
