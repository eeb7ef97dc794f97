"""Command line: ``python pipeline.py [COMMAND] [options]`` (also installed as ``aliv3-ident``).

Commands: ``run`` (default) runs every stage; ``init DIR`` writes a bench.yaml draft for the logs
in DIR; ``list`` shows the stages and whether each is up to
date; ``show [KEY]`` prints params.yaml or one dotted key (``validation.*`` keys read the model
stages' results); ``simulate`` runs one scenario; any stage name runs that stage and what it needs.
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import sys
from pathlib import Path

DEFAULT_CAMPAIGN = Path("data") / "raw" / "aliv3_2013"


def project_root() -> Path:
    """Where ``data/`` lives: $ALIV3_ROOT; else the current folder when it holds the default
    campaign; else the checkout this package runs from (so the commands work from any folder)."""
    if os.environ.get("ALIV3_ROOT"):
        return Path(os.environ["ALIV3_ROOT"])
    cwd = Path.cwd()
    if (cwd / DEFAULT_CAMPAIGN / "bench.yaml").exists():
        return cwd
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / DEFAULT_CAMPAIGN / "bench.yaml").exists():
        return checkout
    return cwd


#: What each scenario flies (default duration); ``simulate --list-scenarios`` prints these lines.
SCENARIO_HELP = {
    "open_loop": "Figure 4.1: no controller, the rotors held at the hover trim; the state drifts away (5 s)",
    "lqr12_steps": "Figure 4.4: 12-state LQR following steps of X, Y, Z and psi; psi does not follow (25 s)",
    "hover6": "Figure 4.7: 6-state continuous LQR holding -1 m from rest, attitude statistics (20 s)",
    "hover6_perturbed": "Figure 4.9: 6-state continuous LQR hovering at -1 m, phi and theta kicked by 0.2 rad "
                        "at 2 s (12 s)",
    "hover6_ic": "Figure 4.8: 6-state continuous LQR from Z = -2 m, phi = theta = 0.2 rad (10 s)",
    "hover6_noquant": "Figure 4.10: as hover6 without the 1 us PWM quantiser (20 s)",
    "hover6_discrete": "Figure 4.11: 6-state discrete LQR (lqrd, 50 Hz) holding -1 m from rest (20 s)",
    "hover6_discrete_ic": "Figure 4.12: 6-state discrete LQR (50 Hz) from Z = -2 m, phi = theta = 0.2 rad (10 s)",
    "hover6_ic_lag": "as hover6_ic with the assumed first-order motor lag (actuator.time_constant) (10 s)",
    "tilt_yaw_step": "tilt-rotor: a 30 deg yaw step at 1 s made by tilting the swivel arms, servos modelled (8 s)",
    "tilt_forward": "tilt-rotor: ramp to 1 m/s forward flight with a level body, servos modelled (12 s)",
    "tilt_position_hold": "tilt-rotor: position hold from X = +0.5 m, Y = -0.5 m with sensor and GPS noise (20 s)",
}


def scenario_names() -> dict:
    """Every scenario ``simulate`` knows: name -> one line (the Chapter 4 ones and the tilt ones)."""
    from sim.analysis.scenarios import SCENARIOS
    from sim.tilt.control import SCENARIOS as TILT

    names = {n: SCENARIO_HELP.get(n) or getattr(v, "description", "") or "Chapter 4 scenario"
             for n, v in SCENARIOS.items()}
    names.update({f"tilt_{n}": SCENARIO_HELP.get(f"tilt_{n}") or f"tilt-rotor scenario ({n.replace('_', ' ')})"
                  for n in TILT})
    return names


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--campaign", metavar="DIR", help=f"campaign folder with bench.yaml (default {DEFAULT_CAMPAIGN})")
    p.add_argument("--out", metavar="DIR", help="output folder (default data/processed/<campaign name>)")
    p.add_argument("--force", action="store_true", help="recompute even when up to date")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines or bar; warnings, errors and the summary still print")
    p.add_argument("-j", "--jobs", type=_positive, default=None, metavar="N",
                   help="stages run side by side, each in a worker process (default: the CPUs, at most 4; "
                        "1 runs every stage in this process)")


def _positive(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def program_name() -> str:
    """The name the program was started by (``pipeline.py``, ``aliv3-ident``), for usage and hints."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    if name in ("", "-c", "__main__.py") or name.startswith(("pytest", "py.test")):
        return "aliv3-ident"
    return name


