"""The mutation suite: the shipped campaign file and the shipped SSP, broken one way at a
time, through the command line. Each must exit non-zero before any run, with no traceback,
in at most a few lines, naming the element that is wrong. Also every real parameter of
every FMU given NaN or inf (the names from the FMUs' model descriptions) is refused."""
from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from harness import cli
from harness.engine.errors import BadInput
from harness.experiment.flavours import FLAVOURS, fmu_paths
from harness.experiment.scenario import PAPER_CAMPAIGN
from harness.studies import ssp as ssp_build

SSP = ssp_build.SSP_FILE
PAPER = PAPER_CAMPAIGN.read_text()
MAX_LINES = 3
RUN = ["run", "--scenario", "pulse", "--controller", "afcafl", "--t-end", "0.001", "--quiet"]


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, f"the mutation's target {old!r} is not in the shipped file"
    return text.replace(old, new, 1)


def _refused(capsys, argv, named: str):
    """The command exits 2 (bad input) with at most MAX_LINES lines, no traceback, naming
    ``named``; returns the error text."""
    code = cli.main(argv)
    out = capsys.readouterr()
    text = out.err.strip()
    assert code == 2, f"exit {code}; stderr: {out.err}; stdout: {out.out[:300]}"
    assert "Traceback" not in out.err + out.out
    assert 1 <= len(text.splitlines()) <= MAX_LINES, text
    assert not out.out.strip(), f"it printed a result: {out.out[:300]}"
    assert named in text, f"{named!r} not named in: {text}"
    return text


# --- the campaign file: (what is broken, the edit, what the error must name) ---------------

CAMPAIGN_MUTATIONS = [
    ("table name typo", ("[disturbances.pulse]", "[disturbance.pulse]"),
     "did you mean `disturbances`?"),
    ("unknown top-level table", ("[defaults]", "[defualts]"), "did you mean `defaults`?"),
    ("unknown key in [campaign]", ('name = "paper"', 'name = "paper"\nauthor = "me"'),
     "`author`"),
    ("misspelt scenario key", ("record_every = 10", "record_evry = 10"),
     "did you mean `record_every`?"),
    ("misspelt controller parameter", ("Kp = 800.0", "Kpp = 800.0"), "did you mean `Kp`?"),
    ("misspelt plant parameter", ("controller_parameters = {",
                                  "plant_parameters = { m_paylod = 1.0 }\ncontroller_parameters = {"),
     "did you mean `m_payload`?"),
    ("negative gain", ("Kp = 800.0", "Kp = -800.0"), "Kp"),
    ("gain as a string", ("Kp = 800.0", 'Kp = "800"'), "Kp"),
    ("plant parameter NaN", ("controller_parameters = {",
                             "plant_parameters = { m_payload = nan }\ncontroller_parameters = {"),
     "m_payload"),
    ("integer parameter given a fraction", ("controller_parameters = {",
                                            "plant_parameters = { solver = 1.5 }\n"
                                            "controller_parameters = {"), "solver"),
    ("estimator file that does not exist", ("Kd = 600.0", 'Kd = 600.0, fuzzy_full = '
                                            '"/no/such/estimator.fis"'), "fuzzy_full"),
    ("NaN force", ("force_n = [100.0, 0.0]", "force_n = [nan, 0.0]"), "force_n"),
    ("inf torque", ("torque_nm = [100.0, 100.0, 100.0]", "torque_nm = [inf, 100.0, 100.0]"),
     "torque_nm"),
    ("torque of two joints", ("torque_nm = [100.0, 100.0, 100.0]", "torque_nm = [100.0, 100.0]"),
     "torque_nm"),
    ("negative pulse width", ("width_s = 0.01", "width_s = -0.01"), "width_s"),
    ("pulse edge off the step's grid", ("first_s = 0.40", "first_s = 0.40005"), "pulse start"),
    ("misspelt disturbance parameter", ("width_s = 0.01", "widht_s = 0.01"),
     "did you mean `width_s`?"),
    ("boolean as a string", ("horizontal_only = true", 'horizontal_only = "yes"'),
     "horizontal_only"),
    ("unknown disturbance kind", ('kind = "pulse"', 'kind = "gust"'), "gust"),
    ("unknown controller mode", ('mode = "pd"', 'mode = "lqr"'), "mode"),
    ("coupling typo", ('coupling = "strong"', 'coupling = "stong"'), "did you mean `strong`?"),
    ("step as a string", ("step_s = 1e-4 ", 'step_s = "1e-4" '), "step_s"),
    ("step too large", ("step_s = 1e-4 ", "step_s = 1.0 "), "step_s"),
    ("infinite stop time", ("t_end_s = 3.141592653589793", "t_end_s = inf"), "t_end_s"),
    ("unknown trajectory", ('trajectory = "circle"', 'trajectory = "square"'), "trajectory"),
    ("misspelt trajectory parameter", ("radius_m = 0.1", "radius = 0.1"),
     "did you mean `radius_m`?"),
    ("negative radius", ("radius_m = 0.1", "radius_m = -0.1"), "radius_m"),
    ("zero record_every", ("record_every = 10", "record_every = 0"), "record_every"),
    ("noise on an unknown signal", ("record_every = 10", "record_every = 10\nnoise = { x = 0.1 }"),
     "`x`"),
    ("negative noise", ("record_every = 10", "record_every = 10\nnoise = { q = -0.1 }"), "q"),
    ("unknown start", ('start = "rest"', 'start = "flying"'), "start"),
    ("unknown sources", ('start = "rest"', 'start = "rest"\nsources = "both"'), "sources"),
    ("unknown flavour", ('start = "rest"', 'start = "rest"\nfmus = "fortran"'), "fmus"),
    ("negative settle time", ('start = "rest"', 'start = "rest"\nsettle_s = -1.0'), "settle_s"),
    ("no controllers", ("[[controllers]]", "[[controllerz]]"), "controllers"),
    ("not TOML", ("[campaign]", "[campaign"), "cannot read campaign"),
]


