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
* A rerun of a study first moves the previous study aside, into ``.previous/``
  inside the folder (`set_aside`), and removes it only once the new study is
  complete (`discard`). A rerun that is interrupted or killed at any moment
  leaves the new study (marked incomplete) with the old one in ``.previous/``, or
  the old one alone, never a mix; the next rerun finishes what was cut off.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from ..errors import DualarmError

__all__ = ["safe_name", "check_folder", "own_files", "manifest_files", "set_aside", "discard",
           "LOCK_FILE", "PREVIOUS"]

#: The lock file of a folder being written (`executors._lock`).
LOCK_FILE = ".dualarm.lock"
#: Where a rerun keeps the previous study until the new one is complete.
PREVIOUS = ".previous"
#: The manifest of each kind of results folder.
MANIFESTS = {"study": "manifest.json", "sweep": "sweep.json", "spatial": "spatial.json",
             "spatial_sweep": "spatial_sweep.json"}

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
    folder of this ``kind`` ("study", "sweep" or "spatial"); ``force`` writes anyway (and still
    removes only dualarm's own files)."""
    if force or not out.exists():
        return
    if not out.is_dir():
        raise DualarmError(f"{out}: exists and is not a folder; choose another --out")
    entries = {p.name for p in out.iterdir()}
    if not entries:
        return
    others = [k for k in MANIFESTS if k != kind and MANIFESTS[k] in entries]
    if MANIFESTS[kind] in entries or (LOCK_FILE in entries and not others):
        return
    if kind == "study" and (out / PREVIOUS / MANIFESTS["study"]).is_file():
        return  # a rerun was cut off while it moved the previous study aside
    what = (f"the results of a dualarm {others[0]}" if others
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


def _is_complete(out: Path) -> bool:
    try:
        manifest = json.loads((out / MANIFESTS["study"]).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(manifest, dict) and manifest.get("complete") is True


def set_aside(out: Path) -> Path | None:
    """Before a rerun writes ``out``, move the previous study's files (those
    `own_files` allows), then its manifest, into ``out/.previous/``.

    Returns that folder, or None if there is no previous study. The study kept
    aside is the last complete one: if ``out`` holds an incomplete study (a rerun
    that was interrupted) and ``.previous/`` a study already, the incomplete one is
    removed instead. The manifest moves last, so ``out/manifest.json`` is there
    until every file it lists has left ``out``: a move cut off by a kill is
    finished by the next call.
    """
    prev = out / PREVIOUS
    manifest = MANIFESTS["study"]
    if not (out / manifest).is_file():
        return prev if (prev / manifest).is_file() else None
    if (prev / manifest).is_file():
        if not _is_complete(out):
            _remove(out, manifest_files(out))  # an interrupted rerun: keep the complete one
            return prev
        discard(prev)  # an older previous study, cut off before it was removed
    if prev.is_symlink() or (prev.exists() and not prev.is_dir()):
        raise DualarmError(f"{prev}: is in the way of the previous study; move it elsewhere "
                           "and rerun")
    prev.mkdir(exist_ok=True)  # it may hold the files of a move that was cut off
    for name in sorted(own_files(out, manifest_files(out))):
        if (out / name).is_file():
            (prev / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(out / name, prev / name)
    os.replace(out / manifest, prev / manifest)
    return prev


def discard(prev: Path) -> None:
    """Remove a study set aside by `set_aside`: its own files, its manifest, then
    the folders left empty (anything else in them is kept)."""
    _remove(prev, manifest_files(prev))
    for sub in ("runs", "figures", ""):
        try:
            (prev / sub).rmdir()
        except OSError:
            pass


def _remove(out: Path, listed) -> None:
    """Remove the files of ``listed`` that are dualarm's (`own_files`), then the
    manifest."""
    for name in sorted(own_files(out, listed)):
        try:
            (out / name).unlink()
        except FileNotFoundError:
            pass
    try:
        (out / MANIFESTS["study"]).unlink()
    except FileNotFoundError:
        pass
