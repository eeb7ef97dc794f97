"""Fault injection: malformed variants of the default campaign are refused, not believed.

Each case copies data/raw/aliv3_2013, applies ONE mutation and runs the cheapest stage that reads the
mutated file, in-process, into a copy of a good run's output folder.  Every case must give exit code 2,
exactly one stderr line naming the file and (where the data has them) the row and the column or the
bench.yaml key, leave the campaign folder byte-identical and the previous outputs untouched.
"""

from __future__ import annotations

import shutil
import time

import pytest

from campaign_helpers import THESIS_CAMPAIGN, tree_hash

CAMP = "aliv3_2013"      # same folder layout for the good run and every case (outputs know their campaign)


def _run(args, capsys):
    from aliv3_ident.pipeline.cli import main

    capsys.readouterr()
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="session")
def good_run(tmp_path_factory):
    """One good run of the cheapest stage (inertia), reused by every case: a refused run must leave
    its result.json, tables, figures and manifest byte-identical."""
    from aliv3_ident.pipeline.cli import main

    base = tmp_path_factory.mktemp("good")
    camp = base / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    out = base / "out"
    assert main(["inertia", "--campaign", str(camp), "--out", str(out), "-q"]) == 0
    assert (out / "stages" / "inertia" / "result.json").exists()
    return out


# ----------------------------------------------------------------------------------- mutations
def sub(name, old, new, count=1):
    """Replace the first ``count`` occurrences of ``old`` in file ``name`` (it must occur)."""
    def m(camp):
        p = camp / name
        text = p.read_text(encoding="utf-8")
        assert old in text, (name, old)
        p.write_text(text.replace(old, new, count), encoding="utf-8")
    return m


def line(name, n, new):
    """Replace line ``n`` (1-based) of file ``name``."""
    def m(camp):
        p = camp / name
        lines = p.read_text(encoding="utf-8").split("\n")
        lines[n - 1] = new
        p.write_text("\n".join(lines), encoding="utf-8")
    return m


def keep_lines(name, n):
    def m(camp):
        p = camp / name
        p.write_text("\n".join(p.read_text(encoding="utf-8").split("\n")[:n]) + "\n", encoding="utf-8")
    return m


def append(name, text):
    def m(camp):
        with open(camp / name, "a", encoding="utf-8") as f:
            f.write(text)
    return m


def write_bytes(name, data: bytes):
    def m(camp):
        (camp / name).write_bytes(data)
    return m


def make_dir(name):
    def m(camp):
        p = camp / name
        p.unlink()
        p.mkdir()
        (p / "x.csv").write_text("a;b\n1;2\n")
    return m


def add_column(name, header, cell):
    """Append a column ``header`` with ``cell`` in every data row."""
    def m(camp):
        p = camp / name
        lines = p.read_text(encoding="utf-8").rstrip("\n").split("\n")
        p.write_text("\n".join([lines[0] + ";" + header] + [ln + ";" + cell for ln in lines[1:]]) + "\n",
                     encoding="utf-8")
    return m


def _bomb() -> str:
    text = 'lol0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for i in range(1, 9):
        text += f"lol{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n"
    return text


BOMB = _bomb()
B = "bench.yaml"
I = "inertia_oscillations.csv"
P = "pwm_rpm.csv"
T = "time_rpm_motor3.csv"
S = "battery_vs_supply.csv"
V = "pwm_rpm_per_volt.csv"
E = "bec_on_off.csv"
N = "endurance.csv"
IMU, MAG, BARO = "noise_imu_motors_off.log", "noise_compass_motors_off.log", "noise_baro_motors_off.log"
MASS = "mass: {value: 1.903, unit: kg"
R1 = '"1": {position: [0.30, 0.0, 0.0], spin: cw}'

