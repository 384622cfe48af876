"""The views of summaries written by other commands: a known layout and unknown ones."""

from __future__ import annotations

from report.tables import json_view, num, robustness_view

ROBUSTNESS = {
    "vehicle_sha256": "ab",
    "price_of_robustness": {"c1": 1.2},
    "designs": {
        "c1": {"meets_every_requirement": True, "first_failure": None,
               "worst": {"disk_margin": {"value": 0.52, "car": "ms 180 kg"},
                         "rms:tire_load_N": {"value": 0.97, "car": "ms 420 kg"}},
               "cars": [{"car": "nominal", "spectral_radius": 0.9999,
                         "rms": {"body_acc_m_s2": 0.35}, "disk_margin": 0.6}]},
        "c2": {"meets_every_requirement": False, "first_failure": "disk margin 0.4 < 0.5",
               "worst": {"disk_margin": {"value": 0.4, "car": "ms 180 kg"},
                         "rms:tire_load_N": None}},
    },
}


def test_robustness_view_shows_worst_cars_and_c1_per_car():
    text = robustness_view(ROBUSTNESS)
    assert "| c1 | yes | 0.5200 (ms 180 kg) | 0.9700 (ms 420 kg) |  |" in text
    assert "| c2 | no | 0.4000 (ms 180 kg) | – | disk margin 0.4 < 0.5 |" in text
    assert "| nominal | 0.9999 | 0.3500 | 0.6000 |" in text
    assert "`price_of_robustness`: `c1` 1.200" in text


def test_unknown_layouts_fall_back_to_the_generic_view():
    doc = {"designs": {"c1": {"other": 1}}, "passed": 3}
    assert robustness_view(doc) == json_view(doc)
    text = json_view({"kinds_passed": 3, "informational": ["a", "b"],
                      "results": [{"kind": "crc", "passed": True,
                                   "measured": {"max_abs_force_N": 12.5}}]})
    assert "- `kinds_passed`: 3" in text and "- `informational`: a, b" in text
    assert "|  | kind | passed | measured.max_abs_force_N |" in text
    assert "| 0 | crc | True | 12.50 |" in text


def test_number_format():
    assert [num(x) for x in (0.34706, 1127.08, 0.0095346, 0.0, None, float("nan"))] == \
        ["0.347", "1127", "0.00953", "0", "–", "–"]
