"""``ftc identify`` on the UR10e logs (identified on the 50 s file, validated on the two
others), the shipped config/ur10e_identified.yaml against what the command writes, the
identified model's physical consistency, and bad input."""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from ftc_control.cli.main import main
from ftc_control.core.dynamics import identification as ID
from ftc_control.core.simulation.scenario import config_dir
from ftc_control.offline_observation import CsvColumns
from ftc_control.errors import FtcParameterError
from ftc_control.offline_observation import identify as IF

UR = "ur10e-mamedov2020"
FIT = "ur-20_02_12-50sec_12harm.csv"
VALIDATION = ("ur-20_01_17-ptp_10_points.csv", "ur-20_01_22-joint_1.csv")
#: Drive gains (N·m/A) of the dataset's SOURCE.md: torque = gain x actual_current.
GAINS = "10.0,10.6956,8.4566,9.0029,9.4800,10.1232"
COLS = ["--position-cols", "1-6", "--velocity-cols", "7-12", "--effort-cols", "13-18",
        "--effort-scale", GAINS]
CSV = CsvColumns(position_cols=list(range(1, 7)), velocity_cols=list(range(7, 13)),
                 effort_cols=list(range(13, 19)))


def _command(data: Path, out: Path) -> list[str]:
    """The command that wrote config/ur10e_identified.yaml (docs/identification.md; the
    cutoff of 3.1 Hz given: the log's own choice, 8 Hz, validates 1 % worse on joint_1)."""
    return ["identify", str(data / UR / FIT), "--params", str(config_dir() / "ur10e_kalman.yaml"),
            "--urdf", str(data / UR / "ur10e.urdf"), "--output", str(out), *COLS, "--cutoff",
            "3.1", "--quiet"]


@pytest.fixture(scope="module")
def written(tmp_path_factory):  # noqa: ANN001, ANN201
    from conftest import SHARED_DATA
    if not (SHARED_DATA / UR / FIT).is_file():
        pytest.skip(f"shared data not found at {SHARED_DATA}")
    out = tmp_path_factory.mktemp("identify") / "ur10e_identified.yaml"
    assert main(_command(SHARED_DATA, out)) == 0
    return SHARED_DATA, out


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+\.\d+(?:e[-+]?\d+)?", text)]


def test_shipped_file_is_what_the_command_writes(written) -> None:  # noqa: ANN001
    """config/ur10e_identified.yaml and .urdf equal the command's output (numbers to 1e-3
    relative or 5e-5 absolute, everything else exactly). The fit stops at its evaluation
    limit with the cost still moving at 4e-6 relative over its last fifth, so its parameters
    carry the machine's floating-point path (BLAS kernels differ between processors): on
    this kind of machine they came out up to 1.2e-4 relative from the shipped ones, which
    another machine wrote, and the weakly determined products of inertia (1e-4 kg·m² and
    less) up to 2.3e-5 kg·m² apart. What the model predicts is tested on the validation
    logs below."""
    _, out = written
    for suffix in (".yaml", ".urdf"):
        got = out.with_suffix(suffix).read_text()
        shipped = (config_dir() / f"ur10e_identified{suffix}").read_text()
        strip = r"-?\d+\.\d+(?:e[-+]?\d+)?"
        assert re.sub(strip, "#", got) == re.sub(strip, "#", shipped)
        np.testing.assert_allclose(_numbers(got), _numbers(shipped), rtol=1e-3, atol=5e-5)
    assert out.with_suffix(".md").is_file() and out.with_suffix(".png").is_file()


def test_identified_ur10e_predicts_the_validation_logs(written, capsys) -> None:  # noqa: ANN001
    """Pooled torque RMS at most 0.3 x the URDF's on each validation file, and no joint worse
    than the URDF's (the issue's target)."""
    data, _ = written
    setup = IF.load_setup(config_dir() / "ur10e_identified.yaml")
    spec = ID.FilterSpec(**{k: v for k, v in IF.spec_of(config_dir() / "ur10e_identified.yaml")
                            .items() if k in ("cutoff_hz", "order", "velocity_zero")})
    for name in VALIDATION:
        val = IF.validate_file(data / UR / name, setup, csv=CSV, effort_scale=GAINS, spec=spec)
        ru, ri = val.rms("urdf"), val.rms("identified")
        assert val.pooled("identified") <= 0.3 * val.pooled("urdf"), (name, ri, ru)
        assert np.all(ri <= ru), (name, ri / ru)
    # the command says the same
    assert main(["identify", "--validate", str(data / UR / VALIDATION[1]), "--params",
                 str(config_dir() / "ur10e_identified.yaml"), *COLS]) == 0
    text = capsys.readouterr().out
    assert "pooled" in text and "shoulder_pan_joint" in text