def _run_hint() -> str:
    name = program_name()
    return f"python {name}" if name.endswith(".py") else name


class _VersionAction(argparse.Action):
    """``--version``: the package version and the code hash the stages are keyed on (computed only then)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from aliv3_ident import __version__
        from aliv3_ident.pipeline.hashing import code_hash

        print(f"{parser.prog} {__version__} (code {code_hash()[:12]})")
        parser.exit()


def _json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true",
                   help="print the end-of-run summary as one JSON object on stdout (progress goes to stderr)")


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``python pipeline.py`` (one sub-command per stage)."""
    from aliv3_ident.pipeline.graph import STAGES

    prog = program_name()
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Stages (in order):\n" + "\n".join(f"  {s.name:<11} {s.help}" for s in STAGES))
    ap.add_argument("--version", action=_VersionAction, help="print the package version and code hash, and exit")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("run", help="run every stage (only what changed)")
    _common(p)
    _json_flag(p)
    p.add_argument("--strict", action="store_true",
                   help="exit 3 when the validation verdict is not PASS or nothing was identified")
    p.add_argument("--mc-n", type=_positive, default=None, metavar="N",
                   help="Monte Carlo vehicles of this run, the verdict's and the report's (default: "
                        "settings.montecarlo.n of bench.yaml, else 200)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="local worker processes for Monte Carlo")
    p.add_argument("--dask", metavar="ADDRESS", help="send Monte Carlo batches to this Dask scheduler")
    p = sub.add_parser("init", help="write a commented bench.yaml draft for the logs in DIR (never overwrites one)")
    p.add_argument("folder", metavar="DIR", help="folder holding the logs (RCbenchmark/Tyto CSV, UIUC .txt, "
                                                 "ULog, DataFlash .BIN, tidy or sensor CSV)")
    p = sub.add_parser("list", help="list the stages and whether each is up to date")
    _common(p)
    p = sub.add_parser("show", help="print params.yaml, or one dotted KEY (quantities print their SI value)")
    _common(p)
    p.add_argument("key", nargs="?", default="", help="e.g. vehicle.inertia.Ixx, motors.1.hover_pwm, validation.verdict")
    p = sub.add_parser("simulate", help="simulate one scenario from params.yaml")
    _common(p)
    p.add_argument("--scenario", help="scenario name (see --list-scenarios)")
    p.add_argument("--list-scenarios", action="store_true", help="list the scenario names and exit")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="seconds")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--params", metavar="PATH", help="params.yaml to use (default the campaign's)")
    for s in STAGES:
        p = sub.add_parser(s.name, help=s.help)
        _common(p)
        _json_flag(p)
        if s.name == "export":
            p.add_argument("--format", default="all",
                           choices=["json", "matlab", "rotorpy", "gazebo", "gz", "urdf", "px4", "all"])
        if s.name in ("validate",):
            p.add_argument("--strict", action="store_true",
                           help="exit 3 when the verdict is not PASS or nothing was identified")
        if s.name == "montecarlo":
            p.add_argument("--n", type=int, default=None, help="number of vehicles (default 200)")
            p.add_argument("--workers", type=int, default=None, help="local worker processes")
            p.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler address")
            p.add_argument("--seed", type=int, default=None)
    return ap


def parse_args(ap: argparse.ArgumentParser, argv: list):
    """Parse ``argv``; an unknown option is reported by its own sub-command's usage, with the closest
    valid option (``simulate --scenaro`` -> "did you mean --scenario?"), exit 2; an unknown command
    names the closest one.

    Parameters
    ----------
    ap : argparse.ArgumentParser
        The program's parser (with its sub-commands).
    argv : list of str
        The command line without the program name.
    """
    subs = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    if argv and not argv[0].startswith("-") and argv[0] not in subs.choices:
        close = difflib.get_close_matches(argv[0], list(subs.choices), n=1, cutoff=0.6)
        ap.error(f"unknown command '{argv[0]}'" + (f"; did you mean '{close[0]}'?" if close else "")
                 + f" (commands: {', '.join(subs.choices)})")
    args, extra = ap.parse_known_args(argv)
    if not extra:
        return args
    parser = subs.choices.get(args.command, ap)
    opts = sorted({o for a in parser._actions for o in a.option_strings})
    hints = []
    for x in extra:
        if x.startswith("-"):
            close = difflib.get_close_matches(x.split("=", 1)[0], opts, n=1, cutoff=0.6)
            if close:
                hints.append(f"{x}: did you mean {close[0]}?")
    parser.error(f"unrecognized arguments: {' '.join(extra)}" + ("; " + "; ".join(hints) if hints else ""))


def _paths(args):
    root = project_root()
    camp = Path(args.campaign) if args.campaign else root / DEFAULT_CAMPAIGN
    return camp


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 a bug, 2 bad input, 3 FAIL under --strict, 4 the
    system refused a write, 128 + N after signal N; see :mod:`aliv3_ident.pipeline.exits`).

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``); without a command ``run`` is meant.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version"):
        argv = ["run"] + argv
    args = parse_args(ap, argv)
    from aliv3_ident.pipeline.exits import exit_line, interrupt_on_signals, interrupted_line

    try:
        with interrupt_on_signals():           # SIGTERM and SIGHUP like SIGINT
            return _dispatch(args)
    except KeyboardInterrupt as e:
        code, msg = interrupted_line(e)
        print(msg, file=sys.stderr)
        return code
    except BrokenPipeError:          # output piped into head/less that closed early: not an error
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except Exception as e:  # noqa: BLE001 - one clear line for the user, not a traceback
        code, msg = exit_line(e)
        if code == 1 and os.environ.get("ALIV3_DEBUG"):
            raise
        print(msg, file=sys.stderr)
        return code


