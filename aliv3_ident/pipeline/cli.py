"""Command line: ``python pipeline.py [COMMAND] [options]`` (also installed as ``aliv3-ident``).

Commands: ``run`` (default) runs every stage; ``list`` shows the stages and whether each is up to
date; ``show [KEY]`` prints params.yaml or one dotted key (``validation.*`` keys read the model
stages' results); ``simulate`` runs one scenario; any stage name runs that stage and what it needs.
"""

from __future__ import annotations

import argparse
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


def scenario_names() -> dict:
    """Every scenario ``simulate`` knows: name -> one line (the Chapter 4 ones and the tilt ones)."""
    from sim.analysis.scenarios import SCENARIOS
    from sim.tilt.control import SCENARIOS as TILT

    names = {n: (getattr(v, "description", "") or getattr(v, "title", "") or "Chapter 4 scenario")
             for n, v in SCENARIOS.items()}
    names.update({f"tilt_{n}": f"tilt-rotor scenario ({n.replace('_', ' ')}, GPS and servos)" for n in TILT})
    return names


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--campaign", metavar="DIR", help=f"campaign folder with bench.yaml (default {DEFAULT_CAMPAIGN})")
    p.add_argument("--out", metavar="DIR", help="output folder (default data/processed/<campaign name>)")
    p.add_argument("--force", action="store_true", help="recompute even when up to date")
    p.add_argument("-q", "--quiet", action="store_true", help="print only errors and the summary")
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


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``python pipeline.py`` (one sub-command per stage)."""
    from aliv3_ident.pipeline.graph import STAGES

    ap = argparse.ArgumentParser(prog="pipeline.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Stages (in order):\n" + "\n".join(f"  {s.name:<11} {s.help}" for s in STAGES))
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("run", help="run every stage (only what changed)")
    _common(p)
    p.add_argument("--strict", action="store_true", help="exit 3 when the validation verdict is FAIL")
    p.add_argument("--mc-n", type=int, default=None, metavar="N", help="Monte Carlo vehicles (default 200)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="local worker processes for Monte Carlo")
    p.add_argument("--dask", metavar="ADDRESS", help="send Monte Carlo batches to this Dask scheduler")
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
        if s.name == "export":
            p.add_argument("--format", default="all",
                           choices=["json", "matlab", "rotorpy", "gazebo", "gz", "urdf", "px4", "all"])
        if s.name in ("validate",):
            p.add_argument("--strict", action="store_true", help="exit 3 when the verdict is FAIL")
        if s.name == "montecarlo":
            p.add_argument("--n", type=int, default=None, help="number of vehicles (default 200)")
            p.add_argument("--workers", type=int, default=None, help="local worker processes")
            p.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler address")
            p.add_argument("--seed", type=int, default=None)
    return ap


def _paths(args):
    root = project_root()
    camp = Path(args.campaign) if args.campaign else root / DEFAULT_CAMPAIGN
    return camp


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 internal error, 2 bad input, 3 FAIL under --strict).

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``); without a command ``run`` is meant.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help"):
        argv = ["run"] + argv
    args = ap.parse_args(argv)
    try:
        return _dispatch(args)
    except KeyboardInterrupt:
        print("interrupted; previous complete outputs are kept", file=sys.stderr)
        return 130
    except BrokenPipeError:          # output piped into head/less that closed early: not an error
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except Exception as e:  # noqa: BLE001 - one clear line for the user, not a traceback
        from aliv3_ident.core.errors import InputError, StageError

        if isinstance(e, (InputError, StageError)):
            print(f"error: {e}", file=sys.stderr)
            return 2
        if os.environ.get("ALIV3_DEBUG"):
            raise
        print(f"error: {type(e).__name__}: {e} (set ALIV3_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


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
    for k, a in (("n", "n"), ("n", "mc_n"), ("workers", "workers"), ("dask", "dask"), ("seed", "seed")):
        v = getattr(args, a, None)
        if v is not None and args.command in ("run", "montecarlo"):
            mc[k] = v
    if mc:
        options["montecarlo"] = mc
    echo = (lambda *a, **k: None) if getattr(args, "quiet", False) else print
    from aliv3_ident.pipeline.parallel import default_jobs

    jobs = getattr(args, "jobs", None) or default_jobs()
    runner = Runner(campaign, out, STAGES, force=getattr(args, "force", False), options=options, echo=echo,
                    jobs=jobs, progress=not getattr(args, "quiet", False))
    if args.command == "list":
        for name, status, help_ in runner.status():
            print(f"{name:<12} {status:<11} {help_}")
        return 0
    if args.command == "simulate":
        return _simulate(runner, args)
    targets = None if args.command == "run" else [args.command]
    runner.run(targets)
    names = runner.order(targets)
    if "validate" in names:
        v = _validation(out).get("verdict")
        if v:
            print(f"validation verdict: {v}")
    if getattr(args, "strict", False):
        v = _validation(out).get("verdict")
        if v != "PASS":
            print(f"validation verdict: {v} (--strict)", file=sys.stderr)
            return 3
    if args.command == "linearize":
        _print_linearization(out)
    print(f"outputs in {out}")
    return 0


def _print_linearization(out: Path) -> None:
    """Ranks (with the smallest singular values) and where the matrices were written."""
    r = _validation(out, ["linearize"])
    for key, val in sorted(r.items()):
        if isinstance(val, dict):
            for k2, v2 in val.items():
                if "rank" in k2 and not isinstance(v2, (dict, list)):
                    print(f"{key}.{k2}: {v2}")
    files = sorted((out / "linearization").glob("*.csv"))
    if files:
        print("matrices (CSV): " + ", ".join(str(f) for f in files))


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
            print(f"error: no validation results in {out}; run 'python pipeline.py run' first", file=sys.stderr)
            return 1
    else:
        path = out / "params.yaml"
        if not path.exists():
            print(f"error: {path} not found; run 'python pipeline.py run' first", file=sys.stderr)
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
        print(f"error: unknown key '{e.args[0]}'" + (f" (in '{key}')" if e.args[0] != key else ""), file=sys.stderr)
        return 1
    print(format_node(node))
    return 0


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
        raise InputError(("unknown scenario '%s'" % args.scenario if args.scenario else "no --scenario given")
                         + "; valid: " + ", ".join(names), column="--scenario")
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
