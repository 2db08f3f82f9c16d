"""The expression language (mcqcl.catalog.expr): parser, checks, generated OpenCL C against a
NumPy evaluation of the same tree, and every hostile expression of issue 15 refused with
exit code 2 before anything is compiled or written."""
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

import mcqcl
from mcqcl import cli, codegen
from mcqcl.study.config import parse_study
from mcqcl.errors import McqclError, StudyError
from mcqcl.catalog.expr import (FUNCTIONS, CONSTANTS, ExpressionError, Scope, compile_expr,
                                evaluate, exact_value, point_scope)
from mcqcl.catalog.integrands import resolve_integrand


def host(text, d=3, x=None):
    values = {} if x is None else {"x": np.asarray(x, dtype=np.float64)}
    return evaluate(text, "k", point_scope(d), values)


def caret_column(message: str) -> int:
    """The offset in the quoted expression the caret points at."""
    lines = message.splitlines()
    caret = next(i for i, ln in enumerate(lines) if ln.strip() == "^")
    return len(lines[caret]) - 1 - 4


# ---- parsing: precedence, associativity, values ------------------------------------------
@pytest.mark.parametrize("text,value", [
    ("2 + 3 * 4", 14.0), ("(2 + 3) * 4", 20.0), ("10 - 4 - 3", 3.0), ("2 / 4 / 2", 0.25),
    ("2 ^ 3 ^ 2", 512.0), ("(2 ^ 3) ^ 2", 64.0), ("-2 ^ 2", -4.0), ("2 ^ -1", 0.5),
    ("-3 * -2", 6.0), ("--3", 3.0), ("+3", 3.0), ("2 * 3 ^ 2", 18.0),
    ("1 / 2", 0.5),                         # every number is a double: no integer division
    ("7 / 2 * 2", 7.0), ("1 - 2 + 3", 2.0),
    ("1 < 2 ? 5 : 6", 5.0), ("1 > 2 ? 5 : 6", 6.0),
    ("1 < 0 ? 1 : 2 < 3 ? 4 : 5", 4.0),     # ?: is right associative
    ("1 < 2 && 3 < 2 || 1 < 2 ? 7 : 8", 7.0),   # && binds tighter than ||
    ("1 < 2 || 1 < 2 && 3 < 2 ? 7 : 8", 7.0),
    ("!(1 < 2) ? 1 : 2", 2.0), ("!(1 < 2) || 2 <= 2 ? 1 : 2", 1.0),
    ("1 + 2 < 2 + 2 ? 1 : 0", 1.0),         # arithmetic binds tighter than comparison
    ("2 == 2 && 2 != 3 && 3 >= 3 && 2 <= 3 ? 1 : 0", 1.0),
    ("d", 3.0), ("d - 1", 2.0), ("1 / (d + 1)", 0.25), ("2e-1 + .5 + 3. + 1E1", 13.7),
    ("sum(j, j)", 3.0), ("prod(j, j + 1)", 6.0), ("sum(i, prod(j, i + j))", 0 + 6 + 24),
    ("sum(j, 1)", 3.0), ("M_PI", math.pi), ("pi", math.pi), ("e", math.e),
])
def test_host_values(text, value):
    assert host(text) == pytest.approx(value, rel=1e-15)


def test_points_and_reductions_on_host():
    x = np.array([[0.25], [0.5], [0.75]])
    assert host("x[0] + x[d-1]", x=x) == pytest.approx([1.0])
    assert host("sum(j, x[j] * (j + 1))", x=x) == pytest.approx([0.25 + 1.0 + 2.25])
    assert host("prod(j, x[j])", x=x) == pytest.approx([0.25 * 0.5 * 0.75])
    assert host("sum(j, x[d - 1 - j] * j)", x=x) == pytest.approx([0.5 + 0.5])


