"""The pinned floating point (codegen.numerics): in effect in every process of ours, and a
process on other numerics is told so, naming the variable, before it compares any output."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from codegen import numerics

REPO = Path(__file__).resolve().parents[2]
pinnable = pytest.mark.skipif(not numerics.pinnable(),
                              reason="this CPU cannot run the pinned kernels")


def run(code: list[str], **env: str) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if k not in numerics.PINS}
    return subprocess.run([sys.executable, *code], cwd=REPO, capture_output=True, text=True,
                          env=clean | {"PYTHONPATH": str(REPO)} | env, timeout=120)


@pinnable
def test_this_process_runs_the_pinned_numerics():
    assert numerics.state() == numerics.pinned()
    numerics.require()


@pinnable
def test_importing_codegen_first_pins_a_bare_process():
    done = run(["-c", "import codegen.numerics as n; n.require(); print(n.state())"])
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == numerics.pinned()


@pinnable
def test_numpy_loaded_first_is_refused_with_the_fix():
    done = run(["-c", "import numpy; import codegen.numerics as n; n.require()"])
    assert done.returncode != 0
    assert "NumPy was loaded before codegen could pin it" in done.stderr
    assert "OPENBLAS_CORETYPE='Haswell'" in done.stderr


@pinnable
def test_check_under_another_blas_kernel_exits_2_naming_it(tmp_path):
    out = tmp_path / "generated"
    done = run(["-m", "codegen", "--check", "--quiet", "--out", str(out),
                "--build-dir", str(tmp_path / "build")], OPENBLAS_CORETYPE="Sandybridge")
    assert done.returncode == 2, done.stderr
    assert "OPENBLAS_CORETYPE='Sandybridge' (pinned 'Haswell')" in done.stderr
    assert not out.exists() and not (tmp_path / "build").exists()


def test_the_design_and_its_banner_name_the_numerics(paper_result):
    from codegen.output import emit
    assert paper_result.numerics == numerics.state()
    assert f" * numerics {numerics.state()}\n" in emit.banner(paper_result)
