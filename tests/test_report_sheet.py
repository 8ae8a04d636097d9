"""report.md and report.html as a setup sheet: verdict first, the setup, the cycle time
split, the checks with their limits (the numbers of report.json), where to look.

The job is the verify tests' plane (`verify_plane`): hand-made CL data posted by the
real post-processor, verified at a coarse blade grid.
"""

from __future__ import annotations

import json
import re
from html.parser import HTMLParser

import pytest
from helpers import verification_report
from verify_plane import program, write_job, zigzag

from sculptcam.cli import main
from sculptcam.machine.spec import load_machine
from sculptcam.pipeline.post import post_options, program_info
from sculptcam.pipeline.setup import job_boxes
from sculptcam.pipeline.verify import verify_program, verify_settings
from sculptcam.postproc.process import post_process
from sculptcam.verify.reader import read_program
from sculptcam.verify.report import (
    CHECKS,
    build_report,
    html_name,
    markdown,
    motion_figures,
    program_spots,
    write_report,
)

BLADES = 5000


def posted(job, dip=None):
    """(program text, post summary) of the plane's zigzag, ``dip`` as in `zigzag`."""
    machine = load_machine(job.machine)
    box, clear = job_boxes(job)
    res = post_process(
        machine, zigzag(dip=dip), post_options(job), box, program_info(job), clearance_bbox=clear
    )
    return res.program, res.summary


def written(job, folder, dip=None):
    """Verify the plane program, write its reports as `run` does; (report.json mapping
    as read back, md text, html text, program text)."""
    text, summary = posted(job, dip)
    v = verify_program(job, text, settings=verify_settings(job, max_blades=BLADES))
    report = build_report(
        v.report,
        job_name=job.name,
        strategy="amap",
        program="program.ngc" if v.safe else None,
        motion=motion_figures(summary),
        pictures=["remaining.png"],
    )
    j, m = write_report(folder, report, json_name="report.json", md_name="report.md")
    html = (folder / "report.html").read_text(encoding="utf-8")
    return json.loads(j.read_text()), m.read_text(encoding="utf-8"), html, text


@pytest.fixture(scope="module")
def plane(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sheet")
    return write_job(folder), folder


@pytest.fixture(scope="module")
def safe(plane):
    job, folder = plane
    out = folder / "safe"
    out.mkdir()
    return (job, *written(job, out))


@pytest.fixture(scope="module")
def unsafe(plane):
    job, folder = plane
    out = folder / "unsafe"
    out.mkdir()
    return (job, *written(job, out, dip=(2, 0.05)))


class Page(HTMLParser):
    """Checks that every element closes in order; collects headings and table rows."""

    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.errors, self.order = [], [], []
        self.tables, self.cell, self.row, self.doctype = [], None, None, None
        self.h1_class = None
        self.images = []
        self._text = None

    def handle_decl(self, decl):
        self.doctype = decl

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        if tag in self.VOID:
            return
        self.stack.append(tag)
        if tag == "h1" and self.h1_class is None:
            self.h1_class = dict(attrs).get("class")
        if tag in ("h1", "h2", "p", "li"):
            self._text = []
        if tag == "table":
            self.tables.append([])
        if tag == "tr":
            self.row = []
        if tag in ("td", "th"):
            self.cell = []

    def handle_endtag(self, tag):
        if tag in self.VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:]}")
            return
        self.stack.pop()
        if tag in ("h1", "h2", "p", "li") and self._text is not None:
            self.order.append((tag, "".join(self._text).strip()))
            self._text = None
        if tag in ("td", "th"):
            self.row.append("".join(self.cell).strip())
            self.cell = None
        if tag == "tr":
            self.tables[-1].append(self.row)

    def handle_data(self, data):
        if self.cell is not None:
            self.cell.append(data)
        if self._text is not None:
            self._text.append(data)


def parse(text: str) -> Page:
    page = Page()
    page.feed(text)
    page.close()
    assert page.doctype and page.doctype.lower() == "doctype html"
    assert not page.errors and not page.stack, (page.errors, page.stack)
    return page


