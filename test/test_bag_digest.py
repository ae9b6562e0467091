"""tools/bag_digest.py: the same messages give the same digest whatever the file's metadata;
one byte, one log time or one topic name changed gives another; no bag is an error."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
from mcap.writer import Writer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from bag_digest import digest, main  # noqa: E402


def _bag(folder: Path, rows: list[tuple[str, int, bytes]], chunk_size: int = 1024) -> Path:
    folder.mkdir(parents=True)
    with open(folder / "bag_0.mcap", "wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        w.start(profile="ros2", library=f"test {chunk_size}")
        schema = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channels: dict[str, int] = {}
        for topic, t, data in rows:
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "cdr", schema)
            w.add_message(channels[topic], log_time=t, data=data, publish_time=t)
        w.finish()
    return folder


ROWS = [("/a", 10, b"\x00\x01\x00\x00x"), ("/b", 20, b"\x00\x01\x00\x00yy"),
        ("/a", 30, b"\x00\x01\x00\x00zzz")]


@pytest.mark.parametrize("change", [
    lambda r: r[:2] + [("/a", 30, b"\x00\x01\x00\x00zzy")],     # one byte
    lambda r: r[:2] + [("/a", 31, r[2][2])],                     # one log time
    lambda r: r[:2] + [("/c", 30, r[2][2])],                     # one topic
    lambda r: r[:2],                                             # one message fewer
])
def test_digest_sees_every_message(tmp_path: Path, change) -> None:  # noqa: ANN001
    one = _bag(tmp_path / "one", ROWS)
    same = _bag(tmp_path / "same", ROWS, chunk_size=64)   # other chunking and library string
    other = _bag(tmp_path / "other", change(list(ROWS)))
    assert digest(one) == digest(same) and digest(one)[1] == 3
    assert digest(one)[0] != digest(other)[0]
    assert main([str(one), str(same), "--same"]) == 0
    assert main([str(one), str(other), "--same"]) == 1


def test_no_bag_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path)]) == 2
    assert "no .mcap file" in capsys.readouterr().err
