"""The command line off the happy path: `jaxpen predict` under a fit.json, no silent
spin-law defaults, predictions without measured depths, `jaxpen plan`'s required
spin range and --extrapolate, `jaxpen fit`'s intervals and figure formats, `jaxpen
sample`'s outputs and --prior flags, and warnings shown as the command's own."""

import csv
import json

import numpy as np
import pytest
from conftest import SAMPLE

import jaxpen
from jaxpen._cli.main import _FORMATS, main

DROP = ["--d", "0.025", "--rho", "8160", "--rho-g", "2500", "--phi", "0.6", "--h", "0.1"]
MODEL = ["--Kv", "0.39", "--Kz0", "7.2"]


@pytest.fixture(scope="module")
def fit_json(noisy_fit, tmp_path_factory):
    path = tmp_path_factory.mktemp("fit") / "fit.json"
    noisy_fit.to_json(path)
    return path


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


# ---- jaxpen predict --params fit.json, one drop ------------------------------------

def test_predict_one_drop_under_a_fit(capsys, fit_json, noisy_fit):
    rc, out, err = run(capsys, "predict", "--params", fit_json, *DROP, "--omega", "5", "--group", "A")
    assert rc == 0 and err == "", err
    want = noisy_fit.predict({"d": 0.025, "rho": 8160, "rho_g": 2500, "phi": 0.6, "h": 0.1, "omega": 5.0,
                              "group": "A"})
    assert f"depth      delta  = {1e3 * float(want.depth):.4f} mm +- {1e3 * float(want.stderr):.4f} mm" in out
    assert f"({noisy_fit.spin_law} spin law, group 'A')" in out and "spin ratio nu" in out
    assert "warning" not in out and not want.extrapolated


def test_predict_one_drop_outside_the_data_warns(capsys, fit_json):
    rc, out, err = run(capsys, "predict", "--params", fit_json, *DROP[:-1], "5.0", "--group", "A")
    assert rc == 0
    assert "warning: 1 of 1 drops lie outside the fitted data's range in (H~0, nu)" in out
    assert err == "" and out.count("lie outside") == 1  # shown once, not again as a Python warning


@pytest.mark.parametrize("argv, message", [
    ([], "has groups A, B: choose one with --group"),
    (["--group", "Z"], "--group 'Z': "),
    (["--group", "A", "--Kv", "0.4", "--C", "0.1"], "--Kv, --C: --params"),
    (["--group", "A", "--method", "exact"], "--method: --params"),
])
def test_predict_one_drop_under_a_fit_refuses_by_flag(capsys, fit_json, argv, message):
    rc, out, err = run(capsys, "predict", "--params", fit_json, *DROP, *argv)
    assert rc == 2 and out == "" and message in err, err


def test_predict_one_drop_needs_its_flags(capsys, fit_json):
    with pytest.raises(SystemExit):
        main(["predict", "--params", str(fit_json), *DROP[:-2]])
    assert "(missing: --h)" in capsys.readouterr().err


def test_an_implausible_flag_warns_naming_it(capsys, fit_json):
    rc, out, err = run(capsys, "predict", "--params", fit_json, *DROP[:-2], "--h", "20", "--group", "A")
    assert rc == 0
    assert "jaxpen predict: warning: --h 20 (above 10 m; plausible: h from 0 to 10 m); plausible in cm or mm" in err
    assert err.count("warning: --h") == 1 and "<columns>" not in err


# ---- no silent spin-law default -----------------------------------------------------

def test_predict_flags_need_the_spin_laws_parameters_when_spinning(capsys):
    rc, out, err = run(capsys, "predict", *DROP, *MODEL, "--omega", "5")
    assert rc == 2 and "predict needs --C (the linear spin law's slope C)" in err and "omega != 0" in err
    rc, out, err = run(capsys, "predict", *DROP, *MODEL, "--omega", "5", "--spin-law", "saturating", "--C", "0.1")
    assert rc == 2 and "needs --chi-max (the saturating spin law's saturation chi_max)" in err
    rc, out, err = run(capsys, "predict", *DROP, *MODEL, "--chi-max", "0.5")
    assert rc == 2 and "spin law 'linear' takes no --chi-max" in err
    # at omega = 0 the law has no effect: C may be left out, and the depth is that of any C
    rc, out, err = run(capsys, "predict", *DROP, *MODEL, "--spin-law", "rational")
    assert rc == 0, err
    depth = float(jaxpen.penetration_depth(0.025, 8160, 2500, 0.6, 0.1, 0.0, Kv=0.39, Kz0=7.2, C=0.3))
    assert f"{1e3 * depth:.4f} mm" in out


