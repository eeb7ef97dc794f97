"""Faults survived: a failing stage, a refused write or a signal leave the previous outputs byte-identical,
with exit 2 for bad input, 4 for a write the system refused, 1 (and the advice to report it) for a bug.

The cases run the cheap stages on copies of the default campaign, in-process, into a copy of a good
run's output folder, except those that need a process of their own (a file size limit, a signal).
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from campaign_helpers import ROOT, THESIS_CAMPAIGN, tree_hash

CAMP = "aliv3_2013"


def _run(args, capsys):
    from aliv3_ident.pipeline.cli import main

    capsys.readouterr()
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, [ln for ln in cap.err.splitlines() if ln.strip() and not ln.startswith("  warning")]


@pytest.fixture(scope="module")
def good_params(tmp_path_factory):
    """One good run up to params.yaml (inertia, motors, propellers, hover, ...), copied by each case."""
    from aliv3_ident.pipeline.cli import main

    base = tmp_path_factory.mktemp("good_params")
    camp = base / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    out = base / "out"
    assert main(["params", "--campaign", str(camp), "--out", str(out), "-q", "-j", "1"]) == 0
    assert (out / "params.yaml").exists() and (out / "stages" / "hover" / "result.json").exists()
    return out


@pytest.fixture
def case(tmp_path, good_params):
    """(campaign copy, output folder copy of the good run) for one case."""
    camp = tmp_path / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    out = tmp_path / "out"
    shutil.copytree(good_params, out)
    return camp, out


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text(encoding="utf-8")
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


# ------------------------------------------------------------------ a stage that raises replaces nothing
def test_a_typo_that_fails_params_leaves_every_output(case, capsys):
    camp, out = case
    _edit(camp / "bench.yaml", "\nvehicle:\n", "\nvehicel:\n")
    before = tree_hash(out)
    rc, _, err = _run(["params", "--campaign", camp, "--out", out, "-q", "-j", "1"], capsys)
    assert rc == 2, err
    assert len(err) == 1 and "bench.yaml" in err[0] and "vehicle" in err[0], err
    assert tree_hash(out) == before          # stages/hover/result.json, manifest.json: untouched; no RUNNING


def test_a_printed_inertia_below_the_rigs_is_refused_before_params_yaml(case, capsys):
    camp, out = case
    _edit(camp / "bench.yaml", "    prism_inertia_kg_m2: 0.0051\n",
          "    prism_inertia_kg_m2: 0.0051\n    total_from: printed\n")
    _edit(camp / "inertia_oscillations.csv", "4,63;0,1328;0,1208", "4,63;0,1328;0,05")
    before = tree_hash(out)
    rc, _, err = _run(["params", "--campaign", camp, "--out", out, "-q", "-j", "1"], capsys)
    assert rc == 2, err
    assert len(err) == 1 and "vehicle.inertia.Ixx" in err[0] and "-0.0341" in err[0], err
    assert tree_hash(out) == before


def _raise_bug(inp):
    raise ZeroDivisionError("deliberate bug")


def test_a_bug_in_a_stage_is_exit_1_with_the_advice_to_report_it(case, capsys, monkeypatch):
    import dataclasses

    from aliv3_ident.pipeline import graph

    camp, out = case
    monkeypatch.setattr(graph, "STAGES", [dataclasses.replace(s, func=_raise_bug) if s.name == "inertia" else s
                                          for s in graph.STAGES])
    before = tree_hash(out)
    rc, _, err = _run(["inertia", "--campaign", camp, "--out", out, "-q", "--force", "-j", "1"], capsys)
    assert rc == 1, err
    assert len(err) == 1 and "stage 'inertia' failed: ZeroDivisionError" in err[0] and "report" in err[0], err
    assert tree_hash(out) == before


# ------------------------------------------------------------------ the world refuses a write: exit 4
@pytest.mark.parametrize("code,words", [(errno.ENOSPC, "no space left"), (errno.EROFS, "read-only"),
                                        (errno.EACCES, "permission denied"), (errno.EDQUOT, "quota")])
def test_a_refused_write_is_exit_4_naming_the_path_and_the_fix(case, capsys, monkeypatch, code, words):
    from aliv3_ident.pipeline import runner

    camp, out = case
    real = runner.atomic_write_bytes

    def refuse(path, data):
        if str(path).endswith("result.json") or str(path).endswith(".png"):
            raise OSError(code, os.strerror(code), str(path))
        return real(path, data)

    monkeypatch.setattr(runner, "atomic_write_bytes", refuse)
    before = tree_hash(out)
    rc, _, err = _run(["inertia", "--campaign", camp, "--out", out, "-q", "--force", "-j", "1"], capsys)
    assert rc == 4, err
    assert len(err) == 1 and words in err[0] and "inertia" in err[0] and str(out) in err[0], err
    assert "another --out" in err[0], err
    assert tree_hash(out) == before


def test_the_file_size_limit_is_exit_4_and_keeps_the_outputs(case):
    camp, out = case
    before = tree_hash(out)
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (4000, 4000)); "
            "from aliv3_ident.pipeline.cli import main; "
            f"sys.exit(main(['inertia', '--campaign', {str(camp)!r}, '--out', {str(out)!r}, '-q', '--force', "
            "'-j', '1']))")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    err = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 4, p.stderr
    assert len(err) == 1 and "file too large" in err[0] and "EFBIG" in err[0] and str(out) in err[0], err
    assert tree_hash(out) == before


def test_a_dangling_out_symlink_is_refused_naming_it(tmp_path, capsys):
    camp = tmp_path / CAMP
    shutil.copytree(THESIS_CAMPAIGN, camp)
    out = tmp_path / "link"
    out.symlink_to(tmp_path / "nowhere")
    rc, _, err = _run(["inertia", "--campaign", camp, "--out", out, "-q"], capsys)
    assert rc == 2, err
    assert len(err) == 1 and str(out) in err[0] and "nowhere" in err[0] and "'--out'" in err[0], err
    assert not (tmp_path / "nowhere").exists() and out.is_symlink()


# ------------------------------------------------------------------ inputs that are not regular files
@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_a_log_that_is_not_a_regular_file_is_refused_without_opening_it(case, capsys, kind):
    camp, out = case
    log = camp / "pwm_rpm.csv"
    log.unlink()
    if kind == "fifo":
        os.mkfifo(log)                        # opened, it would block the run forever
    elif kind == "device":
        import stat

        try:                                  # a /dev/zero of its own: read, it would never end
            os.mknod(log, stat.S_IFCHR | 0o666, os.makedev(1, 5))
        except OSError as e:
            pytest.skip(f"cannot create a device node here ({e.strerror})")
    else:
        log.mkdir()
    before = tree_hash(out)
    rc, _, err = _run(["motors", "--campaign", camp, "--out", out, "-q", "-j", "1"], capsys)
    assert rc == 2, err
    what = {"fifo": "named pipe", "device": "character device", "folder": "folder"}[kind]
    assert len(err) == 1 and "pwm_rpm.csv" in err[0], err
    assert what in err[0] or "not a regular file" in err[0], err
    assert tree_hash(out) == before


def test_a_lock_of_the_wrong_type_is_refused_naming_it(case, capsys):
    camp, out = case
    (out / ".lock").unlink()
    (out / ".lock").mkdir()
    before = tree_hash(out)
    rc, _, err = _run(["inertia", "--campaign", camp, "--out", out, "-q", "--force"], capsys)
    assert rc == 2, err
    assert len(err) == 1 and str(out / ".lock") in err[0] and "folder" in err[0], err
    assert tree_hash(out) == before


# ------------------------------------------------------------------ messages stay on one line
def test_a_newline_in_a_file_name_does_not_split_the_error_line(case, capsys):
    camp, out = case
    _edit(camp / "bench.yaml", "path: pwm_rpm.csv", 'path: "pwm\\nrpm.csv"')
    rc, _, err = _run(["motors", "--campaign", camp, "--out", out, "-q", "-j", "1"], capsys)
    assert rc == 2, err
    assert len(err) == 1 and "pwm\\nrpm.csv" in err[0], err


def test_the_collision_message_names_both_campaigns(tmp_path, capsys, good_params):
    other = tmp_path / "elsewhere" / CAMP
    shutil.copytree(THESIS_CAMPAIGN, other)
    _edit(other / "bench.yaml", "\ncampaign: ", "\ncampaign: other_")
    out = tmp_path / "out"
    shutil.copytree(good_params, out)
    before = tree_hash(out)
    rc, _, err = _run(["inertia", "--campaign", other, "--out", out, "-q"], capsys)
    assert rc == 2, err
    m = err[0]
    assert len(err) == 1 and "holds the outputs of the campaign folder" in m, err
    assert "'aliv3_2013'" in m and "'other_aliv3_2013'" in m and str(other) in m, m
    assert tree_hash(out) == before


@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
def test_bench_yaml_that_is_not_a_regular_file_is_refused_without_opening(tmp_path, kind):
    """A named pipe would block open() forever and /dev/zero would be read without end: both exit 2."""
    camp = tmp_path / "camp"
    shutil.copytree(THESIS_CAMPAIGN, camp)
    bench = camp / "bench.yaml"
    bench.unlink()
    if kind == "fifo":
        os.mkfifo(bench)
    else:
        bench.symlink_to("/dev/zero")
    out = subprocess.run([sys.executable, str(ROOT / "pipeline.py"), "params", "--campaign", str(camp), "--out",
                          str(tmp_path / "out"), "-q"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert "bench.yaml" in out.stderr and ("named pipe" in out.stderr or "character device" in out.stderr)
    assert not (tmp_path / "out" / "params.yaml").exists()
