"""``ftc identify`` without the command line: a log with torques in, an identified model out.

:func:`identify_file` reads a bag or CSV log like ``ftc observe``
(:func:`~ftc_control.offline_observation.read.read_log`; efforts from a bag's JointState
``effort`` or CSV columns, times ``effort_scale``), runs the params file's time base
(repeated samples skipped, host stamps repaired: the instants the observer sees), and
identifies the model of the params file's URDF and joints
(:mod:`ftc_control.core.dynamics.identification`). :func:`write_identified` writes
IDENTIFIED.yaml (the params file with the identified friction, armature and offset, the
URDF pointing at IDENTIFIED.urdf) and IDENTIFIED.urdf (the URDF with the identified
inertials). :func:`validate_file` predicts another log's torques with an identified file,
beside the URDF's.
"""
from __future__ import annotations

import copy
import json
import math
import os
import re
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import yaml

from ftc_control.core.dynamics import identification as ID
from ftc_control.core.observers import timebase as T
from ftc_control.core.simulation import scenario as S
from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_control.offline_observation.log import JointLog
from ftc_control.offline_observation.read import read_log

__all__ = ["MAX_CONDITION", "PLANT_MODES", "Setup", "TorqueLog", "Identified", "Validation", "load_setup",
           "read_torques", "identify_file", "write_identified", "validate_file",
           "identified_urdf", "original_inertials"]

#: Default limit on the condition number of the log's (column-scaled) base regressor.
MAX_CONDITION = 1.0e4
#: Sections that hold a robot model, in the order one is picked for the identification.
_SECTIONS = ("velocity_observer", "ftc_controller", "plant_simulator")
_PREFIX = {"velocity_observer": "nominal_model", "ftc_controller": "nominal_model",
           "plant_simulator": "model"}
#: What the identification replaces in a params file (merged into the URDF or fitted).
_MODEL_KEYS = ("viscous_friction", "coulomb_friction", "armature", "torque_offset",
               "coulomb_velocity", "payload", "links", "inertia")
_TAG = "ftc-identify"


@dataclass(frozen=True, eq=False)
class Setup:
    """The model to identify, from a params file.

    Attributes
    ----------
    path : Path
    doc : dict
        The parsed params file.
    section : str
        The node section whose model is used (velocity_observer, ftc_controller or
        plant_simulator).
    params : dict
        That section's checked parameters (shared ``/**`` keys merged in).
    model : UrdfModel
        Its model (``nominal_model.*``, or ``model.*`` for the plant): the prior.
    timebase : TimebaseConfig
    """

    path: Path
    doc: dict
    section: str
    params: dict
    model: Any
    timebase: T.TimebaseConfig

    @property
    def joints(self) -> tuple[str, ...]:
        """The model's joints, in the params file's order."""
        return tuple(self.params["joints"])


def load_setup(params: str | Path, urdf: str | Path | None = None,
               section: str | None = None) -> Setup:
    """The params file's URDF model and time base.

    Parameters
    ----------
    params : str or Path
        A ROS 2 params file with a URDF (``urdf_path`` or ``robot_description``).
    urdf : str or Path, optional
        A URDF file used instead of the params file's.
    section : str, optional
        The node whose model to take (default: the first of velocity_observer,
        ftc_controller and plant_simulator the file has a section for).

    Raises
    ------
    FtcParameterError
        No such file, no section with a model, no URDF, or a bad parameter.
    """
    path = Path(params)
    doc = S.read_params_file(path)
    if not isinstance(doc, Mapping):
        raise FtcParameterError("params", f"{path}: expected a ROS 2 params file")
    doc = dict(doc)
    if section is None:
        section = next((s for s in _SECTIONS if S.node_key(doc, s)), "velocity_observer")
    elif section not in _SECTIONS:
        raise FtcParameterError("section", f"expected one of {', '.join(_SECTIONS)}, got "
                                           f"{section!r}")
    table = {sp.name for sp in S.TABLES[section]}
    values = {k: v for k, v in S.node_section(doc, "/**", path).items() if k in table}
    key = S.node_key(doc, section)
    if key is not None:
        values.update(S.node_section(doc, key, path))
    if urdf is not None:
        values.pop("robot_description", None)
        values["urdf_path"] = str(Path(urdf).resolve())
    if not S.uses_urdf(values):
        raise FtcParameterError("urdf_path", f"{path}: the {section} section names no URDF "
                                             "(urdf_path or robot_description); ftc identify "
                                             "fits a URDF's inertials (give one with --urdf)")
    checked = S.validate_node(section, values, (path.resolve().parent,))
    model = S.model_of(checked, _PREFIX[section])
    tb = S.timebase_config(checked) if section == "velocity_observer" else \
        T.TimebaseConfig(repeats="skip", clock="auto")
    return Setup(path, doc, section, checked, model, tb)