@pytest.mark.parametrize("what, edit, named", CAMPAIGN_MUTATIONS,
                         ids=[m[0] for m in CAMPAIGN_MUTATIONS])
def test_a_broken_campaign_file_is_refused_before_any_run(tmp_path, capsys, what, edit, named):
    f = tmp_path / "campaign.toml"
    f.write_text(_edit(PAPER, *edit))
    text = _refused(capsys, RUN + ["--scenarios", str(f), "--out", str(tmp_path / "out")],
                    named)
    assert str(f) in text  # the file named, and the line where the parser has one
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("what, edit, named", [CAMPAIGN_MUTATIONS[i] for i in (0, 4, 11)],
                         ids=[CAMPAIGN_MUTATIONS[i][0] for i in (0, 4, 11)])
def test_the_campaign_command_refuses_them_too(tmp_path, capsys, what, edit, named):
    f = tmp_path / "campaign.toml"
    f.write_text(_edit(PAPER, *edit))
    _refused(capsys, ["campaign", "--scenarios", str(f), "--out", str(tmp_path / "out"),
                      "--quiet"], named)
    assert not (tmp_path / "out").exists()


def test_the_line_is_the_one_that_is_wrong(tmp_path, capsys):
    f = tmp_path / "campaign.toml"
    text = _edit(PAPER, "width_s = 0.01", "width_s = -0.01")
    f.write_text(text)
    line = next(i + 1 for i, t in enumerate(text.splitlines()) if "width_s = -0.01" in t)
    assert f"{f}:{line}: [disturbances.pulse] width_s = -0.01" in _refused(
        capsys, RUN + ["--scenarios", str(f)], "width_s")


def test_a_missing_campaign_file_is_named(tmp_path, capsys):
    _refused(capsys, RUN + ["--scenarios", str(tmp_path / "nope.toml")], "nope.toml")


def test_the_shipped_files_pass():
    from harness.experiment.schema import validate_campaign, validate_study
    from harness.studies.sweep import STUDIES
    validate_campaign(PAPER_CAMPAIGN)
    for study in sorted(STUDIES.glob("*.toml")):
        validate_study(study)


# --- study files -----------------------------------------------------------------------------

STUDY = ('[study]\nname = "s"\nbase_run = "pulse-afcafl-strong"\n[base]\nt_end_s = 0.01\n'
         '[grid]\nstep_s = [1e-4]\n')