def console(argv=None) -> None:
    """The command line as a program (``pipeline.py``, ``aliv3-ident``): :func:`main`, then exit
    without Python's teardown.

    Once :func:`main` has returned, every output is committed and every file closed; what is left
    is the interpreter freeing each object of pandas, pyarrow and the run one by one (0.1-0.2 s of
    a run, measured), which nothing needs: the standard streams are flushed and the ``atexit``
    handlers run, then the process exits with :func:`main`'s code.  An exception that escapes
    :func:`main` (``SystemExit`` of ``--help`` or of a usage error) exits the ordinary way.

    Parameters
    ----------
    argv : list of str, optional
        As for :func:`main`.
    """
    import atexit

    code = main(argv)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):     # a closed pipe: nothing more can reach it
            pass
    atexit._run_exitfuncs()
    os._exit(code)


def check_out_dir(out: Path, campaign_root: Path) -> None:
    """Refuse an output folder that is, is inside or contains the campaign folder (which is never
    written), or that is a file or lies under one (InputError naming ``--out``).

    Parameters
    ----------
    out : Path
        The ``--out`` folder.
    campaign_root : Path
        The campaign folder.
    """
    from aliv3_ident.core.errors import InputError

    o, c = Path(out).resolve(), Path(campaign_root).resolve()
    if o == c or o.is_relative_to(c):
        raise InputError("the output folder must not be the campaign folder or inside it "
                         f"({c} is never written)", file=out, column="--out")
    if c.is_relative_to(o):
        raise InputError(f"the output folder must not contain the campaign folder {c}", file=out, column="--out")
    for p in (o, *o.parents):
        if p.exists():
            if not p.is_dir():
                what = "is a file" if p == o else f"lies under the file {p}"
                raise InputError(f"the output folder {what}; give a folder", file=out, column="--out")
            break