@dataclass(frozen=True, eq=False)
class TorqueLog:
    """A log's accepted samples with torques (N of them).

    Attributes
    ----------
    source : Path
    t : ndarray, shape (N,)
        The time base's instants (s).
    q, tau : ndarray, shape (N, n)
    v : ndarray, shape (N, n) or None
        Logged velocities, when the log has them (and they are used).
    reset : ndarray of bool, shape (N,)
    rows_in : int
        Samples in the log.
    skipped : int
        Samples the time base skipped (repeated, duplicate or non-finite stamps).
    effort_scale : ndarray, shape (n,)
    """

    source: Path
    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    v: np.ndarray | None
    reset: np.ndarray
    rows_in: int
    skipped: int
    effort_scale: np.ndarray


def parse_scale(text: str | Sequence[float] | None, n: int) -> np.ndarray:
    """``--effort-scale``: one factor, or one per joint (``K1,K2,...``).

    Raises
    ------
    FtcParameterError
        Naming ``--effort-scale``.
    """
    if text is None:
        return np.ones(n)
    try:
        vals = ([float(x) for x in text.split(",")] if isinstance(text, str)
                else [float(x) for x in text])
    except ValueError:
        raise FtcParameterError("--effort-scale", f"expected numbers K1,K2,... (one per joint, "
                                                  f"or one for all), got {text!r}") from None
    if len(vals) == 1:
        vals = vals * n
    if len(vals) != n or not all(math.isfinite(v) and v != 0 for v in vals):
        raise FtcParameterError("--effort-scale", f"expected {n} finite non-zero factors (one "
                                                  f"per joint) or one, got {text!r}")
    return np.array(vals)


def read_torques(source: str | Path, setup: Setup, *, fmt: str = "auto",
                 topic: str = "/joint_states", csv: Any = None,
                 effort_scale: Any = None, velocities: str = "auto") -> TorqueLog:
    """Read a log's positions and torques for the setup's joints, through the time base.

    Parameters
    ----------
    velocities : {"auto", "log", "positions"}
        auto: the log's velocities where it has them for every sample, else the positions'.

    Raises
    ------
    FtcInputError
        No torques in the log, joints the log lacks, no usable samples.
    """
    src = Path(source)
    n = len(setup.joints)
    try:
        log: JointLog = read_log(src, setup.joints, fmt=fmt, topic=topic, csv=csv)
    except FtcInputError as exc:
        if "joint" in str(exc):
            raise FtcInputError(f"{exc} -- the URDF's joints ({setup.model.source}) are "
                                f"{list(setup.joints)}: the log must have each of them "
                                "(CSV: --names and --position-cols)") from None
        raise
    if log.effort is None or not np.isfinite(log.effort).any():
        raise FtcInputError(f"{src}: the log has no joint torques for {list(setup.joints)} "
                            "(a bag's JointState effort field is empty; for a CSV give "
                            "--effort-cols, and --effort-scale for currents): ftc identify "
                            "fits the model to measured torques")
    scale = parse_scale(effort_scale, n)
    if velocities not in ("auto", "log", "positions"):
        raise FtcParameterError("--velocities", f"expected auto, log or positions, got "
                                                f"{velocities!r}")
    v = log.v
    if velocities == "positions" or (velocities == "auto" and (
            v is None or not np.isfinite(v).all())):
        v = None
    elif velocities == "log" and v is None:
        raise FtcInputError(f"{src}: --velocities log, but the log has no velocities")
    plan = T.plan(setup.timebase, log.t, log.t, np.where(np.isfinite(log.q), log.q, np.nan))
    keep = plan.action != T.SKIP
    return TorqueLog(src, plan.t[keep], log.q[keep], log.effort[keep] * scale,
                     None if v is None else v[keep], plan.action[keep] == T.RESET,
                     int(log.t.size), int(np.sum(~keep)), scale)


