"""verify.report: report.json rounding and keys, report.md content and the Table-1 comparison."""

from __future__ import annotations

import json

import pytest
from helpers import verification_report as base

from sculptcam.verify.report import build_report, comparison_table, markdown, write_report


def test_build_report_rounds_and_adds_the_run_context():
    rep = build_report(
        base(),
        job_name="seat",
        strategy="amap",
        program="program.ngc",
        path_metrics={"passes": 30, "path_length_mm": 5000.123456789},
        stage_times={"amap": 31.23456},
        inputs_key="abc",
        pictures=["remaining.png"],
    )
    assert rep["max_scallop_mm"] == 0.081235
    assert rep["path_metrics"]["path_length_mm"] == 5000.123457
    assert rep["stage_times_s"] == {"amap": 31.235}
    assert rep["job"] == "seat" and rep["program"] == "program.ngc"
    assert rep["pictures"] == ["remaining.png"] and rep["inputs_key"] == "abc"
    json.dumps(rep)  # JSON-ready


def test_markdown_states_the_verdict_numbers_and_where():
    ok = build_report(base(), job_name="seat", strategy="amap", program="program.ngc")
    text = markdown(ok)
    assert "**Verdict: SAFE**" in text
    assert "Max scallop: 0.0812 mm (tolerance h = 0.1 mm)" in text
    assert "Largest A change per mm of cutting: 0.500 °/mm (line 12)" in text
    bad = build_report(
        base(
            safe=False,
            problems=["gouge 0.0500 mm > 0.005 mm at [5.0, 3.0, 0.0] (line 40)"],
            max_gouge_mm=0.05,
            gouge_points=3,
            gouge_examples=[
                {"point": [5.0, 3.0, 0.0], "uv": [0.5, 0.5], "depth_mm": 0.05, "line": 40}
            ],
        ),
        job_name="seat",
        strategy="amap",
        program=None,
    )
    text = markdown(bad)
    assert "UNSAFE — program withheld" in text
    assert "- gouge 0.0500 mm > 0.005 mm at [5.0, 3.0, 0.0] (line 40)" in text
    assert "0.0500 mm at [5.0, 3.0, 0.0] (uv [0.5, 0.5]), cut by line 40" in text
    kept = markdown({**bad, "program": "program.UNSAFE.ngc"})
    assert "written only as program.UNSAFE.ngc" in kept


def test_table_1_compares_strategies_with_ratios(tmp_path):
    a = build_report(
        base(machining_time_min=10.0),
        job_name="seat",
        strategy="amap",
        program="program.ngc",
        path_metrics={"passes": 20, "path_length_mm": 4000.0, "avg_pcr_per_mm": 0.002},
    )
    b = build_report(
        base(machining_time_min=12.5),
        job_name="seat",
        strategy="isoplanar",
        program="program.isoplanar.ngc",
        path_metrics={"passes": 25, "path_length_mm": 5000.0, "avg_pcr_per_mm": 0.004},
    )
    table = comparison_table({"amap": a, "isoplanar": b})
    rows = {line.split("|")[1].strip(): line for line in table.splitlines()[2:]}
    assert rows["Passes"].split("|")[2:5] == [" 20 ", " 25 ", " 0.800 "]
    assert rows["Path length (mm)"].split("|")[4].strip() == "0.800"
    assert rows["Average PCR (1/mm)"].split("|")[4].strip() == "0.500"
    assert rows["Machining time (min)"].split("|")[4].strip() == "0.800"
    # a missing value shows as a dash, never a made-up number
    assert rows["Link length (mm)"].split("|")[2].strip() == "—"
    j, m = write_report(tmp_path, b, json_name="r.json", md_name="r.md", others={"amap": a})
    text = m.read_text()
    assert "## Table 1: strategies compared" in text
    assert text.index("| | amap | isoplanar | ratio |") > 0
    assert json.loads(j.read_text()) == b


@pytest.mark.parametrize("value", [0.1 + 0.2, -0.0])
def test_rounding_gives_no_negative_zero(value):
    rep = build_report(base(max_gouge_mm=value), job_name="j", strategy=None, program=None)
    assert str(rep["max_gouge_mm"]) in ("0.3", "0.0")
