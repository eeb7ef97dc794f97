"""bench.yaml read as safe YAML with limits: size, nesting depth, alias expansion, duplicate keys.

libyaml (0.2.6+) composes the node tree when it can (fast); the limits are checked on that tree and
the objects built by the strict pure-Python constructor. Anything refused or malformed, and text that
libyaml reads otherwise than the pure-Python loader (a tab, '?', '!', an inner BOM, '|#'), goes to the
pure-Python loader, so messages and rows are the same either way.
"""

from __future__ import annotations

import re
from pathlib import Path

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.files import require_regular_file

__all__ = ["MAX_BENCH_BYTES", "MAX_YAML_DEPTH", "MAX_YAML_NODES", "load_yaml"]


#: Largest bench.yaml accepted (bytes).
MAX_BENCH_BYTES = 1_000_000
#: Deepest nesting of YAML collections accepted in bench.yaml.
MAX_YAML_DEPTH = 50
#: Most YAML nodes bench.yaml may expand to once every alias is replaced by its anchor's content
#: (the default campaign expands to about 1 000; a "billion laughs" bomb to billions).
MAX_YAML_NODES = 100_000


_YAML_FAST: bool | None = None   # read bench.yaml with libyaml? None: if it is 0.2.6+; tests set False
#: What libyaml reads where the pure-Python loader refuses it or reads it otherwise (a tab, '?' in a flow
#: scalar, the tag '!', a BOM past the start, a comment right after '|'): such text skips libyaml.
_PURE_YAML_ONLY = re.compile(r"[\t?!\ufeff]|[|>][-+0-9]*#")


def _fast_yaml() -> bool:
    """libyaml 0.2.6+: it caps nesting at 1 000 levels, which bounds PyYAML's recursive C composer."""
    import yaml

    if _YAML_FAST is not None or not yaml.__with_libyaml__:
        return bool(_YAML_FAST)
    return yaml._yaml.get_version() >= (0, 2, 6)


def _strict_loader():
    """A SafeLoader subclass that refuses duplicate keys, deep nesting and alias bombs."""
    import yaml
    from yaml.nodes import MappingNode

    class StrictLoader(yaml.SafeLoader):
        def __init__(self, stream):
            super().__init__(stream)
            self._depth = 0

        def compose_node(self, parent, index):
            self._depth += 1
            try:
                if self._depth > MAX_YAML_DEPTH:
                    mark = self.peek_event().start_mark
                    raise _Refused(f"nested deeper than {MAX_YAML_DEPTH} levels", mark)
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

        def compose_document(self):
            node = super().compose_document()
            _check_expansion(node)
            return node

        def construct_mapping(self, node, deep=False):
            if isinstance(node, MappingNode):
                seen = {}
                for key_node, _ in node.value:
                    if key_node.tag == "tag:yaml.org,2002:merge":
                        continue
                    try:
                        key = self.construct_object(key_node, deep=True)
                        hash(key)
                    except TypeError:
                        raise _Refused("a mapping key must be a plain value", key_node.start_mark) from None
                    if key in seen:
                        raise _Refused(f"duplicate key '{key}' (first at line {seen[key] + 1}); "
                                       "YAML would silently keep the last one", key_node.start_mark)
                    seen[key] = key_node.start_mark.line
            return super().construct_mapping(node, deep=deep)

    return StrictLoader


def _kids(node) -> list:
    from yaml.nodes import SequenceNode

    return node.value if isinstance(node, SequenceNode) else [x for kv in node.value for x in kv]


def _check_expansion(root):
    """Refuse recursive aliases and documents whose alias expansion exceeds MAX_YAML_NODES."""
    from yaml.nodes import CollectionNode

    sizes: dict[int, int] = {}
    stack = [(root, False)]
    active: set[int] = set()
    while stack:
        node, done = stack.pop()
        nid = id(node)
        if done:
            active.discard(nid)
            total = 1 + sum(sizes.get(id(k), 1) for k in _kids(node))
            if total > MAX_YAML_NODES:
                raise _Refused(f"aliases expand to more than {MAX_YAML_NODES} values "
                               "(an alias bomb?); write the values out", node.start_mark)
            sizes[nid] = total
            continue
        if nid in sizes or not isinstance(node, CollectionNode):
            continue
        if nid in active:
            raise _Refused("recursive alias (an anchor used inside itself)", node.start_mark)
        active.add(nid)
        stack.append((node, True))
        for k in _kids(node):
            if isinstance(k, CollectionNode) and id(k) not in sizes:
                if id(k) in active:
                    raise _Refused("recursive alias (an anchor used inside itself)", k.start_mark)
                stack.append((k, False))


