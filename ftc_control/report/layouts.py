"""Layouts for the tools users open the demo's bag with: Foxglove (JSON) and PlotJuggler (XML).

Each scenario gets a tab with three plots against the header stamps (simulated time):

* the tracking error q - q_d of each joint (``/plant/ground_truth`` minus
  ``/ftc_controller/reference`` at the same stamp: a Foxglove user script, a
  PlotJuggler custom function);
* estimated (``/velocity_observer/joint_states``) against true
  (``/plant/ground_truth``) velocity of each joint;
* the commanded torque (``/ftc_controller/torque``) of each joint against its limits
  ``±max_effort`` (a user script that stamps the scenario file's limits like each torque);
* beside them (Foxglove), a 3D panel with both arms: the plant's (``/tf`` from the true
  state) and the reference (frames under ``reference/``), both drawn from
  ``/robot_description`` by two URDF layers, the second with the frame prefix
  ``reference/`` and its own colour.

The shipped files under ``layouts/`` are made by :func:`write_layouts` (``python -m
ftc_control.report.layouts layouts/``): ``demo_all.*`` for the bag of ``make demo`` /
``ftc demo --scenario all`` (one namespace per scenario), ``single.*`` for one scenario at
the root (``ftc demo --scenario NAME``, ``ftc sim``). Joints are the contract's default
names, ``joint1`` and ``joint2``.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Sequence
from xml.sax.saxutils import escape, quoteattr

#: Topics a layout reads, relative to a scenario's namespace (CONTRACT.md).
TRUTH = "/plant/ground_truth"
REFERENCE = "/ftc_controller/reference"
ESTIMATE = "/velocity_observer/joint_states"
TORQUE = "/ftc_controller/torque"
JOINTS = ("joint1", "joint2")
#: The scenarios of ``ftc demo --scenario all``, in its order (their namespaces).
SCENARIOS = ("ftc_state", "oftc1", "oftc2", "fidc")
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e")
#: Colours of the two arms in the 3D panel: the plant's, the reference's (translucent).
ARM_COLORS = ("#1f77b4", "#ff7f0ea0")
#: Torque limits (N·m) the layouts draw when a scenario file gives none.
DEFAULT_LIMIT = 100.0

_LIMITS = """\
// Torque limits of {title} (the scenario file's max_effort), stamped like {torque}.
import {{ Input }} from "./types";

export const inputs = ["{torque}"];
export const output = "{output}";

const limit = {limits};

type Stamp = {{ sec: number; nanosec: number }};
type Output = {{ header: {{ stamp: Stamp; frame_id: string }}; name: string[]; upper: number[];
                lower: number[] }};

export default function script(event: Input<"{torque}">): Output {{
  const msg = event.message as unknown as {{ header: {{ stamp: Stamp; frame_id: string }};
                                             name: string[] }};
  const upper = Array.from(msg.name, (_, i) => limit[i] ?? limit[limit.length - 1]!);
  return {{ header: msg.header, name: Array.from(msg.name), upper,
           lower: upper.map((x) => -x) }};
}}
"""

_SCRIPT = """\
// Tracking error q - q_d of {title}: {truth} minus {reference} at the same header stamp.
import {{ Input }} from "./types";

export const inputs = ["{truth}", "{reference}"];
export const output = "{output}";

type Stamp = {{ sec: number; nanosec: number }};
type Joints = {{ header: {{ stamp: Stamp; frame_id: string }}; name: string[];
                position: ArrayLike<number> }};
type Output = {{ header: {{ stamp: Stamp; frame_id: string }}; name: string[]; error: number[] }};

const waiting = {{ truth: new Map<string, Joints>(), reference: new Map<string, Joints>() }};

