"""The stage functions the runner calls: shape of the returned dicts and the thesis checks."""
import json

import numpy as np
import pandas as pd
import pytest

from sim.stages import chapter4 as stages


def _statuses(out):
    return {c["name"]: c["status"] for c in out["checks"]}


def _valid_shape(out):
    assert set(out) >= {"results", "tables", "figures", "checks"}
    json.dumps(out["results"], allow_nan=False)
    json.dumps(out["checks"], allow_nan=False)
    for c in out["checks"]:
        assert set(c) == {"name", "ours", "thesis", "unit", "status", "reason"}
        assert c["status"] in ("matches", "differs", "info")
    for t in out["tables"].values():
        assert isinstance(t, pd.DataFrame)
    from matplotlib.figure import Figure

    for f in out["figures"].values():
        if isinstance(f, bytes):        # a stage may hand over a figure it already saved
            assert f.startswith(b"\x89PNG\r\n\x1a\n") and len(f) > 10_000
            continue
        assert isinstance(f, Figure)
        for ax in f.axes:
            assert ax.get_xlabel() and ax.get_ylabel()


def test_linearize_stage(veh):
    out = stages.linearize_stage(veh)
    _valid_shape(out)
    r = out["results"]
    assert r["controllability_rank"] == 10 and r["observability_rank"] == 8
    assert r["kalman_decomposition"]["co"] == 6
    assert len(r["controllability"]["singular_values"]) == 12 and r["controllability"]["tol"] > 0
    assert set(out["tables"]) == {"A12", "B12", "C12", "D12", "A6", "B6", "C6", "D6"}
    assert out["tables"]["B6"].loc["Q", "PWM1"] == pytest.approx(0.11344, rel=1e-3)
    st = _statuses(out)
    assert st["Appendix C 12-state B[R,1] (yaw row)"] == "differs"      # the sign typo
    assert st["Appendix C 12-state B[R,2] (yaw row)"] == "matches"
    assert st["Appendix C 12-state A shape"] == "differs"
    assert st["Appendix C 6-state D: entries to printed digits"] == "matches"


def test_control_stage(veh):
    out = stages.control_stage(veh)
    _valid_shape(out)
    r = out["results"]
    p12 = np.array(r["lqr12"]["poles"])
    assert p12.shape == (12, 2)
    assert np.min(np.abs(p12[:, 0] + 15.9)) < 0.05
    p6 = np.array(r["lqr6"]["poles"])
    assert p6.shape == (6, 2) and np.all(p6[:, 0] < 0)
    for s in ("Z", "phi", "theta"):
        assert set(r["step"][s]) >= {"rise_s", "settle_s"}
    assert r["lqr6_discrete"]["gain_diff_rel"] < 0.01
    assert r["lqr6_discrete"]["lqrd"]["max_abs_pole"] < 1
    st = _statuses(out)
    assert st["Table 4.2 Z rise (0-90 %)"] == "differs"
    assert st["Table 4.2 phi rise (0-90 %)"] == "matches"
    assert all(v == "matches" for k, v in st.items() if k.startswith("Table 4.1"))
    assert st["Table 4.3 poles (real parts, printed digits)"] == "matches"
    by = {c["name"]: c for c in out["checks"]}
    for name in ("plain CARE on the 12-state problem", "6-state continuous poles",
                 "discrete poles inside the unit circle (Figure 4.13)",
                 "lqrd vs dlqr gain (relative Frobenius difference)"):
        assert by[name]["thesis"] is None, name
    assert "reproduced to 4 digits" in by["6-state continuous poles"]["reason"]
    assert by["Table 4.1 pole -1.09+0.942j"]["thesis"] == [-1.09, 9.42]      # as printed (erratum E19)
    assert {"fig4_5_poles12", "fig4_13_discrete_poles"} <= set(out["figures"])


