"""`fish --help` and a subcommand's parser import none of the suite's heavy modules: each
subcommand imports its own when it runs (the command line answers at once)."""

import subprocess
import sys

import pytest

from fish_bringup import cli

#: Modules that take from a tenth of a second to seconds to import.
HEAVY = (
    'numpy',
    'scipy',
    'matplotlib',
    'numba',
    'rclpy',
    'rosbags',
    'fish_tracker.body',
    'fish_dynamics_sim.simulator',
    'fish_dynamics_sim.offline',
)
#: Subcommands whose options come from modules of numpy's (the tracker's body settings,
#: the kinematics' defaults): their parser imports those.
WITH_NUMPY = {'track': {'numpy', 'scipy', 'fish_tracker.body'}, 'kinematics': {'numpy'}}


def imported_by_parser(commands):
    """The modules of HEAVY that a fresh interpreter holds after building the parser."""
    code = (
        'import sys; from fish_bringup import cli; '
        f'cli.build_parser({commands!r}); '
        f'print(" ".join(m for m in {HEAVY!r} if m in sys.modules))'
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


def test_fish_help_imports_nothing_heavy():
    assert imported_by_parser(()) == set()


@pytest.mark.parametrize('command', list(cli.COMMANDS))
def test_a_subcommands_parser_imports_only_what_its_options_need(command):
    assert imported_by_parser((command,)) == WITH_NUMPY.get(command, set())


def test_the_whole_parser_imports_neither_the_simulator_nor_ros_nor_matplotlib():
    assert (
        imported_by_parser(cli.ALL) & {'numba', 'rclpy', 'matplotlib', 'fish_dynamics_sim.offline'}
        == set()
    )


def _helps(parser):
    """{subcommand: its line in `fish --help`} of a parser."""
    return {a.dest: a.help for a in parser._subparsers._group_actions[0]._choices_actions}


def test_the_line_of_help_of_each_subcommand_is_its_full_parsers():
    assert _helps(cli.build_parser(())) == _helps(cli.build_parser(cli.ALL)) == cli.COMMANDS
    assert list(_helps(cli.build_parser(()))) == list(cli.COMMANDS)


def test_a_run_builds_the_parser_of_its_subcommand_alone():
    assert cli.command_of(['simulate', '--duration', '5']) == 'simulate'
    assert cli.command_of(['--help']) is None
    assert cli.command_of(['swim']) is None  # argparse then names the choices


def test_simulate_parses_without_the_simulator_and_its_help_lists_the_model_parameters():
    code = (
        'import sys; from fish_bringup import cli; '
        "args = cli.build_parser(('simulate',)).parse_args(['simulate', '--json']); "
        "print('offline' if 'fish_dynamics_sim.offline' in sys.modules else 'lazy'); "
        "cli.main(['simulate', '--help'])"
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first, _, rest = out.stdout.partition('\n')
    assert first == 'lazy'
    from fish_dynamics_sim.offline import MODEL_PARAMETERS

    text = ' '.join(rest.split())
    assert 'Model parameters for --set: C_f (tangential drag coefficient), C_D' in text
    assert all(f'{name} (' in text for name in MODEL_PARAMETERS)
