"""The plant's equations registered with numba, once (imported only when numba is installed).

The functions of :mod:`sim.plant.equations` and :mod:`sim.plant.sensor_equations` are registered
with ``register_jitable`` here and nowhere else (the kernels of the layers above register their own
equations with :func:`register`): each stays the plain Python function every other caller runs, and
the kernels (:mod:`sim.plant._compiled`, :mod:`sim.analysis._fastloop_compiled`,
:mod:`sim.tilt._compiled`) call it compiled.

A state derivative (``deriv`` here, ``tilt_deriv`` of the tilt-rotor) is *inlined* into the RK4 step
by numba, not called: a call passes each of its six or more arrays as seven fields (pointer,
shape, strides, ...) and LLVM does not inline a function that large by itself.  Measured on the
reference machine: an RK4 step of the rigid body 400-490 -> 300-320 ns (no motor lag), 435-545 ->
365 ns (with it); the Monte Carlo's closed loop 1.52 -> 1.16 CPU-s, the tilt stage's scenarios
1.13 -> 0.75 CPU-s; ~0.5-1.2 s more compilation per kernel on an empty cache (inlining the wrench
and the rigid body too gained 5 % more for 3-7 s more compilation: not done).  The arithmetic, and
so every result, is unchanged (no fast-math; tested against the numpy reference).
"""
from __future__ import annotations

from numba.extending import register_jitable

from sim.plant import equations, sensor_equations

__all__ = ["register"]


def register(module, names, inline=()) -> None:
    """Register the functions ``names`` of ``module`` with numba; those in ``inline`` are inlined
    where they are called.

    Parameters
    ----------
    module : module
        Where the functions are defined.
    names, inline : iterable of str
        The functions, and which of them numba inlines.
    """
    for name in names:
        register_jitable(inline="always" if name in inline else "never")(getattr(module, name))


register(equations, ("rotor_wrench", "rigid_body", "deriv", "rk4_step", "rk4_scratch"), inline=("deriv",))
register(sensor_equations, ("measure_row", "motor_speed", "baro_pressure", "baro_altitude"))