@pytest.mark.parametrize("text,c", [
    ("x[0] - x[1] - x[2]", "((x[0] - x[1]) - x[2])"),
    ("x[0] - (x[1] - x[2])", "(x[0] - (x[1] - x[2]))"),
    ("x[0] ^ x[1] ^ 2", "mcq_user_pow(x[0], mcq_user_pow(x[1], 2.0))"),
    ("pow(x[0], -0.75)", "mcq_user_pow(x[0], (-0.75))"),
    ("powr(x[0], 2)", "mcq_user_powr(x[0], 2.0)"),
    ("1.0 + cos(2*M_PI*x[0]) * x[d-1]", "(1.0 + (cos(((2.0 * M_PI) * x[0])) * x[2]))"),
    ("abs(x[0])", "fabs(x[0])"), ("min(x[0], 1)", "fmin((mcq_real)(x[0]), (mcq_real)(1.0))"),
    ("x[0] < 0.5 ? 1 : 0", "((x[0] < 0.5) ? (mcq_real)(1.0) : (mcq_real)(0.0))"),
    ("d", "3.0"), ("1e300 * 10", "(1e+300 * 10.0)"),
])
def test_generated_c(text, c):
    out = compile_expr(text, "k", point_scope(3))
    assert out.expr == c and out.helpers == ""


def test_reductions_generate_bounded_loops():
    out = compile_expr("prod(j, 1 + cos(2*M_PI*x[j]) / (j+1)^2)", "k", point_scope(5), "p_")
    assert out.expr == "p_0(x)"
    assert "for (int mcq_j0 = 0; mcq_j0 < 5; ++mcq_j0) acc *= " in out.helpers
    assert "\n" not in out.helpers and "#" not in out.helpers
    nested = compile_expr("sum(i, prod(j, x[i] * x[j]))", "k", point_scope(4), "p_")
    # the inner helper (called by the outer one) is defined first
    assert nested.helpers.index("p_1(const mcq_real *x, const int mcq_j0)") < \
        nested.helpers.index("p_0(const mcq_real *x)")


def test_every_function_and_constant_on_host():
    args = {1: [0.3], 2: [0.3, 0.7], 3: [0.3, 0.2, 0.6]}
    ref = {"rsqrt": lambda a: 1 / math.sqrt(a), "exp10": lambda a: 10 ** a,
           "cbrt": lambda a: a ** (1 / 3), "exp2": lambda a: 2 ** a, "abs": abs,
           "tgamma": math.gamma, "round": round, "rint": round, "sign": lambda a: 1.0,
           "powr": math.pow, "min": min, "max": max, "fmin": min, "fmax": max,
           "fdim": lambda a, b: max(a - b, 0.0), "step": lambda e, a: float(a >= e),
           "fma": lambda a, b, c: a * b + c, "clamp": lambda a, lo, hi: min(max(a, lo), hi),
           "mix": lambda a, b, t: a + (b - a) * t, "acosh": lambda a: math.acosh(1 + a)}
    for name, f in FUNCTIONS.items():
        a = args[f.arity]
        text = f"{name}({', '.join(('1 + ' if name == 'acosh' else '') + repr(v) for v in a)})"
        want = ref.get(name) or getattr(math, name)
        assert host(text) == pytest.approx(want(*a), rel=1e-14), name
        assert compile_expr(text, "k", point_scope(1)).expr.startswith(f.c + "("), name
    for name, (c, v) in CONSTANTS.items():
        assert host(name) == v and compile_expr(name, "k", point_scope(1)).expr == c


def test_round_is_halfway_away_from_zero():
    assert [float(host(f"round({v})")) for v in (0.5, 1.5, 2.5, -2.5, 0.49999999999999994)] \
        == [1.0, 2.0, 3.0, -3.0, 0.0]