# id, stage, mutation, file named in the message, other fragments the message must contain
CASES = [
    # ---- bench.yaml: values that cannot be physical
    ("mass_nan", "inertia", sub(B, MASS, "mass: {value: .nan, unit: kg"), B, ["'vehicle.mass", "finite"]),
    ("mass_inf", "inertia", sub(B, MASS, "mass: {value: .inf, unit: kg"), B, ["'vehicle.mass"]),
    ("mass_negative", "inertia", sub(B, MASS, "mass: {value: -1.903, unit: kg"), B, ["'vehicle.mass"]),
    ("mass_zero", "inertia", sub(B, MASS, "mass: {value: 0, unit: kg"), B, ["'vehicle.mass"]),
    ("mass_text", "inertia", sub(B, MASS, "mass: {value: heavy, unit: kg"), B, ["'vehicle.mass"]),
    ("mass_1e308", "inertia", sub(B, MASS, "mass: {value: 1e308, unit: kg"), B, ["'vehicle.mass"]),
    ("mass_gram_force", "inertia", sub(B, MASS, "mass: {value: 1903, unit: gf"), B, ["'vehicle.mass", "force"]),
    ("mass_unknown_unit", "inertia", sub(B, MASS, "mass: {value: 1.903, unit: stone"), B, ["'vehicle.mass"]),
    ("mass_bool", "inertia", sub(B, MASS, "mass: {value: true, unit: kg"), B, ["'vehicle.mass"]),
    ("arm_length_zero", "inertia", sub(B, "arm_length: {value: 0.30", "arm_length: {value: 0"), B,
     ["'vehicle.arm_length'"]),
    ("radius_negative", "inertia", sub(B, "radius: {value: 0.127", "radius: {value: -0.127"), B,
     ["'propeller.radius'"]),
    ("blades_fraction", "inertia", sub(B, "blades: 2", "blades: 2.5"), B, ["'propeller.blades'"]),
    ("temperature_below_zero_kelvin", "inertia", sub(B, "temperature: {value: 26,", "temperature: {value: -300,"), B,
     ["'conditions.temperature'"]),
    ("air_density_zero", "inertia", sub(B, "air_density: {value: 1.225", "air_density: {value: 0"), B,
     ["'conditions.air_density'"]),
    ("gravity_huge", "inertia", sub(B, "gravity: {value: 9.81, unit: m/s^2, source: thesis 2.3.4",
                                    "gravity: {value: 981, unit: m/s^2, source: thesis 2.3.4"), B,
     ["'conditions.gravity'"]),
    ("cells_fraction", "inertia", sub(B, "cells: 3", "cells: 3.5"), B, ["'battery.cells'"]),
    ("capacity_negative", "inertia", sub(B, "capacity: {value: 5000", "capacity: {value: -5000"), B,
     ["'battery.capacity'"]),
    ("sample_rate_zero", "inertia", sub(B, "sample_rate: {value: 50", "sample_rate: {value: 0"), B,
     ["'sensors.sample_rate'"]),
    ("sensor_position_two_coords", "inertia", sub(B, "[0.0, 0.0, -0.032]", "[0.0, -0.032]"), B,
     ["'sensors.position'"]),
    ("prism_inertia_1e308", "inertia", sub(B, "prism_inertia_kg_m2: 0.0051", "prism_inertia_kg_m2: 1e308"), B,
     ["'settings.inertia.prism_inertia_kg_m2'"]),
    ("prism_inertia_negative", "inertia", sub(B, "prism_inertia_kg_m2: 0.0051", "prism_inertia_kg_m2: -0.0051"), B,
     ["'settings.inertia.prism_inertia_kg_m2'"]),
    ("number_1e308_anywhere", "inertia", sub(B, "mad_k: 3", "mad_k: 1e308"), B, ["'settings.propellers.mad_k'"]),
    # ---- bench.yaml: geometry, actuator and motor ids
    ("rotor_position_two_coords", "inertia", sub(B, R1, '"1": {position: [0.30, 0.0], spin: ccw}'), B,
     ["'vehicle.rotors.1.position'"]),
    ("rotor_position_text", "inertia", sub(B, R1, '"1": {position: far, spin: ccw}'), B,
     ["'vehicle.rotors.1.position'"]),
    ("rotor_position_far", "inertia", sub(B, R1, '"1": {position: [300, 0.0, 0.0], spin: ccw}'), B,
     ["'vehicle.rotors.1.position[0]'"]),
    ("rotor_spin_unknown", "inertia", sub(B, R1, '"1": {position: [0.30, 0.0, 0.0], spin: left}'), B,
     ["'vehicle.rotors.1.spin'"]),
    ("rotor_id_not_a_number", "inertia", sub(B, R1, '"one": {position: [0.30, 0.0, 0.0], spin: ccw}'), B,
     ["'vehicle.rotors.one'"]),
    ("rotors_not_a_mapping", "inertia", sub(B, "  rotors:  ", "  rotors: 4\n  meta:\n   rotors_old:"), B,
     ["'vehicle.rotors'"]),
    ("pwm_min_above_pwm_max", "inertia", sub(B, "pwm_min: {value: 900", "pwm_min: {value: 2200"), B,
     ["'actuator.pwm_min'"]),
    ("pwm_min_equal_pwm_max", "inertia", sub(B, "pwm_max: {value: 2100", "pwm_max: {value: 900"), B,
     ["'actuator.pwm_min'"]),
    ("dead_zone_outside_esc_range", "inertia", sub(B, "dead_zone: {value: 950", "dead_zone: {value: 850"), B,
     ["'actuator.dead_zone'"]),
    ("log_motor_unknown", "inertia", sub(B, "table: A.3, motor: 3}", "table: A.3, motor: 5}"), B,
     ["'logs[2].motor'", "unknown motor"]),
    ("log_pwm_outside_esc", "inertia", sub(B, "motor: 3, pwm_us: 1450}", "motor: 3, pwm_us: 5000}"), B,
     ["'logs[3].pwm_us'"]),
    ("setting_unknown_motor", "inertia", sub(B, 'exclude_above_us: {"1": 1850}', 'exclude_above_us: {"5": 1850}'), B,
     ["'settings.motors.pwm_rpm.exclude_above_us.5'", "unknown motor"]),
    ("setting_range_reversed", "inertia", sub(B, "operating_region_us: [1400, 1600]", "operating_region_us: [1600, 1400]"),
     B, ["'settings.motors.pwm_rpm.operating_region_us'"]),
    ("setting_range_beyond_esc", "inertia", sub(B, '"3": [1150, 1900]', '"3": [1150, 2500]'), B,
     ["'settings.motors.rpm_per_volt.fit_range_us.3'"]),
    ("settings_stage_not_mapping", "inertia", sub(B, "  hover:\n    compare_with_thesis: true", "  hover: 5"), B,
     ["'settings.hover'"]),
    ("section_not_mapping", "inertia", sub(B, "propeller:\n  radius: {value: 0.127, unit: m, source: thesis 3.2.8}\n"
                                              "  blades: 2", "propeller: [0.127, 2]"), B, ["'propeller'"]),
    ("datasheet_not_mapping", "inertia", sub(B, "seed: 1, datasheet: *apm1}", "seed: 1, datasheet: 7}"), B,
     ["'logs[7].datasheet'"]),
    ("log_path_outside", "inertia", sub(B, "path: pwm_rpm.csv", "path: ../pwm_rpm.csv"), B, ["'logs[1].path'"]),
    ("log_kind_unknown", "inertia", sub(B, "kind: pwm_rpm,", "kind: pwm_rpmm,"), B, ["'logs[1].kind'"]),
    # ---- bench.yaml: YAML itself
    ("duplicate_key", "inertia", sub(B, "  name: ALIV3 tilt-quadrotor\n",
                                     "  name: ALIV3 tilt-quadrotor\n  mass: {value: 2.5, unit: kg}\n"), B,
     ["row 12", "duplicate key 'mass'"]),
    ("duplicate_top_level_key", "inertia", append(B, "campaign: other\n"), B, ["duplicate key 'campaign'"]),
    ("duplicate_rotor", "inertia", sub(B, '    "2": {position', '    "1": {position'), B, ["row 16", "duplicate key '1'"]),
    ("alias_bomb", "inertia", append(B, BOMB), B, ["row", "alias"]),
    ("recursive_alias", "inertia", append(B, "loop: &loop [1, *loop]\n"), B, ["row", "recursive"]),
    ("nested_20000", "inertia", append(B, "deep: " + "[" * 20000 + "]" * 20000 + "\n"), B, ["row", "nested deeper"]),
    ("python_tag", "inertia", append(B, "x: !!python/object/apply:os.system [echo]\n"), B, ["row", "tags are not allowed"]),
    ("yaml_syntax", "inertia", append(B, "broken: [1, 2\n"), B, ["row", "invalid YAML"]),
    ("impossible_date", "inertia", append(B, "date: 2013-13-45\n"), B, ["invalid YAML value"]),
    ("bench_too_large", "inertia", append(B, ("# " + "x" * 98 + "\n") * 11000), B, ["at most"]),
    ("bench_not_utf8", "inertia", lambda camp: (camp / B).write_bytes((camp / B).read_bytes() + b"x: \xff\n"), B,
     ["UTF-8"]),
    ("bench_is_a_folder", "inertia", make_dir(B), B, ["folder"]),
    ("bench_nul_byte", "inertia", append(B, "x: 1\x00\n"), B, ["NUL"]),
    # ---- inertia_oscillations.csv (Table A.1)
    ("inertia_1e308", "inertia", sub(I, "0,5502;0,0051", "0,5502;1e308"), I, ["row 2", "'I [kg*m^2]'"]),
    ("inertia_negative", "inertia", sub(I, "0,5502;0,0051", "0,5502;-0,0051"), I, ["row 2", "'I [kg*m^2]'"]),
    ("amplitude_zero", "inertia", sub(I, "structure;40;25;", "structure;40;0;"), I, ["row 3", "'A1 [deg]'"]),
    ("amplitude_grows", "inertia", sub(I, "structure;40;25;", "structure;25;40;"), I, ["row 3", "'A1 [deg]'"]),
    ("amplitude_equal", "inertia", sub(I, "structure;40;25;", "structure;40;40;"), I, ["row 3", "'A1 [deg]'"]),
    ("amplitude_missing", "inertia", sub(I, "structure;40;25;", "structure;-;25;"), I, ["row 3", "'A0 [deg]'"]),
    ("period_zero", "inertia", sub(I, "0,78;0,95;", "0,78;0;"), I, ["row 2", "'T [s]'"]),
    ("period_negative", "inertia", sub(I, "3,86;3,86;", "3,86;-3,86;"), I, ["row 3", "'T [s]'"]),
    ("inertia_thousands_dot", "inertia", sub(I, "prism;33,75", "prism;33.75"), I, ["row 2", "'A0 [deg]'", "'.'"]),
    ("inertia_duplicate_setup", "inertia", sub(I, "x;33,75", "structure;33,75"), I, ["row 4", "'setup'"]),
    # ---- pwm_rpm.csv (Table A.2)
    ("row_typed_with_commas", "motors", sub(P, "1250;3686;", "1250,3686;"), P, ["row 5", "'speed motor 4 [rpm]'", "cells"]),
    ("whole_row_with_commas", "motors", sub(P, "1250;3686;3714;3838;3708", "1250,3686,3714,3838,3708"), P,
     ["row 5", "cells"]),
    ("thousands_separator", "motors", sub(P, "1250;3686;", "1250;3.686;"), P, ["row 5", "'speed motor 1 [rpm]'", "'.'"]),
    ("speed_motor_5_column", "motors", sub(P, "speed motor 4 [rpm]", "speed motor 5 [rpm]"), P,
     ["row 1", "'speed motor 5 [rpm]'", "unknown motor 5"]),
    ("extra_motor_column", "motors", add_column(P, "speed motor 5 [rpm]", "100"), P, ["row 1", "'speed motor 5 [rpm]'"]),
    ("pwm_below_esc_range", "motors", sub(P, "952;", "850;"), P, ["row 2", "'PWM [us]'", "900-2100"]),
    ("pwm_above_actuator_max", "motors", sub(B, "pwm_max: {value: 2100", "pwm_max: {value: 2000"), P,
     ["row 13", "'PWM [us]'", "900-2000"]),
    ("pwm_fraction", "motors", sub(P, "1250;3686;", "1250,3686;3686;"), P, ["row 5", "'PWM [us]'", "whole"]),
    ("pwm_missing", "motors", sub(P, "1250;3686;", "-;3686;"), P, ["row 5", "'PWM [us]'", "missing"]),
    ("pwm_duplicate", "motors", sub(P, "1250;3686;", "1150;3686;"), P, ["row 5", "'PWM [us]'", "duplicate"]),
    ("speed_negative", "motors", sub(P, "1250;3686;", "1250;-3686;"), P, ["row 5", "'speed motor 1 [rpm]'", "negative"]),
    ("speed_absurd", "motors", sub(P, "1250;3686;", "1250;3686000;"), P, ["row 5", "'speed motor 1 [rpm]'"]),
    ("speed_infinite", "motors", sub(P, "1250;3686;", "1250;1e999;"), P, ["row 5", "'speed motor 1 [rpm]'"]),
    ("speed_underscore", "motors", sub(P, "1250;3686;", "1250;3_686;"), P, ["row 5", "'speed motor 1 [rpm]'"]),
    ("speed_text", "motors", sub(P, "1250;3686;", "1250;fast;"), P, ["row 5", "'speed motor 1 [rpm]'"]),
    ("too_many_cells", "motors", sub(P, "1250;3686;3714;3838;3708", "1250;3686;3714;3838;3708;99"), P, ["row 5", "cells"]),
    ("field_larger_than_limit", "motors", sub(P, "1250;3686;", '1250;"' + "9" * 140000 + "\n"), P, ["row 5", "CSV"]),
    ("csv_nul_byte", "motors", sub(P, "1250;3686;", "1250;36\x0086;"), P, ["row 5", "'speed motor 1 [rpm]'"]),
    ("unknown_unit", "motors", sub(P, "speed motor 1 [rpm]", "speed motor 1 [furlongs]"), P, ["row 1", "unknown unit"]),
    ("wrong_unit", "motors", sub(P, "PWM [us]", "PWM [s]"), P, ["row 1", "'PWM [s]'", "wrong unit"]),
    ("log_empty", "motors", write_bytes(P, b""), P, ["empty"]),
    ("log_header_only", "motors", keep_lines(P, 1), P, ["row 2", "no data rows"]),
    ("log_not_utf8", "motors", write_bytes(P, "PWM [us];speed motor 1 [rpm]\n1150;29\xe9\n".encode("latin-1")), P,
     ["UTF-8"]),
    ("log_is_a_folder", "motors", make_dir(P), P, ["folder"]),
    ("log_missing", "motors", lambda camp: (camp / P).unlink(), P, ["file not found"]),
    # ---- time_rpm_motor3.csv, battery_vs_supply.csv (A.3, A.4)
    ("time_backwards", "motors", sub(T, "100;4456;", "50;4456;"), T, ["row 4", "'time [s]'", "backwards"]),
    ("time_rpm_negative", "motors", sub(T, "65;4486;", "65;-4486;"), T, ["row 3", "'speed 1350us [rpm]'"]),
    ("time_rpm_short_row", "motors", sub(T, "65;4486;4893;5050;5652;6177", "65;4486;4893;5050;5652"), T,
     ["row 3", "'speed 1650us [rpm]'", "cells"]),
    ("supply_speed_negative", "motors", sub(S, "65;4651;", "65;-4651;"), S, ["row 3", "'speed power supply [rpm]'"]),
    ("supply_time_1e308", "motors", sub(S, "65;4651;", "1e308;4651;"), S, ["row 3", "'time [s]'"]),
    # ---- pwm_rpm_per_volt.csv (A.5)
    ("thrust_negative", "motors", sub(V, "1;1150;237,1;2,12;142;", "1;1150;237,1;2,12;-142;"), V,
     ["row 2", "'thrust [g]'", "negative"]),
    ("current_negative", "motors", sub(V, "2,12;142;1,31;", "2,12;142;-1,31;"), V, ["row 2", "'current [A]'", "negative"]),
    ("current_absurd", "motors", sub(V, "2,12;142;1,31;", "2,12;142;1310;"), V, ["row 2", "'current [A]'"]),
    ("motor_id_5", "motors", sub(V, "1;1150;237,1;", "5;1150;237,1;"), V, ["row 2", "'motor'", "unknown motor 5"]),
    ("motor_id_text", "motors", sub(V, "1;1150;237,1;", "four;1150;237,1;"), V, ["row 2", "'motor'"]),
    ("rpm_per_volt_absurd", "motors", sub(V, "1;1150;237,1;", "1;1150;237100000;"), V, ["row 2", "'RPM/V [rpm/V]'"]),
    ("thrust_coefficient_absurd", "motors", sub(V, "12,29;0,0149;", "12,29;5;"), V, ["row 2", "'C_T [-]'"]),
    ("voltage_absurd", "motors", sub(V, "1,31;12,29;", "1,31;75;"), V, ["row 2", "'voltage [V]'", "0-60"]),
    ("rpm_v_pwm_fraction", "motors", sub(V, "1;1150;237,1;", "1;1150,5;237,1;"), V, ["row 2", "'PWM [us]'", "whole"]),
    ("rpm_v_pwm_outside_esc", "motors", sub(V, "1;1150;237,1;", "1;2150;237,1;"), V, ["row 2", "'PWM [us]'"]),
    # ---- bec_on_off.csv, endurance.csv (A.6, A.7)
    ("bec_duplicate_time", "motors", sub(E, "65;5091;", "30;5091;"), E, ["row 3", "'time [s]'", "duplicate"]),
    ("bec_rpm_per_volt_negative", "motors", sub(E, "30;5128;5085;415;", "30;5128;5085;-415;"), E,
     ["row 2", "'RPM/V without BEC [rpm/V]'"]),
    ("endurance_voltage_negative", "motors", sub(N, "0,5;11,73", "0,5;-11,73"), N, ["row 2", "'voltage [V]'"]),
    ("endurance_voltage_dot", "motors", sub(N, "0,5;11,73", "0,5;11.73"), N, ["row 2", "'voltage [V]'", "'.'"]),
    ("endurance_time_missing", "motors", sub(N, "0,5;11,73", "-;11,73"), N, ["row 2", "'time [min]'"]),
    # ---- sensor noise logs (apm_imu, apm_compass, apm_baro)
    ("imu_3_samples", "noise", keep_lines(IMU, 5), IMU, ["row 5", "at least 100"]),
    ("compass_3_samples", "noise", keep_lines(MAG, 4), MAG, ["row", "at least 100"]),
    ("baro_3_samples", "noise", keep_lines(BARO, 5), BARO, ["row 5", "at least 100"]),
    ("baro_pressure_absurd", "noise", line(BARO, 3, "1005980000 24.50 60.70"), BARO, ["row 3", "Pressure"]),
    ("baro_temperature_absurd", "noise", line(BARO, 3, "100598 2450.00 60.70"), BARO, ["row 3", "Temperature"]),
    ("baro_log_empty", "noise", write_bytes(BARO, b""), BARO, ["empty"]),
    ("baro_log_is_a_folder", "noise", make_dir(BARO), BARO, ["folder"]),
    ("imu_log_missing", "noise", lambda camp: (camp / IMU).unlink(), IMU, ["file not found"]),
]


