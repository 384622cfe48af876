# make fragment for the bench's simulation side (plant, roads, sensors, runs; docs/bench.md).
# Included by the top-level Makefile after hil/hil.mk.

.PHONY: bench-sim

# The bench's per-period work (plant, sensors, float reference) against the sample period.
bench-sim: $(VENV_STAMP) design-json
	$(PY) -m bench.sim --vehicle $(VEHICLE) --out $(BUILD)/bench/hil-sim.json
