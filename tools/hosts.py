#!/usr/bin/env python3
"""Hosts on one machine for DDS across a network link: Linux network namespaces and veth pairs.

Each host is a network namespace ``ftc-<name>`` with one interface ``eth0`` (address
``198.18.<net>.<k>/24``) whose other end sits on a bridge in a switch namespace
``ftc-<net>-sw``; nothing is created in the root namespace, so no DDS traffic can reach the
machine's real network. The addresses come from 198.18.0.0/15, the range RFC 2544 sets aside for
benchmarking network devices. A host's link is the veth end on the switch (``ftcs-<name>``):
taking it down cuts the host off; ``tc ... tbf`` on both ends limits its rate.

Processes run inside a host with ``ip netns exec``; DDS between hosts needs
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (multicast discovery on the host's subnet) and Fast
DDS's UDPv4 transport only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: its shared-memory transport
would otherwise bypass the link, since namespaces share /dev/shm). :func:`host_env` sets both.

Needs root (CAP_NET_ADMIN). Everything made is removed on exit, on an exception, on SIGINT and
SIGTERM, and by ``hosts.py down`` afterwards (which removes every ``ftc-*`` namespace left by a
crashed run).

    sudo tools/hosts.py up plant controller recorder     # make them; prints the addresses
    sudo tools/hosts.py run controller -- ftc_controller --ros-args ...
    sudo tools/hosts.py cut controller 0.5               # link down for 0.5 s, then up
    sudo tools/hosts.py limit controller 1mbit           # tbf on the controller's link
    sudo tools/hosts.py down                             # remove everything
"""
from __future__ import annotations

import argparse
import atexit
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator, Sequence

PREFIX = "ftc-"
DEFAULT_NET = 77