def _check_depth(root):
    """Refuse nesting deeper than MAX_YAML_DEPTH as the pure-Python composer counts it, iteratively: walked
    in document order, an anchored node is met first where it is written; met again, it is an alias."""
    from yaml.nodes import CollectionNode

    entered: set[int] = set()
    stack = [(root, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_YAML_DEPTH:
            raise _Refused(f"nested deeper than {MAX_YAML_DEPTH} levels", node.start_mark)
        if isinstance(node, CollectionNode) and id(node) not in entered:
            entered.add(id(node))
            stack.extend((k, depth + 1) for k in reversed(_kids(node)))


def _libyaml_load(text: str):
    """Hand-written for speed (the pure-Python scanner, parser and composer took 0.1-0.2 s, much of an
    up-to-date ``pipeline.py run``): libyaml composes, the checks of :func:`_strict_loader` run on the node
    tree, then its constructor.  Raises on anything refused or malformed: the pure-Python loader says why."""
    import yaml

    node = yaml.compose(text, Loader=yaml.CSafeLoader)
    _check_expansion(node)       # first: it refuses cycles, which bounds the walk of _check_depth
    _check_depth(node)
    return None if node is None else _strict_loader()("").construct_document(node)   # only its constructor runs


class _Refused(Exception):
    def __init__(self, problem, mark):
        super().__init__(problem)
        self.problem, self.mark = problem, mark


def _yaml_load(path: Path):
    import yaml

    if path.is_dir():
        raise InputError("is a folder, expected the file bench.yaml", file=path)
    require_regular_file(path, None, "the file bench.yaml")     # a FIFO or /dev/zero: never opened
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise InputError("file not found", file=path) from None
    except OSError as e:
        raise InputError(f"cannot be read ({e.strerror})", file=path) from None
    if size > MAX_BENCH_BYTES:
        raise InputError(f"file is {size} bytes; bench.yaml may be at most {MAX_BENCH_BYTES} bytes", file=path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("file not found", file=path) from None
    except UnicodeDecodeError as e:
        raise InputError(f"not UTF-8 text ({e.reason} at byte {e.start})", file=path) from None
    except OSError as e:
        raise InputError(f"cannot be read ({e.strerror})", file=path) from None
    if "\x00" in text:
        raise InputError("contains a NUL byte; bench.yaml must be text", file=path,
                         row=text[: text.index("\x00")].count("\n") + 1)
    _check_flow_depth(text, path)
    if _fast_yaml() and not _PURE_YAML_ONLY.search(text):
        try:
            return _libyaml_load(text)
        except (_Refused, yaml.YAMLError, RecursionError, ValueError, TypeError, OverflowError):
            pass   # refused or malformed: the pure-Python loader below says why, and where
    try:
        return yaml.load(text, Loader=_strict_loader())  # noqa: S506 - a SafeLoader subclass
    except _Refused as e:
        raise InputError(f"invalid YAML: {e.problem}", file=path,
                         row=None if e.mark is None else e.mark.line + 1) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        row = mark.line + 1 if mark is not None else None
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        if "tag" in str(e):
            problem = f"YAML tags are not allowed ({problem}); write plain values"
        raise InputError(f"invalid YAML: {problem}", file=path, row=row) from None
    except RecursionError:
        raise InputError(f"invalid YAML: nested too deeply (at most {MAX_YAML_DEPTH} levels)", file=path) from None
    except (ValueError, TypeError, OverflowError) as e:   # e.g. an impossible date 2013-13-45
        raise InputError(f"invalid YAML value: {e}", file=path) from None


def _check_flow_depth(text: str, path: Path) -> None:
    """Refuse ``[[[[...`` / ``{{{...`` nested deeper than MAX_YAML_DEPTH before the YAML scanner sees
    them (its work grows with the square of the depth).  Quoted strings and comments are skipped."""
    depth, quote, row, prev = 0, None, 1, "\n"
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "\n":
            row += 1
        if quote == "'":
            if ch == "'":
                if i + 1 < n and text[i + 1] == "'":
                    i += 1
                else:
                    quote = None
        elif quote == '"':
            if ch == "\\":
                i += 1
            elif ch == '"':
                quote = None
        elif ch == "#" and prev in " \t\n":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif ch in "'\"" and prev in " \t\n[{,:-":
            quote = ch
        elif ch in "[{":
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise InputError(f"invalid YAML: nested deeper than {MAX_YAML_DEPTH} levels", file=path, row=row)
        elif ch in "]}":
            depth = max(depth - 1, 0)
        prev = ch
        i += 1


def load_yaml(path: Path):
    """The parsed bench.yaml at ``path`` (:class:`InputError` naming the file, row and column when refused).

    Parameters
    ----------
    path : Path
        The file.
    """
    return _yaml_load(path)