@dataclass(frozen=True, eq=False)
class Identified:
    """What :func:`identify_file` found.

    Attributes
    ----------
    setup : Setup
    log : TorqueLog
    motion : Motion
    base : BaseParameters
    excitation : Excitation
    fit : FitResult
    prior : Parameters
        The URDF's (the params file's model as given).
    W : ndarray, shape (M, n, p)
        The regressor of the motion.
    rows : ndarray of bool, shape (M, n)
        The equations fitted (joints in motion).
    elapsed_s : float
    cutoff_choice : CutoffChoice or None
        How the cutoff was chosen (None: given by the caller).
    """

    setup: Setup
    log: TorqueLog
    motion: ID.Motion
    base: ID.BaseParameters
    excitation: ID.Excitation
    fit: ID.FitResult
    prior: ID.Parameters
    W: np.ndarray = field(repr=False)
    rows: np.ndarray = field(repr=False)
    elapsed_s: float = 0.0
    cutoff_choice: ID.CutoffChoice | None = None

    @property
    def params(self) -> ID.Parameters:
        """The identified parameters."""
        return self.fit.params

    def rms(self, which: str = "identified") -> np.ndarray:
        """Per-joint RMS torque error on the fitted log (N·m), ``identified`` or ``urdf``."""
        p = self.params if which == "identified" else self.prior
        return ID.rms_by_joint(self.motion.tau - ID.predict(self.W, p))


def _stage(progress: Callable[[float], None] | None, lo: float, hi: float
           ) -> Callable[[float], None] | None:
    if progress is None:
        return None
    return lambda f: progress(lo + (hi - lo) * min(max(f, 0.0), 1.0))


def identify_file(source: str | Path, setup: Setup, *, fmt: str = "auto",
                  topic: str = "/joint_states", csv: Any = None, effort_scale: Any = None,
                  spec: ID.FilterSpec | None = None, velocities: str = "auto",
                  prior_weight: float = 100.0, with_offset: bool = True,
                  max_condition: float = MAX_CONDITION,
                  progress: Callable[[float], None] | None = None) -> Identified:
    """Identify the setup's model on a log (see the module docstring).

    Raises
    ------
    FtcInputError
        Unreadable log, no torques, joints missing, too little excitation (the message
        names the parameters the log cannot tell apart).
    """
    t0 = time.perf_counter()
    log = read_torques(source, setup, fmt=fmt, topic=topic, csv=csv,
                       effort_scale=effort_scale, velocities=velocities)
    if progress:
        progress(0.05)
    base = ID.base_parameters(setup.model, with_offset=with_offset)
    prior = ID.urdf_parameters(setup.model)
    spec = ID.FilterSpec() if spec is None else spec
    choice = None
    if not spec.cutoff_hz:
        # the filter the data chooses: blocked validation on the log itself
        choice = ID.choose_cutoff(setup.model, base, prior, log.t, log.q, log.tau, log.v,
                                  log.reset, spec, prior_weight=prior_weight,
                                  with_offset=with_offset, progress=_stage(progress, 0.05, 0.6))
        spec = replace(spec, cutoff_hz=choice.cutoff_hz)
    motion = ID.prepare_motion(log.t, log.q, log.tau, log.v, spec, reset=log.reset)
    W = ID.full_regressor(setup.model, motion)
    if progress:
        progress(0.7)
    rows = ID.moving_rows(motion)
    idle = [setup.joints[j] for j in range(len(setup.joints)) if not rows[:, j].any()]
    if idle:
        raise FtcInputError(f"{log.source}: too little excitation: the joints {idle} never "
                            f"move (|q̇| >= {motion.spec.velocity_zero:g} rad/s) in the log, "
                            "so nothing about them can be identified; record a motion of "
                            "every joint (docs/identification.md)")
    ex = ID.excitation(W * rows[:, :, None], base)
    if not ex.condition <= max_condition:
        raise FtcInputError(f"{log.source}: too little excitation: the condition number of "
                            f"the base regressor is {ex.condition:.3g}, above the limit "
                            f"{max_condition:g} (--max-condition); not identifiable from this "
                            f"motion: {', '.join(ex.weakest)}. Record a richer motion "
                            "(docs/identification.md)")
    if progress:
        progress(0.75)
    fit = ID.fit(W, motion.tau, prior, base, prior_weight=prior_weight,
                 with_offset=with_offset, rows=rows, max_iterations=300)
    if progress:
        progress(1.0)
    return Identified(setup, log, motion, base, ex, fit, prior, W, rows,
                      time.perf_counter() - t0, choice)


