"""The cost-function studies (Figs. 2, 4 and the Appendix)."""

import re

import numpy as np
import pytest
from mivs.cli import main
from mivs.figures import CONDITIONS, cost_profiles, derivative_profiles


def test_fig2_every_mi_peaks_at_the_desired_pose():
    t = np.linspace(-0.04, 0.04, 9)
    prof = cost_profiles(t=t)
    for condition in CONDITIONS:
        p = prof[condition]
        for name in ("MI_64", "MI_8", "MI_final"):
            assert p["t"][np.argmax(p[name])] == 0.0, (condition, name)
    nominal = prof["nominal"]
    assert nominal["t"][np.argmin(nominal["SSD"])] == 0.0


def test_fig2_names_a_bad_seed():
    with pytest.raises(ValueError, match="seed: expected an integer >= 0, got 1.5"):
        cost_profiles(seed=1.5)


def test_fig4_the_gradient_ascent_domain_is_wider_than_the_concave_one():
    d = derivative_profiles(t=np.linspace(-0.06, 0.06, 25))
    i0 = int(np.argmin(np.abs(d["t"])))
    assert d["concave"][i0] and d["ascent"].sum() > 2 * d["concave"].sum()
    # Appendix: at the optimum the full Hessian is negative and the eq. (22) one positive
    assert d["hessian"][i0] < 0 < d["hessian_eq22"][i0]


def test_figures_cli_writes_the_figures(tmp_path):
    assert main(["figures", "--out", str(tmp_path)]) == 0
    for name in ("fig2_costs.png", "fig4_derivatives.png", "appendix_hessian.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_figures_from_earlier_outputs(tmp_path):
    servo, compare, sweep = tmp_path / "servo", tmp_path / "compare", tmp_path / "sweep"
    assert main(["servo", "--renderer", "planar", "--max-iter", "10", "--out", str(servo)]) == 0
    assert main(["compare", "--renderer", "planar", "--max-iter", "5", "--out", str(compare)]) == 0
    assert main(["sweep", "--grid", "2", "--rz", "0", "--max-iter", "5", "--workers", "1", "--out", str(sweep)]) == 0
    out = tmp_path / "figs"
    assert main(["figures", "--from", str(servo), str(compare), str(sweep), "--out", str(out)]) == 0
    for name in ("fig5_servo.png", "fig11_compare.png", "fig9_sweep_rz0.png", "fig2_costs.png"):
        assert (out / name).stat().st_size > 0, name
    assert main(["figures", "--from", str(tmp_path / "nothing"), "--out", str(out)]) == 2


@pytest.mark.parametrize(("name", "text", "match"), [
    ("result.json", "{bad", r"result.json is not valid JSON"),
    ("summary.json", '{"mi": 1}', r"summary.json is not an output of mivs \(TypeError"),
    ("results.jsonl", '{"id": "a"}\n', r"results.jsonl is not an output of mivs \(KeyError"),
])
def test_figures_from_a_file_mivs_did_not_write_name_it(tmp_path, capsys, name, text, match):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / name).write_text(text)
    assert main(["figures", "--from", str(tmp_path / "run"), "--out", str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err


@pytest.mark.parametrize(("results", "rz0", "match"), [
    ([], None, "results: no sweep records to plot"), ([{"id": "x"}], None, "results: record 0 is not a sweep record"),
    ([{"rz0": 0.0, "grid": [0, 0, 0]}], 10.0, r"rz0: no records at 10.0 deg \(they have \[0.0\]\)"),
    ([{"rz0": 0.0}], None, "results: every record needs its 'grid' position")])
def test_fig9_names_records_it_cannot_plot(tmp_path, results, rz0, match):
    from mivs.plots import plot_convergence_domain

    with pytest.raises(ValueError, match=match):
        plot_convergence_domain(results, tmp_path / "fig9.png", rz0=rz0)
    assert not (tmp_path / "fig9.png").exists()