def test_scenarios_stage(veh):
    out = stages.scenarios_stage(veh, seed=0)
    _valid_shape(out)
    st = _statuses(out)
    assert st["open loop diverges from hover (Figure 4.1)"] == "matches"
    assert st["12-state loop: X, Y, Z follow, psi does not (Figure 4.4)"] == "matches"
    by = {c["name"]: c for c in out["checks"]}
    q = by["without the quantiser the random walk is reduced over ten times (Figure 4.10)"]
    assert q["status"] == "matches" and q["thesis"] == 10 and q["ours"] > 10     # 'reduced over ten times'
    for n in ("hover6_ic", "hover6_discrete_ic", "hover6_perturbed"):
        c = by[f"{n}: stabilised at Z = -1 m (Figure {out['results']['_meta'][n]['figure']})"]
        assert c["status"] == "matches" and "2 % settling band" in c["reason"]
    # Table 4.4 is compared by ratio only: an order of magnitude is no tolerance, so never 'matches'
    t44 = [c for c in out["checks"] if c["name"].startswith("Table 4.4")]
    assert len(t44) == 12 and all(c["status"] == "info" for c in t44)
    # qualitative statements of the thesis carry no "thesis" value
    assert by["open loop diverges from hover (Figure 4.1)"]["thesis"] is None
    assert "table4_4" in out["tables"]
    # Table 4.2's phi/theta also from the nonlinear perturbation run, within 3 %
    assert st["Table 4.2 phi rise_s from the nonlinear perturbation run"] == "matches"


def test_simulate_scenario(veh):
    out = stages.simulate_scenario(veh, "hover6_discrete_ic", duration=2.0, seed=3)
    df = out["tables"]["trajectory"]
    assert df["t_s"].iloc[-1] == pytest.approx(2.0)
    assert df["Z_m"].iloc[0] == -2.0 and df["phi_rad"].iloc[0] == 0.2
    assert "measurements" in out["tables"]
    json.dumps(out["results"])
    with pytest.raises(KeyError, match="unknown scenario"):
        stages.simulate_scenario(veh, "nope")


def test_states_figure_redrawn_equals_fresh_figure(veh):
    """A StatesFigure redrawn for a second run gives the same pixels as fig_states built for it alone."""
    import io

    import numpy as np
    from PIL import Image

    from sim.stages.figures import StatesFigure, fig_states
    from sim.analysis.scenarios import run_scenarios
    from sim.util import png_bytes

    runs = run_scenarios(["hover6_ic", "open_loop"], veh, duration=2.0)
    sf = StatesFigure()
    sf.png(runs["hover6_ic"], "first")
    reused = sf.png(runs["open_loop"], "second run")
    fresh = png_bytes(fig_states(runs["open_loop"], "second run"))
    a, b = (np.asarray(Image.open(io.BytesIO(x)).convert("RGB")) for x in (reused, fresh))
    assert a.shape == b.shape
    assert np.array_equal(a, b)
    first = np.asarray(Image.open(io.BytesIO(sf.png(runs["hover6_ic"], "first"))).convert("RGB"))
    assert not np.array_equal(first, a)     # the data did change the picture


# ------------------------------------------------------------------ thesis comparisons only when asked
def _thesis_values(out):
    return [c["name"] for c in out["checks"] if c["thesis"] is not None]


@pytest.mark.parametrize("name", ["linearize", "control"])
def test_no_thesis_values_without_compare_thesis(veh, name):
    """compare_thesis=False drops every printed number from the checks; the computed results stay."""
    f = getattr(stages, f"{name}_stage")
    on, off = f(veh, compare_thesis=True), f(veh, compare_thesis=False)
    assert len(_thesis_values(on)) >= 2                 # the comparison exists when asked
    assert off["checks"] and _thesis_values(off) == []
    assert json.dumps(off["results"]) == json.dumps(on["results"])


def test_scenarios_without_compare_thesis(veh):
    names = ["hover6", "hover6_noquant", "hover6_ic"]
    on = stages.scenarios_stage(veh, seed=0, names=names, compare_thesis=True)
    off = stages.scenarios_stage(veh, seed=0, names=names, compare_thesis=False)
    assert any(n.startswith("Table 4.4") for n in _thesis_values(on)) and "table4_4" in on["tables"]
    assert _thesis_values(off) == [] and "table4_4" not in off["tables"]
    by = {c["name"]: c for c in off["checks"]}
    assert by["hover6_ic: stabilised at Z = -1 m (Figure 4.8)"]["status"] == "matches"   # our own check stays
    assert "fig4_10_quantiser" in off["figures"]


def test_realistic_without_compare_thesis(veh):
    from sim.stages.realistic import realistic_stage

    short = {"n_seeds": 1, "duration_s": 6.0, "ic_duration_s": 12.0, "stats_from_s": 2.0}
    on, off = realistic_stage(veh, short, compare_thesis=True), realistic_stage(veh, short, compare_thesis=False)
    assert any(n.startswith("Table 4.5") for n in _thesis_values(on)) and "table4_5" in on["tables"]
    assert _thesis_values(off) == [] and "table4_5" not in off["tables"]
    assert any(c["name"].startswith("EKF: literal") for c in off["checks"])               # not a thesis number
    assert json.dumps(off["results"]) == json.dumps(on["results"])