# --- writing ---------------------------------------------------------------------------------

def _fmt(x: float) -> str:
    return repr(float(f"{x:.10g}"))


def identified_urdf(setup: Setup, params: ID.Parameters, note: str = "") -> str:
    """The URDF text with the identified inertials.

    Each body's inertial goes to the link its joint carries (in that link's frame, which is
    the joint's); the links rigidly attached to it (fixed and locked joints, a payload)
    lose theirs, since the body holds them all. The URDF's own inertials of every changed
    link are kept in a comment (:func:`original_inertials` reads them back).
    """
    from ftc_control.core.dynamics.urdf import Inertial, UrdfDocument, urdf_text

    p = setup.params
    text, source = urdf_text(p.get("urdf_path", ""), p.get("robot_description", ""))
    doc = UrdfDocument(text, source)
    doc.apply(S.model_changes(p, _PREFIX[setup.section]))
    groups = ID.merged_links(setup.model)
    carriers = ID.body_links(setup.model)
    before: dict[str, list[float]] = {}
    for b, links in groups.items():
        for link in links:
            if link not in doc.links:
                continue
            old = doc.inertial_of(link)
            if old is not None:
                before[link] = [old.mass, *old.com, *old.inertia]
                doc.links[link].remove(doc.links[link].find("inertial"))   # type: ignore[arg-type]
        mass, com, Ic = ID.inertials_of(replace(params, inertial=params.inertial[[b]]))[0]
        inertia = (Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2])
        doc.set_inertial(carriers[b], Inertial(float(f"{mass:.10g}"),
                                               tuple(float(f"{c:.10g}") for c in com),  # type: ignore[arg-type]
                                               tuple(float(f"{x:.10g}") for x in inertia)))  # type: ignore[arg-type]
    ET.indent(doc.root)
    body = ET.tostring(doc.root, encoding="unicode")
    head = (f"<?xml version=\"1.0\"?>\n<!-- {note} -->\n" if note else "<?xml version=\"1.0\"?>\n")
    record = json.dumps({"source": Path(source).name, "inertials": before}, sort_keys=True)
    return f"{head}<!-- {_TAG}: URDF inertials before identification {record} -->\n{body}\n"


def original_inertials(urdf_text: str) -> dict[str, list[float]] | None:
    """The URDF's inertials an identified URDF recorded (link -> mass, com, inertia), or None."""
    m = re.search(rf"<!-- {_TAG}: URDF inertials before identification (\{{.*?\}}) -->",
                  urdf_text, re.S)
    if not m:
        return None
    return dict(json.loads(m.group(1))["inertials"])


def _per_joint(x: np.ndarray) -> list[float]:
    return [float(f"{v:.6g}") for v in x]


#: ``--plant``: what the plant of the written params file is.
PLANT_MODES = ("identified", "keep")
#: Plant parameters that name a file, resolved against the params file's folder.
_PATH_KEYS = ("urdf_path", "mjcf_path")


def _node_name(key: str) -> str:
    """A params file's section key as a node name (``/**`` stays)."""
    if key == "/**":
        return key
    return key[4:] if key.startswith("/**/") else key.lstrip("/")


def _moved_path(value: Any, src_dir: Path, out_dir: Path) -> Any:
    """A relative file parameter of the input, as the output (in ``out_dir``) must write it
    to name the same file: unchanged when the folders are the same or the value is not a
    relative path (``package://``, absolute, empty); else absolute."""
    if (not isinstance(value, str) or not value or "://" in value
            or Path(value).expanduser().is_absolute()
            or src_dir.resolve() == out_dir.resolve()):
        return value
    cand = src_dir / value
    return str(cand.resolve()) if cand.exists() else value


