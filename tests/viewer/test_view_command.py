"""``modelgen view`` and ``modelgen.view``: the page is self-contained (nothing fetched: no
``src`` or ``href`` to the network, plotly inline) and carries the scene's counts; bad options,
a missing plotly and a user's file are refused in one line; the views reproduce and simulate
write beside their CSVs share one plotly.min.js."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_error

import modelgen
from modelgen.cli import main
from modelgen.cli.view import write_run_views
from modelgen.model import catalogue

ADAM = catalogue.ARMS_DIR / "adam.yaml"


def _summary(page: str) -> dict:
    found = re.search(r'<script type="application/json" id="modelgen-scene">(.*?)</script>',
                      page, flags=re.S)
    assert found is not None
    return json.loads(found.group(1))


def _fetches(page: str) -> list[str]:
    """Every ``src=``/``href=`` of a script, link or image that names another resource."""
    return re.findall(r'<(?:script|link|img)[^>]*(?:src|href)="([^"]+)"', page)


@pytest.mark.slow
def test_the_page_is_self_contained_and_counts_the_arm(tmp_path: Path, capsys) -> None:
    out = tmp_path / "adam.html"
    assert main(["view", str(ADAM), "-o", str(out), "--posture", "theta2=40"]) == 0
    printed = capsys.readouterr().out
    assert "theta2 40.00" in printed and "static deflection under gravity x" in printed
    page = out.read_text()
    assert _fetches(page) == [] and "Plotly.newPlot" in page and "plotly.js v" in page
    summary = _summary(page)
    assert summary["links"] == 3 and summary["elastic_links"] == 2
    assert summary["joints"] == 7 and summary["wall"] is True and summary["beam_nodes"] == 0
    before = out.read_bytes()
    assert main(["view", str(ADAM), "-o", str(out), "--posture", "theta2=40"]) == 0
    assert out.read_bytes() == before  # the same page again: nothing depends on the run


def test_bad_options_are_refused_in_one_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "v.html"
    for argv, fragment in (
            (["--modes", "13"], "--modes: expected an integer from 0 to 12"),
            (["--contact", "1e4"], "--contact: the modes against the wall; give --modes"),
            (["--posture", "theta2=30", "--run", str(tmp_path / "r.csv")], "--posture: not "),
            (["--posture", "theta9=30"], "--posture: expected NAME=DEGREES")):
        assert fragment in cli_error(capsys, "view", ADAM, "-o", out, *argv)
    user = tmp_path / "mine.html"
    user.write_text("mine")
    assert "refusing to overwrite" in cli_error(capsys, "view", ADAM, "-o", user)
    assert user.read_text() == "mine"
    wrong = tmp_path / "v.png"
    assert ".html" in cli_error(capsys, "view", ADAM, "-o", wrong)


def test_without_plotly_the_command_says_how_to_install_it(tmp_path: Path, capsys,
                                                           monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "plotly", None)
    line = cli_error(capsys, "view", ADAM, "-o", tmp_path / "v.html")
    assert "pip install 'modelgen[view]'" in line
    assert not (tmp_path / "v.html").exists()


def test_view_from_python_shows_inline(tmp_path: Path) -> None:
    page = modelgen.view(modelgen.derive(modelgen.load_arm(ADAM)))
    assert isinstance(page, str) and page.startswith("<!doctype html>")
    frame = page._repr_html_()
    assert frame.startswith("<iframe srcdoc=") and "&lt;html&gt;" in frame and "<html>" not in frame


@pytest.mark.slow
def test_run_views_share_one_plotly(tmp_path: Path, capsys, monkeypatch) -> None:
    """Two run CSVs: two pages that load ``plotly.min.js`` from beside them (written once,
    the package's own), the desired position of an experiment of that name; without plotly
    only a note."""
    model = modelgen.derive(modelgen.load_arm(ADAM))
    header = ["t [s]", "f_n [N]", "x [m]", "y [m]", "z [m]",
              *[f"{n} [m]" for n in model.deflection_names],
              *[f"{n} [rad]" for n in model.joint_names]]
    q = np.array([0.0, np.radians(30), np.radians(-30), 0.0, 0.0, 0.0, 0.0])
    p = model.end_effector_position(q)
    for name in ("z", "mine"):
        rows = [",".join(header)] + [",".join(f"{v:.10g}" for v in [0.01 * k, 1.0, *p,
                                                                  *q[3:], *q[:3]])
                                     for k in range(5)]
        (tmp_path / f"{name}.csv").write_text("\n".join(rows) + "\n")
    written = write_run_views(model, tmp_path, ["z", "mine"], experiments=None, force=False)
    assert sorted(w.name for w in written) == ["mine.html", "plotly.min.js", "z.html"]
    from plotly.offline import get_plotlyjs

    assert (tmp_path / "plotly.min.js").read_text() == get_plotlyjs()
    for name in ("z", "mine"):
        page = (tmp_path / f"{name}.html").read_text()
        assert _fetches(page) == ["plotly.min.js"]
        assert _summary(page)["frames"] == [5]
    capsys.readouterr()
    monkeypatch.setitem(sys.modules, "plotly", None)
    assert write_run_views(model, tmp_path, ["z"], experiments=None, force=False) == []
    assert "pip install 'modelgen[view]'" in capsys.readouterr().out