DESIGN = ["design", "--target-depth", "0.05", "--d", "0.025", "--rho", "8160", "--rho-g", "2500", "--phi", "0.6"]


def test_design_needs_the_spin_laws_parameters_when_spinning(capsys):
    rc, out, err = run(capsys, *DESIGN, *MODEL, "--h", "0.1")  # designs a spin
    assert rc == 2 and "design needs --C (the linear spin law's slope C; or --params fit.json)" in err, err
    rc, out, err = run(capsys, *DESIGN, *MODEL, "--omega", "10")
    assert rc == 2 and "needs --C" in err
    rc, out, err = run(capsys, *DESIGN, *MODEL, "--omega", "10", "--spin-law", "saturating", "--C", "0.05")
    assert rc == 2 and "needs --chi-max" in err


@pytest.mark.slow  # a design of its own program; tests/test_design.py::test_cli_design checks the command's design
def test_design_without_spin_needs_no_spin_law_parameters(capsys):
    rc, out, err = run(capsys, *DESIGN, *MODEL)  # omega = 0: the law has no effect
    assert rc == 0, err
    assert "(Kz(nu) = 7.2; linear, C not needed at omega = 0)" in out
    h = 1e-3 * float(out.split("h     = ")[1].split(" mm")[0])
    assert h == pytest.approx(float(jaxpen.design_height(0.05, 0.025, 8160, 2500, 0.6, 0.0, Kv=0.39, Kz0=7.2,
                                                         C=0.0).value), rel=1e-6)


# ---- jaxpen predict CSV ----------------------------------------------------------------