def md_table(md: str, heading: str) -> list:
    """Rows (lists of cells) of the first table after ``heading`` in the Markdown."""
    rest = md.split(heading + "\n", 1)[1]
    block = []
    for ln in rest.splitlines()[1:]:
        if ln.startswith("|"):
            block.append([c.strip() for c in ln.strip().strip("|").split("|")])
        elif block:
            break
    assert block
    return [r for r in block[1:] if not set("".join(r)) <= set("-:")]


def html_table(page: Page, head: list) -> list:
    table = next(t for t in page.tables if t[0] == head)
    return table[1:]


# --------------------------------------------------------------------------


def test_both_open_with_the_verdict(safe):
    _, report, md, html, _ = safe
    assert report["safe"]
    assert md.splitlines()[0].startswith("# SAFE: program.ngc")
    page = parse(html)
    assert page.order[0][0] == "h1" and page.order[0][1].startswith("SAFE")
    assert page.h1_class == "safe"
    assert page.images == ["remaining.png"]


def test_setup_names_the_tool_its_length_and_the_part_origin(safe):
    job, report, md, html, text = safe
    # the program's own statement of W, independent of the report's parsing
    origin = re.search(r"\(PART_ORIGIN X(\S+) Y(\S+) Z(\S+)\)", text).groups()
    setup = report["setup"]
    assert setup["part_origin_mm"] == pytest.approx([float(x) for x in origin])
    assert setup["part_origin_from"] == "program"
    assert setup["tool"] == job.post.tool and setup["length_offset"] == f"H{job.post.tool}"
    assert setup["tool_length_mm"] == job.tool_length
    assert setup["work_offset"] == "G54" and setup["kinematics"] == "M429"
    assert setup["stock_mm"] == report["settings"]["stock"]
    rows = {r[0]: r[1] for r in md_table(md, "## Setup")}
    assert f"X{origin[0]} Y{origin[1]} Z{origin[2]} mm" in rows["Part origin"]
    assert rows["Tool"].startswith(f"T{job.post.tool} (line {setup['tool_line']})")
    assert f"length {job.tool_length:g} mm" in rows["Tool"] and "G43 H1" in rows["Tool"]
    holder = job.cutter.holder[0]
    assert rows["Holder"].startswith(f"Ø{2 * holder.radius:g} × {holder.length:g} mm")
    assert text.splitlines()[setup["tool_line"] - 1].startswith(f"T{job.post.tool} ")
    # the HTML's setup table is the same
    page = parse(html)
    assert {r[0]: r[1] for r in html_table(page, ["Item", "Setting"])}["Part origin"] == (
        rows["Part origin"]
    )


def test_the_time_split_sums_to_the_total(safe):
    _, report, md, html, _ = safe
    rows = md_table(md, "## Cycle time")
    parts = [float(r[1]) for r in rows if not r[0].startswith("**")]
    total = float(rows[-1][1].strip("*"))
    assert len(parts) == 3
    assert abs(sum(parts) - total) <= 0.015  # three parts, each rounded to 0.01
    motion = report["motion"]
    assert total == round(motion["time_min"], 2)
    cycle = motion["cycle_min"]
    assert sum(cycle.values()) == pytest.approx(motion["time_min"], abs=1e-3)
    assert parts == [round(cycle[k], 2) for k in ("cutting", "links", "reorientation")]
    # rapids and link feeds are the non-cutting time
    assert motion["rapid_time_min"] + motion["link_time_min"] == pytest.approx(
        cycle["links"] + cycle["reorientation"], abs=1e-3
    )
    page = parse(html)
    cells = html_table(page, ["Time", "min", "share"])
    assert [float(r[1]) for r in cells] == parts + [total]


