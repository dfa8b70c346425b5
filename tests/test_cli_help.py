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


def test_helps_name_the_main_jobs_real_task_and_every_algorithm():
    """`flexsat --help` and `flexsat run --help` name the task the main job trains on (its
    constant), and `flexsat train`'s one-liner and --algo help name every algorithm."""
    from flexsat_gym.agents.algorithms import ALGOS
    from flexsat_gym.agents.main_job import ENV_ID, config

    assert list(config()["tasks"]) == [ENV_ID]
    top = " ".join(build_parser().format_help().split())
    run_help = " ".join(_subparsers(build_parser())["run"].format_help().split())
    start = top.split("Start with", 1)[1].split("Each command's", 1)[0]
    run_line = top.split(" run ", 1)[1].split(" envs ", 1)[0]
    what = run_help.split("usage:", 1)[1].split("Writes into", 1)[0]
    for text in (start, run_line, what):
        assert ENV_ID in text and "PPO" in text and "ARS" in text, text
        assert "FlexSat-Vibration-v0" not in text and "ten minutes" not in text, text
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    one_liner = next(a.help for a in sub._choices_actions if a.dest == "train")
    algo_help = next(a.help for a in sub.choices["train"]._actions if "--algo" in a.option_strings)
    for algo in ALGOS:
        assert algo in one_liner and algo in algo_help, algo
