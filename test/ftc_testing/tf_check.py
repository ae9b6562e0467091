"""Check a bag's /tf against Pinocchio's forward kinematics of its recorded joint states.

Independent of ftc_control's kinematics module: the model is built by Pinocchio straight from
the bag's /robot_description text (continuous joints stay Pinocchio's cos/sin joints), the
transforms are decoded by rosbags, and each link's pose is composed along the TF tree
(/tf_static and /tf) from the root, then compared with Pinocchio's ``oMf`` of that link.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
from rosbags.highlevel import AnyReader


def _se3(tr) -> pin.SE3:
    t, r = tr.translation, tr.rotation
    q = pin.Quaternion(r.w, r.x, r.y, r.z)
    return pin.SE3(q.matrix(), np.array([t.x, t.y, t.z]))


def _q(model: pin.Model, names, positions) -> np.ndarray:
    q = pin.neutral(model)
    for name, x in zip(names, positions):
        if not model.existJointName(name):
            continue
        j = model.joints[model.getJointId(name)]
        if j.nq == 2:
            q[j.idx_q:j.idx_q + 2] = (np.cos(x), np.sin(x))
        else:
            q[j.idx_q] = x
    return q


def read_tf_bag(bag: Path, truth: str, reference: str | None, ns: str = ""):
    """Decoded messages of the TF topics and the two JointState topics, by topic."""
    out = {}
    with AnyReader([Path(bag)]) as r:
        for c, log, raw in r.messages():
            out.setdefault(c.topic, []).append((log, r.deserialize(raw, c.msgtype)))
    return out


def check_bag_tf(bag: Path, truth: str = "/plant/ground_truth",
                 reference: str | None = "/ftc_controller/reference", ns: str = "",
                 tol: float = 1e-9, joints: list[str] | None = None) -> dict[str, int]:
    """Assert every /tf frame equals Pinocchio FK of the JointState at the same stamp.

    Returns the number of frames compared per arm (``plant``, ``reference``).
    """
    return check_tf_messages(read_tf_bag(bag, truth, reference, ns), truth, reference, ns,
                             tol, joints)


def check_tf_messages(msgs: dict, truth: str = "/plant/ground_truth",
                      reference: str | None = "/ftc_controller/reference", ns: str = "",
                      tol: float = 1e-9, joints: list[str] | None = None,
                      partial: bool = False) -> dict[str, int]:
    """:func:`check_bag_tf` on decoded messages (topic -> [(time, message)]); with
    ``partial``, TF messages whose joint state was not received are skipped."""
    pre = ns.strip("/") + "/" if ns.strip("/") else ""
    desc = msgs[f"{ns}/robot_description"][0]
    model = pin.buildModelFromXML(desc[1].data)
    data = model.createData()
    static = msgs[f"{ns}/tf_static"][0]
    edges = {t.child_frame_id: (t.header.frame_id, _se3(t.transform))
             for t in static[1].transforms}
    by_stamp = {}
    for topic, arm in ((truth, pre), (reference, pre + "reference/")):
        if topic is None:
            continue
        for _, js in msgs[topic]:
            key = (js.header.stamp.sec, js.header.stamp.nanosec)
            by_stamp[(arm, key)] = (joints or list(js.name), np.asarray(js.position))
    counts = {"plant": 0, "reference": 0}
    for _, m in msgs[f"{ns}/tf"]:
        arm = None
        for t in m.transforms:
            child = t.child_frame_id
            this = pre + "reference/" if child.startswith(pre + "reference/") else pre
            assert arm in (None, this), "a TFMessage mixes the two arms"
            arm = this
        key = (m.transforms[0].header.stamp.sec, m.transforms[0].header.stamp.nanosec)
        if partial and (arm, key) not in by_stamp:
            continue
        names, pos = by_stamp[(arm, key)]
        pin.forwardKinematics(model, data, _q(model, names, pos))
        pin.updateFramePlacements(model, data)
        tree = dict(edges)
        tree.update({t.child_frame_id: (t.header.frame_id, _se3(t.transform))
                     for t in m.transforms})

        def pose(frame: str) -> pin.SE3:
            if frame not in tree:   # the root of the plant's arm
                return pin.SE3.Identity()
            parent, T = tree[frame]
            return pose(parent) * T

        for t in m.transforms:
            link = t.child_frame_id[len(arm):]
            want = data.oMf[model.getFrameId(link, pin.FrameType.BODY)]
            got = pose(t.child_frame_id)
            assert np.allclose(got.translation, want.translation, atol=tol), (link, key)
            assert np.allclose(got.rotation, want.rotation, atol=tol), (link, key)
            counts["reference" if arm.endswith("reference/") else "plant"] += 1
    return counts
