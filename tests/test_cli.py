"""The command line: outputs carry the right numbers, errors are one line and exit non-zero."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import chainstiff as cs
import numpy as np
import pytest
from chainstiff.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_critical_prints_the_critical_force(capsys):
    code, out, _ = run(capsys, "critical", "--lengths", "1,1,1,1", "--stiffness", "1,1,1,1")
    assert code == 0
    value = float(out.split(":")[1])
    assert value == pytest.approx(cs.critical_force(cs.Chain.uniform(4)), rel=1e-9)
    assert value == pytest.approx(0.9240, abs=1e-4)


def test_critical_json_three_link_is_k_over_l(capsys):
    code, out, _ = run(capsys, "critical", "--lengths", "2,2,2", "--stiffness", "0,3,3", "--json")
    assert code == 0
    assert json.loads(out)["critical_force"] == pytest.approx(3 / 2, rel=1e-10)


def test_modes_json_has_the_paper_table(capsys):
    code, out, _ = run(capsys, "modes", "--lengths", "1,1,1,1", "--stiffness", "1", "--method",
                       "paper", "--json")
    assert code == 0
    data = json.loads(out)
    loads = [m["load"] for m in data["modes"]]
    assert loads == pytest.approx([0.9240, 2.3057, 3.5199], abs=5e-4)  # paper rounds 3.5203
    assert [m["label"] for m in data["modes"]] == ["U", "ZU", "Z"]
    assert [m["stable"] for m in data["modes"]] == [True, False, False]
    assert len(data["eigenvalues"]) == 5


def test_modes_table_lists_each_mode(capsys):
    code, out, _ = run(capsys, "modes", "--lengths", "1,1,1", "--stiffness", "0,1,1")
    assert code == 0
    assert "unstable" in out and " stable" in out
    assert out.count("\n") >= 3


def test_bad_input_is_one_line_and_nonzero(capsys):
    code, out, err = run(capsys, "critical", "--lengths", "1,-1", "--stiffness", "1,1")
    assert code != 0
    assert out == ""
    assert err.count("\n") == 1 and "lengths[1]" in err
    code, _, err = run(capsys, "critical", "--lengths", "1,x", "--stiffness", "1,1")
    assert code != 0 and "--lengths" in err and err.count("\n") == 1


def test_curve_csv_and_json(tmp_path, capsys):
    args = ["curve", "--lengths", "1,1", "--stiffness", "0,1", "--initial-angles",
            f"{np.pi / 6},{-np.pi / 3}", "--dx-max", "0.5", "--points", "11"]
    code, out, _ = run(capsys, *args)
    assert code == 0
    rows = list(csv.DictReader(out.splitlines()))
    assert len(rows) == 11
    c = cs.force_deflection(cs.Chain([1, 1], [0, 1], [np.pi / 6, -np.pi / 3]), np.linspace(0, 0.5, 11))
    assert [float(r["axial_load"]) for r in rows] == pytest.approx(list(c.axial_load), rel=1e-9, abs=1e-12)
    path = tmp_path / "c.json"
    code, _, _ = run(capsys, *args, "--format", "json", "--out", str(path))
    assert code == 0
    data = json.loads(path.read_text())
    assert len(data["points"]) == 11 and data["events"] == []


def test_sweep_reports_bad_rows_and_computes_the_rest(tmp_path, capsys):
    designs = tmp_path / "designs.csv"
    designs.write_text("L1,L2,L3,k1,k2,k3\n1,1,1,0,1,1\n1,-1,1,1,1,1\n2,2,,0,4,\n1,1,1,1,1,x\n")
    out = tmp_path / "out.csv"
    code, _, err = run(capsys, "sweep", str(designs), "--out", str(out), "--no-progress")
    assert code == 1  # some rows failed
    rows = list(csv.DictReader(out.read_text().splitlines()))
    assert len(rows) == 4
    assert float(rows[0]["critical_force"]) == pytest.approx(1.0, rel=1e-10)
    assert rows[0]["label"] == "U"
    assert "lengths[1]" in rows[1]["error"]
    assert float(rows[2]["critical_force"]) == pytest.approx(2 * 4 / 2, rel=1e-10)  # 2k/L
    assert rows[3]["error"]
    assert f"{designs}:3:" in err and f"{designs}:5:" in err
    assert "2 bad rows" in err


def test_help_has_an_example_for_every_command():
    for command in ["critical", "modes", "curve", "sweep", "demo"]:
        res = subprocess.run([sys.executable, "-m", "chainstiff", command, "--help"],
                             capture_output=True, text=True, check=False)
        assert res.returncode == 0
        assert "example:" in res.stdout and f"chainstiff {command}" in res.stdout


def test_an_output_file_in_a_missing_folder_is_one_line(tmp_path, capsys):
    missing = tmp_path / "no" / "such" / "folder"
    for extra in (["--out", str(missing / "c.csv")], ["--plot", str(missing / "c.png")]):
        rc = main(["curve", "--lengths", "1,1", "--stiffness", "0,1", "--dx-max", "0.2",
                   "--points", "5", *extra])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("error:") == 1 and "Traceback" not in err
