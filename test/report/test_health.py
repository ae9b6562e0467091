"""report/health.py: worst levels per node from /diagnostics CDR (written with rosbags'
serializer, read back by the module)."""
from __future__ import annotations

from typing import Any

from ftc_control.core import diagnostics as dg
from ftc_control.report.health import MSGTYPE, health_rows, health_table


def _cdr(statuses: list[tuple[str, int, str, str]]) -> bytes:
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    T: Any = ts.types
    msg = T[MSGTYPE](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                        frame_id=""),
        status=[T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level, name=name, message=message, hardware_id="ftc_control",
            values=[T["diagnostic_msgs/msg/KeyValue"](key="lifecycle_state", value=state)])
            for name, level, message, state in statuses])
    return bytes(ts.serialize_cdr(msg, MSGTYPE))


def test_worst_level_its_time_and_the_states() -> None:
    s = 10**9
    msgs = [(5 * s, _cdr([("/a", dg.OK, "inactive", "inactive"), ("/b", dg.OK, "ok", "active")])),
            (6 * s, _cdr([("/a", dg.OK, "ok", "active"), ("/b", dg.STALE, "no loop", "active")])),
            (7 * s, _cdr([("/a", dg.WARN, "late periods 2 %", "active"),
                          ("/b", dg.ERROR, "no command for 1.2 s", "active")])),
            (8 * s, _cdr([("/a", dg.WARN, "late periods 3 %", "active"),
                          ("/b", dg.STALE, "no loop", "active")])),
            (9 * s, _cdr([("/a", dg.OK, "inactive", "inactive")]))]
    rows = {r.name: r for r in health_rows(msgs)}
    a, b = rows["/a"], rows["/b"]
    assert (a.worst, a.worst_t, a.message) == (dg.WARN, 2.0, "late periods 2 %")
    assert a.counts == {dg.OK: 3, dg.WARN: 2}
    assert a.states == ["inactive", "active", "inactive"]
    assert (b.worst, b.worst_t, b.message) == (dg.ERROR, 2.0, "no command for 1.2 s")
    table = "\n".join(health_table(list(rows.values())))
    assert "| /b | ERROR | 2.0 | no command for 1.2 s | 1 | 0 | 1 | 2 | active |" in table
    assert health_table([]) == []
