"""Shared fixtures of the codegen back-end tests: the paper vehicle's design, run once."""

from __future__ import annotations

import pytest

from codegen.inputs.vehicle import load_vehicle


@pytest.fixture(scope="session")
def paper_design():
    """design_all on the paper vehicle (the slow part, ~1 min), shared by every test."""
    from codegen.synthesis.design import design_all

    return design_all(load_vehicle(), lambda _msg: None)


@pytest.fixture(scope="session")
def paper_result(paper_design):
    """The whole back end on the paper vehicle, reusing the session's design."""
    from codegen.pipeline import run

    return run(progress=None, design_all=lambda _vehicle, _say: paper_design)
