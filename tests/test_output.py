"""The one writer behind every output file: manifests and hashes, refusals, links, folders."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from modelgen.emit import EmissionError, Target, _is_generated, emit
from modelgen.output import (
    FILES_MANIFEST,
    OutputError,
    OutputFolder,
    check_file,
    is_manifest,
    sha256,
    write_file,
    write_files,
)
from modelgen.sim.report import write_csv, write_outputs, write_report
from modelgen.sim.simulate import SimulationResult


@pytest.fixture(scope="module")
def law(adam_pipeline):
    return adam_pipeline.law


def _manifest(folder: Path) -> dict:
    return json.loads((folder / FILES_MANIFEST).read_text(encoding="utf-8"))


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# ---- the writer -----------------------------------------------------------------------------


def test_writes_files_and_records_their_hashes(tmp_path):
    out = tmp_path / "new" / "folder"
    paths = write_files(out, {"a.txt": "alpha\n", "b.bin": b"\x00\x01"})
    assert paths == [out / "a.txt", out / "b.bin"]
    assert (out / "a.txt").read_text() == "alpha\n"
    assert (out / "b.bin").read_bytes() == b"\x00\x01"
    manifest = _manifest(out)
    assert is_manifest(manifest)
    assert manifest["files"] == {"a.txt": sha256(b"alpha\n"), "b.bin": sha256(b"\x00\x01")}
    assert _leftovers(out) == []
    assert (out / "a.txt").stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_its_own_file_is_overwritten_silently_and_records_accumulate(tmp_path):
    write_files(tmp_path, {"a.txt": "one"})
    write_files(tmp_path, {"b.txt": "two"})
    write_files(tmp_path, {"a.txt": "three"})
    assert (tmp_path / "a.txt").read_text() == "three"
    assert _manifest(tmp_path)["files"] == {"a.txt": sha256(b"three"), "b.txt": sha256(b"two")}


def test_a_file_that_holds_its_content_is_left_untouched(tmp_path):
    """Writing the same content again keeps the file (its inode and time: what was built from
    it stays valid); other content replaces it."""
    write_files(tmp_path, {"a.py": "x = 1\n"})
    before = os.stat(tmp_path / "a.py")
    os.utime(tmp_path / "a.py", ns=(before.st_atime_ns, before.st_mtime_ns - 10**9))
    old = os.stat(tmp_path / "a.py")
    write_files(tmp_path, {"a.py": "x = 1\n"})
    same = os.stat(tmp_path / "a.py")
    assert (same.st_ino, same.st_mtime_ns) == (old.st_ino, old.st_mtime_ns)
    write_files(tmp_path, {"a.py": "x = 2\n"})
    assert (tmp_path / "a.py").read_text() == "x = 2\n"
    assert os.stat(tmp_path / "a.py").st_mtime_ns != old.st_mtime_ns
    assert _manifest(tmp_path)["files"] == {"a.py": sha256(b"x = 2\n")}


def test_a_users_file_is_refused_without_force_and_replaced_with_it(tmp_path):
    (tmp_path / "a.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"did not generate.*a\.txt.*--force"):
        write_files(tmp_path, {"a.txt": "theirs", "b.txt": "new"})
    assert (tmp_path / "a.txt").read_text() == "mine"
    assert not (tmp_path / "b.txt").exists(), "nothing is written when one file is refused"
    write_files(tmp_path, {"a.txt": "theirs"}, force=True)
    assert (tmp_path / "a.txt").read_text() == "theirs"
    write_files(tmp_path, {"a.txt": "again"})  # now it is modelgen's


def test_a_file_edited_since_modelgen_wrote_it_is_refused(tmp_path):
    write_files(tmp_path, {"a.txt": "generated"})
    (tmp_path / "a.txt").write_text("generated, then edited by hand")
    with pytest.raises(OutputError, match="changed since"):
        write_files(tmp_path, {"a.txt": "regenerated"})
    assert (tmp_path / "a.txt").read_text() == "generated, then edited by hand"


def test_a_users_file_named_like_the_manifest_is_not_a_manifest(tmp_path):
    (tmp_path / FILES_MANIFEST).write_text('{"files": {"a.txt": "not a hash"}}')
    (tmp_path / "a.txt").write_text("mine")
    with pytest.raises(OutputError, match="did not generate"):
        write_files(tmp_path, {"b.txt": "x"})
    with pytest.raises(OutputError, match="reserved"):
        write_files(tmp_path, {FILES_MANIFEST: "x"}, force=True)


def test_a_dangling_link_is_not_followed(tmp_path):
    outside = tmp_path / "outside" / "planted.txt"
    outside.parent.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").symlink_to(outside)
    with pytest.raises(OutputError, match="symbolic link"):
        write_files(out, {"a.txt": "data"})
    assert not outside.exists()
    write_files(out, {"a.txt": "data"}, force=True)
    assert not outside.exists(), "with force the link itself is replaced"
    assert not (out / "a.txt").is_symlink()
    assert (out / "a.txt").read_text() == "data"


def test_force_replaces_a_link_to_a_dotfile_never_the_dotfile(tmp_path):
    dotfile = tmp_path / ".bashrc"
    dotfile.write_text("export PATH\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").symlink_to(dotfile)
    write_files(out, {"a.txt": "data"}, force=True)
    assert dotfile.read_text() == "export PATH\n"
    assert not (out / "a.txt").is_symlink() and (out / "a.txt").read_text() == "data"


def test_the_folder_must_be_a_folder(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        write_files(afile, {"a.txt": "x"}, force=True)
    with pytest.raises(OutputError, match="afile is a file, not a folder"):
        write_files(afile / "sub", {"a.txt": "x"}, force=True)
    (tmp_path / "d" / "a.txt").mkdir(parents=True)
    with pytest.raises(OutputError, match="a folder is in the way"):
        write_files(tmp_path / "d", {"a.txt": "x"}, force=True)
    assert afile.read_text() == "x"


def test_files_are_replaced_never_rewritten_in_place(tmp_path):
    write_files(tmp_path / "out", {"a.txt": "old"})
    other = tmp_path / "hard-link.txt"
    os.link(tmp_path / "out" / "a.txt", other)
    write_files(tmp_path / "out", {"a.txt": "new"})
    assert (tmp_path / "out" / "a.txt").read_text() == "new"
    assert other.read_text() == "old", "a hard link to the old file is untouched"


def test_a_failed_write_is_one_clear_error_and_leaves_no_temporary_file(tmp_path, monkeypatch):
    def refuse(src, dst):
        raise PermissionError(13, "Permission denied", str(dst))

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OutputError, match=r"a\.txt: cannot write \(Permission denied\)"):
        write_files(tmp_path, {"a.txt": "x"})
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_check_writes_nothing(tmp_path):
    folder = OutputFolder(tmp_path / "out")
    folder.check(["a.txt"])
    assert not (tmp_path / "out").exists()
    with pytest.raises(OutputError, match="not a plain file name"):
        folder.check(["../escape.txt"])


def test_single_file_targets(tmp_path):
    with pytest.raises(OutputError, match=r"must end in \.png"):
        check_file(tmp_path / "plot.txt", suffix=".png", what="plot")
    with pytest.raises(OutputError, match="is a folder"):
        write_file(tmp_path, "x")
    path = write_file(tmp_path / "sub" / "x.tex", "text")
    assert path == tmp_path / "sub" / "x.tex" and path.read_text() == "text"


# ---- emit -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_emit_does_not_follow_a_dangling_link(law, tmp_path):
    outside = tmp_path / "outside.py"
    out = tmp_path / "out"
    out.mkdir()
    (out / "adam_controller.py").symlink_to(outside)
    with pytest.raises(EmissionError, match="symbolic link"):
        emit(law, Target.PYTHON, out)
    assert not outside.exists()
    assert sorted(p.name for p in out.iterdir()) == ["adam_controller.py"]
    emit(law, Target.PYTHON, out, force=True)
    assert not outside.exists()
    assert not (out / "adam_controller.py").is_symlink()


def test_emit_with_force_leaves_a_linked_dotfile_intact(law, tmp_path):
    dotfile = tmp_path / ".profile"
    dotfile.write_text("umask 022\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "Makefile").symlink_to(dotfile)
    emit(law, Target.C, out, force=True)
    assert dotfile.read_text() == "umask 022\n"
    assert "generated by modelgen" in (out / "Makefile").read_text()


def test_emit_refuses_an_edited_file_that_still_carries_the_marker(law, tmp_path):
    emit(law, Target.PYTHON, tmp_path)
    path = tmp_path / "adam_controller.py"
    assert _is_generated(path)
    edited = path.read_text() + "\n# my tuning, keep\n"
    path.write_text(edited)
    assert not _is_generated(path)
    with pytest.raises(EmissionError, match="did not generate.*adam_controller.py"):
        emit(law, Target.PYTHON, tmp_path)
    assert path.read_text() == edited


@pytest.mark.slow
def test_emit_refuses_a_users_manifest(law, tmp_path):
    (tmp_path / "manifest.json").write_text('{"generator": "mine", "files": []}\n')
    with pytest.raises(EmissionError, match="manifest.json"):
        emit(law, Target.PYTHON, tmp_path)
    emit(law, Target.PYTHON, tmp_path, force=True)
    emit(law, Target.PYTHON, tmp_path)
    assert _is_generated(tmp_path / "manifest.json")
    assert not (tmp_path / FILES_MANIFEST).exists(), "emit keeps its own manifest only"


# ---- the report's files ---------------------------------------------------------------------


JOINTS = ("theta1", "theta2", "theta4")
DEFLECTIONS = ("dy3", "dz3", "dy5", "dz5")


def _result() -> SimulationResult:
    """A small synthetic run: a decaying oscillation of the deflections after t = 0."""
    t = np.round(np.arange(-0.5, 3.0 + 1e-9, 0.05), 12)
    n = len(t)
    s = np.where(t >= 0, 1e-3 * np.exp(-np.maximum(t, 0)) * np.sin(20 * np.maximum(t, 0)), 0)
    q = np.zeros((n, 7))
    q[:, 3:] = np.outer(s, [1.0, 0.5, 0.2, 0.1])
    return SimulationResult(
        t=t, q=q, qd=np.zeros((n, 7)), f_n=10 - 5 * np.exp(-np.maximum(t, 0)),
        p=np.zeros((n, 3)), theta_dot_com=np.zeros((n, 3)), p_d=np.zeros((n, 3)),
        f_d=np.full(n, 10.0), coordinates=JOINTS + DEFLECTIONS, joint_names=JOINTS,
        deflection_names=DEFLECTIONS, period=0.05)


@pytest.mark.slow
def test_report_csv_and_plots_refuse_a_users_files(tmp_path):
    runs = {"y": _result()}
    for name in ("y.csv", "report.md"):
        (tmp_path / name).write_text("my notes\n")
    with pytest.raises(OutputError, match="y.csv"):
        write_outputs(runs, tmp_path)
    assert not (tmp_path / "y.png").exists()
    with pytest.raises(OutputError, match="report.md"):
        write_report(tmp_path, decomposition="D", figures="T", plots=[])
    with pytest.raises(OutputError, match="y.csv"):
        write_csv(runs["y"], tmp_path / "y.csv")
    assert (tmp_path / "y.csv").read_text() == "my notes\n"
    assert (tmp_path / "report.md").read_text() == "my notes\n"

    figures, plots, csvs = write_outputs(runs, tmp_path, force=True)
    assert [p.name for p in plots] == ["y.png"] and [p.name for p in csvs] == ["y.csv"]
    assert (tmp_path / "y.csv").read_text().startswith("t [s],f_n [N],x [m],y [m],z [m],")
    assert (tmp_path / "y.png").read_bytes()[:4] == b"\x89PNG"
    write_report(tmp_path, decomposition="D", figures=figures, plots=plots, force=True)
    assert (tmp_path / "report.md").read_text().startswith("# ")
    # modelgen's own files now: rewritten without force
    write_outputs(runs, tmp_path)
    write_report(tmp_path, decomposition="D", figures=figures, plots=plots)
    assert set(_manifest(tmp_path)["files"]) == {"y.csv", "y.png", "report.md"}


# ---- concurrent writers -----------------------------------------------------------------------


def _write_many(folder: str, worker: int, count: int, start: object) -> None:
    """One writer process: ``count`` files of its own into ``folder``, once all have started."""
    start.wait()  # type: ignore[attr-defined]
    for i in range(count):
        write_file(Path(folder) / f"w{worker}-{i}.txt", f"worker {worker} file {i}\n")


def test_concurrent_writers_keep_every_record(tmp_path: Path) -> None:
    """Reproducer: 200 files written into one folder by concurrent processes left 71 records
    in the manifest (each read-merge-write lost the others'), after which modelgen refused its
    own files. The read-merge-write is locked."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    workers, count = 4, 15
    start = ctx.Barrier(workers)
    procs = [ctx.Process(target=_write_many, args=(str(tmp_path), w, count, start))
             for w in range(workers)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0] * workers
    records = _manifest(tmp_path)["files"]
    names = {f"w{w}-{i}.txt" for w in range(workers) for i in range(count)}
    assert set(records) == names
    for name in names:                                   # every file is modelgen's own again
        write_file(tmp_path / name, "rewritten\n")
    assert _leftovers(tmp_path) == [] and not (tmp_path / ".modelgen-files.lock").exists()


def test_a_held_lock_is_waited_for_a_bounded_time(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    import fcntl

    from modelgen import output

    write_file(tmp_path / "a.txt", "one")
    monkeypatch.setattr(output, "LOCK_TIMEOUT", 0.05)
    with open(tmp_path / output.LOCK_FILE, "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        with pytest.raises(OutputError, match=r"\.modelgen-files\.lock: another process has "
                                              r"held the manifest's lock for more than 0\.05 s"):
            write_file(tmp_path / "b.txt", "two")
    write_file(tmp_path / "b.txt", "two")              # released: written and recorded
    assert set(_manifest(tmp_path)["files"]) == {"a.txt", "b.txt"}
    with pytest.raises(OutputError, match="reserved"):
        write_file(tmp_path / output.LOCK_FILE, "mine")
    assert not (tmp_path / output.LOCK_FILE).exists()   # its holder removes it
    (tmp_path / output.LOCK_FILE).symlink_to(tmp_path / "elsewhere")
    with pytest.raises(OutputError, match="cannot open the manifest's lock"):
        write_file(tmp_path / "c.txt", "three")
    assert not (tmp_path / "elsewhere").exists()