@pytest.mark.parametrize("case,stage,mutate,fname,frags", CASES, ids=[c[0] for c in CASES])
def test_malformed_campaign_is_refused(tmp_path, capsys, good_run, case, stage, mutate, fname, frags):
    camp = tmp_path / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    out = tmp_path / "out"
    shutil.copytree(good_run, out)
    mutate(camp)
    raw_before, out_before = tree_hash(camp), tree_hash(out)
    rc, _, err = _run([stage, "--campaign", camp, "--out", out], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1, err
    assert fname in lines[0], lines[0]
    for f in frags:
        assert f in lines[0], (f, lines[0])
    assert tree_hash(camp) == raw_before, "the campaign folder was modified"
    assert tree_hash(out) == out_before, "previous outputs were modified"


def test_log_larger_than_the_limit_is_refused(tmp_path, capsys, good_run, monkeypatch):
    from aliv3_ident.ingest import readers

    camp = tmp_path / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    out = tmp_path / "out"
    shutil.copytree(good_run, out)
    monkeypatch.setattr(readers, "MAX_LOG_BYTES", 50_000)
    before = tree_hash(out)
    rc, _, err = _run(["noise", "--campaign", camp, "--out", out], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert ".log" in err and "at most 50000 bytes" in err
    assert tree_hash(out) == before


@pytest.mark.parametrize("where", ["campaign", "inside", "contains", "file", "under_file"])
def test_bad_out_folder_is_refused(tmp_path, capsys, where):
    camp = tmp_path / "c" / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    out = {"campaign": camp, "inside": camp / "out", "contains": tmp_path / "c",
           "file": tmp_path / "out.txt", "under_file": tmp_path / "out.txt" / "sub"}[where]
    (tmp_path / "out.txt").write_text("keep me")
    before = tree_hash(tmp_path)
    rc, _, err = _run(["inertia", "--campaign", camp, "--out", out], capsys)
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and "'--out'" in err and str(out) in err
    assert tree_hash(tmp_path) == before


def test_alias_bomb_is_refused_fast(tmp_path, capsys):
    camp = tmp_path / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    (camp / "bench.yaml").write_text(BOMB + "campaign: bomb\n", encoding="utf-8")
    assert len(BOMB) < 600
    t0 = time.process_time()
    rc, _, err = _run(["inertia", "--campaign", camp, "--out", tmp_path / "out"], capsys)
    assert time.process_time() - t0 < 1.0
    assert rc == 2 and "alias" in err and "bench.yaml" in err
    assert not (tmp_path / "out").exists()


def test_legitimate_alias_still_works():
    from aliv3_ident.ingest.campaign import load_campaign

    c = load_campaign(THESIS_CAMPAIGN)
    ds = c.bench["sensors"]["datasheet"]
    users = [l for l in c.logs.values() if "datasheet" in l.meta]
    assert len(users) == 4
    assert all(l.meta["datasheet"] == ds for l in users)
    assert ds["adc"]["bits"] == 12


def test_mass_in_grams_is_read_as_grams():
    from aliv3_ident.ingest.bench_values import bench_value

    assert bench_value({"vehicle": {"mass": {"value": 1903, "unit": "g"}}}, "vehicle.mass", "kg") == pytest.approx(1.903)
    assert bench_value({"vehicle": {"mass": {"value": 1.903, "unit": "kg"}}}, "vehicle.mass", "kg") == pytest.approx(1.903)


def test_mass_in_grams_loads(tmp_path):
    from aliv3_ident.ingest.bench_values import bench_value
    from aliv3_ident.ingest.campaign import load_campaign

    camp = tmp_path / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    p = camp / "bench.yaml"
    p.write_text(p.read_text(encoding="utf-8").replace(MASS, "mass: {value: 1903, unit: g"), encoding="utf-8")
    c = load_campaign(camp)
    assert bench_value(c.bench, "vehicle.mass", "kg") == pytest.approx(1.903)


def test_enough_classes():
    assert len(CASES) >= 60
    kinds = {c[3] for c in CASES}
    assert {B, I, P, T, S, V, E, N, IMU, MAG, BARO} <= kinds
