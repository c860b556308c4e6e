"""The documentation (README.md and the MkDocs site under docs/) keeps the facts the code has.

The node pages' parameter tables are generated at build time by ``docs/hooks/parameters.py``;
these tests render the pages through that hook, as ``mkdocs build`` does.
"""

import ast
import importlib.util
import re
import subprocess
from pathlib import Path

from fish_msgs_py.gait import FIELDS, PRESETS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
README = (ROOT / 'README.md').read_text()


def _hook():
    spec = importlib.util.spec_from_file_location(
        'docs_parameters_hook', DOCS / 'hooks' / 'parameters.py'
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _page(path):
    """A page's Markdown as the site shows it (the hook's tables filled in)."""
    return _hook().render((DOCS / path).read_text())


def _section(text, heading):
    start = text.index(heading)
    end = text.find('\n## ', start + 1)
    return text[start:] if end < 0 else text[start:end]


def test_the_contract_page_names_every_gait_field_and_preset():
    contract = _page('reference/contract.md')
    gait = _section(contract, '## Gait commands')
    missing = [f'`{name}`' for name in [*FIELDS, *PRESETS] if f'`{name}`' not in gait]
    assert not missing, f'docs/reference/contract.md "Gait commands" does not document {missing}'


def test_the_readme_and_the_install_page_show_the_ci_test_command():
    ci = (ROOT / '.ci' / 'run').read_text()
    assert 'make test' in ci
    assert 'make test' in README and 'make demo' in README
    assert 'make test' in (DOCS / 'install.md').read_text()


def test_the_pilot_page_documents_every_pilot_setting():
    from fish_pilot.config import SETTINGS

    page = _page('reference/pilot.md')
    missing = [name for name in SETTINGS if f'| `{name}` |' not in page]
    assert not missing, f'docs/reference/pilot.md does not document the pilot settings {missing}'


#: node source -> its reference page.
NODE_PAGES = {
    'src/fish_cpg/node.py': 'reference/cpg.md',
    'src/fish_dynamics_sim/node.py': 'reference/sim.md',
    'src/fish_dynamics_sim/camera_node.py': 'reference/camera.md',
    'src/fish_servo_driver/node.py': 'reference/servo-driver.md',
    'src/fish_tracker/node.py': 'reference/tracker.md',
    'src/fish_tracker/camera_node.py': 'reference/fish-camera.md',
    'src/fish_pilot/node.py': 'reference/pilot.md',
    'src/fish_bringup/foxglove_bridge/node.py': 'reference/foxglove.md',
}


def _names_in_source(path):
    """Parameter names a node module spells out: ``declare_parameter('name', ...)`` calls and
    the keys of its module-level ``*PARAMETER*`` tables (read from the source, not imported)."""
    names = set()
    for node in ast.walk(ast.parse((ROOT / path).read_text())):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == 'declare_parameter'
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            names.add(node.args[0].value)
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict):
            targets = [t.id for t in node.targets if isinstance(t, ast.Name)]
            if any('PARAMETER' in t for t in targets):
                names.update(k.value for k in node.value.keys if isinstance(k, ast.Constant))
    return names


def test_every_node_page_lists_every_parameter_its_node_declares():
    missing = {}
    for source, page in NODE_PAGES.items():
        text = _page(page)
        assert '<!-- parameters:' not in text, page  # every marker was filled in
        names = _names_in_source(source)
        # every node but the bridge and fish-camera (no robot in either) declares its robot
        if 'foxglove' not in source and 'fish_tracker/camera_node' not in source:
            names.add('robot')
        gone = sorted(n for n in names if f'| `{n}` |' not in text)
        if gone:
            missing[page] = gone
    assert not missing, f'node pages without the parameters their node declares: {missing}'


def test_the_cpg_page_lists_every_gait_field_as_a_parameter():
    page = _page('reference/cpg.md')
    missing = [name for name in FIELDS if f'| `{name}` |' not in page]
    assert not missing, f'docs/reference/cpg.md does not list the gait parameters {missing}'


def test_the_contract_page_lists_every_contract_topic():
    from fish_msgs_py import contract

    page = _page('reference/contract.md')
    names = [t if t.startswith('/') else f'{contract.NAMESPACE}/{t}' for t in contract.TOPICS]
    missing = [n for n in names if f'| `{n}` |' not in page]
    assert not missing, f'docs/reference/contract.md does not list the topics {missing}'