STUDY_MUTATIONS = [
    ("unknown table", ("[grid]", "[gird]"), "did you mean `grid`?"),
    ("unknown key in [study]", ('name = "s"', 'nmae = "s"'), "did you mean `name`?"),
    ("axis naming no field", ("step_s = [1e-4]", "step = [1e-4]"), "did you mean `step_s`?"),
    ("draw of two kinds", ("[grid]", '[draws]\n"controller_parameters.Kp" = { uniform = [1.0, 2.0], '
                           'normal = [1.0, 0.1] }\n[grid]'), "exactly one"),
    ("campaign file missing", ('name = "s"', 'name = "s"\ncampaign = "nope.toml"'), "nope.toml"),
    ("controller parameter of no FMU", ("[grid]", '[grid]\n"controller_parameters.Kdd" = [1.0]'),
     "did you mean `Kd`?"),
]


@pytest.mark.parametrize("what, edit, named", STUDY_MUTATIONS, ids=[m[0] for m in STUDY_MUTATIONS])
def test_a_broken_study_file_is_refused_before_any_run(tmp_path, capsys, what, edit, named):
    f = tmp_path / "study.toml"
    f.write_text(_edit(STUDY, *edit))
    _refused(capsys, ["sweep", str(f), "--out", str(tmp_path / "out"), "--quiet"], named)
    assert not (tmp_path / "out").exists()


# --- the SSP: (what is broken, a function of the archive's members, what the error names) ---

def _members() -> dict:
    with zipfile.ZipFile(SSP) as z:
        return {n: z.read(n) for n in z.namelist()}


MEMBERS = _members() if SSP.exists() else {}
SSD = "SystemStructure.ssd"
PLANT_SET = "resources/parameters/none-afcafl_full/plant.ssv"
CONTROLLER_SET = "resources/parameters/none-afcafl_full/controller.ssv"


def _ssd(old: str, new: str, count: int = 1):
    def edit(m):
        text = m[SSD].decode()
        assert old in text, f"the mutation's target {old!r} is not in the shipped SSD"
        m[SSD] = text.replace(old, new, count).encode()
    return edit


def _member(name: str, old: bytes, new: bytes):
    def edit(m):
        assert old in m[name], f"{old!r} is not in {name}"
        m[name] = m[name].replace(old, new, 1)
    return edit


def _parameter(name: str, kind: str, value: str, member: str = CONTROLLER_SET):
    """The parameter set's value of ``name`` replaced (or added) with an ssv:kind value."""
    def edit(m):
        text = m[member].decode()
        given = re.compile(rf'<ssv:Parameter name="{re.escape(name)}">\s*<ssv:\w+ value="[^"]*" />')
        mine = f'<ssv:Parameter name="{name}"><ssv:{kind} value="{value}" />'
        if given.search(text):
            text = given.sub(mine, text, 1)
        else:
            text = text.replace("<ssv:Parameters>", f"<ssv:Parameters>{mine}</ssv:Parameter>", 1)
        m[member] = text.encode()
    return edit


def _replace_member(name, data):
    def edit(m):
        m[name] = data
    return edit


def _drop_member(name):
    def edit(m):
        del m[name]
    return edit


def _fmu_without_description(m):
    src = io.BytesIO(m["resources/ThreeLinkArm.fmu"])
    out = io.BytesIO()
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(out, "w") as b:
        for item in a.infolist():
            if item.filename != "modelDescription.xml":
                b.writestr(item, a.read(item))
    m["resources/ThreeLinkArm.fmu"] = out.getvalue()


_FIRST_CONNECTION = re.compile(r'<ssd:Connection startElement="(\w+)" startConnector="([^"]+)" '
                               r'endElement="(\w+)" endConnector="([^"]+)" />')


def _swap_first_connection(m):
    text = m[SSD].decode()
    a, x, b, y = _FIRST_CONNECTION.search(text).groups()
    m[SSD] = _FIRST_CONNECTION.sub(f'<ssd:Connection startElement="{b}" startConnector="{y}" '
                                   f'endElement="{a}" endConnector="{x}" />', text, 1).encode()


def _drive_an_input_twice(m):
    text = m[SSD].decode()
    first = _FIRST_CONNECTION.search(text)
    a, x, b, y = first.groups()
    twin = f'<ssd:Connection startElement="{a}" startConnector="{x}" endElement="{b}" ' \
           f'endConnector="{y}" />'
    m[SSD] = text.replace(first.group(0), first.group(0) + twin, 1).encode()