# ---- errors: message, key, caret --------------------------------------------------------
@pytest.mark.parametrize("text,pos,words", [
    ("x[0] +* 2", 6, "syntax error"),
    ("x[0] + ", 7, "ends too early"),
    ("x[2]", 0, "index out of range: x[2]"),
    ("1 + x[-1]", 4, "x[-1]"),
    ("x[d]", 0, "x[2]"),
    ("sum(j, x[j + 1])", 7, "x[1 .. 2]"),
    ("x[0.5]", 2, "must be an integer"),
    ("x[x[0]]", 2, "an index must be an integer"),
    ("foo(x[0])", 0, "unknown function 'foo'"),
    ("exp(x[0], 1)", 0, "exp takes 1 argument, got 2"),
    ("atan2(x[0])", 0, "atan2 takes 2 arguments, got 1"),
    ("y + 1", 0, "unknown name 'y'"),
    ("2 * x", 4, "x is the point"),
    ("x[0] < 0.5", 5, "cannot be used as a number"),
    ("(x[0] < 0.5) * 2", 6, "cannot be used as a number"),
    ("x[0] ? 1 : 2", 0, "expected a condition"),
    ("!x[0] ? 1 : 2", 1, "expected a condition"),
    ("x[0] < 1 < 2", 9, "do not chain"),
    ("1 ? 2", 5, "expected ':'"),
    ("(x[0]", 5, "expected ')'"),
    ("x[0]; 1", 4, "no statements"),
    ("x[0] % 2", 5, "fmod"),
    ("x[0] & 1", 5, "pointers"),
    ("1.0f", 0, "not a number"),
    ("0x1p3", 0, "not a number"),
    ("1L << 40", 0, "not a number"),
    ("x[0] = 1", 5, "assignment"),
    ("1e999", 0, "out of the range of a double"),
    ("sum(d, x[0])", 4, "index variable"),
    ("sum(j, sum(j, x[j]))", 11, "already a name"),
    ("sum(a, sum(b, sum(c, sum(e2, 1))))", 21, "at most 3"),
    ("1 2", 2, "after a complete expression"),
    ("\u00e9", 0, "U+00E9"),
])
def test_errors_quote_the_expression_with_a_caret(text, pos, words):
    with pytest.raises(ExpressionError) as info:
        compile_expr(text, "integrands[0].expr", point_scope(2))
    msg = str(info.value)
    assert msg.startswith("integrands[0].expr: ")
    assert words in msg
    assert text.replace("\u00e9", "?") in msg.splitlines()[1]
    assert caret_column(msg) == pos


def test_errors_in_long_expressions_show_the_fault():
    text = " + ".join(["x[0]"] * 30) + " + x[7] + " + " + ".join(["x[1]"] * 30)
    with pytest.raises(ExpressionError) as info:
        compile_expr(text, "k", point_scope(2))
    shown = str(info.value).splitlines()[1].strip()
    assert len(shown) <= 90 and shown.startswith("...") and shown.endswith("...")
    col = caret_column(str(info.value))
    assert str(info.value).splitlines()[1][4 + col:].startswith("x[7]")


def _balanced(levels):
    return "1" if levels == 0 else f"({_balanced(levels - 1)}+{_balanced(levels - 1)})"


BALANCED = _balanced(11)   # 4095 nodes in 8189 characters, 12 deep


@pytest.mark.parametrize("text,words", [
    ("+".join(["x[0]"] * 3000), "characters"),
    (BALANCED, "too large"),
    ("(" * 200 + "1" + ")" * 200, "nested too deeply"),
    ("-" * 500 + "1", "nested too deeply"),
    ("2^" * 500 + "2", "nested too deeply"),
    ("exp(" * 150 + "1" + ")" * 150, "nested too deeply"),
    ("x[0]" + "+x[0]" * 150, "nested too deeply"),
])
def test_size_and_depth_are_capped(text, words):
    with pytest.raises(ExpressionError, match=words):
        compile_expr(text, "k", point_scope(2))


def test_nested_reductions_are_bounded_in_work():
    compile_expr("sum(i, sum(j, x[i] * x[j]))", "k", point_scope(512))
    with pytest.raises(ExpressionError, match="2 nested sum/prod at d = 513 evaluate"):
        compile_expr("sum(i, sum(j, x[i] * x[j]))", "k", point_scope(513))
    with pytest.raises(ExpressionError, match="2 nested sum/prod at d = 21201"):
        exact_value("sum(i, sum(j, sum(k, 1)))", 21201, "integrands[0].exact")
    assert exact_value("sum(j, j)", 21201, "k") == 21200 * 21201 / 2


