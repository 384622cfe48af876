# make fragment included by the top-level Makefile (the report, docs/results.md)
# `make report` computes docs/results.md, docs/results/*.png and README.md's results table;
# `make report-check` only compares the banner hash of their inputs (report/provenance.py), so it
# is cheap enough for `make test` and needs no build/.

.PHONY: report report-check test-report

# firmware: the headline runs over CAN are re-made (one VM) when build/hil/ has none of this design
report: $(VENV_STAMP) design-json firmware
	$(PY) -m report --vehicle $(VEHICLE) --design $(DESIGN_JSON)

report-check: $(VENV_STAMP)
	$(PY) -m report --check --vehicle $(VEHICLE)

test-report: $(VENV_STAMP) design-json
	$(PY) -m pytest -q tests/report