SSP_MUTATIONS = [
    ("garbage FMU in the archive", _replace_member("resources/ThreeLinkArm.fmu", b"garbage"),
     "component 'plant' (resources/ThreeLinkArm.fmu) is not a valid FMU"),
    ("FMU without a model description", _fmu_without_description, "'plant'"),
    ("no SSD", _drop_member(SSD), "no SystemStructure.ssd"),
    ("SSD not XML", _replace_member(SSD, b"<ssd:SystemStructureDescription"), "not XML"),
    ("component's FMU missing", _drop_member("resources/Trajectory.fmu"), "'reference'"),
    ("two components of one name", _ssd('name="controller" type=', 'name="plant" type='),
     "component 'plant' twice"),
    ("component that is no FMU", _ssd('type="application/x-fmu-sharedlibrary"',
                                      'type="application/x-ssp-definition"'), "is not an FMU"),
    ("connection to a connector the FMU lacks", _ssd('endConnector="I[1]"', 'endConnector="I[7]"'),
     "I[7]"),
    ("connection to no component", _ssd('endElement="controller"', 'endElement="controler"'),
     "no component 'controler'"),
    ("connection from an input", _swap_first_connection, "from an output to an input"),
    ("input driven twice", _drive_an_input_twice, "already driven"),
    ("connector of the wrong type", _ssd('<ssd:Connector name="I[1]" kind="input">\n'
                                         '            <ssc:Real unit="A" />',
                                         '<ssd:Connector name="I[1]" kind="input">\n'
                                         '            <ssc:Integer />'), "ssc:Integer"),
    ("connector of the wrong kind", _ssd('<ssd:Connector name="I[1]" kind="input">',
                                         '<ssd:Connector name="I[1]" kind="output">'),
     "connector 'I[1]': declared output"),
    ("unit the SSD does not define", _ssd('<ssc:Real unit="A" />', '<ssc:Real unit="mA" />'),
     "unit 'mA' is not defined"),
    ("unit of another dimension (N where the FMU says A)",
     _ssd('<ssc:Real unit="A" />', '<ssc:Real unit="N" />'), "not the same dimension"),
    ("unit definitions removed", _ssd('<ssc:Unit name="A">\n      <ssc:BaseUnit A="1" />\n'
                                      '    </ssc:Unit>', ""), "unit 'A' is not defined"),
    ("parameter naming no variable", _parameter("Kq", "Real", "1.0"), "no variable 'Kq'"),
    ("parameter of the wrong type", _parameter("Kp", "Integer", "800"), "ssv:Integer"),
    ("parameter out of the FMU's range", _parameter("Kp", "Real", "-1.0"), "range"),
    ("parameter NaN", _parameter("Kd", "Real", "NaN"), "Kd"),
    ("parameter not a number", _parameter("Kd", "Real", "fast"), "Kd"),
    ("output set as a parameter", _parameter("I[1]", "Real", "1.0"), "I[1]"),
    ("parameter given twice", _member(CONTROLLER_SET, b"<ssv:Parameters>",
                                      b'<ssv:Parameters><ssv:Parameter name="Kp"><ssv:Real '
                                      b'value="1.0" /></ssv:Parameter>'), "'Kp' twice"),
    ("boolean not true or false", _parameter("Kp", "Boolean", "yes"), "Kp"),
    ("bad stop time", _ssd('stopTime="', 'stopTime="soon'), "stopTime"),
]


def _fmu_member(m, fmu: str, old: bytes, new: bytes, count: int = 1):
    """An FMU of the archive with its modelDescription.xml edited."""
    src, out = io.BytesIO(m[fmu]), io.BytesIO()
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(out, "w") as b:
        for item in a.infolist():
            data = a.read(item)
            if item.filename == "modelDescription.xml":
                assert old in data
                data = data.replace(old, new, count)
            b.writestr(item, data)
    m[fmu] = out.getvalue()


def _controller_in_milliampere(m):
    """The controller FMU says its currents are in mA (the plant's are in A)."""
    _fmu_member(m, "resources/AfcaflController.fmu", b'unit="A"', b'unit="mA"', -1)
    _fmu_member(m, "resources/AfcaflController.fmu", b'<Unit name="A">',
                b'<Unit name="mA"><BaseUnit A="1" factor="0.001" /></Unit><Unit name="A">')