def identified_document(ident: Identified, urdf_name: str, plant: str = "identified",
                        out_dir: Path | None = None) -> dict[str, Any]:
    """The params file with the identified model.

    ``plant="identified"`` (``ftc identify --plant identified``, the default): ``urdf_path``
    (IDENTIFIED.urdf, relative) and ``model.*`` / ``nominal_model.*`` friction, armature
    and offset under ``/**``; each node section's own model keys (merged into the URDF or
    fitted) and ``urdf_path`` / ``robot_description`` / ``mjcf_path`` removed: every node,
    the plant too, is the identified model.

    ``plant="keep"``: only what the controller and the observer believe changes. ``/**``
    holds the identified ``urdf_path`` and ``nominal_model.*`` (the plant reads neither
    ``nominal_model.*`` nor, then, the shared ``urdf_path``), no ``model.*`` and no
    ``robot_description``; the ``plant_simulator`` section is the input's, copied as it is
    (keys this version does not know too: ``engine``, ``mjcf_path``, ...), with the shared
    keys it read from the input's ``/**`` (its URDF, model errors) written into it, so that
    it sees exactly the parameters it saw (a relative file is written absolute when the
    output is in another folder).

    Raises
    ------
    FtcParameterError
        An unknown ``plant``.
    """
    if plant not in PLANT_MODES:
        raise FtcParameterError("--plant", f"expected one of {', '.join(PLANT_MODES)}, got "
                                           f"{plant!r}")
    P = ident.params
    joint = {"viscous_friction": _per_joint(P.viscous_friction),
             "coulomb_friction": _per_joint(P.coulomb_friction),
             "armature": _per_joint(P.armature),
             "torque_offset": _per_joint(P.torque_offset)}
    doc_in = ident.setup.doc
    keep = plant == "keep"
    out: dict[str, Any] = {}
    shared_key = "/**"
    plant_key = None
    for key, value in doc_in.items():
        name = _node_name(key)
        if name == "/**":
            shared_key = key
        if name == "plant_simulator":
            plant_key = key
            if keep:
                out[key] = copy.deepcopy(value)
                continue
        section = dict(value or {})
        params = dict(section.get("ros__parameters", {}) or {})
        drop = ["urdf_path", "robot_description"] + (["mjcf_path"] if name == "plant_simulator"
                                                     else [])
        for k in drop:
            params.pop(k, None)
        for prefix in ("model", "nominal_model"):
            sub = params.get(prefix)
            if isinstance(sub, dict):
                sub = {k: v for k, v in sub.items() if k not in _MODEL_KEYS
                       and not (keep and name == "/**" and prefix == "model")}
                if sub:
                    params[prefix] = sub
                else:
                    params.pop(prefix)
            for k in list(params):
                if k.startswith(prefix + ".") and (k.split(".")[1] in _MODEL_KEYS or (
                        keep and name == "/**" and prefix == "model")):
                    params.pop(k)
        out[key] = {"ros__parameters": params}
    shared = out.setdefault(shared_key, {"ros__parameters": {}})["ros__parameters"]
    shared["urdf_path"] = urdf_name
    shared["joints"] = list(ident.setup.joints)
    shared["gravity"] = [float(g) for g in ident.setup.params["gravity"]]
    if not keep:
        shared["model"] = {k: list(v) for k, v in joint.items()}    # no YAML anchors: ROS's
    shared["nominal_model"] = {k: list(v) for k, v in joint.items()}   # parser takes none
    if keep:
        _keep_plant(out, shared_key, plant_key, ident.setup, out_dir)
    # /** first, as a reader expects it
    return {shared_key: out.pop(shared_key), **out}


def _keep_plant(out: dict[str, Any], shared_key: str, plant_key: str | None, setup: Setup,
                out_dir: Path | None) -> None:
    """``--plant keep``: write into the plant's section every key of its table that the
    output's ``/**`` sets (or the input's set) and its own section does not, at the value
    the input gave it (its default if none), so that ``/**`` changes nothing of the plant."""
    table = {sp.name: sp for sp in S.TABLES["plant_simulator"]}
    shared_in = {k: v for k, v in S.node_section(setup.doc, "/**", setup.path).items()
                 if k in table} if "/**" in setup.doc else {}
    shared_out = {k: v for k, v in S.flatten(out[shared_key]["ros__parameters"]).items()
                  if k in table}
    own = S.node_section(setup.doc, plant_key, setup.path) if plant_key else {}
    src_dir = setup.path.resolve().parent
    dst_dir = src_dir if out_dir is None else Path(out_dir)
    add: dict[str, Any] = {}
    for name in sorted(set(shared_in) | set(shared_out)):
        if name in own:
            continue
        value = shared_in[name] if name in shared_in else table[name].default
        if name in shared_out and shared_out[name] == value:
            continue
        add[name] = _moved_path(value, src_dir, dst_dir) if name in _PATH_KEYS else value
    moved = {k: _moved_path(v, src_dir, dst_dir) for k, v in own.items()
             if k in _PATH_KEYS and _moved_path(v, src_dir, dst_dir) != v}
    if not add and not moved and plant_key is None:
        return
    key = plant_key or "plant_simulator"
    section = out.setdefault(key, {"ros__parameters": {}})
    if section is None or section.get("ros__parameters") is None:
        section = out[key] = {"ros__parameters": {}}
    params = section["ros__parameters"]
    for name, value in {**add, **moved}.items():
        d = params
        *head, last = name.split(".")
        for h in head:
            d = d.setdefault(h, {})
        d[last] = value


