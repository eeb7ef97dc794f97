"""Linear models and controllers designed on them (thesis 4.1, 4.3).

linearize    Jacobians at the hover trim, ranks, Kalman decomposition
lqr          continuous and discrete LQR / LQI designs, step metrics, ``LQRController``
controllers  the realistic loop's thesis LQR and LQI (designs and per-tick update)
"""
