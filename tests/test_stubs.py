"""The boundary to the compiled extension is typed and checked: ``_core.pyi`` against the
module itself (``mypy.stubtest``), the ``Literal`` option aliases against the core's lists,
and results that cross as the declared result classes, never as tuples or dicts."""

from __future__ import annotations

import os
import subprocess
import sys
from typing import get_args

import chainstiff as cs
import numpy as np
from chainstiff import _core


def test_the_stubs_match_the_compiled_module():
    env = dict(os.environ, MYPYPATH="")
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "chainstiff._core"],
                       capture_output=True, text=True, env=env, cwd=os.path.dirname(__file__), timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_option_aliases_are_the_core_lists():
    assert _core.OPTIONS == {
        "method": get_args(cs.Method),
        "follow": get_args(cs.Follow),
        "on_invalid": get_args(cs.OnInvalid),
    }


def test_results_cross_as_the_declared_classes():
    chain = cs.Chain([1, 1, 1], [0, 1, 1])
    a = _core.buckling_modes(cs.Chain.uniform(4), "paper")
    assert type(a) is cs.BucklingAnalysis and all(type(m) is cs.Mode for m in a.modes)
    assert a.method == "paper" and a.eigenvalues is not None and not a.modes[0].angles.flags.writeable
    eqs = _core.equilibria(chain, 0.01)
    assert all(type(e) is cs.Equilibrium for e in eqs)
    e = eqs[0]
    assert e.axial_load == -e.fx and e.stable == (e.kind == "min")
    curve = _core.force_deflection(chain, np.linspace(0, 0.1, 5))
    assert type(curve) is cs.Curve and curve.follow == "stable"
    assert all(type(ev) is cs.Event for ev in curve.events)
    np.testing.assert_array_equal(curve.axial_load, -curve.fx)
    curves = _core.force_deflection_curves(np.ones((2, 3)), np.ones((2, 3)), None, np.linspace(0, 0.1, 5))
    assert type(curves) is cs.Curves and curves.angles.shape == (2, 5, 3)
    assert curves[0] == curve.__class__(**{f: getattr(curves[0], f) for f in curve.__dataclass_fields__})


def test_every_function_takes_a_chain_or_a_pair():
    pair = ([1.0, 2.0, 1.5], [1.0, 0.0, 2.0])
    chain = cs.Chain(*pair)
    assert cs.critical_force(pair) == cs.critical_force(chain)
    assert cs.buckling_modes(pair) == cs.buckling_modes(chain)
    assert _core.critical_force(list(pair)) == _core.critical_force(chain)
    np.testing.assert_array_equal(cs.critical_force(pair, gradient=True)[1],
                                  cs.critical_force(chain, gradient=True)[1])
    assert cs.force_deflection(pair, [0.0, 0.01]) == cs.force_deflection(chain, [0.0, 0.01])


def test_a_wrong_type_is_a_public_picklable_error():
    import pickle

    try:
        cs.critical_force(cs.Chain.uniform(3), method=1)  # type: ignore[arg-type]
    except cs.InvalidTypeError as e:
        assert isinstance(e, TypeError) and isinstance(e, cs.InvalidInputError)
        assert type(pickle.loads(pickle.dumps(e))) is cs.InvalidTypeError
        assert repr(e).startswith("InvalidTypeError(")
    else:
        raise AssertionError("method=1 was accepted")