def test_an_index_valid_at_one_d_only_is_refused_at_the_other():
    study = {"name": "s", "n": [16], "samplers": ["random"], "dims": [8, 2],
             "integrands": [{"name": "x5", "expr": "x[5]", "exact": 0.5}]}
    with pytest.raises(StudyError, match=r"integrands\[0\]\.expr: index out of range: "
                       r"x\[5\], the point has x\[0\] \.\. x\[1\] \(d = 2\)"):
        parse_study(study)
    study["dims"] = [8, 6]
    assert len(parse_study(study).cells) == 2


@pytest.mark.parametrize("text,cls", [
    ("1.0 + cos(2*M_PI*x[0]) * x[1]", "smooth"), ("pow(x[0], -0.75)", "smooth"),
    ("d > 2 ? x[0] : floor(d) * x[1]", "smooth"),      # jumps in d only, not in x
    ("fabs(x[0] - 0.5)", "kink"), ("max(x[0], x[1])", "kink"),
    ("sum(j, fmin(x[j], 0.5))", "kink"),
    ("x[0] < 0.5 ? 1 : 0", "discontinuous"), ("floor(2 * x[0]) + fabs(x[1])", "discontinuous"),
    ("prod(j, step(0.5, x[j]))", "discontinuous"),
])
def test_smoothness_class_from_the_tree(text, cls):
    assert compile_expr(text, "k", point_scope(2)).smoothness == cls
    f = resolve_integrand({"expr": text}, 2)
    assert f.smoothness == cls
    cv = {"type": "control_variate", "g": {"expr": text, "exact": 0.0}}
    g = resolve_integrand({"expr": "x[0]", "estimator": cv}, 2)
    assert g.smoothness == cls


def test_scopes():
    rej = Scope(scalars=("x",), d=2)
    assert evaluate("6 * x * (1 - x)", "k", rej, {"x": np.array([0.5])}) == 1.5
    with pytest.raises(ExpressionError, match="unknown array 'x'"):
        compile_expr("x[0]", "k", rej)
    with pytest.raises(ExpressionError, match="'d' has no meaning"):
        compile_expr("d", "k", Scope())
    with pytest.raises(ExpressionError, match=r"u\[0\] \.\. u\[0\]"):
        compile_expr("u[1]", "k", point_scope(1, "u"))


# ---- exact -------------------------------------------------------------------------------
def test_exact_forms():
    assert exact_value(0.5, 3, "k") == 0.5
    assert exact_value("1 / (d + 1)", 3, "k") == 0.25
    assert exact_value("(1/2)^d", 3, "k") == 0.125
    assert exact_value("prod(j, 1 / (j + 1))", 3, "k") == pytest.approx(1 / 6, rel=1e-15)
    assert exact_value({2: 0.25, 3: 0.125}, 3, "k") == 0.125
    with pytest.raises(ExpressionError, match="no exact value for d = 4"):
        exact_value({2: 0.25, 3: 0.125}, 4, "integrands[0].exact")
    with pytest.raises(ExpressionError, match="unknown array 'x'"):
        exact_value("x[0]", 2, "k")
    for bad in (True, [1.0], {"2": 1.0}, {2: "a"}):
        with pytest.raises(ExpressionError):
            exact_value(bad, 2, "k")


def test_exact_expression_in_a_study_and_resolve():
    f = resolve_integrand({"expr": "prod(j, 2 * x[j])", "exact": "1"}, 4)
    assert f.exact == 1.0
    f = resolve_integrand({"expr": "x[0]^2", "exact": {1: 1 / 3, 2: 1 / 3}}, 2)
    assert f.exact == 1 / 3
    g = {"name": "s", "n": [16], "samplers": ["random"], "dims": [2, 3],
         "integrands": [{"name": "p", "expr": "prod(j, x[j])", "exact": "0.5^d"}]}
    study = parse_study(g)
    assert sorted({resolve_integrand(c.integrand_spec, c.d).exact for c in study.cells}) \
        == [0.125, 0.25]
    g["integrands"][0]["exact"] = {2: 0.25}
    with pytest.raises(StudyError, match=r"integrands\[0\]\.exact: no exact value for d = 3"):
        parse_study(g)
    g["integrands"][0]["exact"] = "0.5^"
    with pytest.raises(StudyError, match=r"integrands\[0\]\.exact: .*ends too early"):
        parse_study(g)