def test_identified_ur10e_is_physically_consistent() -> None:
    """Each body of the shipped identified URDF: mass > 0, inertia about the centre of mass
    positive definite, triangle inequality; armature and friction >= 0."""
    setup = IF.load_setup(config_dir() / "ur10e_identified.yaml")
    params = ID.urdf_parameters(setup.model)
    for pi in params.inertial:
        c = ID.consistency(pi)
        assert c["mass"] > 0
        assert c["principal"][0] > 0
        ev = c["principal"]
        assert ev[0] + ev[1] > ev[2] and ev[0] + ev[2] > ev[1] and ev[1] + ev[2] > ev[0]
    assert np.all(params.armature >= 0) and np.all(params.viscous_friction >= 0)
    assert np.all(params.coulomb_friction >= 0)
    # the URDF's inertials of every link that changed are recorded in the identified URDF
    text = (config_dir() / "ur10e_identified.urdf").read_text()
    before = IF.original_inertials(text)
    assert before and "upper_arm_link" in before
    ET.fromstring(text.split("\n", 1)[1])   # valid XML


def test_identified_file_is_a_params_file_for_every_node() -> None:
    """The observer's and the other nodes' tables take the identified model (/** keys)."""
    from ftc_control.core.simulation import scenario as S
    from ftc_control.offline_observation import load_observer_settings

    path = config_dir() / "ur10e_identified.yaml"
    doc = yaml.safe_load(path.read_text())
    settings = load_observer_settings(path)
    assert settings.joints[0] == "shoulder_pan_joint"
    shared = doc["/**"]["ros__parameters"]
    for node, prefix in (("plant_simulator", "model"), ("ftc_controller", "nominal_model"),
                         ("velocity_observer", "nominal_model")):
        values = S.flatten(shared)
        values = {k: v for k, v in values.items() if k in {s.name for s in S.TABLES[node]}}
        if node == "plant_simulator":
            values["initial_position"] = [0.0, -1.57, 0.0, -1.57, 0.0, 0.0]
            values["initial_velocity"] = [0.0] * 6
            values["disturbance.amplitude"] = [0.0] * 6
        if node == "ftc_controller":
            values.update({"reference.amplitude": [0.0] * 6, "reference.phase": [0.0] * 6,
                           "reference.offset": [0.0, -1.57, 0.0, -1.57, 0.0, 0.0],
                           **{k: [1.0] * 6 for k in ("k1", "k2", "k3", "kp", "kd")}})
        checked = S.validate_node(node, values, (path.parent,))
        model = S.model_of(checked, prefix)
        np.testing.assert_allclose(model.armature, shared[prefix]["armature"])
        np.testing.assert_allclose(model.offset, shared[prefix]["torque_offset"])


def _cli_error(args: list[str], capsys) -> str:  # noqa: ANN001
    assert main(args) == 2
    return capsys.readouterr().err


def test_bad_input_names_the_problem(shared_data, tmp_path, capsys) -> None:  # noqa: ANN001
    data = shared_data / UR
    base = ["--params", str(config_dir() / "ur10e_kalman.yaml"), "--urdf",
            str(data / "ur10e.urdf"), "--quiet"]
    # a log without torques
    err = _cli_error(["identify", str(data / FIT), *base, "-o", str(tmp_path / "a.yaml"),
                      "--position-cols", "1-6"], capsys)
    assert "no joint torques" in err and "--effort-cols" in err
    # too little excitation: only joint 1 moves
    err = _cli_error(["identify", str(data / VALIDATION[1]), *base, "-o",
                      str(tmp_path / "b.yaml"), *COLS], capsys)
    assert "too little excitation" in err and "wrist_1_joint" in err
    # a condition number above the stated limit names the weakest parameters
    err = _cli_error(["identify", str(data / FIT), *base, "-o", str(tmp_path / "c.yaml"), *COLS,
                      "--max-condition", "5"], capsys)
    assert "above the limit 5" in err and "not identifiable from this motion:" in err
    # a URDF whose joints are not the log's
    panda = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
    from ftc_control.core.dynamics.urdf import resolve_package_uri
    err = _cli_error(["identify", str(data / FIT), "--params",
                      str(config_dir() / "panda_observer.yaml"), "--urdf",
                      str(resolve_package_uri(panda)), "-o", str(tmp_path / "d.yaml"), *COLS,
                      "--quiet"], capsys)
    assert "panda_joint" in err and "URDF's joints" in err
    assert not any(tmp_path.iterdir())   # nothing half-written


