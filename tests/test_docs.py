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


def test_design_changes_record_the_issue_13_additions():
    from fish_tracker.trajectory import SIM_ONLY, biology_metrics

    changes = (Path(__file__).resolve().parents[1] / 'docs' / 'design-changes.md').read_text()
    keys = set(biology_metrics(1.0, 0.1)) | set(SIM_ONLY)
    named = ['## `fish optimize`', '## `fish gait --file FILE`', '## `--scheduler`',
             *(f'`{k}`' for k in sorted(keys))]
    missing = [n for n in named if n not in changes]
    assert not missing, f'docs/design-changes.md does not record {missing}'

