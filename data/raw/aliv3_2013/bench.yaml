# Bench campaign of the ALIV3 tilt-quadrotor, 2013 (MSc thesis, Appendix A and Chapter 3).
# Format: docs/bench_yaml.md.  Quantities are a number or {value, unit}; paths are relative to this folder.
schema: aliv3-ident/bench/1
campaign: aliv3_2013
description: >
  ALIV3 bench tests transcribed from the thesis's Appendix A (Tables A.1-A.7) as printed.
  Sensor noise logs are SYNTHETIC (the thesis publishes only Tables 3.11-3.15): see make_noise_logs.py.

vehicle:
  name: ALIV3 tilt-quadrotor
  mass: {value: 1.903, unit: kg, stderr: 0.0003, source: "thesis 3.1.1 (1903 g; stderr: assumed 1 g scale resolution, uniform)"}
  cg_height: {value: 0.161, unit: m, source: thesis 3.1.1 (from the base)}
  arm_length: {value: 0.30, unit: m, source: "derived: the l that reproduces Appendix C's B is 0.2998 m"}  # not measured: docs/numerics.md "Arm length"
  rotors:            # body frame x to rotor 1 (fixed arm), y to rotor 4 (swivel arm), z down
    "1": {position: [0.30, 0.0, 0.0], spin: cw}
    "2": {position: [0.0, -0.30, 0.0], spin: ccw}
    "3": {position: [-0.30, 0.0, 0.0], spin: ccw}
    "4": {position: [0.0, 0.30, 0.0], spin: cw}
    # spin: the propeller's sense of rotation SEEN FROM ABOVE (docs/conventions.md "Rotor spin"); a ccw
    # rotor pushes the airframe clockwise seen from above (+Q about z down). These spins give the thesis's
    # Mz = -Q1 + Q2 + Q3 - Q4 (eq. 2.8); its text labels 1, 4 "counter-clockwise": docs/thesis_errata.md E23
  tilt:              # swivel arms of rotors 2 and 4 (thesis 2.2.1): neither dimensioned nor identified in the thesis
    tilted_rotors: [2, 4]
    hub_offset: {value: [0.0, 0.0, 0.0], unit: m, assumed: true,
                 source: "assumed 0: the thesis gives no U-arm dimensions (hub from the intersection of the two tilt axes, rotor frame)"}
    theta_range: {value: [-30, 30], unit: deg, assumed: true, source: "assumed +-30 deg: not given in the thesis (theta_i about body y)"}
    phi_range: {value: [-30, 30], unit: deg, assumed: true, source: "assumed +-30 deg: not given in the thesis (phi_i about the arm)"}
    servo:           # the four tilt servos (thesis 2.2.1, 2.2.3: Futaba S3003); never identified (sim/plant/servo.py)
      model: Futaba S3003
      supply_voltage: {value: 4.8, unit: V, assumed: true, source: "assumed: 4.8 V datasheet figure (servo rail: the ESCs' 5 V BEC)"}
      time_per_60deg: {value: 0.23, unit: s, assumed: true, source: "Futaba S3003 datasheet: 0.23 s/60 deg at 4.8 V, no load (not measured on the vehicle)"}
      time_constant: {value: 0.04, unit: s, assumed: true, source: "assumed: small-signal lag of a hobby-servo position loop (not in the datasheet)"}
      travel: {value: 180, unit: deg, assumed: true, source: "assumed: about 180 deg of mechanical travel of a standard servo"}
      quantum: {value: 0.09, unit: deg, assumed: true, source: "assumed: 1 us of a 1000-2000 us pulse mapped to about 90 deg"}
      stall_torque: {value: 0.3138, unit: N*m, assumed: true, source: "Futaba S3003 datasheet: 3.2 kg*cm at 4.8 V (not measured on the vehicle)"}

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
  dead_zone: {value: 950, unit: us, assumed: true, note: "below this the rotor does not turn (A.2 starts at 952 us)"}
  quantization: {value: 1, unit: us, source: integer PWM (thesis 2.6.3)}

assumptions:                     # not identified in the thesis: docs/thesis_errata.md E6
  motor_time_constant:
    value: 0.05
    unit: s
    note: "NOT identified in the thesis (taken from another work, value not printed); assumed"

