"""Emitted files kept in the cache folder (modelgen.emit.reuse): a second emission of the same
law writes the same bytes without rendering, and a record somebody else wrote, or one for
another law, is never used."""

from __future__ import annotations

import dataclasses
import json

import pytest

from modelgen import cache
from modelgen.emit import Target, emit
from modelgen.emit import reuse as reuse_mod


def _texts(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _records(cache):
    return sorted((cache / "emitted").glob("*.json"))


def _no_render(monkeypatch):
    """Make any rendering fail, so that a test sees whether the files came from the cache."""
    import modelgen.emit as emit_pkg

    def refuse(*_args, **_kwargs):
        raise AssertionError("rendered although the record should have been used")

    monkeypatch.setattr(emit_pkg, "_law_files", refuse)


@pytest.mark.parametrize("target", [Target.PYTHON, Target.C])
def test_a_second_emission_reuses_the_files_byte_for_byte(adam_pipeline, fresh, tmp_path,
                                                          monkeypatch, target):
    law = adam_pipeline.law
    first = tmp_path / "first"
    emit(law, target, first, reuse=True)  # rendered and kept
    assert len(_records(fresh)) == 1
    _no_render(monkeypatch)
    second = tmp_path / "second"
    emit(law, target, second, reuse=True)
    assert _texts(second) == _texts(first)
    with pytest.raises(AssertionError, match="rendered"):  # without reuse: rendered
        emit(law, target, tmp_path / "third")


def test_a_changed_law_is_emitted_afresh(adam_pipeline, fresh, tmp_path):
    law = adam_pipeline.law
    emit(law, Target.PYTHON, tmp_path / "a", reuse=True)
    gains = dataclasses.replace(law.gains, K_fp=law.gains.K_fp * 1.5)
    other = dataclasses.replace(law, gains=gains)
    assert reuse_mod.emission_key(other, "python", "double", False) != \
        reuse_mod.emission_key(law, "python", "double", False)
    emit(other, Target.PYTHON, tmp_path / "b", reuse=True)
    assert len(_records(fresh)) == 2


def test_a_forged_record_is_refused_and_the_files_emitted_afresh(adam_pipeline, fresh,
                                                                 tmp_path, caplog):
    law = adam_pipeline.law
    emit(law, Target.PYTHON, tmp_path / "a", reuse=True)
    (record,) = _records(fresh)
    text = record.read_text()
    # somebody with write access to the cache puts code of theirs into the record
    payload = json.loads(text)
    payload["files"] = [[name, body + "\nimport os  # planted\n"] for name, body in
                        payload["files"]]
    record.write_text(json.dumps(payload, separators=(",", ":")))  # the old MAC kept
    emit(law, Target.PYTHON, tmp_path / "b", reuse=True)
    assert "planted" not in "".join(p.read_text() for p in (tmp_path / "b").iterdir())
    assert _texts(tmp_path / "b") == _texts(tmp_path / "a")
    assert "does not verify" in caplog.text
    # the record was written again, sealed: the next emission uses it
    assert "planted" not in record.read_text()


def test_the_key_follows_the_package_and_the_precision(adam_pipeline):
    law = adam_pipeline.law
    keys = {reuse_mod.emission_key(law, t, p, False)
            for t, p in [("c", "double"), ("c", "single"), ("python", "double")]}
    assert len(keys) == 3
    assert len(cache.package_fingerprint()) == 64


def test_a_sealed_record_naming_a_path_outside_the_folder_is_not_used(adam_pipeline, fresh,
                                                                       tmp_path):
    """Even under a valid MAC, a record whose file name leaves the output folder (or is
    hidden) is refused: the files are emitted afresh and nothing lands outside."""
    from modelgen.cache import cache_secret, seal

    law = adam_pipeline.law
    emit(law, Target.PYTHON, tmp_path / "a", reuse=True)
    (record,) = _records(fresh)
    key = reuse_mod.emission_key(law, "python", "double", False)
    for name in ("../escaped.py", ".hidden.py", "sub/x.py"):
        payload = json.dumps({"format": reuse_mod.RECORD_FORMAT, "key": key,
                              "files": [[name, "print('planted')\n"]]},
                             separators=(",", ":")).encode()
        record.write_bytes(seal(record, reuse_mod.RECORD_KIND, payload, cache_secret()))
        out = tmp_path / "out"
        emit(law, Target.PYTHON, out, reuse=True, force=True)
        assert not (tmp_path / "escaped.py").exists()
        assert _texts(out) == _texts(tmp_path / "a")
