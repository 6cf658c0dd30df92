"""controller.fis: MATLAB .fis export and import, round trips and import errors."""
import numpy as np
import pytest

from controller.fuzzy.fis import DEFAULT_POINTS, from_fis_text, read_fis, to_fis_text, write_fis
from controller.fuzzy import FuzzyFileError, load_system, save_system
from controller.fuzzy.definition import NumpyDefinition
from fuzzy_reference import SkfuzzyEvaluator
from test_fuzzy import system_a, system_b, system_c

# As MATLAB's writefis writes it (quoting, spacing, %.15g numbers), AND rules only.
TIPPER = """[System]
Name='tipper'
Type='mamdani'
Version=2.0
NumInputs=2
NumOutputs=1
NumRules=3
AndMethod='min'
OrMethod='max'
ImpMethod='min'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='service'
Range=[0 10]
NumMFs=3
MF1='poor':'gaussmf',[1.5 0]
MF2='good':'gaussmf',[1.5 5]
MF3='excellent':'gaussmf',[1.5 10]

[Input2]
Name='food'
Range=[0 10]
NumMFs=2
MF1='rancid':'trapmf',[0 0 1 3]
MF2='delicious':'trapmf',[7 9 10 10]

[Output1]
Name='tip'
Range=[0 30]
NumMFs=3
MF1='cheap':'trimf',[0 5 10]
MF2='average':'trimf',[10 15 20]
MF3='generous':'trimf',[20 25 30]

[Rules]
1 1, 1 (1) : 1
2 0, 2 (1) : 1
3 2, 3 (1) : 1
"""


@pytest.mark.parametrize("make", [system_a, system_b, system_c])
def test_system_to_fis_and_back_is_equal(make):
    system = make()
    text = to_fis_text(system)
    assert from_fis_text(text) == system
    assert to_fis_text(from_fis_text(text)) == text


def test_matlab_text_to_system_and_back_is_equal():
    assert to_fis_text(from_fis_text(TIPPER)) == TIPPER


def test_matlab_file_imports_and_evaluates(tmp_path):
    path = tmp_path / "tipper.fis"
    # Windows line ends and MATLAB comment lines are read too
    path.write_bytes(("% written by hand\n" + TIPPER.replace("[Rules]\n", "[Rules]\n% AND\n"))
                     .replace("\n", "\r\n").encode())
    system = read_fis(path)
    assert system.name == "tipper"
    assert system.input_names == ("service", "food") and system.output_names == ("tip",)
    assert all(v.points == DEFAULT_POINTS for v in system.inputs + system.outputs)
    assert system.inputs[0].terms[0].kind == "gaussmf"
    assert system.inputs[0].terms[0].params == (1.5, 0.0)                # [sigma c]
    assert system.rules[1].antecedent == ("good", None)
    fast, reference = NumpyDefinition(system), SkfuzzyEvaluator(system)
    assert fast([5.0, 5.0])[0] == pytest.approx(15.0, abs=1e-9)        # only 'average' fires
    for x in np.random.default_rng(0).uniform(-1, 11, size=(100, 2)):
        np.testing.assert_allclose(fast(x), reference(x), rtol=1e-9, atol=1e-9)
    assert load_system(path) == system


def test_our_extras_survive_in_comments(tmp_path):
    system = system_c()                      # description, 51-point and 121-point universes
    text = to_fis_text(system)
    assert '%afcafl {"format": "afcafl-mamdani/1", "description": "mixed test system"}' in text
    assert '%afcafl {"points": 51}' in text
    assert "%afcafl" not in to_fis_text(from_fis_text(TIPPER))
    units = to_fis_text(system_a())
    assert '%afcafl {"points": 201, "unit": "rad"}' in units
    path = tmp_path / "c.fis"
    save_system(system, path)
    assert path.read_text() == text
    assert load_system(path) == read_fis(path) == system
    write_fis(system, path)
    assert read_fis(path) == system


def test_numbers_are_written_as_matlab_does_and_exactly():
    system = from_fis_text(TIPPER.replace("[10 15 20]", "[10.5 15 0.30000000000000004e2]"))
    text = to_fis_text(system)
    assert "MF2='average':'trimf',[10.5 15 30.000000000000004]" in text
    assert from_fis_text(text) == system
    tiny = from_fis_text(TIPPER.replace("[0 5 10]", "[-0 1e-05 10]"))
    assert "MF1='cheap':'trimf',[0 1e-05 10]" in to_fis_text(tiny)


def edit(old, new):
    assert old in TIPPER
    return TIPPER.replace(old, new, 1)


