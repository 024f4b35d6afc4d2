"""The optional extras: the import of their packages, the quiet bar, and one list of pins."""
from __future__ import annotations

import re
import runpy
import sys
from pathlib import Path

import pytest
import setuptools

from selfstab_ros import extras
from selfstab_ros.core.errors import SelfStabError

ROOT = Path(__file__).resolve().parents[2]


def missing(monkeypatch: pytest.MonkeyPatch, *names: str) -> None:
    """Make ``import name`` fail as for a package that is not installed (None in sys.modules)."""
    for name in names:
        monkeypatch.setitem(sys.modules, name, None)


def test_a_missing_package_is_named_with_its_extra(monkeypatch):
    missing(monkeypatch, 'distributed')
    with pytest.raises(extras.MissingExtra) as caught:
        extras.require('distributed', 'the Dask fan-out')
    assert str(caught.value) == ("the Dask fan-out needs distributed, which is not installed "
                                 "(the 'dask' extra: pip install -r requirements-dask.txt)")
    # a SelfStabError (a command's one line) and a ModuleNotFoundError (what importing it is)
    assert isinstance(caught.value, SelfStabError)
    assert isinstance(caught.value, ModuleNotFoundError) and caught.value.name == 'distributed'
    assert caught.value.extra == 'dask'


def test_from_extras_import_is_the_import_or_the_named_error(monkeypatch):
    from selfstab_ros.extras import matplotlib
    assert matplotlib is sys.modules['matplotlib']
    missing(monkeypatch, 'gymnasium')
    with pytest.raises(extras.MissingExtra, match=r"gymnasium is not installed \(the 'sim'"):
        from selfstab_ros.extras import gymnasium  # noqa: F401
    with pytest.raises(ImportError):
        from selfstab_ros.extras import numpy  # noqa: F401 -- not a package of an extra
    with pytest.raises(ValueError, match='not a package of an extra'):
        extras.require('numpy')


def test_a_broken_package_is_not_called_missing(monkeypatch):
    # matplotlib is there, a module of its own is not: that error goes through unchanged
    missing(monkeypatch, 'matplotlib.pyplot')
    with pytest.raises(ModuleNotFoundError) as caught:
        extras.require('matplotlib.pyplot')
    assert not isinstance(caught.value, extras.MissingExtra)


def test_without_tqdm_the_bar_is_quiet(monkeypatch, capsys):
    from selfstab_ros.extras import tqdm
    assert tqdm is sys.modules['tqdm'].tqdm
    missing(monkeypatch, 'tqdm')
    from selfstab_ros.extras import tqdm as bar
    assert bar is extras.QuietBar
    assert list(bar(range(3), desc='x', unit='ep')) == [0, 1, 2]
    with bar(total=10, disable=None, mininterval=5.0) as b:
        b.update(4)
        b.update()
        b.set_postfix(loss=1.0)
        b.set_postfix_str('ok')
        b.set_description('done')
    assert b.n == 5 and b.total == 10
    assert capsys.readouterr() == ('', '')


def test_a_default_output_is_skipped_with_one_line(monkeypatch, capsys):
    assert extras.output_or_skip('t.png', 'matplotlib', 'timeline') == 't.png'
    assert extras.output_or_skip(None, 'matplotlib', 'timeline') is None
    assert capsys.readouterr().err == ''
    missing(monkeypatch, 'matplotlib')
    assert not extras.available('matplotlib')
    assert extras.output_or_skip('t.png', 'matplotlib', 'timeline') is None
    assert capsys.readouterr().err == ("timeline skipped: matplotlib is not installed (the "
                                       "'plots' extra: pip install -r requirements-plots.txt)\n")


def pins(name: str) -> set[str]:
    """The package names ``requirements-<name>.txt`` (or ``name``.txt) pins, ``-r`` included."""
    path = ROOT / (f'{name}.txt' if name == 'requirements' else f'requirements-{name}.txt')
    out = set()
    for line in path.read_text().splitlines():
        line = line.split('#')[0].strip()
        if line.startswith('-r '):
            out |= pins(line[3:].strip()[len('requirements-'):-len('.txt')])
        elif line:
            out.add(re.split(r'[=<>\[]', line)[0].lower())
    return out


#: the distribution that installs each importable name of an extra
DISTRIBUTIONS = {'pybullet': 'pybullet', 'pybullet_utils': 'pybullet',
                 'pybullet_data': 'pybullet', 'gymnasium': 'gymnasium',
                 'matplotlib': 'matplotlib', 'tqdm': 'tqdm', 'dask': 'dask',
                 'distributed': 'distributed'}


def test_each_extra_is_one_requirements_file_and_setup_py_reads_them(monkeypatch):
    assert set(DISTRIBUTIONS) == set(extras.PROVIDED_BY)
    for module, extra in extras.PROVIDED_BY.items():
        assert DISTRIBUTIONS[module] in pins(extra), (module, extra)
        assert DISTRIBUTIONS[module] not in pins('base'), module
    assert pins('experiments') >= pins('sim') | pins('plots')
    captured: dict = {}
    monkeypatch.setattr(setuptools, 'setup', lambda **kw: captured.update(kw))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / 'setup.py'))
    got = captured['extras_require']
    assert set(got) == set(extras.EXTRAS)
    for name, requirements in got.items():
        assert {re.split(r'[=<>\[]', r)[0].lower() for r in requirements} == pins(name), name
        assert all('==' in r for r in requirements), requirements  # pinned, as the files are
    # make (requirements.txt) installs the runtime and every extra
    assert pins('requirements') >= pins('base') | pins('experiments') | pins('dask')
