"""The results-folder contract: where results go, which folders may be written, and
which files dualarm may remove.

* A default folder is ``results/<name>`` with the scenario's or sweep's name made
  safe (`safe_name`): no absolute paths, no ``..``, no separators, never empty.
* A folder that is not empty and holds no dualarm results of the same kind (a
  study's ``manifest.json``, a sweep's ``sweep.json``, or the lock file of an
  unfinished one) is refused (`check_folder`), unless forced.
* dualarm removes only files it wrote: names of the shapes it writes, listed in
  its own manifest, inside the folder and not through a symbolic link
  (`own_files`).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from ..errors import DualarmError

__all__ = ["safe_name", "check_folder", "own_files", "LOCK_FILE"]

#: The lock file of a folder being written (`executors._lock`).
LOCK_FILE = ".dualarm.lock"
#: The manifest of each kind of results folder.
MANIFESTS = {"study": "manifest.json", "sweep": "sweep.json"}

#: Files a study writes (relative paths); only these may ever be removed.
_STUDY_FILES = re.compile(
    r"^(summary\.csv|summary\.md|scenario\.toml|manifest\.json"
    r"|runs/[A-Za-z0-9_.+-]+\.csv|figures/fig[0-9]+_[a-z_]+\.(png|pdf))$")


def safe_name(name: str, default: str) -> str:
    """``name`` as a single, safe folder name: letters, digits, ``.``, ``_`` and ``-``
    (other characters become ``-``), no leading dots or dashes; ``default`` if
    nothing is left."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip(".-")
    return safe[:100] or default


def check_folder(out: Path, kind: str, *, force: bool = False) -> None:
    """Refuse to write into ``out`` unless it is new, empty, or a dualarm results
    folder of this ``kind`` ("study" or "sweep"); ``force`` writes anyway (and still
    removes only dualarm's own files)."""
    if force or not out.exists():
        return
    if not out.is_dir():
        raise DualarmError(f"{out}: exists and is not a folder; choose another --out")
    entries = {p.name for p in out.iterdir()}
    if not entries:
        return
    other = next(k for k in MANIFESTS if k != kind)
    if MANIFESTS[kind] in entries or (LOCK_FILE in entries and MANIFESTS[other] not in entries):
        return
    what = (f"the results of a dualarm {other}" if MANIFESTS[other] in entries
            else "files that are not dualarm results")
    raise DualarmError(f"{out}: not empty, and it holds {what}; choose another --out (or pass "
                       "--force to write there anyway: dualarm then touches only the files it "
                       "writes)")


def own_files(out: Path, listed) -> set[str]:
    """The entries of ``listed`` (relative paths from a dualarm manifest) that are
    files dualarm writes, inside ``out`` and reached without a symbolic link."""
    root = out.resolve()
    keep = set()
    for name in listed:
        if not isinstance(name, str) or not _STUDY_FILES.match(name):
            continue
        path = out / name
        try:
            if path.is_symlink() or path.resolve() != root / name:
                continue
        except OSError:
            continue
        keep.add(name)
    return keep


def manifest_files(out: Path, kind: str = "study") -> list:
    """The ``files`` a dualarm manifest in ``out`` lists (empty if it has none)."""
    try:
        manifest = json.loads((out / MANIFESTS[kind]).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    files = manifest.get("files") if isinstance(manifest, dict) else None
    return files if isinstance(files, list) and "dualarm_version" in manifest else []
