"""Closed loops and what is measured on them.

closedloop  sensors -> estimator -> controller, the realistic loop's library, ``run_loops``
scenarios   the named scenarios of Chapter 4
metrics     step, hover and initial-condition metrics of noisy runs
"""
