"""Digest of a bag's messages: SHA-256 over every (topic, log time, serialized bytes) in log-time
order, read with mcap's own reader. Two bags with the same digest hold the same messages, byte
for byte, at the same times; metadata (the recording's start, file names, chunking,
compression) does not count.

Used to show that a change moved code without changing behaviour (issue 21: ``ftc sim`` of
every shipped file at two commits)::

    python tools/bag_digest.py runs/before/bag runs/after/bag --same

Exits 1 with ``--same`` when the digests differ, 2 for a path that holds no .mcap file.
"""
from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

from mcap.reader import make_reader


def digest(bag: Path) -> tuple[str, int]:
    """(hex digest, message count) of the .mcap files of ``bag`` (a folder or one file)."""
    files = sorted(bag.glob("*.mcap")) if bag.is_dir() else [bag]
    if not files or not all(f.is_file() and f.suffix == ".mcap" for f in files):
        raise FileNotFoundError(f"{bag}: no .mcap file there")
    h = hashlib.sha256()
    count = 0
    for path in files:
        with open(path, "rb") as f:
            for _schema, channel, msg in make_reader(f).iter_messages(log_time_order=True):
                topic = channel.topic.encode()
                h.update(len(topic).to_bytes(4, "little") + topic)
                h.update(msg.log_time.to_bytes(8, "little"))
                h.update(len(msg.data).to_bytes(4, "little") + msg.data)
                count += 1
    return h.hexdigest(), count


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="+", type=Path, help="bag folders (or .mcap files)")
    ap.add_argument("--same", action="store_true",
                    help="exit 1 unless every bag has the same digest")
    args = ap.parse_args(argv)
    seen = set()
    for bag in args.bags:
        try:
            hexdigest, count = digest(bag)
        except FileNotFoundError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        seen.add(hexdigest)
        print(f"{hexdigest[:16]}  {count:8d} messages  {bag}")
    if args.same and len(seen) > 1:
        print("the bags differ", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
