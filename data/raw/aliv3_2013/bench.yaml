# Bench campaign of the ALIV3 tilt-quadrotor, 2013 (MSc thesis, Appendix A and Chapter 3).
# Format: docs/bench_yaml.md.  Quantities are a number or {value, unit}; paths are relative to this folder.
schema: aliv3-ident/bench/1
campaign: aliv3_2013
description: >
  ALIV3 bench tests transcribed from the thesis's Appendix A (Tables A.1-A.7) as printed.
  Sensor noise logs are SYNTHETIC (the thesis publishes only Tables 3.11-3.15): see make_noise_logs.py.

vehicle:
  name: ALIV3 tilt-quadrotor
  mass: {value: 1.903, unit: kg, source: thesis 3.1.1}
  cg_height: {value: 0.161, unit: m, source: thesis 3.1.1 (from the base)}
  arm_length: {value: 0.30, unit: m, source: "derived: the l that reproduces Appendix C's B is 0.2998 m"}
  rotors:            # body frame x to rotor 1 (fixed arm), y to rotor 4 (swivel arm), z down
    "1": {position: [0.30, 0.0, 0.0], spin: ccw}
    "2": {position: [0.0, -0.30, 0.0], spin: cw}
    "3": {position: [-0.30, 0.0, 0.0], spin: cw}
    "4": {position: [0.0, 0.30, 0.0], spin: ccw}

propeller:
  radius: {value: 0.127, unit: m, source: thesis 3.2.8}
  blades: 2

conditions:
  temperature: {value: 26, unit: degC, source: thesis 3.2.2}
  pressure: {value: 102, unit: kPa, source: thesis 3.2.2}
  air_density: {value: 1.225, unit: kg/m^3, source: "thesis 3.2.8 (ISA sea level; 26 degC, 102 kPa would give 1.188)"}
  gravity: {value: 9.81, unit: m/s^2, source: thesis 2.3.4}
  sea_level_pressure: {value: 101325, unit: Pa, source: thesis eq. 2.105}

battery:
  chemistry: LiPo
  cells: 3
  capacity: {value: 5000, unit: mAh}
  c_rating: 20
  nominal_voltage: {value: 11.1, unit: V}

actuator:
  pwm_min: {value: 900, unit: us, source: thesis Appendix E (Arduino refuses other values)}
  pwm_max: {value: 2100, unit: us, source: thesis Appendix E}
  dead_zone: {value: 950, unit: us, note: "assumed: below this the rotor does not turn (A.2 starts at 952 us)"}
  quantization: {value: 1, unit: us, source: integer PWM (thesis 2.6.3)}

assumptions:
  motor_time_constant:
    value: 0.05
    unit: s
    note: "NOT identified in the thesis (taken from another work, value not printed); assumed"

sensors:
  sample_rate: {value: 50, unit: Hz, source: thesis 2.4}
  position: {value: [0.0, 0.0, -0.032], unit: m, source: "thesis 3.3.2: r_s from the CG, body frame"}
  # >>> sensors datasheet (issue 4)
  # <<< sensors datasheet

settings:
  inertia:
    prism_setup: prism
    rig_setup: structure
    prism_inertia_kg_m2: 0.0051
    amplitude_resolution_deg: 1.0     # amplitudes were read by eye
    period_resolution_s: 0.01         # tachometer, printed to 0.01 s
    total_from: printed               # Table A.1 prints I per setup; see docs/thesis_discrepancies.md
  # >>> motors settings (issue 3)
  # <<< motors settings
  # >>> propellers settings (issue 3)
  # <<< propellers settings
  # >>> sensors settings (issue 4)
  # <<< sensors settings
  # >>> validation settings (issue 6)
  # <<< validation settings

logs:
  - {name: inertia, kind: inertia_oscillations, format: csv, path: inertia_oscillations.csv, table: A.1}
  - {name: pwm_rpm, kind: pwm_rpm, format: csv, path: pwm_rpm.csv, table: A.2}
  - {name: time_rpm_motor3, kind: time_rpm, format: csv, path: time_rpm_motor3.csv, table: A.3, motor: 3}
  - {name: battery_vs_supply, kind: battery_vs_supply, format: csv, path: battery_vs_supply.csv, table: A.4, motor: 3, pwm_us: 1450}
  - {name: pwm_rpm_per_volt, kind: pwm_rpm_per_volt, format: csv, path: pwm_rpm_per_volt.csv, table: A.5}
  - {name: bec_on_off, kind: bec, format: csv, path: bec_on_off.csv, table: A.6, motor: 3, pwm_us: 1450}
  - {name: endurance, kind: endurance, format: csv, path: endurance.csv, table: A.7, pwm_us: 1500}
  # >>> sensor logs (issue 4)
  # <<< sensor logs
