"""Study validation: every kind of mistake is an error naming its YAML path and the
allowed values; valid studies plan the cells the README describes."""
import pytest
import yaml

from mcqcl.study.config import StudyError, parse_study

BASE = {
    "name": "t", "seed": 1, "trials": 4, "n": {"powers_of_two": [4, 8]}, "dims": [2, 3],
    "samplers": ["random", {"name": "sobol", "randomize": "owen"}],
    "integrands": [{"name": "genz_gaussian", "a": 2.0}],
}


def study(**changes):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for k, v in changes.items():
        if v is None:
            data.pop(k)
        else:
            data[k] = v
    return data


def test_quickstart_plans_cells():
    from pathlib import Path

    from mcqcl.study.config import load_study

    s = load_study(Path(__file__).parents[1] / "configs" / "quickstart.yaml")
    assert len(s.cells) == 4 * 3 * 2
    assert s.ns == [2**k for k in range(4, 17)]
    random = [c for c in s.cells if c.sampler == "random"]
    assert {c.trials for c in random} == {256}
    assert all(c.trials == 32 for c in s.cells if c.sampler == "sobol")


def test_deterministic_cells_get_one_trial():
    s = parse_study(study(samplers=[{"name": "halton"}, {"name": "sobol"}]))
    assert all(c.trials == 1 and c.deterministic for c in s.cells)


@pytest.mark.parametrize("changes,match", [
    (dict(samplers=["random", {"name": "sobol", "randomize": "permute_digits"}]),
     r"samplers\[1\].randomize: 'permute_digits' is not available for 'sobol'; choose one of none, shift, owen"),
    (dict(samplers=["sobel"]), r"samplers\[0\].name: unknown sampler 'sobel'; choose one of random"),
    (dict(samplers=[{"name": "sobol", "scramble": True}]),
     r"samplers\[0\].scramble: unknown key; allowed keys are name, randomize, dims, trials, n"),
    (dict(integrands=[{"name": "genz_gauss"}]), r"integrands\[0\].name: unknown integrand 'genz_gauss'"),
    (dict(integrands=[{"name": "genz_gaussian", "b": 1}]), r"integrands\[0\].b: unknown key"),
    (dict(integrands=[{"name": "genz_gaussian", "a": [1, 2, 3, 4]}]), r"integrands\[0\].*'a'"),
    (dict(integrands=[{"name": "w", "expr": ""}]), r"integrands\[0\].expr: expected a non-empty"),
    # a string exact is an expression in d (mcqcl.catalog.expr)
    (dict(integrands=[{"name": "w", "expr": "x[0]", "exact": "one"}]), r"integrands\[0\].exact: unknown name 'one'"),
    (dict(integrands=[{"name": "w", "expr": "x[0]", "exact": [1.0]}]), r"integrands\[0\].exact: expected a number, an expression in d"),
    (dict(trials=0), r"trials: expected an integer >= 1"),
    (dict(trials="many"), r"trials: expected an integer"),
    (dict(n={"powers_of_two": [8, 4]}), r"n.powers_of_two: expected 0 <= lo <= hi"),
    (dict(n=[16, "x"]), r"n\[1\]: expected an integer"),
    (dict(n=None), r"n: missing"),
    (dict(dims=[2, 2]), r"dims: duplicate values"),
    (dict(colour="blue"), r"colour: unknown key; allowed keys are name, description, seed"),
    (dict(samplers=[{"name": "random", "dims": [5]}]), r"samplers\[0\].dims: \[5\] not in the study's dims"),
    (dict(samplers=[{"name": "sobol", "randomize": "owen"}], dims=[30000]),
     r"samplers\[0\] at d=30000: sobol supports d <= 21201"),
    (dict(fit={"nmin": 4}), r"fit.nmin: unknown key; allowed keys are n_min, n_max"),
    (dict(expect=[{"sampler": "random"}]), r"expect\[0\]: give exactly one of slope, slope_below"),
    (dict(expect=[{"sampler": "halton", "slope": [-1, -0.5]}]), r"expect\[0\].sampler: 'halton' matches nothing"),
    (dict(expect=[{"sampler": "random", "slope": [-0.4, -0.6]}]), r"expect\[0\].slope: expected \[low, high\]"),
    (dict(expect=[{"sampler": "random", "slope_below": -1, "use": "all"}]), r"expect\[0\].use"),
    (dict(samplers=[{"name": "random", "dims": [2]}],
          integrands=[{"name": "genz_gaussian", "dims": [3]}]), r"no cell to run"),
    (dict(integrands=[{"name": "w", "expr": "x[0]"}, {"name": "w", "expr": "x[1]"}]),
     r"integrands\[1\].name: duplicate integrand name 'w'"),
])
def test_mistakes_name_their_yaml_path(changes, match):
    with pytest.raises(StudyError, match=match):
        parse_study(study(**changes))


def test_not_a_mapping():
    with pytest.raises(StudyError, match="must be a YAML mapping"):
        parse_study(["name"])


def test_entry_overrides_narrow_axes():
    s = parse_study(study(samplers=[{"name": "random", "dims": [3], "n": [16, 64],
                                     "trials": 2}],
                          n=[16, 64, 256]))
    assert [(c.d, c.ns, c.trials) for c in s.cells] == [(3, (16, 64), 2)]


def test_deterministic_randomizations_run_one_trial():
    """faure's permutations are the same for every trial (a structural choice): like
    'none', the cell runs one trial instead of repeating identical ones."""
    from mcqcl.study.config import parse_study

    st = parse_study({"name": "f", "n": [16, 64], "trials": 8, "samplers": [
        {"name": "halton", "randomize": "faure"}, {"name": "halton", "randomize": "owen"},
        "halton", "random"], "integrands": ["genz_gaussian"]})
    got = {(c.randomize if c.sampler == "halton" else c.sampler): (c.trials, c.deterministic)
           for c in st.cells}
    assert got == {"faure": (1, True), "owen": (8, False), "none": (1, True),
                   "random": (8, False)}


def test_exponent_floats_without_a_dot_are_numbers():
    # PyYAML (YAML 1.1) reads 1e-3 as a string; a study file reads it as YAML 1.2 does.
    from mcqcl.safeyaml import load_yaml

    got = load_yaml("targets: [1e-2, 1E+3, -3e2, 1.0e-2]\nname: 1e5x\nquoted: '1e5'\n")
    assert got == {"targets": [0.01, 1000.0, -300.0, 0.01], "name": "1e5x", "quoted": "1e5"}
    assert all(isinstance(v, float) for v in got["targets"])
    study = parse_study(load_yaml(
        "name: t\nsamplers: [random]\nintegrands: [genz_gaussian]\ndims: [2]\n"
        "n: [16, 64]\ntrials: 4\ntargets: [1e-2]\n"))
    assert study.targets == [0.01]
