"""Every flag of every command line says what it does in ``--help``."""
import pytest

from runs.drive import compare, sweep
from runs.inspect import bench, evaluate


@pytest.mark.parametrize("tool", [bench, compare, evaluate, sweep], ids=lambda m: m.__name__)
def test_every_flag_has_help(tool):
    parser = tool.build_parser()
    bare = [a.option_strings[0] for a in parser._actions if a.option_strings and not a.help]
    assert bare == []
