"""The README documents every gait key and preset the code accepts."""

from pathlib import Path

from fish_msgs_py.gait import FIELDS, PRESETS

README = (Path(__file__).resolve().parents[1] / 'README.md').read_text()


def test_readme_names_every_gait_field_and_preset():
    missing = [f'`{name}`' for name in [*FIELDS, *PRESETS] if f'`{name}`' not in README]
    assert not missing, f'README does not document {missing}'


def test_readme_shows_the_ci_test_command():
    ci = (Path(__file__).resolve().parents[1] / '.ci' / 'run').read_text()
    assert 'make test' in ci and 'make test' in README


def test_readme_documents_every_pilot_setting():
    from fish_pilot.config import SETTINGS

    missing = [f'`{name}`' for name in SETTINGS if f'| `{name}` |' not in README]
    assert not missing, f'README does not document the pilot settings {missing}'
