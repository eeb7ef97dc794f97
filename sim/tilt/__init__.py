"""Tilting rotors, servos and GPS (the thesis's future work, 5.2).

model    the tilted rotors' wrench on the plant, trims, linearisation
control  the tilt-rotor controllers and scenarios
"""
