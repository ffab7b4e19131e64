"""C compilation of casadi functions, cached by code hash; the thesis-method cost evaluator."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from armcap.configs import CostWeights, IocConfig
from armcap.ioc import COST_TERMS, TcpTarget, arm_model_functions, prepare_ocp


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no cc")
def test_compiled_function_is_equal_and_cached(tmp_path: Path) -> None:
    from armcap.ioc._compiled import compiled

    x = ca.SX.sym("x", 3)
    f = ca.Function("tiny_test_fn", [x], [ca.sin(x) * ca.dot(x, x), ca.jacobian(ca.exp(x), x)])
    c = compiled(f, tmp_path)
    libs = list(tmp_path.glob("tiny_test_fn_*.so"))
    assert len(libs) == 1
    value = np.array([0.3, -1.2, 2.0])
    for got, expected in zip(c(value), f(value), strict=True):
        np.testing.assert_allclose(np.array(got), np.array(expected), rtol=1e-14)
    mtime = libs[0].stat().st_mtime_ns
    compiled(f, tmp_path)  # same code: loads the cached library
    assert libs[0].stat().st_mtime_ns == mtime and len(list(tmp_path.glob("*.so"))) == 1
    g = ca.Function("tiny_test_fn", [x], [ca.cos(x), ca.jacobian(x, x)])
    compiled(g, tmp_path)  # other code under the same name: a second library
    assert len(list(tmp_path.glob("*.so"))) == 2


def test_compile_levels_are_cached_apart_and_a_broken_compiler_falls_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from armcap.ioc import _compiled

    x = ca.SX.sym("x", 2)
    f = ca.Function("tiny_level_fn", [x], [ca.sin(x)])
    if shutil.which("gcc") or shutil.which("cc"):
        _compiled.compiled(f, tmp_path, level=0)
        _compiled.compiled(f, tmp_path, level=1)
        assert sorted(p.name[-6:] for p in tmp_path.glob("*.so")) == ["_O0.so", "_O1.so"]
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setattr(_compiled, "_warned", set())
    g = ca.Function("tiny_level_fn", [x], [ca.cos(x)])  # not cached: needs the compiler
    with caplog.at_level("WARNING", logger=_compiled.__name__):
        first = _compiled.compiled(g, tmp_path / "other")
        second = _compiled.compiled(g, tmp_path / "other")
    assert first is g and second is g  # the virtual machine's function, still usable
    assert float(first(0.0)[0]) == 1.0
    warnings = [r for r in caplog.records if "no-such-compiler" in r.getMessage()]
    assert len(warnings) == 1 and "virtual machine" in warnings[0].getMessage()
    assert not list((tmp_path / "other").glob("*.tmp"))  # no partial library left behind


def test_the_config_rejects_an_unknown_compile_level() -> None:
    with pytest.raises(ValueError, match="casadi_compile_level"):
        IocConfig(casadi_compile_level=7)


def test_dense_cost_of_an_ocp_solution_matches_its_quadrature() -> None:
    from armcap.ioc._thesis_method import dense_cost, ocp_trajectory

    cfg = IocConfig(model="yumi", n_knots=8)
    ocp = prepare_ocp(arm_model_functions(cfg), config=cfg)
    down = np.diag([1.0, -1.0, -1.0])
    r = ocp.solve(
        TcpTarget(np.array([0.35, -0.2, 0.25]), down), TcpTarget(np.array([0.3, -0.45, 0.35]), down)
    )
    assert r.converged
    weights = {n: getattr(CostWeights(), n) for n in COST_TERMS}
    dense = dense_cost(ocp.functions, ocp_trajectory(r), r.duration_s, weights, breaks=7)
    quadrature = sum(weights[n] * r.terms[n] for n in COST_TERMS)
    # 2-point Gauss-Legendre per interval against 30 points: close, not equal
    assert dense == pytest.approx(quadrature, rel=5e-3)
    assert dense != quadrature
    q, qd, _ = ocp_trajectory(r)(np.array([0.0, r.duration_s]))
    np.testing.assert_allclose(q, r.q_rad[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-6)  # end: integrated to the defect tolerance


def test_an_unloadable_cached_library_falls_back_to_the_virtual_machine(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from armcap.ioc import _compiled

    x = ca.SX.sym("x", 2)
    f = ca.Function("tiny_broken_fn", [x], [ca.exp(x)])
    gen = ca.CodeGenerator("tiny_broken_fn.c", {"with_header": False})
    gen.add(f)
    gen.generate(f"{tmp_path}/")
    digest = hashlib.sha256((tmp_path / "tiny_broken_fn.c").read_bytes()).hexdigest()[:20]
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / f"tiny_broken_fn_{digest}_O0.so").write_bytes(b"not a shared library")
    monkeypatch.setattr(_compiled, "_warned", set())
    with caplog.at_level("WARNING", logger=_compiled.__name__):
        got = _compiled.compiled(f, cache)
    assert got is f
    assert any("cannot load" in r.getMessage() for r in caplog.records)