def _dispatch(args) -> int:
    from aliv3_ident.ingest.campaign import load_campaign

    if args.command == "init":    # no campaign yet: aliv3_ident/pipeline/init.py writes its bench.yaml
        from aliv3_ident.pipeline.init import init_command
        return init_command(args, run_hint=_run_hint())
    camp_dir = _paths(args)
    campaign = load_campaign(camp_dir)
    out = Path(args.out) if args.out else project_root() / "data" / "processed" / campaign.name
    check_out_dir(out, campaign.root)
    if (out / "RUNNING").exists() and args.command in ("show", "list"):
        print(f"warning: {out} is incomplete: the last run did not finish, so its outputs may not belong "
              "together (run again)", file=sys.stderr)
    if args.command == "show":
        return _show(out, args.key)
    from aliv3_ident.pipeline.runner import Runner
    from aliv3_ident.pipeline.graph import STAGES

    options = {}
    if getattr(args, "format", None):
        options["export"] = {"format": args.format}
    mc = {}
    for k, a in (("n", "n"), ("workers", "workers"), ("dask", "dask"), ("seed", "seed")):
        v = getattr(args, a, None)
        if v is not None and args.command in ("run", "montecarlo"):
            mc[k] = v
    if mc:
        options["montecarlo"] = mc
    # run --mc-n sets the pipeline's own Monte Carlo (the verdict and the report use it), as
    # settings.montecarlo.n in bench.yaml would; montecarlo --n makes a variant kept apart
    settings = {"montecarlo": {"n": args.mc_n}} if getattr(args, "mc_n", None) is not None else {}
    echo = _echo(args)
    from aliv3_ident.pipeline.parallel import default_jobs

    jobs = getattr(args, "jobs", None) or default_jobs()
    runner = Runner(campaign, out, STAGES, force=getattr(args, "force", False), options=options, settings=settings,
                    echo=echo, jobs=jobs, progress=not getattr(args, "quiet", False))
    if args.command == "list":
        for name, status, help_ in runner.status():
            print(f"{name:<12} {status:<11} {help_}")
        return 0
    if args.command == "simulate":
        return _simulate(runner, args)
    targets = None if args.command == "run" else [args.command]
    runner.run(targets)
    return _report_run(out, args, runner.order(targets))


def _echo(args):
    """Where the runner's lines go: stdout; stderr under ``--json`` (stdout holds the JSON); under
    ``-q`` only the warnings (on stderr), never the progress."""
    quiet, to_err = getattr(args, "quiet", False), getattr(args, "json", False)

    def echo(*a, **k):
        text = " ".join(map(str, a))
        if quiet and not text.lstrip().startswith("warning"):
            return
        print(text, file=sys.stderr if (quiet or to_err) else sys.stdout, flush=True)
    return echo


def _report_run(out: Path, args, names: list) -> int:
    """After ``run`` or a stage: what the run found (summary, ``--json``), the command's own lines
    (export: the files; montecarlo: each controller's success rate; linearize: the ranks) and the exit
    code (3 under ``--strict`` when the verdict is not PASS or nothing was identified)."""
    from aliv3_ident.report.summary import collect_summary, fmt_failed, format_summary

    s = collect_summary(out, names)
    strict = getattr(args, "strict", False)
    if s["n_identified"] == 0:
        print("warning: nothing was identified: every identification stage was skipped or found no data "
              "(see the skipped stages)", file=sys.stderr)
    extra = _command_lines(out, args.command)
    if getattr(args, "json", False):
        s["command"] = args.command
        s.update(extra)
        print(json.dumps(s, indent=1, default=str))
    else:
        for line in extra.get("lines", []):
            print(line)
        if args.command == "run" or "validate" in names and args.command == "validate":
            print(format_summary(s))
        else:
            print(f"outputs in {out}")
    if strict:
        if s["n_identified"] == 0:
            print("--strict: nothing was identified", file=sys.stderr)
            return 3
        if s["verdict"] != "PASS":
            for f in s["failed"]:
                print(f"failed {fmt_failed(f)}", file=sys.stderr)
            print(f"validation verdict: {s['verdict'] or 'none'} (--strict)", file=sys.stderr)
            return 3
    return 0


