"""``mcqcl check``'s machine-readable verdicts (JUnit XML, JSON), its summary line and
1-based numbering, and ``mcqcl run --check``'s exit code, on one tiny study whose second
expectation fails."""
import json
import xml.etree.ElementTree as ET

import pandas as pd
import pytest
import yaml

from mcqcl import cli

TINY = {
    "name": "tiny", "seed": 5, "trials": 8, "n": {"powers_of_two": [4, 9]}, "dims": [2],
    "samplers": ["random", {"name": "sobol", "randomize": "owen"}],
    "integrands": [{"name": "genz_gaussian", "a": 2.0}],
    "expect": [{"sampler": "sobol", "slope_below": -0.8},
               {"sampler": "random", "slope_below": -1.0},     # MC is N^-1/2: fails
               {"slope_below": 0.0}],
}


@pytest.fixture(scope="module")
def finished(dev, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("check")
    study = tmp / "tiny.yaml"
    study.write_text(yaml.safe_dump(TINY))
    out = tmp / "out"
    # without --check a finished run exits 0 even though expectation 2 fails
    assert cli.main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    return study, out


def test_run_check_exits_1_on_a_failing_expectation(finished, tmp_path):
    study, _ = finished
    assert cli.main(["run", str(study), "--out", str(tmp_path / "o"), "--quiet",
                     "--check"]) == 1
    passing = dict(TINY, expect=[TINY["expect"][0]])
    p = tmp_path / "passing.yaml"
    p.write_text(yaml.safe_dump(passing))
    assert cli.main(["run", str(p), "--out", str(tmp_path / "p"), "--quiet",
                     "--check"]) == 0


def test_summary_line_and_1_based_numbers(finished, capsys):
    _, out = finished
    assert cli.main(["check", str(out)]) == 1
    text = capsys.readouterr().out
    assert text.rstrip().splitlines()[-1] == "2 of 3 expectations hold; failing: #2"
    table = pd.read_fwf(pd.io.common.StringIO(text.rsplit("\n", 2)[0]))
    assert sorted(set(table["#"])) == [1, 2, 3]
    assert set(table.loc[table["#"] == 2, "passed"]) == {"FAIL"}
    # report.md numbers them the same way
    report = (out / "report.md").read_text()
    assert "| 2 | sampler=random |" in report


def test_junit_xml_one_case_per_expectation(finished, tmp_path):
    _, out = finished
    junit = tmp_path / "reports" / "mcqcl.xml"
    assert cli.main(["check", str(out), "--junit", str(junit)]) == 1
    root = ET.parse(junit).getroot()
    suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
    assert len(suites) == 1
    suite = suites[0]
    cases = suite.findall("testcase")
    assert len(cases) == 3 == int(suite.get("tests"))
    assert int(suite.get("failures")) == 1
    names = [c.get("name") for c in cases]
    assert [n.split(":")[0] for n in names] == ["expectation 1", "expectation 2",
                                                 "expectation 3"]
    failed = [c for c in cases if c.find("failure") is not None]
    assert [c.get("name") for c in failed] == [names[1]]
    message = failed[0].find("failure").get("message")
    slopes = pd.read_csv(out / "slopes.csv")
    row = slopes[slopes.sampler == "random"].iloc[0]
    assert f"slope {row.slope:.2f}" in message
    assert f"[95% CI {row.ci_low:.2f}, {row.ci_high:.2f}]" in message
    assert f"theory {row.theory_slope:.2f}" in message
    assert "slope < -1" in message


def test_junit_xml_loads_in_junitparser_if_installed(finished, tmp_path):
    junitparser = pytest.importorskip("junitparser")
    _, out = finished
    junit = tmp_path / "j.xml"
    cli.main(["check", str(out), "--junit", str(junit)])
    xml = junitparser.JUnitXml.fromfile(str(junit))
    cases = [c for suite in xml for c in suite]
    assert len(cases) == 3
    assert sum(not c.is_passed for c in cases) == 1


def test_json_on_stdout(finished, capsys):
    _, out = finished
    assert cli.main(["check", str(out), "--json", "-"]) == 1
    captured = capsys.readouterr()
    doc = json.loads(captured.out)            # stdout is the JSON document only
    assert "FAIL" in captured.err             # the table went to stderr
    assert doc["study"] == "tiny" and doc["passed"] is False
    assert (doc["expectations"], doc["holding"]) == (3, 2)
    assert [v["number"] for v in doc["verdicts"]] == [1, 2, 3]
    assert [v["passed"] for v in doc["verdicts"]] == [True, False, True]
    v3 = doc["verdicts"][2]
    assert v3["cells"] == 2 and v3["cells_passed"] == 2
    slopes = pd.read_csv(out / "slopes.csv").set_index("sampler")
    for cell in v3["results"]:
        assert cell["slope"] == pytest.approx(slopes.loc[cell["sampler"], "slope"])
        assert cell["theory_slope"] == pytest.approx(
            slopes.loc[cell["sampler"], "theory_slope"])


def test_json_file_and_unwritable_target(finished, tmp_path, capsys):
    _, out = finished
    target = tmp_path / "v.json"
    cli.main(["check", str(out), "--json", str(target)])
    assert json.loads(target.read_text())["summary"].startswith("2 of 3")
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["check", str(out), "--json", str(blocker / "x.json")]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_check_on_an_incomplete_run_exits_4(finished, tmp_path, capsys):
    import shutil

    _, out = finished
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    run = json.loads((copy / "run.json").read_text())
    run["status"] = "running"
    (copy / "run.json").write_text(json.dumps(run))
    assert cli.main(["check", str(copy), "--junit", str(tmp_path / "j.xml")]) == 4
    assert "the run did not complete (run.json status: running)" in capsys.readouterr().err
    assert not (tmp_path / "j.xml").exists()


def test_expectations_are_evaluated_once_into_checks_csv(finished, tmp_path):
    """The runner writes checks.csv; check and the report read it (not evaluate again):
    the stored verdict equals a fresh evaluation, and a verdict edited in the file is
    what check reports."""
    import shutil

    from mcqcl import analysis
    from mcqcl.analysis.check import CHECKS_FILE, check_results, read_checks

    _, out = finished
    stored = read_checks(out)
    assert stored is not None and len(stored) > 0
    slopes = pd.read_csv(out / "slopes.csv", keep_default_na=False,
                         na_values=["", "NaN", "nan"])
    fresh = analysis.check_expectations(slopes.drop(columns=["expectation", "passed"]),
                                        TINY["expect"])
    assert list(stored["passed"]) == list(fresh["passed"])
    assert list(stored["condition"]) == list(fresh["condition"])
    assert stored["slope"].to_numpy() == pytest.approx(fresh["slope"].to_numpy(), rel=0, abs=0)
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    edited = pd.read_csv(copy / CHECKS_FILE)
    edited["passed"] = True
    edited.to_csv(copy / CHECKS_FILE, index=False)
    assert bool(check_results(copy)["passed"].all())
    assert cli.main(["check", str(copy)]) == 0 and cli.main(["check", str(out)]) == 1
    # without checks.csv (a directory of an older version) check evaluates the slopes
    (copy / CHECKS_FILE).unlink()
    assert cli.main(["check", str(copy)]) == 1


def test_checks_csv_keeps_names_as_written(dev, tmp_path):
    """Integrand names that pandas would read as NA or a number come back as text."""
    from mcqcl.analysis.check import read_checks

    study = dict(TINY, samplers=["random"], integrands=[
        {"name": "NA", "expr": "x[0]", "exact": 0.5},
        {"name": "007", "expr": "x[1]", "exact": 0.5}],
        expect=[{"integrand": "NA", "slope_below": 0.0},
                {"integrand": "007", "slope_below": 0.0}])
    path = tmp_path / "names.yaml"
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert list(read_checks(out)["integrand"]) == ["NA", "007"]