def summary_lines(ident: Identified) -> list[str]:
    """What the header of IDENTIFIED.yaml and the command's output say."""
    m = ident.motion
    ex = ident.excitation
    ru, ri = ident.rms("urdf"), ident.rms("identified")
    lines = [
        f"identified by `ftc identify` on {ident.log.source.name}: {ident.log.rows_in} samples "
        f"({ident.log.skipped} skipped by the time base, {m.rows_dropped} with a non-finite "
        f"value), {m.n_samples} filtered samples fitted",
        f"filter: {m.describe()}",
        *([f"filter choice: {ident.cutoff_choice.describe()}"] if ident.cutoff_choice else []),
        f"base parameters: {ident.base.rank} of {len(ident.base.names)} (QR with column "
        f"pivoting); condition number of the log's base regressor {ex.condition:.3g} "
        f"(columns scaled to unit norm)",
        f"fit: physically consistent bodies (log-Cholesky), friction and armature >= 0, prior "
        f"toward the URDF weight {ident.fit.prior_weight:g}; a joint's equations at rest left "
        "out",
        "torque RMS on this log [N·m] per joint, URDF -> identified:",
    ]
    for j, name in enumerate(ident.setup.joints):
        lines.append(f"  {name}: {ru[j]:.3g} -> {ri[j]:.3g}")
    lines.append(f"  pooled: {ID.pooled_rms(ident.motion.tau - ID.predict(ident.W, ident.prior)):.3g}"
                 f" -> {ID.pooled_rms(ident.motion.tau - ID.predict(ident.W, ident.params)):.3g}")
    return lines


def _spec_record(ident: Identified) -> str:
    s = ident.motion.spec
    return json.dumps({"cutoff_hz": s.cutoff_hz, "order": s.order, "velocity_zero":
                       s.velocity_zero, "velocities": ident.motion.velocity_source,
                       "effort_scale": [float(x) for x in ident.log.effort_scale]})


def spec_of(params_file: str | Path) -> dict[str, Any]:
    """The filter an identified params file was made with ({} for another file)."""
    try:
        text = Path(params_file).read_text()
    except OSError:
        return {}
    m = re.search(rf"^# {_TAG}: (\{{.*\}})$", text, re.M)
    return dict(json.loads(m.group(1))) if m else {}


def write_identified(output: str | Path, ident: Identified, *, overwrite: bool = False,
                     plant: str = "identified") -> tuple[Path, Path]:
    """Write IDENTIFIED.yaml and IDENTIFIED.urdf beside it (atomically; the yaml is loaded
    back as the velocity_observer would, and the URDF's model checked against the fit).
    ``plant``: ``identified`` (the plant becomes the identified model) or ``keep`` (the
    input's plant, unchanged; :func:`identified_document`).

    Raises
    ------
    FtcParameterError
        An output exists (without ``overwrite``), or the written file does not load.
    """
    out = Path(output)
    urdf = out.with_suffix(".urdf")
    for p in (out, urdf):
        if p.exists() and not overwrite:
            raise FtcParameterError("--output", f"'{p}' exists already: choose another "
                                                "IDENTIFIED.yaml or pass --force (nothing "
                                                "was overwritten)")
    out.parent.mkdir(parents=True, exist_ok=True)
    note = f"the inertials identified by ftc identify on {ident.log.source.name}"
    urdf_text_ = identified_urdf(ident.setup, ident.params, note)
    doc = identified_document(ident, urdf.name, plant, out.parent)
    header = "".join(f"# {line}\n" for line in summary_lines(ident))
    header += ("# plant: the input's plant_simulator section, unchanged (--plant keep); only what "
               "the controller and the observer believe is identified\n" if plant == "keep" else
               "# plant: the identified model (--plant identified)\n")
    header += f"# {_TAG}: {_spec_record(ident)}\n"
    text = header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100,
                                   allow_unicode=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=".ftc_identify.", dir=out.parent))
    try:
        (tmp_dir / urdf.name).write_text(urdf_text_)
        (tmp_dir / out.name).write_text(text)
        # every node's loader takes it; with keep, the section read is the observer's
        check = load_setup(tmp_dir / out.name,
                           section="velocity_observer" if plant == "keep" else None)
        got = ID.urdf_parameters(check.model)
        ref = ident.params.vector()
        err = np.max(np.abs(got.vector() - ref) / (np.abs(ref) + 1e-6))
        if not err < 1e-5:
            raise FtcParameterError("--output", f"the written model differs from the fit "
                                                f"(relative {err:.3g}); nothing was written")
        os.replace(tmp_dir / urdf.name, urdf)
        os.replace(tmp_dir / out.name, out)
    finally:
        for p in tmp_dir.iterdir():
            p.unlink()
        tmp_dir.rmdir()
    return out, urdf


