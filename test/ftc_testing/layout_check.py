"""Check the shipped Foxglove and PlotJuggler layouts against the messages of a bag."""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

_FIELD = re.compile(r"^(?P<topic>/[^.]+)\.(?P<field>\w+)\[(?P<index>\d+)\]$")


def _array(msg, field):
    return list(getattr(msg, field))


def foxglove_problems(path: Path, msgs: dict[str, list]) -> list[str]:
    """Every plotted path reads a filled array element of a topic of the bag, the label names
    that element's joint, and every script reads topics of the bag and feeds a plot."""
    doc = json.loads(path.read_text())
    problems = []
    outputs = {}
    for sid, node in doc["userNodes"].items():
        src = node["sourceCode"]
        inputs = json.loads(re.search(r"export const inputs = (\[.*?\]);", src).group(1))
        output = re.search(r'export const output = "([^"]+)";', src).group(1)
        outputs[output] = inputs
        problems += [f"script {sid}: input {t} not in the bag" for t in inputs if t not in msgs]
    plotted = set()
    for pid, cfg in doc["configById"].items():
        for p in cfg.get("paths", []):
            m = _FIELD.match(p["value"])
            if m is None:
                problems.append(f"{pid}: cannot parse {p['value']}")
                continue
            topic, field, i = m["topic"], m["field"], int(m["index"])
            plotted.add(topic)
            joint = p["label"].split()[0]
            if topic in outputs:  # the script's error[i]: joint i of its inputs
                sources = [msgs.get(t, [None])[0] for t in outputs[topic]]
                if any(s is None or list(s.name)[i] != joint for s in sources):
                    problems.append(f"{pid}: {p['value']} is not joint {joint}")
                continue
            if topic not in msgs:
                problems.append(f"{pid}: topic {topic} not in the bag")
                continue
            bad = [k for k, msg in enumerate(msgs[topic])
                   if len(_array(msg, field)) <= i or list(msg.name)[i] != joint]
            if bad:
                problems.append(f"{pid}: {p['value']} ({joint}) missing in {len(bad)} messages")
            if p.get("timestampMethod") != "headerStamp":
                problems.append(f"{pid}: {p['value']} is not plotted against header stamps")
    problems += [f"script output {t} is plotted nowhere" for t in outputs if t not in plotted]
    problems += _three_d_problems(doc, msgs)
    return problems


def _frames(msgs: dict[str, list]) -> set[str]:
    out = set()
    for topic, items in msgs.items():
        if topic.endswith("/tf") or topic.endswith("/tf_static"):
            for m in items:
                for t in m.transforms:
                    out |= {t.header.frame_id, t.child_frame_id}
    return out


def _three_d_problems(doc: dict, msgs: dict[str, list]) -> list[str]:
    """What a person would miss in a 3D panel: a URDF layer whose topic is not in the bag, a
    link of that URDF without a frame (under the layer's prefix) in the bag's TF, a followed
    frame that does not exist, fewer than two arms."""
    problems = []
    frames = _frames(msgs)
    for pid, cfg in doc["configById"].items():
        if not pid.startswith("3D!"):
            continue
        arms = [x for x in cfg.get("layers", {}).values() if x.get("layerId") == "foxglove.Urdf"]
        if len(arms) < 2:
            problems.append(f"{pid}: {len(arms)} URDF layers, expected the arm and the reference")
        if cfg.get("followTf") not in frames:
            problems.append(f"{pid}: follows frame {cfg.get('followTf')!r}, not in the bag's TF")
        for layer in arms:
            topic = layer.get("topic")
            if layer.get("sourceType") != "topic" or topic not in msgs:
                problems.append(f"{pid}: URDF layer {layer.get('label')}: topic {topic} not in "
                                "the bag")
                continue
            links = [e.get("name") for e in ET.fromstring(msgs[topic][0].data).iter("link")]
            missing = [link for link in links if layer["framePrefix"] + link not in frames]
            if missing:
                problems.append(f"{pid}: URDF layer {layer.get('label')}: no TF frame for "
                                f"{[layer['framePrefix'] + x for x in missing]}")
        prefixes = {x.get("framePrefix") for x in arms}
        if len(prefixes) != len(arms):
            problems.append(f"{pid}: two URDF layers on the same frames {sorted(prefixes)}")
    return problems


def plotjuggler_problems(path: Path, msgs: dict[str, list]) -> list[str]:
    """Every curve is a custom function or a TOPIC/JOINT/FIELD series PlotJuggler's JointState
    parser makes from the bag, and so is every source of a custom function."""
    root = ET.parse(path).getroot()
    snippets = {s.get("name"): s for s in root.iter("snippet")}
    problems = []

    def series_ok(name: str) -> bool:
        topic, joint, field = name.rsplit("/", 2)
        return topic in msgs and all(
            joint in msg.name and len(_array(msg, field)) == len(msg.name) for msg in msgs[topic])

    for s in snippets.values():
        sources = [s.findtext("linked_source")] + [v.text for v in s.find("additional_sources")]
        problems += [f"snippet {s.get('name')}: {x} is no series of the bag"
                     for x in sources if not series_ok(x)]
    for c in root.iter("curve"):
        name = c.get("name")
        if name not in snippets and not series_ok(name):
            problems.append(f"curve {name} is no series of the bag")
    return problems
