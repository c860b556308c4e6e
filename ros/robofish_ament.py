"""The shared part of every ``ros/<package>/setup.py``.

Each ROS package of the suite is an ``ament_python`` package here whose Python package is a
symlink into ``src/`` (``ros/fish_cpg/fish_cpg -> ../../src/fish_cpg``): one source tree
serves the pip install (``pyproject.toml`` at the root) and the colcon build. The name,
version, description, maintainer and licence are read from the package's ``package.xml``,
so they are written once.

colcon builds ament_python packages without looking at their ``exec_depend``s, so a
workspace where one is missing would build and then fail when a node starts. The install
step therefore checks that the interpreter the executables will run with imports every
dependency, and says on stderr which one is missing and how to get it (colcon shows it
under ``--- stderr: <package>``).
"""

import importlib.util
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from setuptools import find_packages, setup

#: rosdep key -> the Python module it provides (every other dependency of a package.xml
#: is a ROS package whose Python module has its name, e.g. rclpy, std_msgs, fish_cpg).
ROSDEP_MODULES = {
    'python3-numpy': 'numpy',
    'python3-scipy': 'scipy',
    'python3-yaml': 'yaml',
    'python3-serial': 'serial',
    'python3-numba': 'numba',
    'python3-matplotlib': 'matplotlib',
    'python3-rosbags-pip': 'rosbags',
    'python3-websockets': 'websockets',
    'python3-tqdm': 'tqdm',
}
#: ROS dependencies that are not Python modules (not checked here).
NOT_PYTHON = {'rmw_fastrtps_cpp'}


def exec_depends(package_xml):
    """The ``exec_depend`` (and ``depend``) keys of a package.xml, in order."""
    root = ElementTree.parse(package_xml).getroot()
    return [e.text.strip() for e in root if e.tag in ('exec_depend', 'depend')]


def pip_requirements(pip_only):
    """``[(distribution, module)]`` of ``pip_only``: a mapping module -> the distribution
    on PyPI that provides it (``{'foxglove': 'foxglove-sdk'}``: ``pip install foxglove``
    is another project), or a list of names where both are the same (``['cma']``)."""
    if isinstance(pip_only, dict):
        return [(dist, module) for module, dist in pip_only.items()]
    return [(name, name) for name in pip_only]


def importable(module, find_spec=importlib.util.find_spec):
    """Whether ``module`` imports as the real thing: a module or regular package (one with a
    file), or a namespace package with a portion that is not a ROS package's directory.

    ``setup.py`` puts ``ros/`` on ``sys.path`` to import this file, so ``ros/fish_pilot/``
    (the ROS package's directory, holding ``package.xml`` and no ``__init__.py``) makes
    ``fish_pilot`` importable as an empty namespace package when the real one is not built
    (a ``COLCON_IGNORE`` in it) or not installed. A namespace package of its own (rosbags
    is one) has portions that hold no ``package.xml``.
    """
    try:
        spec = find_spec(module)
    except (ImportError, ValueError):
        return False
    if spec is None:
        return False
    if spec.origin not in (None, 'namespace'):
        return True
    portions = list(spec.submodule_search_locations or ())
    return any(not (Path(p) / 'package.xml').is_file() for p in portions)


def missing_dependencies(package_xml, pip_only=(), find_spec=importlib.util.find_spec):
    """``(dependency, module)`` of every dependency this interpreter cannot import.

    Args:
        package_xml: the package's manifest.
        pip_only: Python modules the package needs that have no rosdep key (see
            :func:`pip_requirements`); each is named ``'<distribution> (pip)'``.
        find_spec: how a module is looked up (``importlib.util.find_spec``).
    """
    wanted = [
        (key, ROSDEP_MODULES.get(key, key))
        for key in exec_depends(package_xml)
        if key not in NOT_PYTHON
    ]
    wanted += [(f'{dist} (pip)', module) for dist, module in pip_requirements(pip_only)]
    return [(key, module) for key, module in wanted if not importable(module, find_spec)]


def missing_message(name, missing, python=sys.executable):
    """The warning for :func:`missing_dependencies`'s result (None when nothing is missing)."""
    if not missing:
        return None
    listed = ', '.join(
        f'{key} (Python module {module})' if key != module else key for key, module in missing
    )
    pip = [key[: -len(' (pip)')] for key, module in missing if key.endswith(' (pip)')]
    return (
        f'WARNING: {name}: {python} cannot import its dependencies {listed}; its '
        'executables will fail until they are installed: rosdep install --from-paths '
        'src -y --ignore-src (rosdep keys), build the fish_* packages in this workspace'
        + (f', python3 -m pip install {" ".join(pip)} (no rosdep key)' if pip else '')
    )


def _manifest(path):
    root = ElementTree.parse(path).getroot()
    maintainer = root.find('maintainer')
    return {
        'name': root.findtext('name').strip(),
        'version': root.findtext('version').strip(),
        'description': ' '.join(root.findtext('description').split()),
        'maintainer': maintainer.text.strip(),
        'maintainer_email': maintainer.get('email'),
        'license': root.findtext('license').strip(),
    }


def setup_package(setup_py, executables, data=None, bin_scripts=(), pip_only=()):
    """``setup()`` of one ament_python package of the suite.

    Args:
        setup_py: the package's ``setup.py`` (``__file__``).
        executables: executable name -> ``module:function``; installed in
            ``lib/<package>/`` (setup.cfg) so that ``ros2 run <package> <name>`` finds them.
        data: subdirectory of the Python package -> glob patterns; installed in
            ``share/<package>/<subdirectory>/``, where the code looks for them in a
            workspace (``fish_msgs_py.resources``).
        bin_scripts: files of this directory installed in ``bin/`` as they are.
        pip_only: Python modules without a rosdep key (checked, and named in the warning).
    """
    here = Path(setup_py).resolve().parent
    meta = _manifest(here / 'package.xml')
    name = meta['name']
    if {'install', 'develop'} & set(sys.argv[1:]):
        message = missing_message(name, missing_dependencies(here / 'package.xml', pip_only))
        if message:
            print(message, file=sys.stderr)
    data_files = [
        ('share/ament_index/resource_index/packages', [f'resource/{name}']),
        (f'share/{name}', ['package.xml']),
    ]
    for subdir, patterns in (data or {}).items():
        files = sorted(
            {
                str(p.relative_to(here))
                for pattern in patterns
                for p in (here / name / subdir).glob(pattern)
                if p.is_file()
            }
        )
        if not files:
            raise SystemExit(f'{name}: no files match {patterns} in {name}/{subdir}')
        data_files.append((f'share/{name}/{subdir}', files))
    if bin_scripts:
        data_files.append(('bin', list(bin_scripts)))
    setup(
        **meta,
        packages=find_packages(where=str(here), include=[name, f'{name}.*']),
        data_files=data_files,
        install_requires=['setuptools'],
        zip_safe=False,
        entry_points={
            'console_scripts': [f'{exe} = {target}' for exe, target in executables.items()]
        },
    )
