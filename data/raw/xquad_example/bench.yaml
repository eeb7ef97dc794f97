# Example campaign: an X quadrotor, every log SYNTHETIC (make_logs.py writes them from its TRUTH, seed 11).
# Format: docs/bench_yaml.md ("Describing a vehicle").  Quantities are a number or {value, unit}.
schema: aliv3-ident/bench/1
campaign: xquad_example
description: >
  X quadrotor (rotors at +-45 deg, 0.25 m from the CG, no tilting rotors). Every log is SYNTHETIC, drawn by
  make_logs.py from a known truth: identifying it is a round trip.
compare_thesis: false   # not the thesis's vehicle

vehicle:
  name: example X quadrotor
  mass: {value: 1.50, unit: kg}
  arm_length: {value: 0.25, unit: m}
  rotors:            # body FRD from the CG (x forward, y right, z down); spin seen from above
    "1": {position: [0.1768, 0.1768, 0.0], spin: ccw}     # front right
    "2": {position: [-0.1768, -0.1768, 0.0], spin: ccw}   # rear left
    "3": {position: [0.1768, -0.1768, 0.0], spin: cw}     # front left
    "4": {position: [-0.1768, 0.1768, 0.0], spin: cw}     # rear right

propeller:
  radius: {value: 0.127, unit: m}
  blades: 2

conditions:
  air_density: {value: 1.225, unit: kg/m^3}
  gravity: {value: 9.81, unit: m/s^2}

battery:
  cells: 3
  capacity: {value: 5000, unit: mAh}
  nominal_voltage: {value: 12.0, unit: V}

actuator:
  pwm_min: {value: 1000, unit: us}
  pwm_max: {value: 2000, unit: us}
  dead_zone: {value: 1050, unit: us, assumed: true, note: "below this the rotor does not turn (assumed)"}
  quantization: {value: 1, unit: us}

assumptions:
  motor_time_constant: {value: 0.04, unit: s, note: "not identified here; assumed"}

sensors:
  sample_rate: {value: 10, unit: Hz}
  position: {value: [0.0, 0.0, -0.02], unit: m}

settings:
  inertia:
    prism_setup: prism
    rig_setup: structure
    prism_inertia_kg_m2: 0.0051
    amplitude_resolution_deg: 0.25
    period_resolution_s: 0.001
  motors:
    compare_with_thesis: false
    rpm_per_volt:
      default_fit_range_us: [1150, 1850]
      validation_region_us: [1450, 1650]
  hover:
    compare_with_thesis: false
  propellers:
    compare_with_thesis: false
    operating_region_us: [1350, 1650]
  noise:
    rate: measured
    min_segment_s: 5
    welch_segment_s: 5

logs:
  - {name: inertia, kind: inertia_oscillations, format: csv, path: inertia_oscillations.csv,
     synthetic: true, generator: make_logs.py, seed: 11}
  - {name: pwm_rpm_per_volt, kind: pwm_rpm_per_volt, format: csv, path: pwm_rpm_per_volt.csv,
     synthetic: true, generator: make_logs.py, seed: 11}
  - {name: noise_imu, kind: imu_noise, format: sensor_csv, path: noise_imu.csv, condition: motors_on,
     synthetic: true, generator: make_logs.py, seed: 11}
  - {name: noise_mag, kind: compass_noise, format: sensor_csv, path: noise_mag.csv, condition: motors_on,
     synthetic: true, generator: make_logs.py, seed: 11}
  - {name: noise_baro, kind: baro_noise, format: sensor_csv, path: noise_baro.csv, condition: motors_on,
     synthetic: true, generator: make_logs.py, seed: 11}