def _command_lines(out: Path, command: str) -> dict:
    """The lines a command prints besides the summary, and the same as JSON-able data."""
    if command == "export":
        files = (_validation(out, ["export"]).get("exports") or {}).get("files") or []
        return {"exports": [str(out / f) for f in files],
                "lines": ["exported: " + (", ".join(str(out / f) for f in files) if files else "no files")]}
    if command == "montecarlo":
        ctl = (_validation(out, ["montecarlo"]).get("montecarlo") or {}).get("controllers") or {}
        lines = []
        for name, c in ctl.items():
            lo, hi = (c.get("ci95") or [None, None])[:2]
            lines.append(f"{name}: success {c.get('n_success')}/{c.get('n')} = {c.get('success_rate', 0):.3f}"
                         + (f", Wilson 95 % [{lo:.3f}, {hi:.3f}]" if lo is not None else ""))
        return {"montecarlo": ctl and {n: {k: c.get(k) for k in ("n", "n_success", "success_rate", "ci95")}
                                       for n, c in ctl.items()}, "lines": lines}
    if command == "linearize":
        return _linearization_lines(out)
    return {}


def _linearization_lines(out: Path) -> dict:
    """The ranks, each with how it was computed, and where the matrices were written."""
    r = _validation(out, ["linearize"])
    lines, ranks = [], {}
    cs = (r.get("controllability") or {}).get("rank", r.get("controllability_rank"))
    fd = (r.get("controllability_finite_difference") or {}).get("rank")
    obs = (r.get("observability") or {}).get("rank", r.get("observability_rank"))
    n = len(r.get("state_names") or []) or 12
    rule = r.get("rank_tolerance_rule", "numpy matrix_rank default tolerance")
    if cs is not None:
        ranks["controllability_rank"] = cs
        lines.append(f"controllability rank {cs} of {n}: A, B by {r.get('jacobian_method', 'complex-step')} "
                     f"derivatives (exact to rounding), rank tolerance {rule}")
    if fd is not None:
        ranks["controllability_rank_finite_difference"] = fd
        f = r.get("controllability_finite_difference") or {}
        sv, tol = (f.get("singular_values") or [None])[-1], f.get("tol")
        at = f" (smallest singular value {sv:.2g} against the tolerance {tol:.2g})" if sv is not None and tol else ""
        lines.append(f"controllability rank {fd} of {n} with A, B by finite differences: their truncation error "
                     f"lifts singular values that are zero in exact arithmetic above the tolerance{at}; an "
                     "artefact, reported to show why the complex step is used")
    if obs is not None:
        ranks["observability_rank"] = obs
        lines.append(f"observability rank {obs} of {n} (complex-step A, C)")
    for d in r.get("uncontrollable_directions") or []:
        lines.append(f"  uncontrollable direction: {d}")
    files = sorted((out / "linearization").glob("*.csv"))
    if files:
        lines.append("matrices (CSV): " + ", ".join(str(f) for f in files))
    return {"linearization": ranks, "lines": lines}


def _validation(out: Path, stages=None) -> dict:
    """Merged ``results`` of the model stages (what ``show validation.*`` reads), or of ``stages``."""
    from aliv3_ident.pipeline.graph import MODEL_STAGES

    merged = {}
    for name in stages or MODEL_STAGES:
        p = out / "stages" / name / "result.json"
        if p.exists():
            r = json.loads(p.read_text()).get("results") or {}
            if isinstance(r, dict):
                merged.update(r)
    return merged


def _show(out: Path, key: str) -> int:
    import yaml

    from aliv3_ident.core.lookup import get_path
    from aliv3_ident.model.params import format_node

    if key == "validation" or key.startswith("validation."):
        data = {"validation": _validation(out)}
        if not data["validation"]:
            print(f"error: no validation results in {out}; run '{_run_hint()} run' first", file=sys.stderr)
            return 1
    else:
        path = out / "params.yaml"
        if not path.exists():
            print(f"error: {path} not found; run '{_run_hint()} run' first", file=sys.stderr)
            return 1
        data = yaml.safe_load(path.read_text())
        if not key:
            print(path.read_text(), end="")
            return 0
        head = key.split(".")[0]
        if head not in data:
            # not a params.yaml key: a stage result (tilt.*, montecarlo.controllers, holdout.criteria, ...)
            from aliv3_ident.pipeline.graph import STAGES

            names = [s_.name for s_ in STAGES]
            results = _validation(out, names)
            if head in results:
                data = results
            elif head in names:                       # <stage>.<key>: that stage's own results
                data = {head: _validation(out, [head])}
    try:
        node = get_path(data, key)
    except KeyError as e:
        print(f"error: unknown key '{e.args[0]}'" + (f" (in '{key}')" if e.args[0] != key else "")
              + _key_hint(data, e.args[0]), file=sys.stderr)
        return 1
    print(format_node(node))
    return 0


