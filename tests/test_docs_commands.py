"""Every command line the README and docs/*.md quote (``python -m runs.X ...``,
``python -m tools.X ...``, a console script of setup.cfg, ``make run ARGS="..."``) uses only
flags that command's own parser knows.

Each command's parser is caught as its ``main`` is about to parse (``parse_known_args``
raises here instead), so nothing runs; the flags after a bare ``--`` of compare and the sweep
are those of ``runs.custom``, which takes every launcher flag."""
from __future__ import annotations

import argparse
import configparser
import importlib
import importlib.util
import re
import shlex
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MAKE_TARGETS = {"run": "runs.cartpole", "bench": "runs.bench", "gpu-check": "tools.gpu_check"}
"""``make TARGET ARGS="..."``: the command the Makefile passes ``ARGS`` to."""
SHELL_SCRIPTS = {"tools/gpu_check.sh": "tools.gpu_check"}
"""Scripts that pass their arguments on to a command."""
AFTER_SEPARATOR = "runs.custom"
"""Whose flags follow a bare ``--`` (compare's and the sweep's: every launcher's and the env's)."""
NOT_OURS = {
    # pages another part of the project keeps; their stale lines are listed, not fixed here
}
"""``(page, command, flag)`` found stale in a page this test does not fix; kept exact, so that
a line fixed there must leave this list too."""


def _console_scripts() -> dict[str, str]:
    """``{script: module}`` as setup.cfg declares them."""
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    lines = cfg["options.entry_points"]["console_scripts"].strip().splitlines()
    return {name.strip(): target.strip().split(":")[0]
            for name, target in (line.split("=", 1) for line in lines)}


SCRIPTS = _console_scripts()
COMMAND = re.compile(r"(?<![\w./=-])(?:python -m ((?:runs|tools)\.[a-z_]+)\b|"
                     r"(" + "|".join(map(re.escape, sorted([*SCRIPTS, *SHELL_SCRIPTS],
                                                           key=len, reverse=True)))
                     + r")(?![\w-])|make (" + "|".join(MAKE_TARGETS) + r") ARGS=)")


