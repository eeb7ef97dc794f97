"""The plant: what the vehicle is and how it moves (thesis 2.3-2.6).

params      the one reader of params.yaml -> :class:`~sim.plant.params.Vehicle` (SI)
allocation  the effectiveness matrix of N rotors (positions, thrust axes, spins, K_T, K_Q)
model       equations of motion on the allocation, motor chain, hover trim
simulate    fixed-step closed-loop simulation of one or N vehicles
sensors     gyroscope, accelerometer, compass, barometer; gps; servo and swivel-arm geometry
"""
