"""Every error message a user can trigger is asserted, with its text, by at least one test.

The audit parses (never imports) every module of ``illuminv_torch`` and finds each *message site*: a
``raise SomeError(<message>)``, or a ``return SomeError(<message>)`` in a helper that builds an exception for a
``raise`` elsewhere (``raise _unknown(...)`` is then not a site of its own), whose message is a string literal,
an f-string, or a ``+`` of those. The message's literal parts are cut at newlines and trimmed (whitespace,
punctuation next to a value, and a trailing ``got``, which tests usually stop before); the longest part is the
site's *fragment*.

A site is covered when some string literal of a test file (as written, or with its regex escapes removed, so
that ``match=r"step \\(5\\) must not exceed"`` counts for ``f"step ({step}) must not exceed ..."``) contains the
start of the fragment: its first ``PREFIX_SHARE`` and at least ``PREFIX_MIN`` characters, all of it when shorter.
A fragment under ``MIN_FRAGMENT`` characters says too little alone, so then every literal part of at least
``MIN_PART`` characters must occur in one and the same test string. Any test string counts, not only a
``match=`` argument: expected messages often sit in a ``parametrize`` table or an ``assert ... in err``.

Sites with no literal message (a bare re-raise, a bare exception class used for control flow) and the few that
no user can reach are accepted only when ``ALLOWLIST`` names them, with a reason. Keys name a file and an
expression or fragment, not a line, so that edits elsewhere in the file do not break them. The audit reads
files as text only: it imports neither torch nor the package and takes well under a second.
"""

from __future__ import annotations

import ast
import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "illuminv_torch"
TESTS = ROOT / "tests"

MIN_FRAGMENT = 12
"""A longest literal part shorter than this is not specific enough alone: all parts must then be found."""
PREFIX_SHARE = 0.6
PREFIX_MIN = 20
"""A test need not repeat all of a long fragment: its first ``PREFIX_SHARE`` (and at least ``PREFIX_MIN``
characters, or all of it when shorter) must be found."""
MIN_PART = 4
"""Literal parts shorter than this (``": "``, ``", got "``) are ignored when all parts must be found."""

ALLOWLIST: dict[str, str] = {
    "illuminv_torch/transform/job.py::<bare raise>": (
        "re-raises the KeyboardInterrupt after the interrupted report is written; the command line turns it into "
        "exit 130 (tests/test_transform_job.py checks the report and the exit code)"
    ),
    # "<path from the repo root>::<the raised expression; for a literal message, the start of its fragment>"
    "illuminv_torch/cli.py::ValueError": (
        "bare ValueError for control flow in _size/_interval parsing; caught at once and re-raised as an "
        "ArgumentTypeError whose message is audited"
    ),
    "illuminv_torch/evaluation/representations.py::ValueError": (
        "bare ValueError for control flow in parse_representation; caught at once and re-raised with the "
        "audited 'bad argument ... write key=number' message"
    ),
    "illuminv_torch/evaluation/outputs.py::<bare raise>": (
        "bare re-raise after cleaning up a partly written file; the original OSError reaches the user"
    ),
    "illuminv_torch/cli.py::internal error: _vpr_pairs has no query/reference pairs": (
        "internal AssertionError guard, unreachable from the command line: argparse's --dataset choices are "
        "the branches of _vpr_pairs plus tilde, which eval-vpr and eval-match handle first (asserted anyway "
        "in test_error_messages.py)"
    ),
    "illuminv_torch/training/train.py::not JSON serialisable": (
        "json.dumps default= hook for the run summary, which holds only plain values: an internal invariant"
    ),
}


@dataclass(frozen=True)
class Site:
    path: str
    line: int
    expr: str
    parts: tuple[str, ...]

    @property
    def fragment(self) -> str:
        return max(self.parts, key=len) if self.parts else ""

    def allow_key(self) -> str | None:
        for key in ALLOWLIST:
            path, _, start = key.partition("::")
            if path == self.path and (self.fragment.startswith(start) if self.parts else self.expr == start):
                return key
        return None