def test_non_finite_rows_are_skipped_and_counted(shared_data, tmp_path, capsys) -> None:  # noqa: ANN001
    lines = (shared_data / UR / FIT).read_text().splitlines()
    for k in (1000, 2000, 3000):
        cells = lines[k].split(",")
        cells[14] = "nan"
        lines[k] = ",".join(cells)
    log = tmp_path / "log.csv"
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "id.yaml"
    assert main(["identify", str(log), "--params", str(config_dir() / "ur10e_kalman.yaml"),
                 "--urdf", str(shared_data / UR / "ur10e.urdf"), "-o", str(out), *COLS,
                 "--quiet", "--no-figure"]) == 0
    text = capsys.readouterr().out
    assert "3 with a non-finite value" in text
    assert "3 with a non-finite value" in out.read_text()


def _bag(path: Path, log, effort: bool) -> Path:  # noqa: ANN001
    from ftc_control.bags.writer import OfflineBagWriter
    from ftc_control.messages.joint_state import JointStateEncoder
    from ftc_testing import panda_log as PL

    enc = JointStateEncoder(list(PL.JOINTS) + ["panda_finger_joint1"])
    with OfflineBagWriter(path) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(log.t.size):
            ns = int(round(log.t[k] * 1e9)) + 5_000_000_000
            bag.write("/joint_states", ns, enc.encode(
                ns, np.append(log.q[k], 0.02), np.zeros(0),
                np.append(log.tau[k], 0.0) if effort else np.zeros(0)))
    return path


def test_a_bag_with_efforts_and_one_without(tmp_path, capsys) -> None:  # noqa: ANN001
    """A Panda bag (JointState with effort, a finger joint beside the arm's, as a driver
    records it): identified from the effort field; the same bag without efforts is refused."""
    from ftc_testing import panda_log as PL

    log = PL.panda_log(12.0)
    out = tmp_path / "panda_identified.yaml"
    assert main(["identify", str(_bag(tmp_path / "bag", log, True)), "--params",
                 str(config_dir() / "panda_observer.yaml"), "-o", str(out), "--quiet",
                 "--no-figure"]) == 0
    text = capsys.readouterr().out
    assert "12000 samples" in text and "pooled" in text
    setup = IF.load_setup(out)
    truth = ID.urdf_parameters(PL.true_model())
    np.testing.assert_allclose(ID.urdf_parameters(setup.model).torque_offset,
                               truth.torque_offset, atol=0.05)
    err = _cli_error(["identify", str(_bag(tmp_path / "bag2", log, False)), "--params",
                      str(config_dir() / "panda_observer.yaml"), "-o",
                      str(tmp_path / "x.yaml"), "--quiet"], capsys)
    assert "no joint torques" in err and "effort" in err


# --- --plant keep | identified -----------------------------------------------------------------

def _scenario_input(tmp_path: Path) -> Path:
    """config/panda_trajectory.yaml in a folder of its own: a shared URDF under /**, the
    nominal friction under /**, the plant's model errors (payload, friction) in its section."""
    src = tmp_path / "in"
    src.mkdir()
    path = src / "scenario.yaml"
    path.write_text((config_dir() / "panda_trajectory.yaml").read_text())
    return path


