"""The closed loop's parts are checked against sim.protocols, and the templates fly."""
import numpy as np
import pytest

from sim.analysis.closedloop import ClosedLoop, TrueStateChannel
from sim.plant.model import MotorOptions, hover_trim
from sim.plant.params import load_params
from sim.plant.simulate import simulate
from sim.protocols import GyroPassThrough, HoldTrim


@pytest.fixture(scope="module")
def veh():
    return load_params("tests/fixtures/params_thesis.yaml")


def test_parts_without_the_protocol_methods_are_refused(veh):
    u0 = hover_trim(veh).pwm
    with pytest.raises(TypeError, match="estimator object .*Estimator"):
        ClosedLoop(object(), HoldTrim(u0))
    with pytest.raises(TypeError, match="controller object .*Controller"):
        ClosedLoop(GyroPassThrough(), object())
    with pytest.raises(TypeError, match="sensor object .*Sensor"):
        ClosedLoop(GyroPassThrough(), HoldTrim(u0), [object()])


def test_template_loop_holds_the_trim(veh):
    """GyroPassThrough + HoldTrim on the ideal motor line: the hover state does not move."""
    tr = hover_trim(veh)
    loop = ClosedLoop(GyroPassThrough(), HoldTrim(tr.pwm), [TrueStateChannel()])
    r = simulate(veh, tr.x, 1.0, loop, motors=MotorOptions.ideal())
    assert np.abs(r.x[0, -1] - tr.x).max() < 1e-9
    assert loop.history()["pwm"].shape == (1, 51, 4)