export default function script(
  event: Input<"{truth}"> | Input<"{reference}">,
): Output | undefined {{
  const msg = event.message as unknown as Joints;
  const key = `${{msg.header.stamp.sec}}.${{msg.header.stamp.nanosec}}`;
  const isTruth = event.topic === "{truth}";
  const mine = isTruth ? waiting.truth : waiting.reference;
  const other = isTruth ? waiting.reference : waiting.truth;
  const match = other.get(key);
  if (match === undefined) {{
    mine.set(key, msg);
    if (mine.size > 1000) {{
      const oldest = mine.keys().next();
      if (!oldest.done) mine.delete(oldest.value);
    }}
    return undefined;
  }}
  other.delete(key);
  const q = isTruth ? msg : match;
  const qd = isTruth ? match : msg;
  const error = Array.from(q.name, (_, i) => q.position[i]! - qd.position[i]!);
  return {{ header: q.header, name: Array.from(q.name), error }};
}}
"""


def _error_topic(prefix: str) -> str:
    return f"/studio_script/{prefix.strip('/') or 'run'}_tracking_error"


def _limits_topic(prefix: str) -> str:
    return f"/studio_script/{prefix.strip('/') or 'run'}_torque_limits"


def _foxglove_plot(title: str, paths: list[tuple[str, str]],
                   colors: Sequence[str] | None = None) -> dict[str, Any]:
    colors = colors or [_COLORS[i % len(_COLORS)] for i in range(len(paths))]
    return {
        "foxglovePanelTitle": title,
        "paths": [{"value": value, "label": label, "enabled": True,
                   "timestampMethod": "headerStamp", "color": colors[i]}
                  for i, (value, label) in enumerate(paths)],
        "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
        "legendDisplay": "floating", "showPlotValuesInLegend": True, "isSynced": True,
        "xAxisVal": "timestamp", "sidebarDimension": 240,
    }


def _urdf_layer(name: str, label: str, topic: str, frame_prefix: str, color: str,
                order: int) -> dict[str, Any]:
    return {"layerId": "foxglove.Urdf", "instanceId": name, "label": label, "visible": True,
            "frameLocked": True, "sourceType": "topic", "topic": topic, "url": "",
            "filePath": "", "parameter": "", "framePrefix": frame_prefix,
            "displayMode": "visual", "fallbackColor": color, "order": order}


def foxglove_3d(prefix: str, root: str = "base_link") -> dict[str, Any]:
    """The 3D panel of one run: both arms from its ``robot_description``, its TF.

    The plant's arm is the URDF on the run's frames (``oftc1/`` under a namespace), the
    reference arm the same URDF under ``reference/``; ``/robot_description`` itself is not
    drawn a third time. The camera follows the plant's root link ``root``.
    """
    from ftc_control.messages.tf import DESCRIPTION_TOPIC, frame_prefix

    plant, ref = frame_prefix(prefix), frame_prefix(prefix, True)
    topic = f"{prefix}{DESCRIPTION_TOPIC}"
    tag = prefix.strip("/") or "run"
    return {
        "foxglovePanelTitle": f"{tag}: the arm (blue) and the reference (orange)",
        "cameraState": {"distance": 1.0, "perspective": True, "phi": 35.0,
                        "thetaOffset": 30.0, "targetOffset": [0.15, 0.0, 0.0],
                        "target": [0, 0, 0], "targetOrientation": [0, 0, 0, 1],
                        "fovy": 45, "near": 0.01, "far": 1000},
        "followMode": "follow-pose", "followTf": plant + root,
        "scene": {"transforms": {"showLabel": False, "axisScale": 0.3, "lineWidth": 1}},
        "transforms": {}, "topics": {topic: {"visible": False}},
        "layers": {
            f"grid_{tag}": {"layerId": "foxglove.Grid", "instanceId": f"grid_{tag}",
                            "label": "grid", "visible": True, "frameId": plant + root,
                            "size": 1, "divisions": 10, "lineWidth": 1, "color": "#248eff40",
                            "position": [0, 0, 0], "rotation": [0, 0, 0], "order": 0},
            f"arm_{tag}": _urdf_layer(f"arm_{tag}", "arm (true state)", topic, plant,
                                      ARM_COLORS[0], 1),
            f"reference_{tag}": _urdf_layer(f"reference_{tag}", "reference arm", topic, ref,
                                            ARM_COLORS[1], 2)},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal",
                    "pointTopic": "/clicked_point", "poseEstimateTopic": "/initialpose",
                    "poseEstimateXDeviation": 0.5, "poseEstimateYDeviation": 0.5,
                    "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
    }


def scenario_limits(name: str) -> list[float]:
    """``max_effort`` of a shipped scenario file (N·m per joint), :data:`DEFAULT_LIMIT` if
    it has none (a URDF's effort limits are not looked up here)."""
    from ftc_control.core.simulation.scenario import load_scenario, scenario_path

    try:
        values = load_scenario(scenario_path(name)).params["ftc_controller"].get("max_effort")
    except Exception:  # noqa: BLE001 - no such file: the default
        values = None
    return [float(x) for x in values] if values else [DEFAULT_LIMIT]


def foxglove_layout(prefixes: Sequence[str], joints: Sequence[str] = JOINTS,
                    limits: Sequence[Sequence[float]] | None = None) -> dict[str, Any]:
    """A Foxglove layout: one tab per run prefix (``""`` for the root, ``"/oftc1"`` ...).

    Parameters
    ----------
    prefixes : sequence of str
        Namespace of each run's topics.
    joints : sequence of str
        Joint names, in the order of the messages' arrays.
    limits : sequence of sequence of float, optional
        Per prefix, the torque limits per joint (N·m; the last one repeats);
        default :data:`DEFAULT_LIMIT`.

    Returns
    -------
    dict
        The layout (``configById``, ``userNodes``, ``layout`` ...), for ``json.dump``.
    """
    config: dict[str, Any] = {}
    scripts: dict[str, Any] = {}
    tabs = []
    for n, p in enumerate(prefixes):
        tag = p.strip("/") or "run"
        ids = [f"Plot!{tag}_error", f"Plot!{tag}_velocity", f"Plot!{tag}_torque", f"3D!{tag}"]
        limit = list(limits[n]) if limits is not None else [DEFAULT_LIMIT]
        config[ids[0]] = _foxglove_plot(
            f"{tag}: tracking error q - q_d [rad]",
            [(f"{_error_topic(p)}.error[{j}]", name) for j, name in enumerate(joints)])
        config[ids[1]] = _foxglove_plot(
            f"{tag}: estimated vs true velocity [rad/s]",
            [path for j, name in enumerate(joints) for path in (
                (f"{p}{ESTIMATE}.velocity[{j}]", f"{name} estimated"),
                (f"{p}{TRUTH}.velocity[{j}]", f"{name} true"))])
        torque_paths, colors = [], []
        for j, name in enumerate(joints):
            c = _COLORS[j % len(_COLORS)]
            torque_paths += [(f"{p}{TORQUE}.effort[{j}]", name),
                             (f"{_limits_topic(p)}.upper[{j}]", f"{name} limit +"),
                             (f"{_limits_topic(p)}.lower[{j}]", f"{name} limit -")]
            colors += [c, c + "80", c + "80"]
        config[ids[2]] = _foxglove_plot(
            f"{tag}: commanded torque and its limits ±max_effort [N·m]", torque_paths, colors)
        config[ids[3]] = foxglove_3d(p)
        scripts[f"torque_limits_{tag}"] = {
            "name": f"torque limits {tag}",
            "sourceCode": _LIMITS.format(title=tag, torque=p + TORQUE, output=_limits_topic(p),
                                         limits=json.dumps(limit))}
        scripts[f"tracking_error_{tag}"] = {
            "name": f"tracking error {tag}",
            "sourceCode": _SCRIPT.format(title=tag, truth=p + TRUTH, reference=p + REFERENCE,
                                         output=_error_topic(p))}
        tabs.append({"title": tag, "layout": {
            "direction": "row", "first": ids[3], "splitPercentage": 45,
            "second": {"direction": "column", "first": ids[0], "splitPercentage": 33.3,
                       "second": {"direction": "column", "first": ids[1], "second": ids[2],
                                  "splitPercentage": 50}}}})
    config["Tab!scenarios"] = {"activeTabIdx": 0, "tabs": tabs}
    return {"configById": config, "globalVariables": {}, "userNodes": scripts,
            "playbackConfig": {"speed": 1}, "layout": "Tab!scenarios"}


def _pj_series(prefix: str, topic: str, joint: str, field: str) -> str:
    # PlotJuggler's JointState parser names a series TOPIC/JOINT/FIELD
    return f"{prefix}{topic}/{joint}/{field}"


def _pj_error_name(prefix: str, joint: str) -> str:
    return f"{prefix.strip('/') or 'run'}: tracking error {joint}"


def plotjuggler_layout(prefixes: Sequence[str], joints: Sequence[str] = JOINTS) -> str:
    """A PlotJuggler 3 layout: one tab per run prefix, the tracking errors as custom functions.

    Parameters
    ----------
    prefixes : sequence of str
        Namespace of each run's topics (``""`` for the root).
    joints : sequence of str
        Joint names.

    Returns
    -------
    str
        The layout XML.
    """
    def plot(curves: list[str]) -> list[str]:
        lines = ['     <DockArea name="...">',
                 '      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">',
                 '       <range left="0" right="1" top="1" bottom="-1"/>',
                 '       <limitY/>']
        lines += [f'       <curve name={quoteattr(c)} color="{_COLORS[i % len(_COLORS)]}"/>'
                  for i, c in enumerate(curves)]
        return lines + ["      </plot>", "     </DockArea>"]

    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<root>',
           ' <tabbed_widget name="Main Window" parent="main_window">']
    snippets = []
    for p in prefixes:
        tag = p.strip("/") or "run"
        out += [f'  <Tab tab_name={quoteattr(tag)} containers="1">', '   <Container>',
                '    <DockSplitter orientation="-" count="3" sizes="0.333;0.333;0.334">']
        out += plot([_pj_error_name(p, j) for j in joints])
        out += plot([s for j in joints for s in (_pj_series(p, ESTIMATE, j, "velocity"),
                                                 _pj_series(p, TRUTH, j, "velocity"))])
        out += plot([_pj_series(p, TORQUE, j, "effort") for j in joints])
        out += ['    </DockSplitter>', '   </Container>', '  </Tab>']
        for j in joints:
            snippets += [f'  <snippet name={quoteattr(_pj_error_name(p, j))}>',
                         '   <global></global>',
                         '   <function>return value - v1</function>',
                         f'   <linked_source>{escape(_pj_series(p, TRUTH, j, "position"))}'
                         '</linked_source>',
                         '   <additional_sources>',
                         f'    <v1>{escape(_pj_series(p, REFERENCE, j, "position"))}</v1>',
                         '   </additional_sources>', '  </snippet>']
    out += ['  <currentTabIndex index="0"/>', ' </tabbed_widget>',
            ' <use_relative_time_offset enabled="1"/>', ' <Plugins/>',
            ' <customMathEquations>', *snippets, ' </customMathEquations>', ' <snippets/>',
            '</root>', '']
    return "\n".join(out)


#: The shipped layouts: file name -> run prefixes.
SHIPPED = {"demo_all": tuple(f"/{s}" for s in SCENARIOS), "single": ("",)}


def write_layouts(folder: str | Path) -> list[Path]:
    """Write the shipped layouts (``demo_all.*``, ``single.*``) into ``folder``.

    Returns
    -------
    list of Path
        The files written.
    """
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    written = []
    for name, prefixes in SHIPPED.items():
        fox = d / f"{name}.foxglove.json"
        limits = [scenario_limits(pre.strip("/") or "oftc1") for pre in prefixes]
        fox.write_text(json.dumps(foxglove_layout(prefixes, limits=limits), indent=2,
                                  ensure_ascii=False) + "\n", encoding="utf-8")
        pj = d / f"{name}.plotjuggler.xml"
        pj.write_text(plotjuggler_layout(prefixes), encoding="utf-8")
        written += [fox, pj]
    return written


if __name__ == "__main__":
    for f in write_layouts(sys.argv[1] if len(sys.argv) > 1 else "layouts"):
        print(f)
