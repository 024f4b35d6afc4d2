"""docs/cli.md's command reference is what the commands' --help prints today."""
from __future__ import annotations

from pathlib import Path

import pytest

from selfstab_ros.cli import COMMANDS
from selfstab_ros.cli.reference import MARKER, main, reference, with_reference

DOC = Path(__file__).resolve().parents[3] / 'docs' / 'cli.md'


def test_docs_cli_md_is_up_to_date():
    text = DOC.read_text(encoding='utf-8')
    assert text == with_reference(text), (
        'docs/cli.md is out of date: python -m selfstab_ros.cli.reference --write docs/cli.md')


def test_the_reference_has_every_command_and_no_local_path():
    text = reference()
    for name in COMMANDS:
        assert f'\n### selfstab {name}\n\n```text\nusage: selfstab {name}' in text, name
    assert str(DOC.parents[1]) not in text  # nothing of the machine it was generated on


def test_writing_replaces_only_what_follows_the_marker(tmp_path, capsys):
    doc = tmp_path / 'cli.md'
    doc.write_text(f'# Title\n\nprose\n\n{MARKER}\n\nstale\n', encoding='utf-8')
    assert main(['--write', str(doc)]) == 0
    text = doc.read_text(encoding='utf-8')
    assert text.startswith(f'# Title\n\nprose\n\n{MARKER}\n\n## Reference\n')
    assert 'stale' not in text
    doc.write_text('no marker', encoding='utf-8')
    assert main(['--write', str(doc)]) == 2
    assert capsys.readouterr().err.startswith(
        'python -m selfstab_ros.cli.reference: error: no reference marker')
    with pytest.raises(ValueError):
        with_reference('no marker')