def test_predict_csv_without_depths_has_no_residual(capsys, fit_json, noisy_csv, tmp_path):
    with open(noisy_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    keep = [k for k in rows[0] if k not in ("delta", "sigma")]
    src = tmp_path / "drops.csv"
    with open(src, "w", newline="") as f:
        w = csv.DictWriter(f, keep, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows[:4] + [{**rows[0], "h": "2.5", "note": "far"}])
    rc, out, err = run(capsys, "predict", src, "--params", fit_json)
    assert rc == 0 and err == "", err
    target = tmp_path / "drops_predictions.csv"
    with open(target, newline="") as f:
        got = list(csv.DictReader(f))
    assert list(got[0]) == keep + ["delta_pred", "delta_stderr"] and len(got) == 5  # no residual column
    depth = np.array([float(r["delta_pred"]) for r in got])
    lines = out.splitlines()
    assert lines[0] == f"predicted 5 drops with {fit_json} (linear spin law); wrote {target}"
    assert lines[1].startswith(f"  delta_pred {1e3 * depth.min():.4g} to {1e3 * depth.max():.4g} mm, delta_stderr ")
    assert lines[1].endswith("; no delta column, so no residual column")
    assert lines[2].startswith("warning: 1 of 5 drops lie outside the fitted data's range")
    assert lines[3] == f"  extrapolated: {src}, line 6"


def test_predict_csv_with_depths_summarises_the_residuals(capsys, fit_json, noisy_csv, tmp_path):
    rc, out, err = run(capsys, "predict", noisy_csv, "--params", fit_json, "--out", tmp_path / "p.csv")
    assert rc == 0 and "residual delta - delta_pred: RMS" in out and "warning" not in out
    with open(tmp_path / "p.csv", newline="") as f:
        assert "residual" in next(csv.reader(f))


def test_predict_csv_refuses_one_drop_flags(capsys, fit_json, noisy_csv):
    rc, out, err = run(capsys, "predict", noisy_csv, "--params", fit_json, "--d", "0.02", "--omega", "3")
    assert rc == 2 and "--d, --omega: predict" in err and "leave these out" in err


def test_unit_warnings_are_the_commands_own(capsys, fit_json, noisy_csv, tmp_path):
    text = noisy_csv.read_text().splitlines()
    i = text[0].split(",").index("h")
    rows = [r.split(",") for r in text[1:]]
    for r in rows:
        r[i] = repr(float(r[i]) * 100)  # h in cm
    src = tmp_path / "cm.csv"
    src.write_text("\n".join([text[0]] + [",".join(r) for r in rows]) + "\n")
    rc, out, err = run(capsys, "predict", src, "--params", fit_json)
    assert rc == 0
    (line,) = [ln for ln in err.splitlines() if "column 'h'" in ln]
    assert line.startswith(f"jaxpen predict: warning: {src}, line ") and "plausible in cm or mm: give h in m" in line


# ---- jaxpen plan ---------------------------------------------------------------------

class _Plan:
    def save(self, out, figure=True):
        return []

    def __str__(self):
        return "a plan"


PLAN = ["plan", "--n", "3", "--values", "Kv=0.39,Kz0=7.2,C=0.08", "--noise", "0.02", "--sphere", "0.02,14920",
        "--bed", "2500,0.6", "--h-range", "0.01,0.4"]


def test_plan_needs_the_spin_range_and_passes_extrapolate(capsys, monkeypatch):
    with pytest.raises(SystemExit):
        main(PLAN)
    assert "--omega-range" in capsys.readouterr().err
    seen = []
    monkeypatch.setattr(jaxpen, "plan", lambda *a, **kw: seen.append((a[2], kw)) or _Plan())
    assert main(PLAN + ["--omega-range", "0,0"]) == 0
    assert main(PLAN + ["--omega-range", "0,20", "--extrapolate"]) == 0
    assert [(limits.omega, kw["extrapolate"]) for limits, kw in seen] == [((0.0, 0.0), False), ((0.0, 20.0), True)]


# ---- jaxpen fit and compare ----------------------------------------------------------

def test_fit_writes_the_profile_intervals(capsys, noisy_csv, tmp_path):
    out = tmp_path / "out"
    rc, text, err = run(capsys, "fit", noisy_csv, "--out", out, "--no-figures")
    assert rc == 0
    fit = json.loads((out / "fit.json").read_text())
    free = [n for n, v in zip(fit["parameters"], fit["vary"]) if v]
    assert [i["parameter"] for i in fit["intervals"]] == free and {i["level"] for i in fit["intervals"]} == {0.95}
    for i in fit["intervals"]:  # around the value, a little wider than value +- 1.96 stderr at most
        value = fit["values"][fit["parameters"].index(i["parameter"])]
        assert i["low"] < value < i["high"] and i["method"] == "chi2" and i["threshold"] > 0
    report = (out / "report.txt").read_text()
    assert "Profile-likelihood intervals" in report and "Profile-likelihood intervals" in text
    assert "profile intervals" in report.split("Time: ")[1]


def test_fit_without_intervals_and_in_two_formats(capsys, noisy_csv, tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr(jaxpen.FitResult, "save_figures",
                        lambda self, out, baseline=None, formats=("png",): seen.append(formats) or [])
    out = tmp_path / "out"
    rc, text, err = run(capsys, "fit", noisy_csv, "--out", out, "--no-intervals", "--format", "png, PDF,png")
    assert rc == 0 and seen == [("png", "pdf")]
    assert json.loads((out / "fit.json").read_text())["intervals"] == []
    assert "Profile-likelihood" not in text and "profile intervals" not in text
    # the report (its timing line naming only the stages that ran) prints before the figures are drawn
    time_line = text.split("Time: ")[1].splitlines()[0]
    assert time_line.startswith("reading the data ") and "joint fit" in time_line
    assert "bootstrap" not in time_line and "figures" not in time_line
    assert text.index("Time: ") < text.index("figures: ")


class _Comparison:
    def __str__(self):
        return "a comparison"

    def to_json(self, path):
        path.write_text("{}")

    def figure(self):
        return "figure"


def test_compare_writes_its_figure_in_each_format(capsys, monkeypatch, tmp_path):
    import jaxpen._files.style

    saved = []
    monkeypatch.setattr(jaxpen, "compare", lambda *a, **kw: _Comparison())
    monkeypatch.setattr(jaxpen._files.style, "save", lambda figs, out, formats=("png",): saved.append(formats) or [])
    assert main(["compare", "--out", str(tmp_path), "--format", "svg,pdf"]) == 0
    assert saved == [("svg", "pdf")]


def test_a_bad_format_is_refused_before_fitting(capsys, monkeypatch):
    monkeypatch.setattr(jaxpen, "fit", lambda *a, **kw: pytest.fail("fitted"))
    rc, out, err = run(capsys, "fit", "--format", "png,jpg", "--no-figures")
    assert rc == 2 and "--format expects a comma list of png, pdf, svg (e.g. png,pdf), got 'png,jpg'" in err


def test_the_formats_are_those_figures_save_in():
    from jaxpen._files.style import FORMATS

    assert _FORMATS == FORMATS


# ---- jaxpen sample -------------------------------------------------------------------

@pytest.mark.slow  # a full posterior
def test_sample_writes_the_posterior_of_the_fit(capsys, noisy_csv, noisy_posterior, tmp_path):
    out = tmp_path / "post"
    counts = [x for k, v in SAMPLE.items() for x in (f"--{k}", v)]  # noisy_posterior's: its compiled sampler
    rc, text, err = run(capsys, "sample", noisy_csv, "--out", out, *counts, "--seed", "0")
    assert rc == 0, err
    for name in ("fit.json", "posterior.txt", "posterior.json", "posterior_corner.png", "posterior_trace.png"):
        assert (out / name).is_file(), name
    post = jaxpen.Posterior.from_json(out / "posterior.json")
    want = noisy_posterior
    assert post.names == want.names and (post.chains, post.draws, post.info["warmup"]) == (4, 500, 500)
    # the fit of `jaxpen fit`, the same as noisy_fit's from far starting values but for the last digits
    np.testing.assert_allclose(jaxpen.FitResult.from_json(out / "fit.json").values, want.fit.values, rtol=1e-7)
    # a start that differs in those digits gives chains of other draws: the same posterior within its
    # Monte Carlo error (some 0.05 sd apart in medians)
    for name in want.names:
        assert abs(post.median(name) - want.median(name)) < 0.25 * np.std(want.samples[name]), name
    summary = (out / "posterior.txt").read_text()
    assert summary.startswith("jaxpen posterior of ") and summary.rstrip("\n") in text
    assert f"wrote {out / 'fit.json'}, {out / 'posterior.txt'}, {out / 'posterior.json'}, posterior_corner.png" in text


@pytest.mark.parametrize("prior, message", [
    ("chi_max=uniform", "--prior expects NAME=KIND:A,B"),
    ("chi_max:uniform:0.2,1", "--prior expects NAME=KIND:A,B"),
    ("C=gauss:0,1", "--prior expects NAME=KIND:A,B"),
    ("C=normal:0,1:log", "--prior expects NAME=KIND:A,B"),
    ("C=normal:zero,1", "--prior 'C=normal:zero,1': A and B must be numbers"),
    ("C=uniform:1,0.2", "--prior 'C=uniform:1,0.2': uniform(1, 0.2): needs a < b"),
])
def test_a_malformed_prior_is_refused_before_fitting(capsys, monkeypatch, prior, message):
    monkeypatch.setattr(jaxpen, "fit", lambda *a, **kw: pytest.fail("fitted"))
    rc, out, err = run(capsys, "sample", "--prior", "noise=loguniform:1e-3,10", "--prior", prior)
    assert rc == 2 and out == "" and err.startswith(f"jaxpen sample: error: {message}"), err
    if "expects" in message:
        assert "e.g. 'chi_max=uniform:0.2,1'" in err and "':internal'" in err


def test_sample_refuses_an_unknown_prior_and_a_missing_blackjax(capsys, monkeypatch, noisy_fit, tmp_path):
    import jaxpen._cli.main
    import jaxpen._inference.sample

    monkeypatch.setattr(jaxpen._cli.main, "_joint_fit", lambda a, ds, fixed: noisy_fit)
    monkeypatch.setattr(jaxpen.JointFit, "sample", lambda *a, **kw: pytest.fail("sampled"))
    rc, out, err = run(capsys, "sample", "--prior", "Kq[A]=normal:1,2:internal", "--out", tmp_path / "p")
    assert rc == 2 and "jaxpen sample: error: priors: unknown or unfitted parameter 'Kq[A]'" in err
    assert "'Kv[A]'" in err and not (tmp_path / "p").exists()  # nothing written

    def missing():
        raise ImportError("a posterior needs blackjax (the bayes extra): pip install 'jaxpen[bayes]'")

    monkeypatch.setattr(jaxpen._inference.sample, "blackjax", missing)
    monkeypatch.setattr(jaxpen, "fit", lambda *a, **kw: pytest.fail("fitted"))
    rc, out, err = run(capsys, "sample")
    assert rc == 2 and out == ""
    assert err == "jaxpen sample: error: a posterior needs blackjax (the bayes extra): pip install 'jaxpen[bayes]'\n"


@pytest.mark.slow  # a new interpreter
def test_python_dash_m_jaxpen_is_the_command(tmp_path):
    import subprocess
    import sys

    got = subprocess.run([sys.executable, "-m", "jaxpen", "predict", "--d", "0.02", "--rho", "7800", "--rho-g", "2500",
                          "--phi", "0.6", "--h", "0.1", "--omega", "0", "--Kv", "0.39", "--Kz0", "7.2"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert got.returncode == 0, got.stderr[-2000:]
    depth = float(jaxpen.penetration_depth(0.02, 7800.0, 2500.0, 0.6, 0.1, 0.0, Kv=0.39, Kz0=7.2, C=0.0))
    assert f"delta  = {depth * 1e3:.4f} mm" in got.stdout, (got.stdout, depth)