def check_rows_agree(rows, report):
    """Every measured value and limit of the checks table is report.json's."""
    checks = report["checks"]
    by_label = {label: (key, fmt) for key, label, fmt in CHECKS}
    top = {
        "scallop": report["max_scallop_mm"],
        "gouge": report["max_gouge_mm"],
        "collisions": report["collisions"],
        "axis_limits": report["axis_limit_violations"],
    }
    seen = set()
    for label, measured, limit, result in rows:
        key, fmt = by_label[label]
        seen.add(key)
        check = checks[key]
        assert result == {True: "PASS", False: "FAIL"}[check["pass"]]
        if key == "program_end":
            assert measured == f"{check['value']} at line {check['line']}"
            assert check["line"] == report["program_end"]["line"]
            continue
        assert check["value"] == top[key]
        assert measured == fmt.format(check["value"])  # the stated format
        assert float(measured) == pytest.approx(check["value"], abs=0.5e-4)
        if fmt == "{:d}":
            assert int(limit) == check["limit"] == 0
        else:
            assert float(limit.removeprefix("≤ ")) == check["limit"]
    assert seen == {key for key, _, _ in CHECKS}
    assert checks["scallop"]["limit"] == report["settings"]["scallop"]
    assert checks["gouge"]["limit"] == report["settings"]["gouge_tol"]


@pytest.mark.parametrize("case", ["safe", "unsafe"])
def test_checks_table_numbers_are_report_json_s(case, request):
    _, report, md, html, _ = request.getfixturevalue(case)
    rows = md_table(md, "## Checks")
    check_rows_agree(rows, report)
    page = parse(html)
    assert html_table(page, ["Check", "Measured", "Limit", "Result"]) == rows
    assert all(r[3] == "PASS" for r in rows) == report["safe"]


def test_an_unsafe_report_says_unsafe_first_and_names_the_worst_line(unsafe):
    _, report, md, html, text = unsafe
    assert not report["safe"] and report["checks"]["gouge"]["pass"] is False
    spot = report["worst_spots"][0]
    assert spot["check"] == "gouge" and spot["fails"]
    assert spot["line"] == report["gouge_examples"][0]["line"]
    # the line is the dipped move (the dip is 0.05 mm into the plane at Z0)
    assert re.match(r"G1 .*Z-0\.05\b", text.splitlines()[spot["line"] - 1])
    assert spot["section"].startswith("pass 2")
    head = md.split("## Setup", 1)[0]
    assert md.startswith("# UNSAFE") and "program withheld" in md.splitlines()[0]
    assert f"Worst spot: line {spot['line']} ({spot['section']}): gouge" in head
    page = parse(html)
    assert page.h1_class == "unsafe" and page.order[0][1].startswith("UNSAFE")
    before_setup = []
    for tag, words in page.order:
        if tag == "h2":
            break
        before_setup.append(words)
    assert any(f"Worst spot: line {spot['line']}" in w for w in before_setup)
    rows = md_table(md, "## Where to look")
    assert rows[0][0] == "**FAIL** gouge" and rows[0][5] == str(spot["line"])


def test_rotary_moves_name_their_lines_and_sections(plane):
    text = "\n".join(
        [
            "%",
            "(PART_ORIGIN X0 Y0 Z0)",
            "G21 G90 G94",
            "(start)",
            "G0 Z50",
            "G0 A-10 C0",
            "(link to pass 1: reorient clear of the scene)",
            "G0 A-20 C400",
            "(end: rotaries home)",
            "G0 A0 C360",
            "M2",
            "%",
        ]
    )
    machine = load_machine(plane[0].machine)
    moves = read_program(text, machine, None, origin=[0.0, 0.0, 0.0])
    got = program_spots({"parser": "own", "settings": {}}, text, moves, None)
    assert got["worst_spots"] == []
    by = {(m["what"], m["axis"]): m for m in got["rotary_moves"]}
    c = by[("largest C move", "C")]
    assert (c["turn_deg"], c["line"], c["rapid"]) == (pytest.approx(400.0), 8, True)
    assert c["section"] == "link to pass 1: reorient clear of the scene"
    a = by[("largest A move", "A")]
    assert (a["line"], a["turn_deg"], a["from_deg"]) == (
        10,
        pytest.approx(20.0),
        pytest.approx(-20.0),
    )
    end_c = by[("last rotary move", "C")]
    assert (end_c["from_deg"], end_c["to_deg"], end_c["line"]) == (
        pytest.approx(400.0),
        pytest.approx(360.0),
        10,
    )
    assert end_c["section"] == "end: rotaries home"
    assert by[("last rotary move", "A")]["turn_deg"] == pytest.approx(20.0)


