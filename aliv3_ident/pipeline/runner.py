"""The runner: a fixed graph of stages, content-hash caching, atomic outputs and a manifest.

A stage re-runs only when its inputs (raw log bytes, upstream results, params.yaml), its settings or
the code changed.  Every file is written to a temporary name and renamed into place, so an
interrupted run leaves the previous complete outputs.  ``manifest.json`` records, per stage, the
hash key, the input hashes, the settings, the package version, the time taken and the outputs.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from aliv3_ident import __version__
from aliv3_ident.ingest.campaign import Campaign
from aliv3_ident.core.errors import InputError, StageError, printable  # noqa: F401 - re-exported
from aliv3_ident.core.files import require_regular_file
from aliv3_ident.core.results import StageInput, StageResult
from aliv3_ident.pipeline.parallel import compute, fork_available, run_parallel
from aliv3_ident.pipeline.workers import start_pool
from aliv3_ident.pipeline.hashing import code_hash, sha256_file, sha256_json
from aliv3_ident.pipeline.progress import Progress
from aliv3_ident.pipeline.staging import Staging, atomic_write_bytes, atomic_write_text, folder_lock

__all__ = ["StageDef", "Outcome", "Runner", "atomic_write_bytes", "atomic_write_text", "sha256_file",
           "sha256_json", "code_hash", "missing_needs", "RUNNING"]



@dataclass(frozen=True)
class StageDef:
    """A stage: its function, the log kinds it reads and the stages it needs.

    ``role`` is 'identify' (tables in, params tree out), 'params' (writes params.yaml), or 'model'
    (gets the parsed params.yaml in ``StageInput.params``; runs after params).  ``needs`` lists the
    optional packages the stage imports, as ``(module, extra)`` pairs: when one is not installed the
    stage is skipped with "needs MODULE (pip install '.[EXTRA]')".  Any exception raised inside a
    stage is an error with its message, never a skip.

    Attributes
    ----------
    name : str
        Stage name.
    func : callable
        ``func(StageInput) -> StageResult`` (or a dict).
    kinds : tuple of str
        Log kinds it reads.
    after : tuple of str
        Stages it runs after.
    role : str
        'identify', 'params' or 'model'.
    help : str
        One line for ``--help``.
    needs : tuple
        ``(module, extra)`` optional packages.
    defaults : tuple
        ``(option, value)`` pairs of the pipeline's own run of this stage.
    cost : float
        Expected seconds on the reference machine; with ``--jobs`` > 1 the ready stage heading
        the longest expected chain starts first (the last run's seconds are used when known).
    simulates : bool
        It flies the compiled plant: a parallel run that will run it warms the plant in a worker first.
    """

    name: str
    func: Callable
    kinds: tuple = ()
    after: tuple = ()
    role: str = "identify"
    help: str = ""
    needs: tuple = ()
    defaults: tuple = ()        # (option, value) pairs of the pipeline's own run of this stage
    cost: float = 1.0           # expected seconds (reference machine): long chains start first
    simulates: bool = False


@dataclass
class Outcome:
    """What running (or not running) one stage came to.

    Attributes
    ----------
    name : str
        Stage name.
    status : str
        'ran', 'up to date' or 'skipped'.
    seconds : float
        Wall time of the run [s].
    message : str
        Skip reason or note.
    result : StageResult or None
        The stage's result, when it ran.
    """

    name: str
    status: str                 # 'ran' | 'up to date' | 'skipped'
    seconds: float = 0.0
    message: str = ""
    result: StageResult | None = None


def missing_needs(sd: "StageDef") -> str | None:
    """The skip reason when an optional package of ``sd`` is not installed, else None.

    Parameters
    ----------
    sd : StageDef
        The stage.
    """
    for module, extra in sd.needs:
        if importlib.util.find_spec(module) is None:
            return f"needs {module} (pip install '.[{extra}]')"
    return None


EXECUTION_OPTIONS = frozenset({"workers", "dask"})
_UNSET = object()
RUNNING = "RUNNING"


class Runner:
    """Runs the stages of one campaign into ``out`` (``data/processed/<campaign>/``).

    Parameters
    ----------
    campaign : Campaign
        The loaded campaign.
    out : Path
        Output folder.
    stages : iterable of StageDef
        The stages it may run.
    force : bool
        Rerun stages even when up to date.
    options : dict, optional
        Stage name -> command-line options of that stage (an option that changes the result makes
        an ad-hoc variant, kept apart from the pipeline's run: :meth:`variant`).
    settings : dict, optional
        Stage name -> settings of this run over bench.yaml's ``settings`` of that stage (``run
        --mc-n``): the pipeline's run itself, keyed and recorded like bench.yaml settings.
    echo : callable
        Where progress lines go (default ``print``).
    jobs : int
        Stages run at the same time, each in a worker process (1: all in this process).
    progress : bool
        Show the run's progress on stderr (a bar on a terminal, else a line per 10 %).
    """

    def __init__(self, campaign: Campaign, out: Path, stages, *, force: bool = False, options: dict | None = None,
                 settings: dict | None = None, echo=print, jobs: int = 1, progress: bool = False):
        self.c = campaign
        self.settings_override = {k: dict(v) for k, v in (settings or {}).items()}
        self.jobs = max(1, int(jobs))
        self.progress = progress
        self._progress = None
        self.out = Path(out)
        self.stages = {s.name: s for s in stages}
        self.force = force
        self.options = options or {}
        self.echo = echo
        self.manifest_path = self.out / "manifest.json"
        self._staging = Staging(self.out)
        self.manifest = self._load_manifest()
        self._results: dict[str, StageResult] = {}
        self._exiting_pool = None           # the workers of the last run, exiting (run() joins them)
        self._keys: dict[str, str] = {}
        self._raw_hash: dict[str, str] = {}

    # ----------------------------------------------------------------- graph
    def order(self, targets=None) -> list[str]:
        """Stage names in dependency order; with ``targets`` only those and what they need."""
        seen, out = set(), []

        def visit(n):
            if n in seen:
                return
            seen.add(n)
            for a in self.stages[n].after:
                visit(a)
            out.append(n)

        for n in (targets or list(self.stages)):
            if n not in self.stages:
                raise KeyError(n)
            visit(n)
        return out

    # ------------------------------------------------------------- manifest
    def _load_manifest(self) -> dict:
        try:
            m = json.loads(self.manifest_path.read_text())
            if isinstance(m, dict) and isinstance(m.get("stages"), dict):
                return m
        except (OSError, ValueError):
            pass
        return {"stages": {}}

    def _save_manifest(self) -> None:
        self.manifest.update({"campaign": self.c.name, "campaign_dir": self.campaign_dir_rel(),
                              "package_version": __version__, "code_hash": code_hash()})
        atomic_write_text(self._staging.dest("manifest.json"), json.dumps(self.manifest, indent=2, sort_keys=True, default=str))

    def campaign_dir_rel(self) -> str:
        """The campaign folder relative to the output folder (reproducible across checkouts)."""
        return os.path.relpath(self.c.root.resolve(), self.out.resolve())

    def rel(self, path: Path) -> str:
        """A campaign file's path relative to the campaign folder."""
        try:
            return str(Path(path).resolve().relative_to(self.c.root.resolve()))
        except ValueError:
            return str(path)

    def check_owner(self) -> None:
        """Refuse an output folder that holds another campaign folder's outputs (same ``campaign:`` name)."""
        other = self.manifest.get("campaign_dir")
        if not other or not self.manifest.get("stages"):
            return
        if not os.path.isabs(other):
            other = os.path.normpath(os.path.join(self.out.resolve(), other))
        if Path(other).resolve() != self.c.root.resolve():
            theirs = str(self.manifest.get("campaign", "?"))
            names = (f"same campaign name {theirs!r}" if theirs == self.c.name
                     else f"campaign names {theirs!r} there, {self.c.name!r} here")
            raise InputError(f"holds the outputs of the campaign folder {printable(other)}, not of "
                             f"{printable(self.c.root)} ({names}); give this campaign its own --out or another "
                             "'campaign:' name", file=self.out)

    # ------------------------------------------------------------------ keys
    def raw_hash(self, log) -> str:
        if log.name not in self._raw_hash:
            from aliv3_ident.ingest import readers

            # stat first: a FIFO, a device or a folder is never opened, an oversized log never hashed
            require_regular_file(log.path, readers.max_log_bytes(log), "a log file")
            try:
                self._raw_hash[log.name] = sha256_file(log.path)
            except OSError as e:
                raise InputError(f"cannot be read ({e.strerror or e})", file=log.path) from None
        return self._raw_hash[log.name]

    def logs_for(self, sd: StageDef):
        return [l for l in self.c.logs.values() if l.kind in sd.kinds]

    def settings_for(self, sd: StageDef) -> dict:
        """Stage ``sd``'s settings: bench.yaml's, under this run's overrides (``settings``)."""
        over = self.settings_override.get(sd.name)
        return {**self.c.settings(sd.name), **over} if over else self.c.settings(sd.name)

    def variant(self, name: str) -> dict:
        """The options of this run that change what stage ``name`` computes.

        Execution options (``workers``, ``dask``) never change a result; options equal to the
        pipeline's own (the stage's ``defaults``, overridden by its bench.yaml settings) are dropped.
        An empty dict is the pipeline's run of the stage; anything else is an ad-hoc variant whose
        result is kept apart (``stages/<name>.<option>-<value>/``).
        """
        sd = self.stages[name]
        defaults = dict(sd.defaults)
        st = self.settings_for(sd)
        defaults.update({k: st[k] for k in defaults if k in st})
        return {k: v for k, v in sorted(self.options.get(name, {}).items())
                if k not in EXECUTION_OPTIONS and v is not None and defaults.get(k, _UNSET) != v}

    def stage_id(self, name: str) -> str:
        """``name`` for the pipeline's run, ``name.opt-value`` for an ad-hoc variant."""
        v = self.variant(name)
        return name + "".join(f".{k}-{val}" for k, val in v.items())

    def params_sha256(self) -> str:
        """sha256 of the params.yaml now on disk ('' when there is none)."""
        try:
            return sha256_file(self._staging.find("params.yaml"))
        except FileNotFoundError:
            return ""

    def key(self, name: str) -> str:
        """Hash of everything stage ``name`` reads: its logs' bytes, its parsed settings, the code,
        its upstream results (model stages: params.yaml's bytes instead of the params stage's key)
        and the options that change its result."""
        if name in self._keys:
            return self._keys[name]
        sd = self.stages[name]
        inputs = {l.name: [self.raw_hash(l), l.kind, l.format, sorted(l.meta.items(), key=str)] for l in self.logs_for(sd)}
        upstream = {a: self.key(a) for a in sd.after if not (sd.role == "model" and a == "params")}
        k = {"stage": name, "code": code_hash(), "inputs": inputs, "settings": self.settings_for(sd),
             "upstream": upstream, "options": self.variant(name)}
        if sd.role in ("params", "identify"):
            k["bench"] = {kk: v for kk, v in self.c.bench.items() if kk not in ("settings", "logs")}
        if sd.role == "model":
            k["params_sha256"] = self.params_sha256()
            k["compare_thesis"] = bool(self.c.bench.get("compare_thesis", False))   # not in params.yaml
        self._keys[name] = sha256_json(k)
        return self._keys[name]

    def up_to_date(self, name: str) -> bool:
        """True when the manifest holds this stage's current key and all its outputs exist."""
        if self.force:
            return False
        m = self.manifest["stages"].get(self.stage_id(name))
        if not m or m.get("key") != self.key(name):
            return False
        return all(self._staging.find(o).exists() for o in m.get("outputs", []))

    def status(self) -> list[tuple[str, str, str]]:
        """(stage, 'up to date' | 'needs run', help) for ``list``."""
        rows = []
        for n in self.order():
            try:
                s = "up to date" if self.up_to_date(n) else "needs run"
            except InputError as e:
                s = f"error: {e}"
            rows.append((n, s, self.stages[n].help))
        return rows

    # ------------------------------------------------------------ results
    def result(self, name: str) -> StageResult:
        """The result of an up-to-date stage, loaded from disk (tables lazily as DataFrames)."""
        if name in self._results:
            return self._results[name]
        d = self._staging.find(f"stages/{name}")   # downstream stages read the pipeline's run, never a variant
        try:
            meta = json.loads((d / "result.json").read_text())
        except FileNotFoundError:
            from aliv3_ident.core.errors import StageBug

            raise StageBug(f"stage '{name}': its result is needed but this run neither made it nor found it "
                           f"in {self.out} (only a variant of it ran?)") from None
        tables = {}
        if meta.get("tables"):
            import pandas as pd
            tables = {t: pd.read_parquet(d / f"{t}.parquet") for t in meta["tables"]}
        r = StageResult.coerce({**meta, "tables": tables, "figures": {}})
        self._results[name] = r
        return r

    def load_tables(self, sd: StageDef) -> dict:
        import pandas as pd

        out = {}
        for l in self.logs_for(sd):
            df = pd.read_parquet(self._staging.find(f"tables/{l.name}.parquet"))
            meta = json.loads(self._staging.find(f"tables/{l.name}.json").read_text())
            df.attrs = {"source": meta["source"], "headers": meta["headers"]}
            out[l.name] = df
        return out

    # ---------------------------------------------------------------- run
    def run(self, targets=None) -> list[Outcome]:
        """Run ``targets`` (default: every stage) and what they need; only what changed re-runs.

        Every output goes to the staging area first (:class:`~aliv3_ident.pipeline.staging.Staging`);
        only when every stage asked for succeeded does it replace the previous outputs, under a
        ``RUNNING`` marker that is removed once the renames are done.  A stage that raises, bad input
        or a refused write leave the previous outputs byte-identical.  Leftovers of a killed run
        are cleaned first.
        """
        names = self.order(targets)
        self._check_out_link()
        with folder_lock(self.out, self.echo):
            self.manifest = self._load_manifest()      # another run may have finished while we waited
            self._keys.clear()
            self.check_owner()
            self.clean_leftovers()
            # we hold the lock, so a marker left in the folder is a killed run's: this run completes
            # what it needs and then clears it (even when every stage turns out to be up to date)
            self._running = (self.out / RUNNING).exists()
            self._staging.begin()
            try:
                outcomes = self._run_staged(names)
            except BaseException:
                self._join_workers()
                self._staging.discard()
                self._forget()
                raise
            try:
                self._commit()          # while the workers of a successful run exit
            finally:
                self._join_workers()
        return outcomes

    def _join_workers(self) -> None:
        """Wait for the exiting workers of the last run, if any."""
        pool, self._exiting_pool = self._exiting_pool, None
        if pool is not None:
            pool.join()

    def _run_staged(self, names: list) -> list[Outcome]:
        """Ingest and run the stages ``names`` (into the staging area); the outcomes in order."""
        parallel = self.jobs > 1 and len(names) > 1 and fork_available()
        pool = None
        if parallel and not all(self.up_to_date(n) for n in names):
            # forked before the logs are read, so that the workers import their libraries
            # while this process ingests (and before the progress bar starts its thread)
            self.echo(f"{'workers':<14} starting {self.jobs} processes ...")
            pool = start_pool(self.jobs, warm_plant=any(self.stages[n].simulates and not self.up_to_date(n)
                                                         for n in names))
        echo = self.echo
        ok = False
        try:
            self.ingest(list(names))
            self._progress = Progress({n: self.expected_seconds(n) for n in names}, echo,
                                      enabled=self.progress)
            self.echo = self._progress.echo
            outcomes = run_parallel(self, names, pool) if parallel else [self.run_stage(n) for n in names]
            ok = True
        finally:
            if pool is not None:
                # after a success the processes exit while the outputs are committed (run joins them)
                pool.close(cancel=True, terminate=not ok, wait=not ok)
                self._exiting_pool = None if not ok else pool
            if self._progress is not None:
                self._progress.close()
            self.echo, self._progress = echo, None
        return outcomes

    def _commit(self) -> None:
        """Replace the previous outputs by the staged ones under the ``RUNNING`` marker."""
        from aliv3_ident.pipeline.exits import signals_deferred

        if not (self._staging.has_changes() or self._running):
            self._staging.discard()
            return
        try:
            self.manifest["generation"] = int(self.manifest.get("generation", 0)) + 1
            self._save_manifest()       # staged too: a full disk fails here, before anything is replaced
            with signals_deferred():    # a signal now waits until the outputs are whole again
                atomic_write_text(self.out / RUNNING, "a run is replacing the outputs of this folder; if no run "
                                                      "is active it was interrupted: outputs may not belong "
                                                      "together (run again)\n")
                self._staging.commit()
                (self.out / RUNNING).unlink(missing_ok=True)
                self._running = False
        except BaseException:
            self._staging.discard()
            self._forget()
            raise

    def _forget(self) -> None:
        """After a failed run: drop what this run computed (none of it reached the output folder)."""
        self.manifest = self._load_manifest()
        self._results.clear()
        self._keys.clear()
        self.__dict__.pop("_params_cache", None)
        self._running = False

    def _check_out_link(self) -> None:
        """Refuse an output folder that is a symbolic link to nothing (InputError naming ``--out``)."""
        if self.out.is_symlink() and not self.out.exists():
            raise InputError(f"is a symbolic link to {printable(os.readlink(self.out))}, which does not exist; "
                             "create that folder or give another --out", file=self.out, column="--out")

    _running = False

    def _mark_running(self) -> None:
        """Outside a staged run (stages run one by one by a caller): mark the folder before writing."""
        if not self._running and not self._staging.active:
            self.out.mkdir(parents=True, exist_ok=True)
            atomic_write_text(self.out / RUNNING, "a run is writing this folder; if no run is active it was "
                                                  "interrupted: outputs may not belong together (run again)\n")
            self._running = True

    def clean_leftovers(self) -> None:
        """Remove what a killed run left behind: the staging area, ``.*.tmp`` files, ``stages/.*``."""
        if not self.out.exists():
            return
        Staging(self.out).discard()
        for p in list(self.out.rglob(".*.tmp")):
            p.unlink(missing_ok=True)
        sd = self.out / "stages"
        if sd.exists():
            for p in sd.iterdir():
                if p.name.startswith(".") and p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)

    def incomplete(self) -> bool:
        """True when the output folder carries the marker of an unfinished run."""
        return (self.out / RUNNING).exists()

    def ingest(self, names) -> None:
        """Read and validate every log the stages ``names`` need; write tables only if all are valid."""
        need = {l.name: l for n in names for l in self.logs_for(self.stages[n])}
        todo = []
        for l in need.values():
            m = self.manifest.setdefault("ingest", {}).get(l.name)
            tp = self.out / "tables" / f"{l.name}.parquet"
            want = sha256_json([self.raw_hash(l), l.kind, l.format, sorted(l.meta.items(), key=str), code_hash()])
            if self.force or not m or m.get("key") != want or not tp.exists():
                todo.append((l, want))
        if not todo:
            return
        t0 = time.perf_counter()
        from aliv3_ident.ingest.readers import read_log
        from aliv3_ident.ingest.tables import validate

        frames = []
        for l, want in todo:
            df = validate(read_log(l), l.kind)
            frames.append((l, want, df))
        import io

        for l, want, df in frames:
            buf = io.BytesIO()
            attrs = dict(df.attrs)
            df = df.copy()
            df.attrs = {}
            df.to_parquet(buf)
            self._mark_running()
            atomic_write_bytes(self._staging.dest(f"tables/{l.name}.parquet"), buf.getvalue())
            atomic_write_text(self._staging.dest(f"tables/{l.name}.json"),
                              json.dumps({"source": self.rel(l.path), "headers": attrs.get("headers", {}),
                                          "kind": l.kind, "format": l.format, "rows": len(df)}, indent=1))
            self._mark_running()
            self.manifest["ingest"][l.name] = {"key": want, "raw": self.rel(l.path), "sha256": self.raw_hash(l),
                                               "kind": l.kind, "format": l.format, "rows": len(df)}
        self._save_manifest()
        self.echo(f"{'ingest':<14} ran         {time.perf_counter() - t0:6.2f} s  ({len(todo)} log(s))")

    def _params_tree(self) -> tuple[dict | None, str]:
        """params.yaml parsed once per run (and its sha256), for the model stages."""
        if not hasattr(self, "_params_cache"):
            import yaml

            path = self._staging.find("params.yaml")
            try:
                raw = path.read_bytes()
            except FileNotFoundError:
                raise InputError("file not found; run 'python pipeline.py params' first", file=path) from None
            try:
                # libyaml where present: the file is ~45 KB: the pure-Python loader takes ~0.2 s, libyaml 0.02 s,
                # of every run's critical path (params -> simulator stages)
                loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
                tree = yaml.load(raw.decode("utf-8"), Loader=loader)
            except (yaml.YAMLError, UnicodeDecodeError) as e:
                raise InputError(f"not valid YAML: {str(e).splitlines()[0]}", file=path) from None
            self._params_cache = (tree, hashlib.sha256(raw).hexdigest())
        return self._params_cache

    def _input(self, sd: StageDef) -> StageInput:
        upstream = {a: self.result(a) for a in sd.after}
        inp = StageInput(tables=self.load_tables(sd), logs={l.name: l for l in self.logs_for(sd)},
                         settings=self.settings_for(sd), bench=dict(self.c.bench), upstream=upstream,
                         options=dict(self.options.get(sd.name, {})), campaign=self.c.name)
        if sd.role == "model":
            inp.params, inp.params_sha256 = self._params_tree()
        if sd.name == "report":
            # the report embeds every upstream figure and the manifest; the runner reads them
            inp.manifest = json.loads(json.dumps(self.manifest, default=str))
            for name in self.order(sd.after):
                try:
                    meta = json.loads(self._staging.find(f"stages/{name}/result.json").read_text())
                except (OSError, ValueError):
                    continue
                for f in meta.get("figures", []):
                    if self._staging.find(f).exists():
                        inp.figures[f] = self._staging.find(f).read_bytes()
        return inp

    def expected_seconds(self, name: str) -> float:
        """What stage ``name`` took last time in this folder [s], else its graph estimate (``cost``)."""
        return float(self.manifest["stages"].get(name, {}).get("seconds") or self.stages[name].cost)

    def _up_to_date_outcome(self, name: str) -> Outcome | None:
        """The 'up to date' outcome of stage ``name`` (printed), or None when it must run."""
        if not self.up_to_date(name):
            return None
        sid = self.stage_id(name)
        msg = self.manifest["stages"][sid].get("skipped") or ""
        self.echo(f"{sid:<14} up to date" + (f"  (skipped: {msg})" if msg else ""))
        self._progress_event("finish", name)
        return Outcome(name, "up to date", 0.0, msg)

    def _progress_event(self, what: str, name: str) -> None:
        if self._progress is not None:
            getattr(self._progress, what)(name)

    def starting(self, name: str) -> None:
        """Print that stage ``name`` starts computing (and count it as running)."""
        self.echo(f"{self.stage_id(name):<14} running ...")
        self._progress_event("start", name)

    def skip_reason(self, name: str) -> str | None:
        """Why stage ``name`` is skipped without running (an optional package missing), or None."""
        return missing_needs(self.stages[name])

    def run_stage(self, name: str) -> Outcome:
        """Run one stage (in this process) unless it is up to date; write its outputs and manifest entry."""
        done = self._up_to_date_outcome(name)
        if done is not None:
            return done
        sd = self.stages[name]
        self.starting(name)
        t0 = time.perf_counter()
        reason = self.skip_reason(name)
        res = StageResult(skipped=reason) if reason else compute(name, sd.func, self._input(sd))
        return self._finish(name, res, t0)

    def release(self, name: str, res: StageResult) -> None:
        """Stage ``name``'s result before its outputs are written (a worker still renders its
        figures): the stages that need it may start (:func:`~aliv3_ident.pipeline.parallel.run_parallel`)."""
        if self.stage_id(name) == name:
            self._results[name] = res

    def _finish(self, name: str, res: StageResult, t0: float) -> Outcome:
        """Write the result of stage ``name`` (started at ``perf_counter()`` ``t0``), its manifest entry."""
        sd = self.stages[name]
        sid = self.stage_id(name)
        self._mark_running()
        outputs = self._write(sid, res)
        if "params.yaml" in res.files:
            self.__dict__.pop("_params_cache", None)
            # the keys of the stages after params hash params.yaml's bytes: recompute them
            for n in [n for n in self._keys if self.stages[n].role == "model"]:
                del self._keys[n]
        dt = time.perf_counter() - t0
        self.manifest["stages"][sid] = {
            "key": self.key(name), "ran_at": time.strftime("%Y-%m-%dT%H:%M:%S"), "seconds": round(dt, 3),
            "options": self.variant(name),
            "inputs": {l.name: {"path": self.rel(l.path), "sha256": self.raw_hash(l)} for l in self.logs_for(sd)},
            "upstream": list(sd.after), "settings": self.settings_for(sd), "package_version": __version__,
            "outputs": outputs, "skipped": res.skipped, "warnings": len(res.warnings)}
        self._save_manifest()
        if sid == name:
            res.figures = {}    # on disk now; downstream stages read results, not pictures
            self._results[name] = res
        if res.skipped:
            self.echo(f"{sid:<14} skipped     {dt:6.2f} s  ({res.skipped})")
        else:
            extra = f"  ({len(res.warnings)} warning(s))" if res.warnings else ""
            self.echo(f"{sid:<14} ran         {dt:6.2f} s{extra}")
        for w in res.warnings:
            self.echo(f"  warning [{name}]: {w}")
        self._progress_event("finish", name)
        return Outcome(name, "ran", dt, res.skipped or "", res)

    def _write(self, name: str, res: StageResult) -> list[str]:
        """Write a stage's figures, tables and result.json atomically; return the output paths."""
        outputs = []
        fig_names = []
        if res.figures:
            for fname, fig in res.figures.items():
                rel = Path("figures") / f"{name}_{fname}.png"
                atomic_write_bytes(self._staging.dest(rel), fig)   # PNG bytes: compute() rendered them
                outputs.append(str(rel))
                fig_names.append(str(rel))
        stages_dir = self._staging.dest("stages")
        stages_dir.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=stages_dir))
        try:
            for tname, df in res.tables.items():
                df = df.copy()
                df.attrs = {}
                df.to_parquet(tmp / f"{tname}.parquet")
                outputs.append(f"stages/{name}/{tname}.parquet")
            from aliv3_ident.core.results import _jsonable
            meta = {"stage": name, "params": res.params, "results": _jsonable(res.results),
                    "checks": [c.to_dict() for c in res.checks], "warnings": res.warnings,
                    "skipped": res.skipped, "tables": list(res.tables), "figures": fig_names}
            (tmp / "result.json").write_text(json.dumps(meta, indent=1, default=str))
            outputs.append(f"stages/{name}/result.json")
            final = stages_dir / name
            old = stages_dir / f".{name}.old"
            if old.exists():
                shutil.rmtree(old)
            if final.exists():
                os.replace(final, old)
            os.replace(tmp, final)
            if old.exists():
                shutil.rmtree(old)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        for rel, data in res.files.items():
            path = self.out / rel
            if not path.resolve().is_relative_to(self.out.resolve()):
                raise ValueError(f"stage {name} tried to write outside the output folder: {rel}")
            atomic_write_bytes(self._staging.dest(rel), data.encode("utf-8") if isinstance(data, str) else data)
            outputs.append(str(rel))
        return outputs