def _joined(first: int, lines: list[str]) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` of code lines from line ``first`` on, a line ending in a
    backslash joined with the next."""
    i = 0
    while i < len(lines):
        start, joined = i, lines[i]
        while joined.endswith("\\") and i + 1 < len(lines):
            i += 1
            joined = joined[:-1] + " " + lines[i]
        yield first + start, joined
        i += 1


def _quoted(text: str) -> Iterator[tuple[int, str]]:
    """``(line number, text)`` of each code block, fenced or indented by four spaces, and each
    inline code span of a markdown page."""
    fenced = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
    for block in fenced.finditer(text):
        yield from _joined(text.count("\n", 0, block.start(1)) + 1, block.group(1).split("\n"))
    prose = fenced.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    lines = prose.split("\n")
    code, first = [], 0
    for number, line in enumerate([*lines, ""], 1):
        if line.startswith("    ") and (code or lines[number - 2].strip() == ""):
            code, first = [*code, line], first or number
        elif code:
            yield from _joined(first, code)
            code, first = [], 0
    for span in re.finditer(r"`([^`]+)`", prose):
        if "\n\n" not in span.group(1):
            yield prose.count("\n", 0, span.start()) + 1, span.group(1).replace("\n", " ")


def _tokens(text: str) -> list[str]:
    """Shell words up to the end of the command (a pipe, ``;``, ``&&``, a redirection)."""
    text = re.sub(r"<[\w .:/-]+>", "X", text)  # a placeholder, <sha>: a word, not a redirection
    lexer = shlex.shlex(text, posix=True, punctuation_chars=True)
    lexer.whitespace_split, lexer.commenters = True, "#"
    words: list[str] = []
    try:
        for word in lexer:
            if word and set(word) <= set("();<>|&"):
                break
            words.append(word)
    except ValueError:  # an unclosed quote in prose: the plain words
        words = text.split("#", 1)[0].split()
    return words


def commands() -> list[tuple[str, int, str, list[str]]]:
    """``(page, line, module, words after the command)`` of every quoted command line."""
    found = []
    for page in DOCS:
        for line, text in _quoted(page.read_text()):
            for match in COMMAND.finditer(text):
                script = match.group(2) or ""
                module = (match.group(1) or SCRIPTS.get(script) or SHELL_SCRIPTS.get(script)
                          or MAKE_TARGETS.get(match.group(3) or ""))
                rest = text[match.end():]
                if match.group(3):  # make run ARGS="...": the words inside the quotes
                    rest = (_tokens(rest) or [""])[0]
                found.append((str(page.relative_to(ROOT)), line, module, _tokens(rest)))
    return found


class _Parsing(Exception):
    """Raised where a command's ``main`` starts parsing, carrying its parser."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        super().__init__(parser.prog)
        self.parser = parser


_FLAGS: dict[str, set[str]] = {}


def flags_of(module: str) -> set[str]:
    """Every option string of ``python -m module``'s parser, caught before it parses."""
    if module not in _FLAGS:
        def caught(self: argparse.ArgumentParser, *args: object, **kwargs: object) -> None:
            raise _Parsing(self)

        main = importlib.import_module(module).main
        saved, argv = argparse.ArgumentParser.parse_known_args, sys.argv
        argparse.ArgumentParser.parse_known_args = caught  # type: ignore[method-assign,assignment]
        sys.argv = [module]
        try:
            main()
        except _Parsing as parsing:
            _FLAGS[module] = {o for a in parsing.parser._actions for o in a.option_strings}
        finally:
            argparse.ArgumentParser.parse_known_args = saved  # type: ignore[method-assign]
            sys.argv = argv
        assert module in _FLAGS, f"{module}: main() did not parse a command line"
    return _FLAGS[module]


def unknown_flags() -> list[tuple[str, int, str, str]]:
    """``(page, line, command, flag)`` of each flag a quoted command line gives its command
    and its parser does not know."""
    bad = []
    for page, line, module, words in commands():
        target = module
        for word in words:
            if word == "--":
                target = AFTER_SEPARATOR
                continue
            flag = word.lstrip("[(").split("=", 1)[0].rstrip(",.;:)]")
            if re.fullmatch(r"--[a-z][a-z0-9-]*", flag) and flag not in flags_of(target):
                bad.append((page, line, target, flag))
    return bad


def test_the_pages_quote_commands_of_every_kind():
    found = commands()
    modules = {module for _, _, module, _ in found}
    assert {"runs.cartpole", "runs.compare", "runs.bench", "tools.exact_planner"} <= modules
    assert any(page == "README.md" and module == "runs.cartpole" and words[:1] == ["--resume"]
               for page, _, module, words in found)
    make = COMMAND.search('`make run ARGS="--resume results/x --trials 20"`')
    assert make is not None and MAKE_TARGETS[make.group(3)] == "runs.cartpole"
    for module in modules:
        assert importlib.util.find_spec(module) is not None, f"{module}: no such command"


def test_every_flag_a_page_quotes_is_one_its_command_takes():
    bad = unknown_flags()
    ours = [f"{page}:{line}: {cmd} has no {flag}" for page, line, cmd, flag in bad
            if (page, cmd, flag) not in NOT_OURS]
    assert ours == []
    assert {(page, cmd, flag) for page, _, cmd, flag in bad} >= set(NOT_OURS)


def test_a_flag_is_caught_only_where_its_command_lacks_it():
    assert "--trials" in flags_of("runs.cartpole") and "--trials" not in flags_of("runs.bench")
    assert "--preset" in flags_of("runs.bench") and "--presets" not in flags_of("runs.bench")
    assert "--env-id" in flags_of(AFTER_SEPARATOR)
    assert _tokens("python -m runs.x --a 1 | tee log  # comment") == [
        "python", "-m", "runs.x", "--a", "1"]