def test_a_report_without_the_sheet_keys_still_renders_its_checks():
    """A report of an earlier version (no setup, checks or spots): the checks table
    comes from its own keys, and no setup is made up."""
    old = verification_report(
        job="seat",
        strategy="amap",
        program="program.ngc",
        simulated=False,
        skipped="test",
        max_scallop_mm=None,
        max_gouge_mm=None,
        collisions=None,
        program_end={"code": "M30", "line": 99, "spindle": "off", "coolant": "off"},
    )
    md = markdown(old)
    assert "## Setup" not in md
    rows = {r[0]: r for r in md_table(md, "## Checks")}
    assert rows["Gouge depth, mm"][1:] == ["—", "≤ 0.005", "NOT RUN"]
    assert rows["Program end"][1:] == ["M30 at line 99", "M2, M30 or %", "PASS"]
    times = md_table(md, "## Cycle time")
    assert [r[1] for r in times] == ["11.00", "1.50", "**12.50**"]


def test_html_name_follows_the_markdown_name():
    assert html_name("report.md") == "report.html"
    assert html_name("bad.UNSAFE.report.md") == "bad.UNSAFE.report.html"


def test_verify_command_writes_the_html_beside_the_markdown(plane, tmp_path, capsys):
    job, _ = plane
    good = tmp_path / "good.ngc"
    good.write_text(program(job, zigzag()))
    out = tmp_path / "rep"
    args = ["verify", str(job.path), "-o", str(out), "-q", "--max-blades", str(BLADES)]
    assert main([*args, "--program", str(good), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    html = (out / "good.report.html").read_text(encoding="utf-8")
    page = parse(html)
    assert page.images == ["good.remaining.png"] and (out / "good.remaining.png").is_file()
    rows = html_table(page, ["Check", "Measured", "Limit", "Result"])
    check_rows_agree(rows, report)
    # without the post's plan, the time is the program's as read back: feeds and rapids
    times = html_table(page, ["Time", "min", "share"])
    assert [float(r[1]) for r in times] == [
        round(report["controller_feed_time_min"], 2),
        round(report["controller_rapid_time_min"], 2),
        round(report["controller_time_min"], 2),
    ]


def test_the_verify_command_reuses_a_report_only_with_its_html(plane, tmp_path, capsys):
    job, _ = plane
    prog = tmp_path / "p.ngc"
    prog.write_text(program(job, zigzag()))
    out = tmp_path / "rep"
    args = ["verify", str(job.path), "-o", str(out), "--max-blades", str(BLADES), "--program"]
    assert main([*args, str(prog)]) == 0
    assert "reused" not in capsys.readouterr().err
    assert main([*args, str(prog)]) == 0
    assert "verify: reused" in capsys.readouterr().err
    (out / "p.report.html").unlink()  # a report without its html is verified again
    assert main([*args, str(prog)]) == 0
    assert "verify: reused" not in capsys.readouterr().err
    assert (out / "p.report.html").is_file()
    # the same name, now unsafe: the safe verdict's three files go
    prog.write_text(program(job, zigzag(dip=(1, 0.05))))
    assert main([*args, str(prog)]) == 3
    capsys.readouterr()
    assert not any((out / f"p.report.{ext}").exists() for ext in ("json", "md", "html"))
    assert all((out / f"p.UNSAFE.report.{ext}").is_file() for ext in ("json", "md", "html"))
