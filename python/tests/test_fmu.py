"""The controller FMU (`export --format fmu`), checked by an independent FMI implementation (FMPy)."""

import csv
import importlib.util
import os
import shutil

import pytest

import ehatune
from conftest import DEFAULT, SMALL, cli


def need_fmpy():
    if importlib.util.find_spec("fmpy") is None:
        if os.environ.get("EHATUNE_REQUIRE_EXAMPLES"):
            pytest.fail("fmpy is not installed (CI installs it: pip install fmpy)")
        pytest.skip("fmpy is not installed")


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu") / "run"
    return ehatune.tune(DEFAULT, out=d, set=SMALL, threads=2)


def replay(fmu: str, trace: str) -> tuple:
    """Feeds the trace's x_ref_m and x_meas_m to the FMU sample by sample; its u_v against the trace's."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(fmu)
    unzipped = extract(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="controller")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    step = md.defaultExperiment.stepSize
    got, want = [], []
    with open(trace, newline="") as fh:
        for r in csv.DictReader(fh):
            f.setReal([vr["x_ref_m"], vr["x_meas_m"]], [float(r["x_ref_m"]), float(r["x_meas_m"])])
            got.append(f.getReal([vr["u_v"]])[0])
            want.append(float(r["u_v"]))
            f.doStep(currentCommunicationPoint=float(r["t_s"]), communicationStepSize=float(step))
    kp = f.getReal([vr["kp_v_per_m"]])[0]
    f.terminate()
    f.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    return got, want, kp


def test_fmpy_validates_the_controller_fmu(tuned, tmp_path):
    need_fmpy()
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = ehatune.Run(tuned).export("fmu", out=tmp_path / "c.fmu")
    assert validate_fmu(fmu) == []
    md = read_model_description(fmu)
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    assert float(md.defaultExperiment.stepSize) == 0.001
    ports = {v.name: (v.causality, v.unit) for v in md.modelVariables}
    assert ports["x_ref_m"] == ("input", "m") and ports["x_meas_m"] == ("input", "m")
    assert ports["u_v"] == ("output", "V")
    assert ports["kp_v_per_m"] == ("parameter", "V/m")
    best = ehatune.Run(tuned).best
    kp = next(v for v in md.modelVariables if v.name == "kp_v_per_m")
    assert float(kp.start) == best["controller"]["kp"]


@pytest.mark.parametrize("scenario", [0, 4, 7])
def test_the_fmu_fed_a_trace_gives_the_traces_command_sample_for_sample(tuned, tmp_path, scenario):
    need_fmpy()
    fmu = ehatune.Run(tuned).export("fmu", out=tmp_path / "c.fmu")
    trace = tmp_path / "t.csv"
    cli("simulate", str(DEFAULT), "--controller", tuned, "--scenario", str(scenario), "--trace", str(trace))
    got, want, kp = replay(fmu, str(trace))
    assert len(got) == 5001
    assert any(abs(u) > 0.01 for u in want), "the scenario moves the controller"
    assert got == want
    assert kp == ehatune.Run(tuned).best["controller"]["kp"]


def test_the_fmu_refuses_another_guid_and_setting_a_gain(tuned, tmp_path):
    need_fmpy()
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = ehatune.Run(tuned).export("fmu", out=tmp_path / "c.fmu")
    md = read_model_description(fmu)
    d = extract(fmu)
    wrong = FMU2Slave(guid="{not-this-one}", unzipDirectory=d, modelIdentifier="ehatune_controller", instanceName="w")
    with pytest.raises(Exception):
        wrong.instantiate()
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="ehatune_controller", instanceName="c")
    f.instantiate()
    kp = next(v.valueReference for v in md.modelVariables if v.name == "kp_v_per_m")
    with pytest.raises(Exception):
        f.setReal([kp], [1.0])
    f.freeInstance()
    shutil.rmtree(d, ignore_errors=True)


def test_without_a_c_compiler_the_export_says_what_is_missing(tuned, tmp_path):
    out = cli("export", tuned, "--format", "fmu", "--out", str(tmp_path / "x.fmu"), check=False,
              env={"CC": "/nonexistent/cc"})
    assert out.returncode == 2 and "C compiler" in out.stderr and "/nonexistent/cc" in out.stderr
    assert not (tmp_path / "x.fmu").exists()


def open_slave(path: str, name: str):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(path)
    d = extract(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    return f, {v.name: v.valueReference for v in md.modelVariables}, d


def closed_loop(controller: str, plant: str, trace: str) -> tuple:
    """The two FMUs in a loop (controller first in each step), the reference and disturbances
    from the trace; the number of samples identical in every signal, of how many."""
    ctrl, cv, cd = open_slave(controller, "controller")
    pl, pv, pd = open_slave(plant, "plant")
    same = total = 0
    with open(trace, newline="") as fh:
        for r in csv.DictReader(fh):
            t = float(r["t_s"])
            xm, xmeas, dp, v = pl.getReal([pv["x_m"], pv["x_meas_m"], pv["dp_pa"], pv["v_m_s"]])
            ctrl.setReal([cv["x_ref_m"], cv["x_meas_m"]], [float(r["x_ref_m"]), xmeas])
            u = ctrl.getReal([cv["u_v"]])[0]
            pl.setReal([pv["u_v"], pv["f_dis_n"], pv["q_dis_m3_s"]], [u, float(r["f_dis_n"]), float(r["q_dis_m3_s"])])
            got = (xm, xmeas, dp, v, u)
            want = tuple(float(r[k]) for k in ("x_m", "x_meas_m", "dp_pa", "v_m_s", "u_v"))
            same += got == want
            total += 1
            ctrl.doStep(t, 0.001)
            pl.doStep(t, 0.001)
    for f, d in ((ctrl, cd), (pl, pd)):
        f.terminate()
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return same, total


def test_fmpy_validates_the_plant_fmu(tuned, tmp_path):
    need_fmpy()
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    p = tmp_path / "p.fmu"
    out = cli("export", tuned, "--format", "fmu", "--plant", "--out", str(p))
    assert "plant FMU" in out.stdout
    assert validate_fmu(str(p)) == []
    md = read_model_description(str(p))
    ports = {v.name: (v.causality, v.unit) for v in md.modelVariables}
    for name, unit in (("u_v", "V"), ("f_dis_n", "N"), ("q_dis_m3_s", "m3/s")):
        assert ports[name] == ("input", unit)
    for name, unit in (("x_m", "m"), ("x_meas_m", "m"), ("dp_pa", "Pa"), ("v_m_s", "m/s")):
        assert ports[name] == ("output", unit)


@pytest.mark.parametrize("sets", [
    ["reference.steps=[{time_s=0.0,size=0.01},{time_s=2.0,size=-0.000003}]"],
    ["reference.steps=[{time_s=0.0,size=0.003}]", "disturbance.flow.steps=[{time_s=2.0,size=-2e-8}]"],
])
def test_the_two_fmus_in_a_loop_reproduce_simulate_sample_for_sample(tuned, tmp_path, sets):
    need_fmpy()
    c, p, trace = tmp_path / "c.fmu", tmp_path / "p.fmu", tmp_path / "t.csv"
    cli("export", tuned, "--format", "fmu", "--out", str(c))
    cli("export", tuned, "--format", "fmu", "--plant", "--out", str(p))
    args = ["simulate", str(DEFAULT), "--controller", tuned, "--trace", str(trace)]
    for s in sets:
        args += ["--set", s]
    cli(*args)
    same, total = closed_loop(str(c), str(p), str(trace))
    assert total == 5001 and same == total, f"{total - same} of {total} samples differ"


def test_the_plant_fmu_refuses_a_step_that_is_not_whole_samples(tuned, tmp_path):
    need_fmpy()
    p = tmp_path / "p.fmu"
    cli("export", tuned, "--format", "fmu", "--plant", "--out", str(p))
    pl, pv, d = open_slave(str(p), "plant")
    with pytest.raises(Exception):
        pl.doStep(0.0, 0.0015)
    pl.doStep(0.0, 0.002)
    pl.freeInstance()
    shutil.rmtree(d, ignore_errors=True)


@pytest.mark.parametrize("experiment", ["nl-p.toml", "p585.toml", "nl-i.toml", "pi.toml"])
def test_the_papers_controllers_and_plant_in_a_loop_reproduce_simulate(tmp_path, experiment):
    need_fmpy()
    from conftest import REPO

    e = str(REPO / "experiments" / "paper" / experiment)
    c, p, trace = tmp_path / "c.fmu", tmp_path / "p.fmu", tmp_path / "t.csv"
    assert "controller FMU" in cli("fmu", e, "--out", str(c)).stdout
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(c)) == []
    assert "plant FMU" in cli("fmu", e, "--plant", "--out", str(p)).stdout
    cli("simulate", e, "--trace", str(trace))
    same, total = closed_loop(str(c), str(p), str(trace))
    assert total > 1000 and same == total, f"{experiment}: {total - same} of {total} samples differ"


def test_fmu_refuses_to_overwrite_its_experiment(tmp_path):
    from conftest import REPO

    e = tmp_path / "e.toml"
    e.write_text((REPO / "experiments" / "paper" / "nl-p.toml").read_text())
    out = cli("fmu", str(e), "--out", str(e), check=False)
    assert out.returncode == 2 and "nl-p" in e.read_text()
