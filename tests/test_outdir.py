"""Output folders stay whole: a run that fails or is interrupted leaves the last
complete run's files, concurrent runs into one folder are refused, leftovers of
killed runs are cleaned, --out is checked before any work, and a reader of a file
the manifest does not vouch for is warned."""

import json
import shutil
import threading
import warnings

import pytest

import jaxpen
from jaxpen._cli.main import main
from jaxpen._files.outdir import MANIFEST, _sha256, output_folder, read_manifest


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def snapshot(folder):
    """{name: sha256} of the files of a folder, hidden ones included."""
    return {p.name: _sha256(p) for p in folder.iterdir() if p.is_file()}


def assert_whole(folder):
    """The folder's manifest is complete and lists exactly its visible files, with their checksums."""
    m = read_manifest(folder)
    assert m is not None and m["complete"]
    visible = {p.name: _sha256(p) for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")}
    assert {**m["files"], MANIFEST: visible[MANIFEST]} == visible
    assert not [p for p in folder.iterdir() if p.name.startswith(".run-") or p.name.endswith(".part")]
    return m


FAST = ("--no-figures", "--no-intervals")


@pytest.fixture(scope="module")
def saturating_run(noisy_csv, tmp_path_factory):
    """A complete `jaxpen fit --spin-law saturating` into a folder."""
    out = tmp_path_factory.mktemp("runs") / "O"
    assert main(["fit", str(noisy_csv), "--spin-law", "saturating", "--out", str(out), *FAST]) == 0
    return out


def test_an_interrupted_fit_leaves_the_last_complete_run(capsys, monkeypatch, noisy_csv, saturating_run):
    out = saturating_run
    m0 = assert_whole(out)
    assert json.loads((out / "fit.json").read_text())["spin_law"] == "saturating"
    (out / ".predictions.csv.x1y2.part").write_text("left by a killed run")
    before = {k: v for k, v in snapshot(out).items() if not k.endswith(".part")}
    written = jaxpen.FitResult.to_json

    def killed(self, path, **sections):  # the new run's fit.json is written, then the run is killed
        written(self, path, **sections)
        raise KeyboardInterrupt

    monkeypatch.setattr(jaxpen.FitResult, "to_json", killed)
    rc, _, err = run(capsys, "fit", noisy_csv, "--spin-law", "rational", "--out", out, *FAST)
    assert rc == 130 and "as the last complete run left it" in err
    after = snapshot(out)
    assert {k: v for k, v in after.items() if k != ".jaxpen.lock"} == {k: v for k, v in before.items()
                                                                       if k != ".jaxpen.lock"}
    assert assert_whole(out)["run"] == m0["run"]
    assert json.loads((out / "fit.json").read_text())["spin_law"] == "saturating"


def test_a_second_run_into_a_held_folder_is_refused_before_any_work(capsys, monkeypatch, tmp_path, noisy_csv):
    monkeypatch.setattr(jaxpen, "fit", lambda *a, **kw: pytest.fail("fitted"))
    monkeypatch.setattr(jaxpen, "compare", lambda *a, **kw: pytest.fail("compared"))
    held, release = threading.Event(), threading.Event()

    def other_run():
        with output_folder(tmp_path / "O", "jaxpen fit (another process)"):
            held.set()
            release.wait(60)

    t = threading.Thread(target=other_run)
    t.start()
    try:
        assert held.wait(60)
        for cmd in ("fit", "compare"):
            rc, _, err = run(capsys, cmd, noisy_csv, "--out", tmp_path / "O")
            assert rc == 2 and "another jaxpen run is writing into this folder" in err, err
    finally:
        release.set()
        t.join()


def test_out_naming_a_file_is_refused_before_any_work(capsys, monkeypatch, tmp_path, noisy_csv):
    monkeypatch.setattr(jaxpen, "fit", lambda *a, **kw: pytest.fail("fitted"))
    (tmp_path / "f").write_text("x")
    rc, _, err = run(capsys, "fit", noisy_csv, "--out", tmp_path / "f")
    assert rc == 2 and "exists and is not a folder" in err


class _Comparison:
    def __init__(self, text, fail=False):
        self.text, self.fail = text, fail

    def __str__(self):
        return self.text

    def to_json(self, path):
        path.write_text(json.dumps({"text": self.text}))

    def figure(self):
        if self.fail:
            raise KeyboardInterrupt
        return None


def test_compare_publishes_whole_or_not_at_all(capsys, monkeypatch, tmp_path):
    import jaxpen._files.style

    out = tmp_path / "O"
    monkeypatch.setattr(jaxpen._files.style, "save", lambda figs, folder, formats=("png",): [
        (folder / "compare_laws.png").write_bytes(b"png") and str(folder / "compare_laws.png")])
    monkeypatch.setattr(jaxpen, "compare", lambda *a, **kw: _Comparison("first"))
    assert run(capsys, "compare", "--out", out)[0] == 0
    m = assert_whole(out)
    assert sorted(m["files"]) == ["compare.json", "compare.txt", "compare_laws.png"]
    monkeypatch.setattr(jaxpen, "compare", lambda *a, **kw: _Comparison("second", fail=True))
    assert run(capsys, "compare", "--out", out)[0] == 130
    assert assert_whole(out)["run"] == m["run"] and (out / "compare.txt").read_text() == "first\n"
    # a run without figures removes the previous run's figure: nothing of the first run is left
    monkeypatch.setattr(jaxpen, "compare", lambda *a, **kw: _Comparison("third"))
    assert run(capsys, "compare", "--out", out, "--no-figures")[0] == 0
    assert sorted(assert_whole(out)["files"]) == ["compare.json", "compare.txt"]


def test_a_fit_json_changed_after_its_run_is_read_with_a_warning(saturating_run, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(saturating_run, folder)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        jaxpen.FitResult.from_json(folder / "fit.json")
    assert not [w for w in seen if "manifest" in str(w.message) or "run" in str(w.message)]
    d = json.loads((folder / "fit.json").read_text())
    (folder / "fit.json").write_text(json.dumps(d, indent=2))  # the same content, other bytes
    with pytest.warns(UserWarning, match="changed since the run that wrote it"):
        jaxpen.FitResult.from_json(folder / "fit.json")
