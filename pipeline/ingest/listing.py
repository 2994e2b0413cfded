"""What lies under a source folder: every file once, and what could not be listed.

``Path.rglob`` is not enough for a scheduled job that runs as its own user:
it passes over a folder it may not read without a word (a trial's run then
marked that folder's files ``removed`` and exited 0), and it does not enter a
symlinked folder (a vehicle folder linked in from a NAS was never read).
``walk`` follows symlinked folders, each folder once (a link back to a parent
is not followed round), lists a file reached by two paths once, and says what
it could not list.
"""

from __future__ import annotations

import os
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

SKIPPED_FOLDERS = ("lost+found",)
"""Folders never walked: fsck's ``lost+found`` at the root of every ext filesystem is
root-only (mode 700), so on a mounted disk it would be an unreadable folder in every run,
and it holds recovered fragments, never logs."""


@dataclass(frozen=True)
class Unlisted:
    """A folder whose contents could not be listed, or a symlink to nothing."""

    path: Path
    rule: str  # folder_unreadable | symlink_broken | path_unreadable
    reason: str


@dataclass
class Listing:
    files: list[Path] = field(default_factory=list)  # every regular file, each once, sorted
    unlisted: list[Unlisted] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # paths not followed or files read once for two paths, and why


def os_error_reason(exc: OSError) -> str:
    """'permission denied' from ``[Errno 13] Permission denied: '/x'`` (the path is said beside it)."""
    return (exc.strerror or type(exc).__name__).lower()


def walk(root: Path) -> Listing:
    """Every file under ``root`` (following symlinks), what could not be listed, and notes.

    Hidden files and folders (``.name``) are not listed. Folders are walked
    breadth first, real folders before symlinked ones, so that a file which is
    both under the root and reached through a link keeps its own path. A file
    reached by two paths (a linked folder linked twice, a file symlink, a hard
    link) is listed once, by the first path in that order, and a note names
    the other. A symlinked folder already walked, or one holding the root
    (a link to a parent), is not walked again.
    """
    root = Path(root)
    out = Listing()
    try:
        os.stat(root)
    except OSError as exc:
        out.unlisted.append(Unlisted(root, "folder_unreadable", os_error_reason(exc)))
        return out
    if not os.path.isdir(root):
        out.files = [root] if os.path.isfile(root) else []
        return out
    real_root = Path(os.path.realpath(root))
    walked: dict[tuple[int, int], Path] = {}  # folder identity (device, inode) -> the path it was walked by
    found: dict[tuple[int, int], list[tuple[bool, int, Path]]] = {}  # file identity -> (through a link, order, path)
    stat_failed: list[Path] = []
    real_folders, linked_folders = deque([root]), deque()
    order = 0
    while real_folders or linked_folders:
        through_link = not real_folders
        folder = real_folders.popleft() if real_folders else linked_folders.popleft()
        try:
            st = os.stat(folder)  # a symlink's target
        except OSError as exc:
            out.unlisted.append(Unlisted(folder, "folder_unreadable", os_error_reason(exc)))
            continue
        ident = (st.st_dev, st.st_ino)
        first = walked.get(ident)
        target = Path(os.path.realpath(folder)) if through_link else folder
        if (through_link and real_root.is_relative_to(target)) or (first is not None and first in folder.parents):
            out.notes.append(f"{folder}: leads back to {target}, a folder that holds it: not followed (a cycle)")
            continue
        if first is not None:
            out.notes.append(f"{folder}: the folder {first} again (through a symlink): its files are read once, by that path")
            continue
        walked[ident] = folder
        try:
            with os.scandir(folder) as it:
                entries = sorted(it, key=lambda e: e.name)
        except OSError as exc:
            out.unlisted.append(Unlisted(folder, "folder_unreadable", os_error_reason(exc)))
            continue
        for e in entries:
            if e.name.startswith("."):
                continue
            path = Path(e.path)
            try:
                link, is_dir = e.is_symlink(), e.is_dir()  # is_dir follows a symlink
                is_file = not is_dir and e.is_file()
            except OSError as exc:  # a symlink into a folder this user may not search
                out.unlisted.append(Unlisted(path, "path_unreadable", f"cannot tell a file from a folder: {os_error_reason(exc)}"))
                continue
            if is_dir:
                if e.name not in SKIPPED_FOLDERS:
                    (linked_folders if link or through_link else real_folders).append(path)
            elif is_file:
                try:
                    fst = e.stat()
                except OSError:
                    # seen by name but not by stat (a folder readable but not searchable): listed,
                    # so that opening it quarantines it with the reason instead of passing it over
                    stat_failed.append(path)
                    continue
                found.setdefault((fst.st_dev, fst.st_ino), []).append((link or through_link, order, path))
                order += 1
            elif link and not os.path.exists(path):
                out.unlisted.append(Unlisted(path, "symlink_broken", f"a symlink to {os.readlink(path)}, which does not exist (a share not mounted?)"))
    for paths in found.values():
        kept, *others = sorted(paths)
        out.files.append(kept[2])
        for *_, other in others:
            out.notes.append(f"{other}: the same file as {kept[2]} (a symlink or hard link): read once, as {kept[2]}")
    out.files = sorted(out.files + stat_failed)
    return out