# ---- the device against the host: the same tree, two evaluators ---------------------------
ORACLE = [
    ("1.0 + cos(2*M_PI*x[0]) * x[d-1]", 3),
    ("x[0] - x[1] - x[2] * 2 ^ x[1] ^ 2 / (1 + x[0])", 3),
    ("-x[0]^2 + 2^-x[1] + pow(x[2], 0.5) + powr(x[0], 1.5) + 1 / 3", 3),
    ("x[0] < 0.5 ? x[1] : x[0] < 0.75 && !(x[1] > 0.5) ? 2 : 3 * x[2]", 3),
    ("(x[0] <= 0.25 || x[1] >= 0.5) && x[2] != x[0] && x[2] == x[2] ? 1 : -1", 3),
    ("d > 2 ? sum(j, x[j] * (j + 1)) : 0", 3),
    ("prod(j, 1 + cos(2*M_PI*x[j]) / (j+1)^2)", 5),
    ("sum(i, prod(j, 1 + x[i] * x[j])) / d^2 + sum(j, x[d - 1 - j] * j)", 4),
    ("M_PI * M_E + M_PI_2 * M_PI_4 + M_1_PI + M_2_PI + M_2_SQRTPI + M_SQRT2 + M_SQRT1_2 "
     "+ M_LN2 * M_LN10 + M_LOG2E * M_LOG10E + pi * e * x[0]", 1),
]


def _function_sums():
    """Every function in a few expressions, each term O(1), arguments in its domain."""
    one, two, three = [], [], []
    for name, f in FUNCTIONS.items():
        if f.arity == 1:
            arg = "1.5 + x[0]" if name == "acosh" else "0.1 + 0.8 * x[0]"
            one.append(f"{name}({arg})")
        elif f.arity == 2:
            two.append(f"{name}(0.1 + 0.8 * x[0], 0.2 + 0.7 * x[1])")
        else:
            three.append(f"{name}(x[0], 0.3 + 0.1 * x[1], 0.6)")
    half = len(one) // 2
    return [(" + ".join(one[:half]), 2), (" + ".join(one[half:]), 2),
            (" + ".join(two), 2), (" + ".join(three), 2),
            ("round(4 * x[0] - 2) + rint(4 * x[0] - 2) + floor(4 * x[1]) + sign(x[0] - 0.5)"
             " + step(0.5, x[1]) + trunc(3 * x[0] - 1.5)", 2)]


@pytest.mark.parametrize("text,d", ORACLE + _function_sums())
def test_device_equals_numpy_oracle_on_the_same_tree(dev, text, d):
    """n = 1: each trial's estimate is f at that trial's first random point."""
    trials = 64
    spec = {"expr": text}
    x = np.stack([mcqcl.points("random", 1, d, seed=5, trial=t, device=dev)[0]
                  for t in range(trials)]).T
    want = host(text, d=d, x=x)
    f = resolve_integrand(spec, d)
    for lanes in (8, 1):
        # the generated code builds over lanes as well as scalar (no scalar fallback)
        v = codegen.estimate_variant("random", "none", f, d, lanes)
        dev.program(v.key(), v.source(), codegen.BUILD_OPTIONS)
        got = mcqcl.estimate(spec, "random", d=d, n=1, trials=trials, seed=5, lanes=lanes,
                             device=dev).estimate.to_numpy()
        np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), rtol=2e-13,
                                   atol=1e-13)


