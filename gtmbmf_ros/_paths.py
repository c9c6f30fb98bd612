"""Where the package's data folders (config/, msg_schemas/, launch/) live at run time.

``share_dir(sub)`` looks, in order, at
1. the source tree: ``<repo root>/<sub>`` next to the ``gtmbmf_ros`` package (a checkout,
   ``pip install -e .``, colcon ``--symlink-install``); the repo root is recognised by its
   ``package.xml`` naming gtmbmf_ros, so a stray ``site-packages/config`` is never picked up;
2. ``ament_index_python``'s share directory for gtmbmf_ros (a colcon install or a sourced
   ROS 2 workspace), if ament_index_python is importable and knows the package;
3. ``sys.prefix/share/gtmbmf_ros/<sub>`` (plain ``pip install .`` into a venv puts the
   setup.py data_files there), then the user base (``pip install --user``).
"""

from __future__ import annotations

import site
import sys
from pathlib import Path

PACKAGE = "gtmbmf_ros"
_PKG_DIR = Path(__file__).resolve().parent


def _source_root() -> Path | None:
    root = _PKG_DIR.parent
    pkg_xml = root / "package.xml"
    try:
        if pkg_xml.is_file() and f"<name>{PACKAGE}</name>" in pkg_xml.read_text("utf-8"):
            return root
    except OSError:
        pass
    return None


def _ament_share() -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # PackageNotFoundError, bad AMENT_PREFIX_PATH, ...
        return None


def candidates(sub: str) -> list[Path]:
    """All places ``share_dir(sub)`` tries, in order (for error messages and tests)."""
    out = []
    root = _source_root()
    if root is not None:
        out.append(root / sub)
    ament = _ament_share()
    if ament is not None:
        out.append(ament / sub)
    out.append(Path(sys.prefix) / "share" / PACKAGE / sub)
    try:
        out.append(Path(site.getuserbase()) / "share" / PACKAGE / sub)
    except Exception:  # pragma: no cover - site may be stripped down
        pass
    return out


def share_dir(sub: str) -> Path:
    """The first existing ``<sub>`` folder (e.g. ``"msg_schemas"``, ``"config"``).

    Raises FileNotFoundError naming every place looked at when none exists.
    """
    tried = candidates(sub)
    for path in tried:
        if path.is_dir():
            return path
    raise FileNotFoundError(
        f"gtmbmf_ros data folder {sub!r} not found; looked in: "
        + ", ".join(str(p) for p in tried)
    )


def package_file(rel: str) -> Path:
    """A file shipped inside the Python package itself (e.g. ``"envs/pendulum.xml"``)."""
    return _PKG_DIR / rel