def test_the_servo_page_lists_a_calibration_entry_per_prototype_joint():
    page = _page('reference/servo-driver.md')
    row = next(line for line in page.splitlines() if line.startswith('| `neutral_us` |'))
    assert '[1500, 1500, 1500, 1500, 1500]' in row, row  # the prototype's five joints


def test_design_changes_record_the_issue_13_additions():
    from fish_tracker.trajectory import SIM_ONLY, biology_metrics

    changes = (DOCS / 'design-changes.md').read_text()
    keys = set(biology_metrics(1.0, 0.1)) | set(SIM_ONLY)
    named = [
        '## `fish optimize`',
        '## `fish gait --file FILE`',
        '## `--scheduler`',
        *(f'`{k}`' for k in sorted(keys)),
    ]
    missing = [n for n in named if n not in changes]
    assert not missing, f'docs/design-changes.md does not record {missing}'


def test_the_calibration_guide_chains_calibration_and_gait_design_in_order():
    guide = (DOCS / 'guides' / 'calibrate.md').read_text()
    lead = guide[: guide.index('\n## ')]
    steps = [
        'fish up --backend hardware',
        'fish analyze',
        'fish fit',
        'fish optimize --model fit/model.yaml',
        'fish gait --file fast/best_gait.yaml',
    ]
    at = [' '.join(lead.split()).find(s) for s in steps]
    assert -1 not in at and at == sorted(at), dict(zip(steps, at, strict=True))
    headings = {line[3:].strip() for line in guide.splitlines() if line.startswith('## ')}
    named = [
        'Calibrate your fish: `fish fit`',
        'Design gaits on the model: `fish optimize`',
        'Scale out on Dask: `--scheduler`, `--workers`',
    ]
    assert all(h in headings for h in named), [h for h in named if h not in headings]
    # the lead's pointers to the other pages: the whole fish, the tracker, the metrics
    for target, heading in (
        ('bringup.md', '# The whole fish'),
        ('real-fish.md#the-camera-tracker', '## The camera tracker'),
        ('simulate.md#using-it-the-first-commands', '## Using it'),
        ('#scale-out-on-dask-scheduler-workers', '## Scale out on Dask'),
    ):
        assert f']({target})' in lead, target
        page = target.split('#')[0] or 'calibrate.md'
        assert heading in (DOCS / 'guides' / page).read_text(), (page, heading)


def _markdown_files():
    return [ROOT / 'README.md', *sorted(DOCS.rglob('*.md'))]


def test_every_image_the_docs_show_is_in_the_repository():
    shown = []
    for md in _markdown_files():
        for target in re.findall(r'!\[[^\]]*\]\(([^)\s]+)\)', md.read_text()):
            shown.append((ROOT / md.parent / target).resolve().relative_to(ROOT).as_posix())
    assert shown  # the docs do show figures
    missing = [p for p in shown if not (ROOT / p).is_file()]
    assert not missing, f'the docs show images that are not there: {missing}'
    tracked = subprocess.run(
        ['git', 'ls-files', '--', *shown], cwd=ROOT, capture_output=True, text=True
    )
    if tracked.returncode == 0:  # a git checkout (not an unpacked source tree)
        untracked = set(shown) - set(tracked.stdout.split())
        assert not untracked, f'images the docs show git does not track (.gitignore?): {untracked}'


def test_the_readme_is_at_most_250_lines():
    lines = README.count('\n') + (not README.endswith('\n'))
    assert lines <= 250, f'README.md has {lines} lines: keep it at most 250, the rest in docs/'


def test_no_file_refers_to_notes_outside_the_repository():
    files = [ROOT / 'README.md', *DOCS.rglob('*'), *(ROOT / 'src').rglob('*')]
    listed = subprocess.run(
        ['git', 'ls-files', 'README.md', 'docs', 'src'], cwd=ROOT, capture_output=True, text=True
    )
    if listed.returncode == 0:  # a git checkout: its tracked files only (not *.egg-info)
        files = [ROOT / p for p in listed.stdout.split()]
    found = []
    for path in files:
        if path.is_file() and path.suffix not in {'.png', '.pyc'}:
            text = path.read_text(errors='replace')
            found += [
                f'{path.relative_to(ROOT)}: {s}' for s in ('../shared', 'shared/docs') if s in text
            ]
    assert not found, f'references outside the repository: {found}'


def test_every_page_the_readme_links_exists():
    links = re.findall(r'\]\(((?:docs/)?[^)#\s:]+\.md)(?:#[^)]*)?\)', README)
    assert links
    missing = [link for link in links if not (ROOT / link).is_file()]
    assert not missing, f'README.md links pages that are not there: {missing}'
