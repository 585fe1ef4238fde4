"""Every Python file carries the Apache-2.0 header (ament_copyright where it is installed)."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEADER = 'Licensed under the Apache License, Version 2.0'


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    try:
        from ament_copyright.main import main
    except ImportError:
        files = [ROOT / 'setup.py', *ROOT.glob('jerk_planner/**/*.py'), *ROOT.glob('test/*.py')]
        missing = [str(f.relative_to(ROOT)) for f in files if HEADER not in f.read_text()[:800]]
        assert not missing, f'files without the license header: {missing}'
    else:
        assert main(argv=[str(ROOT / 'jerk_planner'), str(ROOT / 'test')]) == 0
