"""tools/code_size.py counts lines of code without docstrings, comments and blank lines."""
from tools.code_size import code_lines

SOURCE = '''"""Module docstring,
two lines."""
import os  # a comment after code counts

# a comment alone does not


def f(x: int) -> int:
    """A docstring."""
    y = (x +
         1)
    return y
'''


def test_code_lines_leave_out_docstrings_comments_and_blank_lines() -> None:
    # import, def, the two lines of y's expression, return
    assert code_lines(SOURCE) == 5
    assert code_lines("") == 0
    assert code_lines('x = """not a docstring,\nan assigned string"""\n') == 2