def _literal_parts(node: ast.expr) -> list[str] | None:
    """The literal text of a message expression, or None when it is not built from literals."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.JoinedStr):
        return [v.value for v in node.values if isinstance(v, ast.Constant) and isinstance(v.value, str)]
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        left, right = _literal_parts(node.left), _literal_parts(node.right)
        if left is None and right is None:
            return None
        return (left or []) + (right or [])
    return None


def _is_exception_call(node: ast.expr | None) -> bool:
    if not isinstance(node, ast.Call):
        return False
    func = node.func
    name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else ""
    return name.endswith(("Error", "Exception", "Exit"))


def _site(path: str, node: ast.Raise | ast.Return) -> Site:
    exc = node.exc if isinstance(node, ast.Raise) else node.value
    if exc is None:
        return Site(path, node.lineno, "<bare raise>", ())
    expr = ast.unparse(exc)
    parts = None
    if isinstance(exc, ast.Call) and exc.args:
        parts = _literal_parts(exc.args[0])
    if parts is None:
        return Site(path, node.lineno, expr, ())
    pieces = [_trim(p) for part in parts for p in part.split("\n")]
    return Site(path, node.lineno, expr, tuple(p for p in pieces if p))


def _trim(part: str) -> str:
    """A literal part without the edges a test need not repeat: whitespace, punctuation before or after a value,
    and the ``got`` that introduces the offending value (tests usually stop before it)."""
    part = part.strip().lstrip(".:;,)] ")
    return re.sub(r"(,?\s*\bgot|[:;,(\[ ])+$", "", part).strip()


def _exception_builders(tree: ast.Module) -> set[str]:
    """Functions of a module that return an exception with a literal message (``return ConfigError(f"...")``)."""
    return {
        node.name
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef)
        and any(isinstance(n, ast.Return) and _is_exception_call(n.value) for n in ast.walk(node))
    }


@functools.cache
def raise_sites() -> tuple[Site, ...]:
    """Every message site of the package. ``raise helper(...)`` of a same-module builder is not a site: the
    builder's ``return`` is, and is audited instead."""
    sites = []
    for file in sorted(PACKAGE.rglob("*.py")):
        rel = file.relative_to(ROOT).as_posix()
        tree = ast.parse(file.read_text(encoding="utf-8"), filename=rel)
        builders = _exception_builders(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise):
                exc = node.exc
                if isinstance(exc, ast.Call) and isinstance(exc.func, ast.Name) and exc.func.id in builders:
                    continue
                sites.append(_site(rel, node))
            elif isinstance(node, ast.Return) and _is_exception_call(node.value):
                sites.append(_site(rel, node))
    return tuple(sites)


def _unescape(pattern: str) -> str:
    """A regex as the text it matches literally: ``\\(`` -> ``(``, ``\\.`` -> ``.``."""
    return re.sub(r"\\(.)", r"\1", pattern)


def _test_strings() -> list[str]:
    """Every string literal (and literal part of an f-string) in the test files, as written and unescaped."""
    strings: set[str] = set()
    this = Path(__file__).resolve()
    for file in sorted(TESTS.rglob("*.py")):
        if file.resolve() == this:
            continue
        for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"), filename=str(file))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and len(node.value) >= MIN_PART:
                strings.add(node.value)
                strings.add(_unescape(node.value))
    return sorted(strings)


def _covered(site: Site, strings: list[str]) -> bool:
    fragment = site.fragment
    if len(fragment) < MIN_FRAGMENT:
        parts = [p for p in site.parts if len(p) >= MIN_PART] or [fragment]
        return any(all(p in s for p in parts) for s in strings)
    head = fragment[: max(PREFIX_MIN, math.ceil(PREFIX_SHARE * len(fragment)))]
    return any(head in s for s in strings)


def test_every_raise_message_is_asserted_by_a_test() -> None:
    sites = raise_sites()
    assert len(sites) > 150, f"the audit found only {len(sites)} raise sites: is the parser broken?"
    strings = _test_strings()
    uncovered, unlisted = [], []
    for site in sites:
        if site.allow_key() is not None:
            continue
        if not site.parts:
            unlisted.append(f"{site.path}:{site.line}: raise {site.expr} (no literal message)")
        elif not _covered(site, strings):
            uncovered.append(f"{site.path}:{site.line}: {site.fragment!r}")
    problems = []
    if uncovered:
        problems.append(f"{len(uncovered)} raise message(s) that no test asserts:\n  " + "\n  ".join(uncovered))
    if unlisted:
        problems.append(
            f"{len(unlisted)} raise(s) without a literal message and not in ALLOWLIST:\n  " + "\n  ".join(unlisted)
        )
    assert not problems, "\n".join(problems)


def test_allowlist_entries_are_used() -> None:
    """A stale allowlist entry hides nothing today but would hide a new site tomorrow: drop it."""
    used = {site.allow_key() for site in raise_sites()}
    assert not set(ALLOWLIST) - used, f"unused ALLOWLIST entries: {sorted(set(ALLOWLIST) - used)}"
