"""The kept design (codegen.synthesis.design_cache): found only for the same inputs."""

from __future__ import annotations

from codegen.inputs.vehicle import DEFAULT_VEHICLE
from codegen.synthesis import design_cache


def test_kept_design_is_found_for_the_same_file_only(tmp_path):
    vehicle = tmp_path / "car.toml"
    vehicle.write_text(DEFAULT_VEHICLE.read_text())
    build = tmp_path / "build"
    assert design_cache.load(build, vehicle) is None
    design_cache.save(build, vehicle, {"a design": [1.0, 2.0]})
    assert design_cache.load(build, vehicle) == {"a design": [1.0, 2.0]}
    vehicle.write_text(DEFAULT_VEHICLE.read_text() + "\n# edited\n")
    assert design_cache.load(build, vehicle) is None          # another file: another key
    design_cache.save(build, vehicle, "second")
    assert [p.name for p in (build / design_cache.FOLDER).iterdir()] == \
        [design_cache.path(build, vehicle).name]               # the old key is gone


def test_key_covers_the_codegen_sources(monkeypatch, tmp_path):
    before = design_cache.key(DEFAULT_VEHICLE)
    source = tmp_path / "codegen"
    (source / "synthesis").mkdir(parents=True)
    (source / "synthesis" / "hinf.py").write_text("x = 1\n")
    monkeypatch.setattr(design_cache, "CODEGEN", source)
    one = design_cache.key(DEFAULT_VEHICLE)
    (source / "synthesis" / "hinf.py").write_text("x = 2\n")
    assert len({before, one, design_cache.key(DEFAULT_VEHICLE)}) == 3