def _archive(tmp_path: Path, edit) -> Path:
    m = dict(MEMBERS)
    edit(m)
    out = tmp_path / "broken.ssp"
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:  # (stored: quick to write)
        for name, data in m.items():
            z.writestr(name, data)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("what, edit, named", SSP_MUTATIONS, ids=[m[0] for m in SSP_MUTATIONS])
def test_a_broken_ssp_is_refused_before_the_first_step(tmp_path, capsys, what, edit, named):
    f = _archive(tmp_path, edit)
    text = _refused(capsys, ["run", "--ssp", str(f), "--t-end", "0.001", "--quiet", "--out",
                             str(tmp_path / "out")], named)
    assert str(f) in text
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_units_convert_by_ssp_1_0s_factor(tmp_path):
    """A connector declared in mA of an FMU in A converts both ways (the same run); an FMU
    whose currents are in mA feeding one in A: the plant gets a thousandth."""
    from harness.engine.master import Coupling, Master
    from harness.engine.ssp import order_with, read_ssp
    from harness.experiment.runner import run_ssp
    declared = _archive(tmp_path, lambda m: (
        _ssd('<ssc:Real unit="A" />', '<ssc:Real unit="mA" />', 6)(m),
        _ssd("<ssd:Units>", '<ssd:Units><ssc:Unit name="mA"><ssc:BaseUnit A="1" '
             'factor="0.001" /></ssc:Unit>')(m)))
    _, as_shipped, _ = run_ssp(SSP, t_end_s=0.002)
    _, in_milliampere, system = run_ssp(declared, t_end_s=0.002)
    assert not system.conversions and in_milliampere.max_error_mm == as_shipped.max_error_mm
    (tmp_path / "mA").mkdir()
    converted = _archive(tmp_path / "mA", _controller_in_milliampere)
    system = read_ssp(converted, tmp_path / "x")
    assert sorted((c.target, g, o) for c, g, o in system.conversions) == [
        (f"plant.I[{i}]", pytest.approx(1e-3), 0.0) for i in (1, 2, 3)]
    sources = system.sources()
    # Gauss-Seidel, the controller first: the plant gets the current of the same point
    master = Master(system.components, system.connections, sources, Coupling(
        kind="loose", order=order_with(("controller", "plant"), sources)))
    with master:
        result = master.run(1e-4, 3e-4, ["controller.I[1]", "plant.I[1]"])
    sent, got = result.data["controller.I[1]"], result.data["plant.I[1]"]
    assert min(abs(sent)) > 1 and list(got) == pytest.approx(list(sent * 1e-3), rel=1e-12)


@pytest.mark.slow
def test_a_unit_conversion_with_strong_coupling_is_refused(tmp_path, capsys):
    f = _archive(tmp_path, _controller_in_milliampere)
    _refused(capsys, ["run", "--ssp", str(f), "--coupling", "strong", "--quiet"],
             "strong coupling solves the loop through plain connections only")


def test_ssp_files_that_are_not_archives(tmp_path, capsys):
    junk = tmp_path / "junk.ssp"
    junk.write_bytes(b"not a zip")
    _refused(capsys, ["run", "--ssp", str(junk), "--quiet"], "cannot read SSP")
    _refused(capsys, ["run", "--ssp", str(tmp_path / "none.ssp"), "--quiet"], "none.ssp")
    _refused(capsys, ["run", "--ssp", str(SSP), "--parameter-set", "nope", "--quiet"],
             "no parameter set 'nope'")


@pytest.mark.parametrize("option, named", [
    (["--start", "on_path"], "--start"), (["--fmus", "python"], "--fmus"),
    (["--scenario", "pulse"], "--scenario"), (["--fmu-dir", "x"], "--fmu-dir"),
    (["--coupling", "strong", "--gauss-seidel"], "--gauss-seidel")])
def test_options_that_cannot_apply_to_an_ssp_are_refused(capsys, option, named):
    _refused(capsys, ["run", "--ssp", str(SSP), "--quiet", *option], named)


