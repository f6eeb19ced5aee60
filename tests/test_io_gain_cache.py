"""Tests of ismo.io.gain_cache: the default gains' on-disk cache."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import ismo.io.gain_cache as gc
from ismo import ISMOGains, Robot
from ismo.design.defaults import default_design, run_default_design
from ismo.io.config import load_gains, load_report


@pytest.fixture
def arm(paper_arm: Robot) -> Robot:
    """A robot that is not the paper arm and designs fast: the arm with a 0.2 kg load."""
    return paper_arm.with_payload("link3", 0.2)


@pytest.fixture
def designs(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> list[str]:
    """Count the designs run; the cache dir is tmp_path/cache."""
    monkeypatch.setenv(gc.CACHE_ENV, str(tmp_path / "cache"))
    calls: list[str] = []

    def counted(robot, design, bounds=None):  # type: ignore[no-untyped-def]
        calls.append(design.key)
        return run_default_design(robot, design, bounds)

    monkeypatch.setattr(gc, "run_default_design", counted)
    return calls


def test_cache_dir_follows_the_environment_and_the_platform(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv(gc.CACHE_ENV, str(tmp_path / "mine"))
    assert gc.cache_dir() == tmp_path / "mine"
    monkeypatch.delenv(gc.CACHE_ENV)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert gc.cache_dir() == tmp_path / "xdg" / "ismo"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/dir")  # invalid per the XDG spec
    assert gc.cache_dir() == tmp_path / ".cache" / "ismo"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert gc.cache_dir() == tmp_path / ".cache" / "ismo"
    monkeypatch.setattr(sys, "platform", "darwin")
    assert gc.cache_dir() == tmp_path / "Library" / "Caches" / "ismo"
    monkeypatch.setattr(sys, "platform", "win32")
    monkeypatch.setenv("LOCALAPPDATA", str(tmp_path / "local"))
    assert gc.cache_dir() == tmp_path / "local" / "ismo" / "Cache"


def test_cache_hit_returns_the_same_gains_without_designing(
    arm: Robot, designs: list[str], tmp_path: Path
) -> None:
    first = gc.default_gains(arm, 1e-3)
    assert len(designs) == 1 and not first.cached and first.note is None
    assert first.path is not None and first.path.parent == tmp_path / "cache"
    assert first.path.name == f"gains-paper_arm-{first.design.key[:16]}.toml"
    assert load_report(first.path).gains == first.gains == load_gains(first.path)
    assert first.design.frames == ("payload",)
    # No temporary: the gains and the robot's bounds (shared by its designs) only.
    others = [p for p in first.path.parent.iterdir() if p != first.path]
    assert [p.name.split("-")[0] for p in others] == ["bounds"]
    second = gc.default_gains(arm, 1e-3)
    assert len(designs) == 1 and second.cached and second.path == first.path
    assert second.gains == first.gains
    assert second.describe().endswith(f"cached in {first.path})")
    assert "designed in" in first.describe() and f"cached in {first.path}" in first.describe()
    assert first.describe().startswith(
        f"designed for {arm.source} (20 N contact force at 'payload', dt = 1 ms; "
    )
    # The cached gains are those of the design itself.
    assert first.gains == run_default_design(arm, default_design(arm, 1e-3)).gains


def test_key_changes_with_dt_and_with_an_edit_of_the_robot(arm: Robot, designs: list[str]) -> None:
    a = gc.default_gains(arm, 1e-3)
    b = gc.default_gains(arm, 2e-3)
    heavier = arm.with_payload("link2", 0.1)
    c = gc.default_gains(heavier, 1e-3)
    assert len(designs) == 3 and len({a.path, b.path, c.path}) == 3
    assert not (b.cached or c.cached)
    assert b.gains != a.gains and c.gains != a.gains
    assert "dt = 2 ms" in b.describe()
    # Each is now a hit.
    assert all(gc.default_gains(r, dt).cached for r, dt in ((arm, 2e-3), (heavier, 1e-3)))
    assert len(designs) == 3


@pytest.mark.parametrize(
    "content",
    [b"", b"not = [toml", b'format = "ismo"\nversion = 1\n', b"\xff\xfe garbage", None],
    ids=["empty", "bad-toml", "no-gains", "not-utf8", "a-folder"],
)
def test_corrupt_cache_entry_is_ignored_and_rewritten(
    arm: Robot, designs: list[str], content: bytes | None
) -> None:
    good = gc.default_gains(arm, 1e-3)
    assert good.path is not None
    if content is None:
        good.path.unlink()
        good.path.mkdir()  # a folder where the file should be: cannot be read or replaced
    else:
        good.path.write_bytes(content)
    again = gc.default_gains(arm, 1e-3)
    assert len(designs) == 2 and not again.cached and again.gains == good.gains
    if content is None:
        assert again.path is None and again.note is not None and "not cached" in again.note
        assert "not cached" in again.describe()
    else:
        assert again.path == good.path and load_gains(good.path) == good.gains
        assert gc.default_gains(arm, 1e-3).cached and len(designs) == 2


def test_unwritable_cache_dir_still_gives_the_gains(
    arm: Robot, designs: list[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    monkeypatch.setenv(gc.CACHE_ENV, str(blocker / "cache"))
    res = gc.default_gains(arm, 1e-3)
    assert res.path is None and res.note is not None and str(blocker) in res.note
    assert res.gains == gc.default_gains(arm, 1e-3, cache=False).gains
    assert len(designs) == 2


def test_interrupted_write_leaves_no_entry(
    arm: Robot, designs: list[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    def interrupted(report, path):  # type: ignore[no-untyped-def]
        Path(path).write_text('format = "ismo"\n')  # a partial file, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(gc, "save_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        gc.default_gains(arm, 1e-3)
    # No gains entry (the bounds, written whole before the design, may stay).
    assert not list((tmp_path / "cache").glob("gains-*"))
    assert not [p for p in (tmp_path / "cache").iterdir() if not p.name.startswith("bounds-")]


def test_cache_false_designs_and_writes_nothing(
    arm: Robot, designs: list[str], tmp_path: Path
) -> None:
    res = gc.default_gains(arm, 1e-3, cache=False)
    assert len(designs) == 1 and res.path is None and not res.cached
    assert not (tmp_path / "cache").exists()


def test_paper_arm_is_table_v_designs_nothing_and_writes_nothing(
    paper_arm: Robot, designs: list[str], tmp_path: Path
) -> None:
    seen: list[object] = []
    res = gc.default_gains(paper_arm, 1e-3, on_design=seen.append)
    assert res.gains == ISMOGains.paper() and res.design.table_v and res.path is None
    assert res.describe() == "Table V of the paper (designed for this arm)"
    assert designs == [] and seen == [] and not (tmp_path / "cache").exists()


def test_on_design_is_called_before_a_design_only(arm: Robot, designs: list[str]) -> None:
    seen: list[object] = []
    gc.default_gains(arm, 1e-3, on_design=seen.append)
    gc.default_gains(arm, 1e-3, on_design=seen.append)
    assert seen == [default_design(arm, 1e-3)]


def test_a_directory_argument_overrides_the_environment(
    arm: Robot, designs: list[str], tmp_path: Path
) -> None:
    res = gc.default_gains(arm, 1e-3, directory=tmp_path / "here")
    assert res.path is not None and res.path.parent == tmp_path / "here"


def test_designs_of_one_robot_share_its_cached_bounds(
    arm: Robot, designs: list[str], tmp_path
) -> None:
    import ismo.design.bounds as db

    computed: list[int] = []
    real = db.compute_bounds

    def counting(*a, **k):  # type: ignore[no-untyped-def]
        computed.append(1)
        return real(*a, **k)

    import pytest as _pytest

    with _pytest.MonkeyPatch.context() as mp:
        mp.setattr(db, "compute_bounds", counting)
        a = gc.default_gains(arm, 1e-3)
        b = gc.default_gains(arm, 2e-3)  # another design (dt), the same bounds
    assert len(designs) == 2 and a.gains != b.gains
    assert len(computed) == 1
    (entry,) = (tmp_path / "cache").glob("bounds-*.toml")
    from ismo.design.bounds import compute_bounds
    from ismo.io.config import load_bounds

    assert load_bounds(entry) == compute_bounds(arm, samples=a.design.samples, seed=a.design.seed)