class HostsError(RuntimeError):
    """A host could not be made, used or removed (the message says which command failed)."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(["ip", *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise HostsError(f"ip {' '.join(args)}: {proc.stderr.strip() or proc.returncode}")
    return proc


def _tc(ns: str, *args: str) -> None:
    proc = subprocess.run(["ip", "netns", "exec", ns, "tc", *args], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise HostsError(f"tc {' '.join(args)} in {ns}: {proc.stderr.strip()}")


def namespaces(prefix: str = PREFIX) -> list[str]:
    """Every network namespace whose name starts with ``prefix`` (``ftc-``)."""
    out = _ip("netns", "list").stdout.split()
    return [name for name in out if name.startswith(prefix)]


def can_make_hosts() -> tuple[bool, str]:
    """Whether this process can make network namespaces, and why not."""
    if os.geteuid() != 0:
        return False, "needs root (CAP_NET_ADMIN) to make network namespaces"
    probe = f"{PREFIX}probe-{os.getpid()}"
    proc = _ip("netns", "add", probe, check=False)
    if proc.returncode != 0:
        return False, f"ip netns add failed: {proc.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return True, ""


@dataclass
class Hosts:
    """Hosts joined by a switch; use as a context manager (removed at exit, whatever happens).

    Parameters
    ----------
    names : sequence of str
        Host names (letters, digits, ``_``; at most 10 characters: interface names are short).
    net : int
        Third octet of the subnet 198.18.<net>.0/24 (distinct runs at once use distinct nets).
    prefix : str
        Start of every namespace's name (default ``ftc-``), so that users of one machine
        keep apart.
    """

    names: Sequence[str]
    net: int = DEFAULT_NET
    made: list[str] = field(default_factory=list)
    prefix: str = PREFIX

    def __post_init__(self) -> None:
        for n in self.names:
            if not n or len(n) > 10 or not n.replace("_", "").isalnum():
                raise HostsError(f"host name {n!r}: expected 1-10 letters, digits or _")
        if not 0 <= self.net <= 255:
            raise HostsError(f"net {self.net}: expected 0..255")

    @property
    def switch(self) -> str:
        return f"{self.prefix}{self.net}-sw"

    def ns(self, name: str) -> str:
        """The namespace of host ``name``."""
        return f"{self.prefix}{self.net}-{name}"

    def address(self, name: str) -> str:
        """The host's IPv4 address."""
        return f"198.18.{self.net}.{10 + list(self.names).index(name)}"

    def link(self, name: str) -> str:
        """The switch-side interface of the host's link."""
        return f"ftcs{self.net}{name}"[:15]

    # -- making and removing ---------------------------------------------------------------
    def up(self) -> Hosts:
        """Make the switch and the hosts (removes a leftover set of the same net first)."""
        self.down()
        try:
            _ip("netns", "add", self.switch)
            self.made.append(self.switch)
            _ip("-n", self.switch, "link", "set", "lo", "up")
            _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
            _ip("-n", self.switch, "link", "set", "br0", "up")
            for name in self.names:
                ns = self.ns(name)
                _ip("netns", "add", ns)
                self.made.append(ns)
                _ip("-n", ns, "link", "set", "lo", "up")
                # the pair is made inside the host, its far end moved to the switch
                _ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name",
                    self.link(name))
                _ip("-n", ns, "link", "set", self.link(name), "netns", self.switch)
                _ip("-n", ns, "addr", "add", f"{self.address(name)}/24", "dev", "eth0")
                _ip("-n", ns, "link", "set", "eth0", "up")
                _ip("-n", self.switch, "link", "set", self.link(name), "master", "br0")
                _ip("-n", self.switch, "link", "set", self.link(name), "up")
                # multicast (DDS discovery) leaves through eth0
                _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")
        except BaseException:
            self.down()
            raise
        return self

    def down(self) -> None:
        """Remove the hosts and the switch of this net (deleting a namespace deletes its
        interfaces, and a veth pair goes with either end)."""
        mine = [self.switch] + [self.ns(n) for n in self.names]
        for ns in namespaces(self.prefix):
            if ns in mine or ns.startswith(f"{self.prefix}{self.net}-"):
                _ip("netns", "del", ns, check=False)
        self.made.clear()

    def __enter__(self) -> Hosts:
        self.up()
        atexit.register(self.down)
        return self

    def __exit__(self, *exc: object) -> None:
        self.down()
        atexit.unregister(self.down)

    # -- using -----------------------------------------------------------------------------
    def command(self, name: str, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside host ``name``."""
        return ["ip", "netns", "exec", self.ns(name), *argv]

    def set_link(self, name: str, up: bool) -> None:
        """Take the host's link down or bring it up (both ends, as a pulled cable)."""
        state = "up" if up else "down"
        _ip("-n", self.switch, "link", "set", self.link(name), state)

    def cut(self, name: str, seconds: float) -> tuple[float, float]:
        """Link down for ``seconds``, then up; the monotonic times of both edges."""
        self.set_link(name, False)
        down = time.monotonic()
        try:
            time.sleep(seconds)
        finally:
            self.set_link(name, True)
        return down, time.monotonic()

    def limit(self, name: str, rate: str, burst: str = "16kb", latency: str = "50ms") -> None:
        """Token-bucket limit on the host's link, both directions (``tc qdisc ... tbf``)."""
        _tc(self.ns(name), "qdisc", "replace", "dev", "eth0", "root", "tbf", "rate", rate,
            "burst", burst, "latency", latency)
        _tc(self.switch, "qdisc", "replace", "dev", self.link(name), "root", "tbf", "rate", rate,
            "burst", burst, "latency", latency)

    def unlimit(self, name: str) -> None:
        """Remove the rate limit."""
        for ns, dev in ((self.ns(name), "eth0"), (self.switch, self.link(name))):
            subprocess.run(["ip", "netns", "exec", ns, "tc", "qdisc", "del", "dev", dev, "root"],
                           capture_output=True)


def host_env(base: dict[str, str] | None = None, domain: int | None = None) -> dict[str, str]:
    """Environment for ROS 2 nodes on these hosts: SUBNET discovery, UDPv4 only."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env.pop("ROS_STATIC_PEERS", None)
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    return env


@contextmanager
def hosts(names: Sequence[str], net: int = DEFAULT_NET) -> Iterator[Hosts]:
    """``with hosts(["plant", "controller"]) as h: ...``; removed at exit."""
    with Hosts(list(names), net) as h:
        yield h


# --- command line ---------------------------------------------------------------------------

def _main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hosts.py", description=__doc__.split("\n\n")[0],
                                 epilog=__doc__.split("\n\n", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--net", type=int, default=DEFAULT_NET,
                    help=f"third octet of 198.18.NET.0/24 (default {DEFAULT_NET})")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("up", help="make the hosts (and the switch)")
    p.add_argument("names", nargs="+")
    sub.add_parser("down", help="remove every host and switch of this net")
    sub.add_parser("list", help="list the ftc-* namespaces")
    p = sub.add_parser("run", help="run a command inside a host, with SUBNET/UDPv4 DDS")
    p.add_argument("name")
    p.add_argument("argv", nargs=argparse.REMAINDER)
    p = sub.add_parser("cut", help="take a host's link down for S seconds")
    p.add_argument("name")
    p.add_argument("seconds", type=float)
    p = sub.add_parser("limit", help="rate-limit a host's link (tbf), e.g. 1mbit; 'off' removes")
    p.add_argument("name")
    p.add_argument("rate")
    args = ap.parse_args(argv)
    names = [ns.rsplit("-", 1)[1] for ns in namespaces()
             if ns.startswith(f"{PREFIX}{args.net}-") and not ns.endswith("-sw")]
    try:
        if args.cmd == "up":
            h = Hosts(args.names, args.net).up()
            for n in args.names:
                print(f"{n}: namespace {h.ns(n)}, address {h.address(n)}, link {h.link(n)}")
        elif args.cmd == "down":
            Hosts(names or ["x"], args.net).down()
        elif args.cmd == "list":
            print("\n".join(namespaces()))
        else:
            h = Hosts(names, args.net)
            if args.name not in names:
                raise HostsError(f"no host {args.name!r} (hosts: {', '.join(names) or 'none'})")
            if args.cmd == "run":
                cmd = args.argv[1:] if args.argv[:1] == ["--"] else args.argv
                os.execvpe("ip", h.command(args.name, cmd), host_env())
            elif args.cmd == "cut":
                h.cut(args.name, args.seconds)
            elif args.cmd == "limit":
                if args.rate == "off":
                    h.unlimit(args.name)
                else:
                    h.limit(args.name, args.rate)
    except HostsError as exc:
        print(f"hosts.py: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    sys.exit(_main())
