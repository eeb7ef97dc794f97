"""Multirotor simulator (thesis 2.3-2.6 and Chapter 4). Its only input is a params.yaml file.

Sub-packages, bottom to top (each imports only from those below it; pyproject.toml's import-linter
contract checks it):

plant       ``params`` (``load_params(path) -> Vehicle``), ``allocation`` (effectiveness matrix of N
            rotors), ``model`` (equations of motion, motor chain, ``hover_trim``), ``simulate`` (RK4,
            one or N vehicles), ``sensors``, ``gps``, ``servo``, ``swivel``
control     ``linearize`` (Jacobians, ranks, Kalman decomposition), ``lqr`` (LQR/LQI designs),
            ``controllers`` (the realistic loop's thesis LQR and LQI)
estimation  ``ekf``: attitude EKF (Algorithm 4.1), high-pass velocity filter, height Kalman filter
analysis    ``closedloop`` (sensors -> estimator -> controller), ``scenarios``, ``metrics``
tilt        tilting rotors (``model``) and their controllers (``control``)
stages      the pipeline's stage functions (they take data, never a path): ``chapter4``,
            ``realistic``, ``montecarlo``, ``tilt``, ``verdict``; their ``figures``; ``thesis`` numbers
util, protocols   ``jsonable``, ``check``, ``new_figure``; the ``Sensor``/``Estimator``/``Controller`` interfaces
"""
from sim.plant.params import ParamsError, Vehicle, load_params

__all__ = ["Vehicle", "ParamsError", "load_params"]
