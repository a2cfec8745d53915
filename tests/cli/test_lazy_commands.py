"""The command line loads only the subcommand it runs; the table of commands is complete."""
import json
import subprocess
import sys

import click


def test_the_lazy_table_names_every_registered_command():
    from viscoarm.cli.main import COMMANDS, _register, cli

    _register()
    assert set(cli.commands) == set(COMMANDS)
    for name, module in COMMANDS.items():
        cmd = cli.commands[name]
        assert isinstance(cmd, click.Command)
        assert cmd.callback.__module__ == f"viscoarm.cli.{module}"


def test_one_command_imports_only_its_own_module():
    code = ("import sys, json\n"
            "from viscoarm.cli.main import main\n"
            "rc = main(['viscoelasticity', 'list'])\n"
            "mods = sorted(m for m in sys.modules if m.startswith('viscoarm.cli.'))\n"
            "print(json.dumps([rc, mods]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    rc, mods = json.loads(proc.stdout.strip().splitlines()[-1])
    assert rc == 0
    assert "viscoarm.cli.viscoelasticity" in mods
    assert not {"viscoarm.cli.run", "viscoarm.cli.bench", "viscoarm.cli.reproduce"} & set(mods)


def test_help_lists_every_command(capsys):
    from viscoarm.cli.main import COMMANDS, main

    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in COMMANDS)
