"""The README quotes numbers only from documented commands: every block marked
`<!-- readme-numbers: ... -->` gives a `$ shakebot ...` command and lines of its output; this runs
the command and checks each quoted line is in what it prints now."""

import re
import shlex
from pathlib import Path

import pytest

from shakebot_tui.cli import main

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"<!-- readme-numbers: (?P<name>[^>]*?) -->\s*```text\n(?P<body>.*?)```", re.S)


def _blocks():
    return [(m["name"], m["body"]) for m in BLOCK.finditer((ROOT / "README.md").read_text())]


def test_the_readme_has_its_numbers_blocks():
    assert [name for name, _ in _blocks()] == ["analyze granite"]


@pytest.mark.parametrize("name,body", _blocks(), ids=[n for n, _ in _blocks()])
def test_readme_numbers_are_what_the_command_prints(name, body, capsys, monkeypatch):
    lines = body.rstrip("\n").split("\n")
    assert lines[0].startswith("$ shakebot "), lines[0]
    argv = shlex.split(lines[0][len("$ shakebot "):])
    monkeypatch.chdir(ROOT)  # the command's paths are relative to the repository
    assert main(argv) == 0
    printed = {ln.rstrip() for ln in capsys.readouterr().out.splitlines()}
    quoted = [ln.rstrip() for ln in lines[1:] if ln.strip()]
    assert quoted, "a numbers block quotes at least one output line"
    missing = [ln for ln in quoted if ln not in printed]
    assert not missing, f"README block {name!r}: not in the command's output now: {missing}"
