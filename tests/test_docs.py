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


def test_readme_chains_calibration_and_gait_design_in_order():
    start = README.index('## Calibrate your fish, then design gaits')
    lead = README[start:README.index('\n## ', start + 1)]
    steps = ['fish up --backend hardware', 'fish analyze', 'fish fit',
             'fish optimize --model fit/model.yaml', 'fish gait --file fast/best_gait.yaml']
    at = [' '.join(lead.split()).find(s) for s in steps]
    assert -1 not in at and at == sorted(at), dict(zip(steps, at, strict=True))
    headings = {line[3:].strip() for line in README.splitlines() if line.startswith('## ')}
    named = ['Calibrate your fish: `fish fit`', 'Design gaits on the model: `fish optimize`',
             'The camera tracker', 'Scale out on Dask: `--scheduler`, `--workers`']
    assert all(h in headings for h in named), [h for h in named if h not in headings]
    for short in ('The whole fish', 'Scale out on Dask', 'Using it'):
        assert f'"{short}' in lead and any(h.startswith(short) for h in headings), short


def test_every_image_the_readme_shows_is_in_the_repository():
    import re
    import subprocess

    root = Path(__file__).resolve().parents[1]
    images = re.findall(r'!\[[^\]]*\]\(([^)\s]+)\)', README)
    assert images  # the README does show figures
    missing = [p for p in images if not (root / p).is_file()]
    assert not missing, f'README shows images that are not there: {missing}'
    tracked = subprocess.run(['git', 'ls-files', '--', *images], cwd=root,
                             capture_output=True, text=True)
    if tracked.returncode == 0:  # a git checkout (not an unpacked source tree)
        untracked = set(images) - set(tracked.stdout.split())
        assert not untracked, f'README images git does not track (.gitignore?): {untracked}'
