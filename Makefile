# Active-suspension tool chain: codegen (Python) -> firmware (C) -> HIL bench (Python over CAN).
# `make demo` and `make test` are the two commands a fresh machine needs (README.md).

SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV    := .venv
PY      := $(CURDIR)/$(VENV)/bin/python
export PYTHONPATH := $(CURDIR)
# Small dense problems: BLAS threads only contend with each other on two cores (docs/design.md).
export OPENBLAS_NUM_THREADS := 1
# pytest workers of the in-process suites that design cars (test-codegen, test-hil's host part).
PYTEST_JOBS ?= 2
PYTEST_XDIST = $(if $(filter-out 0,$(PYTEST_JOBS)),-n $(PYTEST_JOBS))
BUILD   := $(CURDIR)/build
VEHICLE ?= codegen/vehicles/paper.toml
VENV_STAMP := $(VENV)/.installed

.PHONY: help system-deps venv demo demo-run test test-layout lint clean
# Keep intermediate objects: the pattern-rule chains would otherwise delete them after each build.
.SECONDARY:

help:
	@echo "make demo        regenerate, build, run the bench scenarios and print the comparison"
	@echo "make test        everything CI runs"
	@echo "make regen       write firmware/generated/ from VEHICLE=$(VEHICLE)"
	@echo "make regen-check fail when firmware/generated/ is stale"
	@echo "make firmware    build/firmware/suspension-ecu (Linux SocketCAN)"
	@echo "make cross       build/cortex-m4/suspension-ecu.elf"
	@echo "make cross-test  the control core on an emulated Cortex-M4 against the host build"
	@echo "make hil SCENARIO=name [VEHICLE=file]   one bench run over CAN"
	@echo "make bench       speed and size figures into build/bench/results.json"
	@echo "make report      docs/results.md, its figures and README's results table"
	@echo "make report-check fail when docs/results.md or README's results table is stale"
	@echo "make robust      every car of the uncertainty box (in-process, firmware over CAN on a subset)"
	@echo "make faults      the fault-injection matrix against the ECU on the bus"
	@echo "make fuzz        libFuzzer on the ECU's frame input (>= 10 million executions)"

# Debian packages (compilers, QEMU, a kernel with vcan, can-utils): installed when missing.
system-deps:
	@.ci/system-deps

venv: $(VENV_STAMP)
$(VENV_STAMP): requirements.txt | system-deps
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -r requirements.txt
	touch $@

include codegen/codegen.mk
include firmware/firmware.mk
include hil/hil.mk
include hil/sim.mk
include bench/bench.mk
include tests/fuzz/fuzz.mk
include report/report.mk

# `make demo` and each part of `make test` record their wall time and commit in
# build/bench/times/<target>.json (bench/timed.py); `make bench` merges them, re-running nothing.
TIMED      = $(PY) -m bench.timed --dir $(BUILD)/bench/times --name
TEST_PARTS := lint test-layout regen-check report-check test-codegen test-firmware fuzz-smoke \
              cross-test test-hil test-report

# The main job: design and emit, build the ECU, then race passive, C1 (firmware over CAN) and C2.
# regen writes design.json too; naming design-json here as well made make, which does not know
# that, design a second time on a fresh build (it had seen design.json missing).
demo: system-deps $(VENV_STAMP)
	@$(TIMED) demo -- $(MAKE) --no-print-directory demo-run
demo-run: regen firmware
	$(PY) -m hil demo --bus auto

lint: $(VENV_STAMP) lint-c
	$(VENV)/bin/ruff check codegen hil bench report tests

test: system-deps $(VENV_STAMP)
	@$(TIMED) test -- $(MAKE) --no-print-directory $(TEST_PARTS:%=timed-%)
	@echo "make test: all suites passed"

# One part of `make test` in its own make, timed.
timed-%: $(VENV_STAMP)
	@$(TIMED) $* -- $(MAKE) --no-print-directory $*

# Package layout (no import cycle, stages in data-flow order) and the bench merge: milliseconds.
test-layout: $(VENV_STAMP)
	$(PY) -m pytest -q tests/test_imports.py tests/bench

clean:
	rm -rf build