sensors:
  sample_rate: {value: 50, unit: Hz, source: thesis 2.4}
  position: {value: [0.0, 0.0, -0.032], unit: m, source: "thesis 3.3.2: r_s from the CG, body frame"}
  # >>> sensors datasheet
  # APM1 IMU shield, thesis 3.3.1 Tables 3.6-3.10, in the units the datasheets print (the stages convert).
  # Log entries of format apm_imu/apm_compass take this block through the alias `datasheet: *apm1`,
  # so the ADC-count conversion of the logs follows any change made here.
  datasheet: &apm1
    adc: {bits: 12, reference_voltage: {value: 3.3, unit: V}, source: "thesis 3.3.1 (2^12 = 4096 intervals, 3,3 V)"}
    accelerometer:
      part: XL335B
      range: {value: 3.0, unit: g, note: "min; typ 3.6 g"}
      sensitivity: {value: 0.300, unit: V/g, min: 0.270, max: 0.330}
      sensitivity_supply: {value: 3.0, unit: V, note: "the XL335B's sensitivity is specified at Vs = 3 V; ratiometric"}
      supply: {value: 3.3, unit: V, note: "APM1 sensor supply: 0.33 V/g, which gives eq. 3.9's printed 0.02395 m/s^2"}
      noise_density: {value: [150, 150, 300], unit: ug/sqrt(Hz), note: "rms; x, y, z"}
      g: {value: 9.81, unit: m/s^2, note: "the g of eq. 3.9"}
      source: thesis Table 3.6
    gyroscope:
      part: [IDG-500, IDG-500, ISZ-500]
      range: {value: 500, unit: deg/s}
      sensitivity: {value: [2.0, 2.0, 2.0], unit: mV/(deg/s)}
      noise_rms: {value: [0.8, 0.8, 0.5], unit: mV}
      bias: {value: 2.8, unit: (deg/s)/s, note: "as printed; 'bias varying rate' 0.1 Hz"}
      source: thesis Tables 3.7-3.8
    magnetometer:
      part: HMC5843
      range: {value: 360, unit: deg}
      resolution: {value: 7, unit: mgauss}
      signal_to_noise: {value: 70, unit: dB}
      gain: {value: 1300, unit: counts/gauss, note: "HMC5843 default gain (datasheet, not in the thesis)"}
      source: thesis Table 3.9
    barometer:
      part: BMP085
      range: {value: [300, 1100], unit: hPa}
      noise: {value: 0.05, unit: hPa}
      noise_altitude: {value: 0.4, unit: m}
      resolution: {value: 0.01, unit: hPa}
      resolution_altitude: {value: 0.08, unit: m}
      source: thesis Table 3.10
  # <<< sensors datasheet

settings:
  inertia:
    prism_setup: prism
    rig_setup: structure
    prism_inertia_kg_m2: 0.0051
    amplitude_resolution_deg: 1.0     # amplitudes were read by eye
    period_resolution_s: 0.01         # tachometer, printed to 0.01 s
    # total_from: recomputed (default) computes every total from its A0, A1, T; 'printed' would take
    # Table A.1's I row instead (flagged derived in params.yaml).  docs/thesis_errata.md E4
  # >>> motors settings
  motors:                           # thesis 3.2.3-3.2.7, see docs/actuators.md
    compare_with_thesis: true
    pwm_rpm:
      operating_region_us: [1400, 1600]   # 3.2.3: linear around the point of operation
      operating_point_us: 1500
      exclude_above_us: {"1": 1850}       # 3.2.3: motor 1 vibrates at full load, not used above 1850 us
    time_rpm:
      outlier_k: 4                        # robust sigmas from the two-regime fit (1550 us at 520 s)
    rpm_per_volt:
      fit_range_us:                       # 3.2.5: these ranges reproduce the printed lines (docs/thesis_errata.md E1)
        "1": [1150, 1750]
        "2": [1150, 1750]
        "3": [1150, 1900]
        "4": [1150, 1750]
      validation_region_us: [1400, 1600]
    endurance:
      assumed_hover_current_A: 18.805     # Fernandes' sizing estimate (eq. 3.7)
      design_endurance_min: 10
      collapse_factor: 4
  hover:
    compare_with_thesis: true
  # <<< motors settings
  # >>> propellers settings
  propellers:                       # thesis 3.2.8
    compare_with_thesis: true
    coefficients_from: recomputed     # C_T, C_P from T, V, I, RPM/V (or: tabulated)
    operating_region_us: [1350, 1650]
    outliers: list                    # the thesis's own choice; the code default is mad (median +- k MAD)
    mad_k: 3
    exclude_us: {"2": [1550, 1650], "3": [1650]}
    include_us: {"2": [1750], "3": [1750]}
  # <<< propellers settings
  # >>> sensors settings
  sensors:
    theoretical_rate: {value: 50, unit: Hz}   # f of Pow = sigma^2/f for the datasheet rms noises (thesis: 50 Hz)
  noise:
    rate: thesis            # f of Pow = sigma^2/f: thesis (sensors.sample_rate = 50 Hz for every sensor, as the
                            # thesis did; the compass logs at ~10 Hz, the barometer at ~20 Hz), measured, or Hz
    compare_thesis: true    # check against Tables 3.11-3.15 (a round trip here: the logs were drawn from them)
    tolerance: 0.10         # recovered vs Tables 3.11-3.15 (synthetic logs: see make_noise_logs.py)
    gap_factor: 1.5         # a step > 1.5 x the median step is a gap: the log is split there
    min_segment_s: 5        # shorter contiguous segments are dropped (and reported)
    welch_segment_s: 10     # Welch window length
    allan_tau_max_fraction: 0.1
  # <<< sensors settings
  # >>> validation settings
  realistic:                    # 4.3.2 closed loop with EKF (sim/stages/realistic.py DEFAULTS lists every key)
    n_seeds: 8                  # noise realisations averaged for Tables 4.5-4.6
    seed: 0
    ekf_variant: consistent     # consistent | thesis_literal | per_step (eqs. 4.18, 4.26-4.27)
    w_input: ideal_z            # high-pass W from the ideal Z; 'baro' (4.2.3 literally) diverges
    height: ideal               # ideal Z (thesis) | estimator (barometer + accelerometer Kalman)
    motor_lag: false            # thesis motor chain (Figure 2.19); true adds the ASSUMED tau
  montecarlo:                   # robustness over the identified uncertainty (n, workers: CLI)
    duration_s: 15.0            # each of the two tests [s]
    rpmv_corr: -0.99            # corr(slope, intercept) of the RPM/V fits (OLS over PWM 1150-1750 us)
    noise_rel_sd: 0.10          # relative spread of the noise powers when params.yaml has no stderr
  validate:                     # PASS/FAIL criteria (sim/stages/verdict.py DEFAULT_CRITERIA; docs/verdict.md)
    continuous_poles_max_real: 0.0    # rad/s
    discrete_poles_max_abs: 1.0
    attitude_std_max_deg: 2.0         # realistic loop, test 1
    attitude_max_err_max_deg: 5.0     # realistic loop, test 1
    z_settle_max_s: 10.0              # realistic loop, test 2 (2 % band of the final value)
    z_offset_max_m: 0.25              # realistic loop, test 2: |final Z - (-1 m)|
    # counted by default: montecarlo_success_min 0.90 (Wilson 95 % lower end) for robust_controller lqi
  # <<< validation settings