def test_estimator_expressions_reach_the_device(dev):
    """g, map and density go through the same language (with reductions)."""
    f = {"expr": "sum(j, x[j])", "exact": "d / 2"}
    cv = {"type": "control_variate", "g": {"expr": "prod(j, 1 + x[j])", "exact": "1.5^d"}}
    df = mcqcl.estimate(f, "sobol", d=3, n=[4096], randomize="owen", trials=4,
                        estimator=cv, device=dev)
    assert np.abs(df.error).max() < 1e-3
    rej = {"type": "is", "warp": "rejection", "density": "2 * x", "bound": 2.0,
           "candidates": 24}
    df = mcqcl.estimate({"expr": "x[0]", "exact": 0.5}, "random", d=1, n=[1 << 14],
                        trials=4, estimator=rej, device=dev)
    assert np.abs(df.error).max() < 0.01   # f / p = 1/2 everywhere: only rounding
    cov = {"type": "is", "warp": "change_of_variables", "map": ["u[0] ^ 0.5"],
           "density": "sum(j, 2 * x[j])"}
    df = mcqcl.estimate({"expr": "x[0]", "exact": 0.5}, "random", d=1, n=[1024],
                        trials=2, estimator=cov, device=dev)
    np.testing.assert_allclose(df.estimate, 0.5, rtol=1e-14)


# ---- hostile input (issue 15, item 1): refused at validation, exit 2, nothing written ------
NEWLINE_ESCAPE = ("1.0)\n__kernel void evil(__global double *p) { p[0] = 1.0; }\n"
                  "#define MCQ_EVIL (1.0")
HOSTILE = [
    ("(((__global double *)prm)[-(1L << 40)] = 1.0)", "not a number"),
    (NEWLINE_ESCAPE, "not part of the expression language"),
    ('1.0\n#include "/etc/passwd"\n', "no preprocessor"),
    ("1.0\n#error boom\n", "no preprocessor"),
    ("1.0\n#pragma OPENCL EXTENSION all : enable\n", "no preprocessor"),
    ("({ volatile int k = 1; while (k) {} 1.0; })", "no braces"),
    (" + ".join(["x[0]"] * 50_000), "characters, more than"),
    ("x[d]", "index out of range: x[2]"),
    ("x[-1]", "index out of range: x[-1]"),
    ("x[5]", "index out of range: x[5]"),
    ("(double)x[0]", "unexpected 'x' after a complete expression"),
    ("x[0] /* */", "syntax error"),
]


def _study(expr_text, where="expr"):
    g = {"name": "wave", "exact": 1.0}
    if where == "expr":
        g["expr"] = expr_text
    else:
        g.update(expr="x[0]", estimators=[{"type": "control_variate",
                                            "g": {"expr": expr_text, "exact": 0.5}}])
    return {"name": "hostile", "n": [16], "trials": 2, "dims": [2], "samplers": ["random"],
            "integrands": [g]}


