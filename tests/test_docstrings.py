"""Every public function and class documents its parameters, with units (after python-control).

The rule, for every public function and class of every module of ``aliv3_ident`` and ``sim``
(name not starting with ``_``, defined in that module, i.e. ``obj.__module__ == module.__name__``):

1. it has a docstring;
2. it is a numpydoc docstring: if the signature (of a function, or of a class's own ``__init__``,
   dataclasses included) has parameters other than ``self``/``cls``/``*args``/``**kwargs`` and
   private ``_name`` ones (recursion helpers), a
   ``Parameters`` section (``Other Parameters`` also counts; for a class, ``Attributes`` too, the
   dataclass convention) names every one of them (``a, b : float`` names both);
3. units: every documented parameter or named return whose NAME denotes a physical quantity
   states a unit in its type or description.  A name denotes a quantity when one of its
   ``_``-separated tokens (lower-cased, a trailing ``s``/``es`` plural allowed) is in
   ``QUANTITY_WORDS``, or its last token is in ``UNIT_SUFFIXES`` (``thrust_N``, ``t_s``).
   A unit is stated when the text has something in square brackets (``[kg]``, ``[1]``) or a
   word from ``UNIT_TOKENS`` (``rad/s``, ``kg``, ``Hz``, ``SI``, ``dimensionless``, ...).

Methods are not checked.  The rule is deliberately simple: it catches a forgotten section or unit,
not a wrong one (a reader still has to check that ``[N]`` is true).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

PACKAGES = ("aliv3_ident", "sim")

QUANTITY_WORDS = frozenset("""
    mass thrust torque omega speed voltage current pwm rate duration time dt ts tau rho density
    radius length pressure temperature sigma inertia gravity position distance power velocity
    acceleration frequency freq period
""".split())

UNIT_SUFFIXES = frozenset("""
    s ms us kg g n nm w v a hz rpm pa m mm rad deg k c mps
""".split())

_UNIT_WORDS = r"""
    rad/s rad/s\^?2 m/s m/s\^?2 m/s² rad/s² N·m N\.m Nm N kg kg·m\^?2 kg·m² kg/m\^?3 kg/m³ g
    s ms us µs μs Pa hPa V A mA W Hz rpm m mm cm rad deg degrees ° °C K SI 1 dimensionless
    unitless fraction percent %
"""
#: the unit words, matched whole (not inside another word), case-sensitively
UNIT_TOKENS = tuple(_UNIT_WORDS.split())
_UNIT_RE = re.compile(r"\[[^\]]+\]|(?<![\w/·.])(?:" + "|".join(UNIT_TOKENS) + r")(?![\w/·])")


def _is_quantity(name: str) -> bool:
    tokens = [t for t in name.strip("*").split("_") if t]
    if not tokens:
        return False
    if len(tokens) > 1 and tokens[-1].lower() in UNIT_SUFFIXES:
        return True
    for t in (t.lower() for t in tokens):
        if t in QUANTITY_WORDS or (t.endswith("s") and t[:-1] in QUANTITY_WORDS) \
                or (t.endswith("es") and t[:-2] in QUANTITY_WORDS):
            return True
    return False


def _has_unit(text: str) -> bool:
    return bool(_UNIT_RE.search(text))


def _signature_params(obj) -> list[str]:
    """Names of the parameters a docstring must document (none when there is no own signature)."""
    target = obj
    if inspect.isclass(obj):
        if "__init__" not in vars(obj):
            return []
        target = obj.__init__
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        return []
    skip = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls") and not p.name.startswith("_") and p.kind not in skip]


def _names(entry) -> list[str]:
    return [n.strip().lstrip("*") for n in entry.name.split(",") if n.strip()]


def problems(obj, qualname: str) -> list[str]:
    """What is wrong with the docstring of ``obj`` under the rule above (empty when nothing)."""
    from numpydoc.docscrape import ClassDoc, FunctionDoc

    if not inspect.getdoc(obj):
        return [f"{qualname}: no docstring"]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            doc = ClassDoc(obj, config={"show_class_members": False}) if inspect.isclass(obj) \
                else FunctionDoc(obj)
        except Exception as e:  # numpydoc raises on malformed sections
            return [f"{qualname}: docstring does not parse as numpydoc ({e})"]
    sections = ["Parameters", "Other Parameters"] + (["Attributes"] if inspect.isclass(obj) else [])
    documented = {n: e for s in sections for e in doc[s] for n in _names(e)}
    out = []
    missing = [p for p in _signature_params(obj) if p not in documented]
    if missing:
        out.append(f"{qualname}: parameters not documented: {', '.join(missing)}")
    entries = [(n, e) for n, e in documented.items()]
    entries += [(n, e) for e in doc["Returns"] + doc["Yields"] for n in _names(e) if e.type]
    for n, e in entries:
        if _is_quantity(n) and not _has_unit(e.type + " " + " ".join(e.desc)):
            out.append(f"{qualname}: {n!r} is a physical quantity documented without a unit")
    return out


def _modules(pkg_name: str):
    pkg = importlib.import_module(pkg_name)
    yield pkg
    for m in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
        yield importlib.import_module(m.name)


def _public_objects(pkg_name: str):
    for mod in _modules(pkg_name):
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield f"{mod.__name__}.{name}", obj


def all_problems(pkg_name: str) -> list[str]:
    return [p for q, o in _public_objects(pkg_name) for p in problems(o, q)]


@pytest.mark.parametrize("pkg_name", ["aliv3_ident", "sim"])
def test_public_docstrings_document_parameters_with_units(pkg_name):
    pytest.importorskip("numpydoc")
    found = all_problems(pkg_name)
    assert not found, f"{len(found)} docstring problems:\n" + "\n".join(found)


def test_the_checker_fails_on_bad_docstrings():
    """The rule can fail: an undocumented parameter, a mass without a unit, no docstring."""
    pytest.importorskip("numpydoc")

    def undocumented(a, b):
        """Sum.

        Parameters
        ----------
        a : float
            First.
        """

    def unitless(mass):
        """Weight.

        Parameters
        ----------
        mass : float
            The vehicle mass.
        """

    def nodoc(x):
        pass

    def good(mass, thrust_N, n, *args, **kwargs):
        """Weight.

        Parameters
        ----------
        mass : float
            The vehicle mass [kg].
        thrust_N : float
            Thrust in N.
        n : int
            How many.

        Returns
        -------
        hover_time : float
            Seconds, s.
        """

    assert any("not documented: b" in p for p in problems(undocumented, "undocumented"))
    assert any("'mass'" in p and "without a unit" in p for p in problems(unitless, "unitless"))
    assert problems(nodoc, "nodoc") == ["nodoc: no docstring"]
    assert problems(good, "good") == []


def test_quantity_and_unit_rules():
    for q in ("mass", "thrust_N", "omega_rad_s", "t_s", "hover_pwm", "dt", "times", "rho", "masses"):
        assert _is_quantity(q), q
    for nq in ("dtype", "counts", "results", "name", "path", "separate", "n", "a"):
        assert not _is_quantity(nq), nq
    for u in ("[kg]", "in rad/s", "Thrust, N.", "SI units", "(dimensionless)", "in us", "kg·m²", "[1]"):
        assert _has_unit(u), u
    for nu in ("The vehicle mass.", "Pulse width", "the speeds", "Names"):
        assert not _has_unit(nu), nu