@pytest.mark.parametrize("argv, named", [
    (["bench", "--repeats", "0"], "--repeats"), (["sweep", "x.toml", "--workers", "-1"],
                                                 "--workers"),
    (["run", "--scenario", "none", "--controller", "pd", "--initial-passes", "0"],
     "--initial-passes"), (["campaign", "--workers", "two"], "--workers")])
def test_counts_below_one_are_refused_by_the_parser(capsys, argv, named):
    """A repeat count, a number of workers or passes must be a whole number >= 1 (bench
    --repeats 0 was an internal error: a median of nothing)."""
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert named in err, err


# --- every real parameter of every FMU, NaN or inf ----------------------------------------------

def _real_parameters(fmu: Path):
    return [v.name for v in read_model_description(str(fmu)).modelVariables
            if v.causality == "parameter" and v.type == "Real" and v.variability != "constant"]


@pytest.mark.slow
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_every_real_parameter_nan_or_inf_in_a_campaign_file_is_refused(tmp_path, capsys, flavour):
    plant, controller = fmu_paths(flavour, cli.FMU_DIR)
    f = tmp_path / "campaign.toml"
    checked = 0
    for table, fmu in (("plant_parameters", plant), ("controller_parameters", controller)):
        names = _real_parameters(fmu)
        assert len(names) >= 10  # (the names come from the model description)
        for i, name in enumerate(names):
            value = ("nan", "inf", "-inf")[i % 3]
            f.write_text(_edit(PAPER, "controller_parameters = { Kp = 800.0, Kd = 600.0 }",
                               f'fmus = "{flavour}"\n{table} = {{ "{name}" = {value} }}'))
            _refused(capsys, RUN + ["--scenarios", str(f)], name)
            checked += 1
    assert checked >= 30


@pytest.mark.slow
@pytest.mark.parametrize("component", ["plant", "controller", "reference", "disturbance"])
def test_every_real_parameter_nan_or_inf_in_an_ssp_is_refused(tmp_path, capsys, component):
    member = f"resources/parameters/none-afcafl_full/{component}.ssv"
    with zipfile.ZipFile(SSP) as z:
        source = re.search(rf'name="{component}" type="[^"]+" source="([^"]+)"',
                           z.read(SSD).decode())[1]
        (tmp_path / "fmu").write_bytes(z.read(source))
    names = _real_parameters(tmp_path / "fmu")
    assert names
    for i, name in enumerate(names):
        value = ("NaN", "INF", "-INF")[i % 3]
        _refused(capsys, ["run", "--ssp", str(_archive(tmp_path, _parameter(
            name, "Real", value, member))), "--quiet"], name)


# --- the handler ------------------------------------------------------------------------------

def test_a_bug_says_so_and_where_to_report_it(monkeypatch, capsys):
    def broken(args):
        return {}["no such key"]
    monkeypatch.setattr(cli, "cmd_analyze", broken)
    monkeypatch.setattr(cli, "_add_analyze", _analyze_with(broken))
    code = cli.main(["analyze"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "internal error: KeyError" in err and "a bug in afcafl" in err and "--debug" in err
    assert cli.main(["analyze", "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err  # --debug shows it


def _analyze_with(func):
    def add(sub):
        sub.add_parser("analyze").set_defaults(func=func)
    return add


def test_a_campaign_stopped_by_bad_input_keeps_its_runs_and_names_the_missing(
        tmp_path, monkeypatch, capsys):
    from harness.studies import campaign

    def stops_after_one(scenarios, out_dir, *args, **kwargs):
        (Path(out_dir) / "runs" / scenarios[0].run_id).mkdir(parents=True)
        (Path(out_dir) / "runs" / scenarios[0].run_id / "run.json").write_text("{}")
        raise BadInput("the FMU of the second run is gone")
    monkeypatch.setattr(campaign, "run_campaign", stops_after_one)
    text = _refused(capsys, ["campaign", "--out", str(tmp_path), "--quiet"],
                    "the FMU of the second run is gone")
    assert "kept 1 of 20 runs" in text and "missing: " in text
    assert "none-pd-loose" not in text.partition("missing: ")[2]  # the one kept
    assert "spring-afc_model-loose" in text.partition("missing: ")[2]
    assert (tmp_path / "runs" / "none-pd-loose" / "run.json").is_file()
