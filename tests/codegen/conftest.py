"""Shared fixtures of the codegen back-end tests: the paper vehicle's design, run once."""

from __future__ import annotations

from pathlib import Path

import pytest

from codegen.inputs.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def paper_design():
    """design_all on the paper vehicle (the slow part, ~1 min), shared by every test; taken from
    the design `make regen-check` just kept in build/codegen when its key (vehicle file, codegen
    sources, library versions: codegen.synthesis.design_cache) matches."""
    from codegen.inputs.vehicle import DEFAULT_VEHICLE
    from codegen.synthesis import design_cache
    from codegen.synthesis.design import design_all

    kept = design_cache.load(REPO / "build" / "codegen", DEFAULT_VEHICLE)
    return kept if kept is not None else design_all(load_vehicle(), lambda _msg: None)


@pytest.fixture(scope="session")
def paper_result(paper_design):
    """The whole back end on the paper vehicle, reusing the session's design."""
    from codegen.pipeline import run

    return run(progress=None, design_all=lambda _vehicle, _say: paper_design)
