"""`listing.walk`: what lies under a source folder, on real folders, links and hard links."""

from __future__ import annotations

import os

from pipeline.ingest import listing, native


def _touch(path, text="x"):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_hard_link_is_one_file_and_hidden_or_lost_and_found_folders_are_not_walked(tmp_path):
    a = _touch(tmp_path / "v1" / "a.csv")
    os.link(a, tmp_path / "v1" / "b.csv")
    _touch(tmp_path / ".sync" / "c.csv")
    _touch(tmp_path / "lost+found" / "#1234")
    _touch(tmp_path / "v1" / ".a.csv.swp")
    out = listing.walk(tmp_path)
    assert out.files == [a]
    assert out.notes == [f"{tmp_path / 'v1' / 'b.csv'}: the same file as {a} (a symlink or hard link): read once, as {a}"]
    assert out.unlisted == []


def test_a_link_to_a_folder_above_the_root_is_a_cycle_not_a_walk_of_the_disk(tmp_path):
    root = tmp_path / "fleet"
    a = _touch(root / "a.csv")
    _touch(tmp_path / "elsewhere.csv")
    (root / "up").symlink_to(tmp_path)
    (root / "disk").symlink_to("/")
    out = listing.walk(root)
    assert out.files == [a]
    assert sorted(n.split(":")[0] for n in out.notes) == [str(root / "disk"), str(root / "up")]
    assert all("not followed (a cycle)" in n for n in out.notes)


def test_a_link_to_nothing_is_named_and_a_linked_file_is_read(tmp_path):
    real = _touch(tmp_path / "outside" / "x.csv")
    (tmp_path / "fleet").mkdir()
    (tmp_path / "fleet" / "x.csv").symlink_to(real)
    (tmp_path / "fleet" / "gone").symlink_to(tmp_path / "not-mounted")
    out = listing.walk(tmp_path / "fleet")
    assert out.files == [tmp_path / "fleet" / "x.csv"]
    assert [(u.path.name, u.rule) for u in out.unlisted] == [("gone", "symlink_broken")]
    assert native.discover(tmp_path / "fleet") == [tmp_path / "fleet" / "x.csv"]
