"""The command registry: nested words, exit codes, group help listing the sub-commands."""

import pytest

from agrigraph.cli.registry import Commands


def _commands() -> tuple[Commands, list[str]]:
    ran: list[str] = []
    commands = Commands(description="test")
    commands.add("eval alpha", lambda args: ran.append(f"alpha {args.n}") or 3,
                 configure=lambda p: p.add_argument("--n", type=int, default=1), help="first")
    commands.add("eval beta", lambda args: ran.append("beta") or 0, help="second")
    commands.add("solo", lambda args: ran.append("solo"), help="alone")
    return commands, ran


def test_nested_words_run_their_handler_and_return_its_exit_code():
    commands, ran = _commands()
    assert commands.run(["eval", "alpha", "--n", "5"]) == 3
    assert commands.run(["solo"]) == 0
    assert ran == ["alpha 5", "solo"]


def test_group_help_lists_its_sub_commands(capsys):
    commands, _ = _commands()
    with pytest.raises(SystemExit):
        commands.run(["--help"])
    out = capsys.readouterr().out
    assert "alpha, beta" in out
    assert "alone" in out


def test_missing_sub_command_is_a_usage_error():
    commands, ran = _commands()
    with pytest.raises(SystemExit) as exc:
        commands.run(["eval"])
    assert exc.value.code == 2 and ran == []