@pytest.mark.parametrize("text,words", HOSTILE, ids=range(len(HOSTILE)))
@pytest.mark.parametrize("where", ["expr", "g"])
def test_hostile_expressions_are_refused_by_the_cli(tmp_path, capsys, monkeypatch, text,
                                                    words, where):
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(_study(text, where)))
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["run", str(study), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    key = "integrands[0].expr" if where == "expr" else "integrands[0].estimators[0].g.expr"
    assert err.startswith(f"mcqcl: error: study.yaml: {key}: ") and words in err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.yaml"]   # nothing written


@pytest.mark.parametrize("text,words", HOSTILE, ids=range(len(HOSTILE)))
def test_hostile_expressions_are_refused_by_the_api(dev, text, words):
    with pytest.raises(McqclError, match="integrand.expr: ") as info:
        mcqcl.estimate({"expr": text}, "random", d=2, n=16, device=dev)
    assert isinstance(info.value, ExpressionError) and words in str(info.value)
    assert info.value.exit_code == 2


def test_hostile_expression_in_a_subprocess(tmp_path):
    """The real command: exit 2, the message and the caret, no traceback, no files."""
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(_study(HOSTILE[0][0])))
    r = subprocess.run([sys.executable, "-m", "mcqcl", "run", "study.yaml"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "integrands[0].expr" in r.stderr and "^" in r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.yaml"]


def test_hostile_map_and_density_are_refused():
    f = {"expr": "x[0]", "exact": 0.5}
    for est, key in [
            ({"type": "is", "warp": "change_of_variables", "map": ["u[0]; 1"],
              "density": "1"}, "estimator.map[0]"),
            ({"type": "is", "warp": "change_of_variables", "map": ["u[1]"],
              "density": "1"}, "estimator.map[0]"),
            ({"type": "is", "warp": "change_of_variables", "map": ["u[0]"],
              "density": "#include <x>"}, "estimator.density"),
            ({"type": "is", "warp": "rejection", "density": "x[0]", "bound": 2.0},
             "estimator.density")]:
        with pytest.raises(ExpressionError, match=rf"integrand\.{re_escape(key)}: "):
            resolve_integrand(dict(f, estimator=est), 1)


def re_escape(s):
    import re

    return re.escape(s)


# ---- raw OpenCL: trusted code only ----------------------------------------------------------
RAW = {"name": "raw", "n": [16], "trials": 2, "dims": [1], "samplers": ["random"],
       "integrands": [{"name": "step", "opencl": "(x[0] < 0.5) ? 1.0 : 0.0", "exact": 0.5}]}


def test_raw_opencl_is_refused_in_a_study_without_trusted_code(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(RAW))
    assert cli.main(["run", "study.yaml", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "integrands[0].opencl: raw OpenCL C is trusted code" in err
    assert "--trusted-code" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.yaml"]
    g = dict(_study("x[0]", "g"))
    g["integrands"][0]["estimators"][0]["g"] = {"opencl": "x[0]", "exact": 0.5}
    with pytest.raises(StudyError, match=r"integrands\[0\]\.estimators\[0\]\.g\.opencl: raw"):
        parse_study(g)


def test_raw_opencl_runs_with_trusted_code(dev, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(RAW))
    assert cli.main(["run", "study.yaml", "--quiet", "--trusted-code", "--out", "o"]) == 0
    assert (tmp_path / "o" / "trials.csv").is_file()
    assert cli.main(["source", "study.yaml"]) == 2
    capsys.readouterr()
    assert cli.main(["source", "study.yaml", "--trusted-code"]) == 0
    assert "#define MCQ_USER_EXPR ((x[0] < 0.5) ? 1.0 : 0.0)" in capsys.readouterr().out
    # the API's caller is trusted: the explicit key is the opt-in
    df = mcqcl.estimate(RAW["integrands"][0], "sobol", d=1, n=[1024], device=dev)
    assert df.estimate.item() == 0.5
    study = parse_study(RAW, trusted_code=True)
    assert study.cells[0].integrand_spec["opencl"] == RAW["integrands"][0]["opencl"]


def test_opencl_and_expr_exclude_each_other():
    with pytest.raises(McqclError, match="exclude each other"):
        resolve_integrand({"expr": "x[0]", "opencl": "x[0]"}, 1)


def test_the_docs_examples_parse():
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "expressions.md").read_text()
    blocks = [yaml.safe_load(b.split("```", 1)[0]) for b in text.split("```yaml\n")[1:]]
    plain, raw = blocks
    for g in plain["integrands"]:
        for d in g.get("dims", [3]):
            f = resolve_integrand({k: v for k, v in g.items() if k != "dims"}, d)
            assert np.isfinite(f.exact)
    x = np.random.default_rng(1).random((3, 200_000))
    pairs = plain["integrands"][1]
    assert host(pairs["expr"], 3, x).mean() == pytest.approx(
        exact_value(pairs["exact"], 3, "k"), rel=0.01)
    study = {"name": "raw", "n": [16], "dims": [1], "samplers": ["random"],
             "integrands": [dict(raw["integrands"][0], estimators=raw["estimators"])]}
    with pytest.raises(StudyError, match="trusted code"):
        parse_study(study)
    assert len(parse_study(study, trusted_code=True).cells) == 2