logs:
  - {name: inertia, kind: inertia_oscillations, format: csv, path: inertia_oscillations.csv, table: A.1}
  - {name: pwm_rpm, kind: pwm_rpm, format: csv, path: pwm_rpm.csv, table: A.2}
  - {name: time_rpm_motor3, kind: time_rpm, format: csv, path: time_rpm_motor3.csv, table: A.3, motor: 3}
  - {name: battery_vs_supply, kind: battery_vs_supply, format: csv, path: battery_vs_supply.csv, table: A.4, motor: 3, pwm_us: 1450}
  - {name: pwm_rpm_per_volt, kind: pwm_rpm_per_volt, format: csv, path: pwm_rpm_per_volt.csv, table: A.5}
  - {name: bec_on_off, kind: bec, format: csv, path: bec_on_off.csv, table: A.6, motor: 3, pwm_us: 1450}
  - {name: endurance, kind: endurance, format: csv, path: endurance.csv, table: A.7, pwm_us: 1500}
  # >>> sensor logs
  # SYNTHETIC: the thesis publishes no raw noise logs; make_noise_logs.py draws them from Tables 3.11-3.15
  # and writes them in the Appendix E loggers' formats (python make_noise_logs.py rewrites them identically).
  - {name: noise_imu_motors_off, kind: imu_noise, format: apm_imu, path: noise_imu_motors_off.log, condition: motors_off,
     synthetic: true, generator: make_noise_logs.py, seed: 1, datasheet: *apm1}
  - {name: noise_imu_motors_on, kind: imu_noise, format: apm_imu, path: noise_imu_motors_on.log, condition: motors_on,
     synthetic: true, generator: make_noise_logs.py, seed: 2, datasheet: *apm1}
  - {name: noise_compass_motors_off, kind: compass_noise, format: apm_compass, path: noise_compass_motors_off.log,
     condition: motors_off, synthetic: true, generator: make_noise_logs.py, seed: 3, datasheet: *apm1}
  - {name: noise_compass_motors_on, kind: compass_noise, format: apm_compass, path: noise_compass_motors_on.log,
     condition: motors_on, synthetic: true, generator: make_noise_logs.py, seed: 4, datasheet: *apm1}
  - {name: noise_baro_motors_off, kind: baro_noise, format: apm_baro, path: noise_baro_motors_off.log,
     condition: motors_off, synthetic: true, generator: make_noise_logs.py, seed: 5}
  - {name: noise_baro_motors_on, kind: baro_noise, format: apm_baro, path: noise_baro_motors_on.log,
     condition: motors_on, synthetic: true, generator: make_noise_logs.py, seed: 6}
  # <<< sensor logs
  # SYNTHETIC: the thesis records no motor test; make_motor_test_log.py plays one from its printed model
  - {name: motor_test, kind: motor_test, format: csv, path: motor_test.csv, synthetic: true,
     generator: make_motor_test_log.py, seed: 7}

compare_thesis: true   # this is the thesis's own vehicle: check every number against the printed one
