"""Where the suite's installed files are, in a colcon workspace and in a pip install.

The same source tree is installed two ways (see ``ros/README.md``):

* **pip** (``pip install robofish``, or ``-e`` from a clone): the data files travel inside
  the Python packages (``fish_msgs_py/data/``, ``fish_bringup/config/``) and the node
  executables are console scripts of the Python environment;
* **colcon** (``colcon build`` of ``ros/*``, an ``ament_python`` package each): every
  package registers itself in the ament resource index
  (``<prefix>/share/ament_index/resource_index/packages/<package>``), its data files go to
  ``<prefix>/share/<package>/`` and its executables to ``<prefix>/lib/<package>/``, as
  ``ros2 run`` expects.

A module finds its package's files through the ament index only when it is itself installed
under the prefix the index names, so a pip install never reads a workspace that happens to
be sourced in the same shell, and a workspace never reads a pip install's copy. The index
is read as ament_index_python reads it (the marker file under each prefix of
``AMENT_PREFIX_PATH``), so this module needs no ROS import.
"""

import os
from pathlib import Path

AMENT_PREFIX_PATH = 'AMENT_PREFIX_PATH'
#: Under a prefix, where the ament index keeps one empty marker file per package.
PACKAGE_MARKERS = Path('share', 'ament_index', 'resource_index', 'packages')


def ament_prefixes(package, env=None):
    """The prefixes on ``AMENT_PREFIX_PATH`` whose ament index registers ``package``, in
    search order (an empty list outside a sourced ROS workspace)."""
    env = os.environ if env is None else env
    found = []
    for item in env.get(AMENT_PREFIX_PATH, '').split(os.pathsep):
        if item and (Path(item) / PACKAGE_MARKERS / package).is_file():
            found.append(Path(item))
    return found


def workspace_prefix(package, module_file, env=None):
    """The ament prefix that this copy of ``package`` is installed under, or None (a pip
    install, or the source tree itself).

    Args:
        package: the ROS package (= Python package) name, e.g. ``'fish_bringup'``.
        module_file: ``__file__`` of a module of that package.
    """
    here = Path(module_file).resolve()
    for prefix in ament_prefixes(package, env):
        if here.is_relative_to(prefix.resolve()):
            return prefix
    return None


def data_dir(package, module_file, *parts, env=None):
    """A directory of ``package``'s installed files.

    ``<prefix>/share/<package>/<parts>`` when the package runs from a colcon workspace
    install, else ``<package dir>/<parts>`` (pip, or a source tree).

    Args:
        package: the ROS package (= Python package) name.
        module_file: ``__file__`` of a module at the top level of that package.
        parts: the subdirectory, e.g. ``'config'`` or ``'data', 'robots'``.
    """
    prefix = workspace_prefix(package, module_file, env)
    base = prefix / 'share' / package if prefix else Path(module_file).resolve().parent
    return base.joinpath(*parts)