BAD_TEXTS = [
    (edit("Type='mamdani'", "Type='sugeno'"),
     "line 3: Type='sugeno' is not supported: only Mamdani systems"),
    (edit("1 1, 1 (1) : 1", "1 1, 1 (1) : 2"),
     "line 38: rule 1: OR rules (connection 2) are not supported; only AND rules"),
    (edit("DefuzzMethod='centroid'", "DefuzzMethod='bisector'"),
     "line 12: DefuzzMethod='bisector' is not supported (only 'centroid'"),
    (edit("ImpMethod='min'", "ImpMethod='prod'"), "line 10: ImpMethod='prod' is not supported"),
    (edit("OrMethod='max'", "OrMethod='probor'"), "line 9: OrMethod='probor' is not supported"),
    (edit("'cheap':'trimf'", "'cheap':'gbellmf'"),
     "line 33: membership function type 'gbellmf' is not supported"),
    (edit("2 0, 2 (1) : 1", "-2 0, 2 (1) : 1"),
     "line 39: rule 2: negated term -2 of input 'service' is not supported"),
    (edit("3 2, 3 (1) : 1", "4 2, 3 (1) : 1"),
     "line 40: rule 3: input 'service' has no MF4 (NumMFs=3)"),
    (edit("3 2, 3 (1) : 1", "3 2 3 (1) : 1"),
     "line 40: rule 3: expected 'antecedents, consequents (weight) : connection'"),
    (edit("3 2, 3 (1) : 1", "3, 3 (1) : 1"), "line 40: rule 3: 1 antecedent indices for 2 inputs"),
    (edit("3 2, 3 (1) : 1", "3 2, 3 (1.5) : 1"), "line 40: rule 3: weight must be in [0, 1]"),
    (edit("3 2, 3 (1) : 1", "0 0, 3 (1) : 1"), "line 40: rule 3: every input is don't care"),
    (edit("NumInputs=2", "NumInputs=3"), "NumInputs=3 but the text has 2 [InputN] sections"),
    (edit("NumRules=3", "NumRules=4"), "line 7: NumRules=4 but [Rules] has 3 rule lines"),
    (edit("NumMFs=2", "NumMFs=3"), "line 22: [Input2] has no MF3"),
    (edit("Range=[0 30]", "Range=[0 15 30]"), "line 31: Range must be [lo hi], got [0 15 30]"),
    (edit("[0 5 10]", "[5 0 10]"),
     "line 33: [Output1]: output 'tip' term 'cheap': trimf parameters must satisfy "
     "a <= b <= c, got [5, 0, 10]"),
    (edit("Version=2.0", "Version=2.0\nTypeReductionMethod='karnikmendel'"),
     "line 5: unknown key 'TypeReductionMethod' in [System]"),
    (edit("[Input2]", "[Input3]"), "line 22: expected [Input2], got [Input3]"),
    (edit("Name='food'", "Name=food"), "line 23: Name must be a quoted string, got food"),
    (TIPPER.split("[Rules]")[0], "expected one [Rules] section, got 0"),
    (edit("NumMFs=2\n", "NumMFs=2\n%afcafl {points: 3}\n"),
     "line 26: %afcafl comment is not valid JSON"),
    (edit("NumMFs=2\n", 'NumMFs=2\n%afcafl {"resolution": 3}\n'),
     "line 26: unknown key 'resolution' in the %afcafl comment of [Input2]"),
    ("Name='x'\n", "line 1: expected [System], got \"Name='x'\""),
]


@pytest.mark.parametrize("text, message", BAD_TEXTS, ids=[m[:40] for _, m in BAD_TEXTS])
def test_unsupported_or_broken_fis(text, message):
    with pytest.raises(FuzzyFileError) as info:
        from_fis_text(text)
    assert message in str(info.value)


def test_errors_name_the_file(tmp_path):
    path = tmp_path / "sugeno.fis"
    path.write_text(edit("Type='mamdani'", "Type='sugeno'"))
    with pytest.raises(FuzzyFileError) as info:
        read_fis(path)
    assert str(info.value).startswith(f"{path}: line 3: Type='sugeno'")
    with pytest.raises(FuzzyFileError, match="missing.fis: cannot read"):
        load_system(tmp_path / "missing.fis")


def test_name_defaults_to_the_file_name(tmp_path):
    path = tmp_path / "unnamed.fis"
    path.write_text(edit("Name='tipper'\n", ""))
    assert read_fis(path).name == "unnamed"
    assert from_fis_text(edit("Name='tipper'\n", "")).name == "Untitled"