def test_plant_keep_leaves_the_plant_and_identifies_what_the_controller_believes(tmp_path) -> None:  # noqa: ANN001
    """--plant keep: the written file parses (load_scenario); the plant's parameters (its
    URDF from the input's /**, its payload and friction) are the input's, its section the
    input's own keys unchanged; the controller's and the observer's model is the identified
    one: the model --plant identified gives every node, the plant included."""
    from ftc_control.core.simulation import scenario as S
    from ftc_testing import panda_log as PL

    params = _scenario_input(tmp_path)
    bag = _bag(tmp_path / "bag", PL.panda_log(8.0), True)
    outs = {}
    for mode in ("keep", "identified"):
        outs[mode] = tmp_path / "out" / f"{mode}.yaml"
        assert main(["identify", str(bag), "--params", str(params), "-o", str(outs[mode]),
                     "--plant", mode, "--cutoff", "3", "--quiet", "--no-figure"]) == 0
    before = S.load_scenario(params).params
    keep = S.load_scenario(outs["keep"]).params
    ident = S.load_scenario(outs["identified"]).params
    assert keep["plant_simulator"] == before["plant_simulator"]
    doc_in = yaml.safe_load(params.read_text())
    own_in = doc_in["plant_simulator"]["ros__parameters"]
    own_out = yaml.safe_load(outs["keep"].read_text())["plant_simulator"]["ros__parameters"]
    assert {k: own_out[k] for k in own_in} == own_in
    assert set(own_out) - set(own_in) == {"urdf_path"}        # the shared one, made its own
    assert own_out["urdf_path"] == doc_in["/**"]["ros__parameters"]["urdf_path"]
    identified = ID.urdf_parameters(S.model_of(ident["plant_simulator"], "model")).vector()
    for node in ("ftc_controller", "velocity_observer"):
        assert keep[node]["urdf_path"].endswith("keep.urdf")
        got = ID.urdf_parameters(S.model_of(keep[node], "nominal_model")).vector()
        np.testing.assert_allclose(got, identified, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(
            ID.urdf_parameters(S.model_of(ident[node], "nominal_model")).vector(), identified,
            rtol=1e-6, atol=1e-9)
    plant = ID.urdf_parameters(S.model_of(keep["plant_simulator"], "model")).vector()
    assert not np.allclose(plant, identified, rtol=1e-3)
    assert "--plant keep" in outs["keep"].read_text().split("/**")[0]


def test_plant_keep_copies_keys_this_version_does_not_know(tmp_path) -> None:  # noqa: ANN001
    """The plant keys of another branch (engine, mjcf_path, command_topic) are copied as they
    are with keep (a relative mjcf_path made absolute when the output is in another folder),
    and --plant identified drops mjcf_path (the plant is the identified URDF)."""
    from types import SimpleNamespace

    src = tmp_path / "in"
    src.mkdir()
    (src / "arm.xml").write_text("<mujoco/>")
    doc = yaml.safe_load((config_dir() / "panda_trajectory.yaml").read_text())
    plant = doc["plant_simulator"]["ros__parameters"]
    plant.update({"engine": "mujoco", "mjcf_path": "arm.xml",
                  "command_topic": "/effort_controller/commands"})
    params = src / "scenario.yaml"
    params.write_text(yaml.safe_dump(doc, sort_keys=False))
    setup = IF.load_setup(params)
    ident = SimpleNamespace(setup=setup, params=ID.urdf_parameters(setup.model))
    same = IF.identified_document(ident, "x.urdf", "keep", src)["plant_simulator"]
    assert same["ros__parameters"] == {**plant, "urdf_path": doc["/**"]["ros__parameters"][
        "urdf_path"]}
    moved = IF.identified_document(ident, "x.urdf", "keep", tmp_path)["plant_simulator"]
    assert moved["ros__parameters"]["mjcf_path"] == str((src / "arm.xml").resolve())
    assert moved["ros__parameters"]["engine"] == "mujoco"
    dropped = IF.identified_document(ident, "x.urdf", "identified", src)
    assert "mjcf_path" not in dropped["plant_simulator"]["ros__parameters"]
    assert dropped["plant_simulator"]["ros__parameters"]["engine"] == "mujoco"
    assert dropped["/**"]["ros__parameters"]["urdf_path"] == "x.urdf"
    with pytest.raises(FtcParameterError, match="expected one of identified, keep"):
        IF.identified_document(ident, "x.urdf", "mujoco", src)


@pytest.mark.parametrize("value", ["mujoco", "Keep", ""])
def test_bad_plant_value_is_refused_with_the_choices(value, tmp_path, capsys) -> None:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(["identify", "log.csv", "--params", "p.yaml", "-o", str(tmp_path / "o.yaml"),
              "--plant", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"invalid choice: '{value}'" in err and "'identified', 'keep'" in err
