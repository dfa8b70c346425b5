"""`flexsat --help` and every sub-command's help speak to users: what it does, what it reads and
writes, at least one example that names the command itself; no internals of the package."""

from __future__ import annotations

import argparse

import pytest

from flexsat_gym.cli import build_parser

INTERNALS = ("_PLUGINS", "add_commands", "module that is not there", "subparsers", "set_defaults")


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no sub-commands")


def test_top_level_help_is_for_users():
    text = build_parser().format_help()
    for word in INTERNALS:
        assert word not in text
    assert "flexsat run" in text and "examples:" in text
    for name in _subparsers(build_parser()):
        assert f"\n    {name}" in text, name                 # every command listed with its one-liner


@pytest.mark.parametrize("name", sorted(_subparsers(build_parser())))
def test_each_command_help_has_an_example_and_no_internals(name):
    text = _subparsers(build_parser())[name].format_help()
    for word in INTERNALS:
        assert word not in text, (name, word)
    assert "example" in text, name
    example = text[text.index("example"):]
    assert f"flexsat {name}" in example, (name, example)
    assert len(text.split("usage:", 1)[1].split("\n\n", 1)[1].split("\n\n", 1)[0]) > 60, name   # a description


def test_version(capsys):
    from flexsat_gym import __version__

    with pytest.raises(SystemExit):
        build_parser().parse_args(["--version"])
    assert capsys.readouterr().out.strip() == f"flexsat_gym {__version__}"