# --- validation ------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Validation:
    """Torque prediction of an identified model on a log, beside the URDF's.

    Attributes
    ----------
    source : Path
    motion : Motion
    identified, urdf : ndarray, shape (M, n)
        Predicted torques (N·m).
    joints : tuple of str
    """

    source: Path
    motion: ID.Motion
    identified: np.ndarray
    urdf: np.ndarray
    joints: tuple[str, ...]
    log: TorqueLog

    def rms(self, which: str = "identified") -> np.ndarray:
        """Per-joint RMS error (N·m)."""
        return ID.rms_by_joint(self.motion.tau - getattr(self, which))

    def pooled(self, which: str = "identified") -> float:
        """RMS over samples and joints (N·m)."""
        return ID.pooled_rms(self.motion.tau - getattr(self, which))


def urdf_baseline(setup: Setup) -> Any:
    """The model before identification of an identified params file: the URDF's recorded
    inertials restored, friction, armature and offset 0 (None if the URDF recorded none)."""
    from ftc_control.core.dynamics.urdf import Inertial, UrdfDocument, build_urdf_model, \
        ModelChanges, urdf_text

    p = setup.params
    text, source = urdf_text(p.get("urdf_path", ""), p.get("robot_description", ""))
    before = original_inertials(text)
    if before is None:
        return None
    doc = UrdfDocument(text, source)
    for link in doc.links:
        if link in before:
            v = before[link]
            doc.set_inertial(link, Inertial(v[0], tuple(v[1:4]), tuple(v[4:10])))  # type: ignore[arg-type]
    n = len(setup.joints)
    zero = (0.0,) * n
    return build_urdf_model(ET.tostring(doc.root, encoding="unicode"), source + " (URDF)",
                            setup.joints, ModelChanges(viscous_friction=zero,
                                                       coulomb_friction=zero),
                            gravity=tuple(p["gravity"]))


def validate_file(source: str | Path, setup: Setup, *, baseline: Any = None,
                  fmt: str = "auto", topic: str = "/joint_states", csv: Any = None,
                  effort_scale: Any = None, spec: ID.FilterSpec | None = None,
                  velocities: str = "auto") -> Validation:
    """Predict a log's torques with the setup's (identified) model and with ``baseline``
    (default: :func:`urdf_baseline`), on the same filtered samples.

    Raises
    ------
    FtcInputError
        As :func:`read_torques`; no baseline when the URDF recorded none.
    """
    log = read_torques(source, setup, fmt=fmt, topic=topic, csv=csv,
                       effort_scale=effort_scale, velocities=velocities)
    motion = ID.prepare_motion(log.t, log.q, log.tau, log.v, spec, reset=log.reset)
    base_model = urdf_baseline(setup) if baseline is None else baseline
    if base_model is None:
        raise FtcInputError(f"{setup.path}: its URDF is not one ftc identify wrote (no record "
                            "of the URDF's inertials): give the URDF to compare with (--urdf)")
    W = ID.full_regressor(setup.model, motion)
    ident = ID.predict(W, ID.urdf_parameters(setup.model))
    Wu = ID.full_regressor(base_model, motion)
    urdf = ID.predict(Wu, ID.urdf_parameters(base_model))
    return Validation(log.source, motion, ident, urdf, setup.joints, log)