def _key_hint(data: dict, missing: str) -> str:
    """"; did you mean 'vehicle.inertia.Ixx'?" for a missing dotted key, from the keys beside it."""
    from aliv3_ident.core.lookup import get_path

    parent, _, last = missing.rpartition(".")
    node = get_path(data, parent, None) if parent else data
    if not isinstance(node, dict) or not node:
        return ""
    keys = [str(k) for k in node]
    close = difflib.get_close_matches(last, keys, n=1, cutoff=0.5) \
        or [k for k in keys if k.lower() == last.lower()]
    if close:
        return f"; did you mean '{parent + '.' if parent else ''}{close[0]}'?"
    return f" (known here: {', '.join(keys[:20])}{', ...' if len(keys) > 20 else ''})"


def _simulate_tilt(vehicle, name: str, duration, seed: int) -> dict:
    """One tilt-rotor scenario as a stage-shaped dict (results, tables, figures)."""
    import pandas as pd

    from sim.tilt.control import design_tilt, run_tilt_scenario
    from sim.stages.tilt import _figure, scenario_metrics

    run = run_tilt_scenario(design_tilt(vehicle), name, seed=seed, duration=duration)
    cols = ["u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s", "x_m", "y_m", "z_m",
            "phi_rad", "theta_rad", "psi_rad"]
    df = pd.DataFrame(run["x"], columns=cols)
    df.insert(0, "time_s", run["t"])
    return {"results": {name: scenario_metrics(run)}, "tables": {"trajectory": df}, "figures": {name: _figure(run)}}


def _simulate(runner, args) -> int:
    import io

    from aliv3_ident.pipeline.runner import atomic_write_bytes

    from aliv3_ident.core.errors import InputError
    from sim.stages.chapter4 import simulate_scenario
    from sim.plant.params import ParamsError, load_params

    names = scenario_names()
    if args.list_scenarios:
        for n, what in names.items():
            print(f"{n:<22} {what}")
        return 0
    if not args.scenario or args.scenario not in names:
        close = difflib.get_close_matches(args.scenario or "", list(names), n=1, cutoff=0.6)
        raise InputError((f"option --scenario: unknown scenario '{args.scenario}'" if args.scenario
                          else "option --scenario is missing: name a scenario")
                         + (f"; did you mean '{close[0]}'?" if close else "")
                         + f" (scenarios: {', '.join(names)}; see --list-scenarios)")
    params = Path(args.params) if args.params else runner.out / "params.yaml"
    if not args.params:
        runner.run(["params"])
    try:
        vehicle = load_params(params)
    except ParamsError as e:
        raise InputError(str(e), file=params) from None
    if args.scenario.startswith("tilt_"):
        res = _simulate_tilt(vehicle, args.scenario[len("tilt_"):], args.duration, args.seed)
    else:
        res = simulate_scenario(vehicle, args.scenario, duration=args.duration, seed=args.seed)
    d = runner.out / "simulations" / f"{args.scenario}_seed{args.seed}"
    for name, df in res.get("tables", {}).items():
        buf = io.BytesIO()
        df.to_parquet(buf)
        atomic_write_bytes(d / f"{name}.parquet", buf.getvalue())
    from sim.util import png_bytes

    for name, fig in res.get("figures", {}).items():
        atomic_write_bytes(d / f"{name}.png", png_bytes(fig))
    print(json.dumps(res.get("results", {}), indent=2, default=str))
    print(f"trajectory and figure in {d}")
    return 0
