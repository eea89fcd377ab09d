"""Rich and plain displays of the result objects: Jupyter tables with the numbers the objects
hold, and plain reprs with significant digits (no ``-0``, no small value printed as 0)."""

from __future__ import annotations

import re

import chainstiff as cs
import numpy as np


def test_buckling_analysis_html_lists_every_mode_with_its_load():
    a = cs.buckling_modes(cs.Chain.uniform(4))
    html = a._repr_html_()
    assert html.startswith("<table>") and html.count("<tr>") == 1 + len(a.modes)
    ref = cs.reference.buckling_modes(([1.0] * 4, [1.0] * 4))
    for m in ref.modes:
        assert f"<td>{m.load:.10g}</td>" in html  # the reference's loads, to 10 digits
        assert f"<td>{m.signs}</td>" in html
    assert "stable" in html and "unstable" in html


def test_curve_html_and_repr_carry_the_events():
    z4 = cs.Chain([1] * 4, [1] * 4, initial_angles=[-0.2417, 0.6821, -0.7958, 0.5170])
    c = cs.force_deflection(z4, np.linspace(0, 1.2, 121))
    html = c._repr_html_()
    assert "quasi-buckling" in html and "121 points" in html
    e = c.events[0]
    assert f"{e.dx:.6g}" in html
    text = repr(c)
    assert "quasi-buckling@" in text and "-0" not in text.replace("e-0", "")


def test_curves_repr_counts_events_by_kind_and_html_names_chains():
    L = np.ones((3, 2))
    K = np.array([[0, 1.0], [0, 2.0], [0, 3.0]])
    curves = cs.force_deflection_curves(L, K, None, np.linspace(0, 0.5, 11))
    text = repr(curves)
    assert "3 chains x 11 points" in text and "bifurcation 3" in text
    html = curves._repr_html_()
    assert html.count("<tr>") == 1 + 3
    # two links, passive base: the bifurcation load is 2k/L
    for k in (1.0, 2.0, 3.0):
        assert f"<td>{2 * k:.6g}</td>" in html


def test_plain_reprs_use_significant_digits():
    c = cs.Chain([1e-7, 2e-7], [1e-9, 3.0])
    assert "1e-07" in repr(c) and "2e-07" in repr(c)
    m = cs.buckling_modes(cs.Chain([1e-7, 1e-7], [0, 1]))
    assert re.search(r"load=2e\+07", repr(m))  # 2k/L


def test_every_chain_function_takes_a_pair_and_names_bad_arguments():
    import pytest

    pair = ([1.0] * 4, [1.0] * 4)
    assert cs.critical_force(pair) == cs.critical_force(cs.Chain(*pair))
    assert cs.buckling_modes(pair) == cs.buckling_modes(cs.Chain(*pair))
    with pytest.raises(cs.InvalidInputError, match="chain must be a chainstiff.Chain or a tuple"):
        cs.buckling_modes(np.ones(4), np.ones(4))
    with pytest.raises(cs.InvalidInputError, match=r"method must be one of .*got ndarray \(arrays go into"):
        cs.buckling_modes(cs.Chain.uniform(4), np.ones(4))
    with pytest.raises(cs.InvalidInputError, match="method must be one of 'auto', .*, got str 'qr'"):
        cs.critical_force(pair, "qr")
