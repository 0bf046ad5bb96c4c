"""The command lines' contract for bad input, checked the same way everywhere."""
from __future__ import annotations

from typing import Callable, Sequence

import pytest


def usage_error(main: Callable[[Sequence[str]], object], argv: Sequence[str], capsys) -> str:
    """Run ``main(argv)``, assert it exits with code 2 after exactly one line on stderr, and
    return that line."""
    with pytest.raises(SystemExit) as exit_info:
        main(list(argv))
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2, exit_info.value.code
    assert len(err) == 1, err
    return err[0]
