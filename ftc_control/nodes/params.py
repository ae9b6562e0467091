"""ROS 2 parameters from the declarative tables of :mod:`ftc_control.core.spec`.

:func:`descriptor_for` turns a :class:`~ftc_control.core.spec.ParamSpec` row into
a ``ParameterDescriptor`` (type, description with unit and range, numeric range,
read-only flag). :func:`declare_table` declares a whole table on a node and
installs validate-then-commit callbacks:

* start-up: the values from ``--params-file`` / ``-p`` (rclpy's overrides) are
  overlaid on the table's defaults and the *whole* set goes through the node's
  validator before anything is declared; an invalid set raises
  :class:`~ftc_control.errors.FtcParameterError` (the node's ``main`` prints it
  and exits non-zero, see :func:`ftc_control.nodes.runtime.run_node`);
* live changes (``ros2 param set``, ``set_parameters``): the candidate set
  (current values overlaid with the changes) is validated as a whole; if the
  validator raises, the change is rejected with its message as the reason and
  the old values stay; if it passes, the new object is handed to ``apply``
  after rclpy has stored the values.

Integers for ``double`` parameters
----------------------------------
rclpy 7.1.6 types a parameter from its YAML/command-line literal: ``K: 50`` or
``-p K:=50`` arrive as INTEGER, and a statically typed DOUBLE parameter
refuses them (``InvalidParameterTypeException`` at declaration, "Wrong
parameter type" on a live set). Writing ``50`` for a gain is an easy mistake
with no ambiguity, so this module converts integers (and integer arrays) to
floats for ``double`` and ``double_array`` parameters, both in the overrides at
start-up and in live sets (through a pre-set callback). Other type mismatches
are reported with a message that names the parameter and the expected type.
"""
from __future__ import annotations

import array
import math
from typing import Any, Callable, Mapping, Optional, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ftc_control.core.spec import ParamSpec
from ftc_control.errors import FtcParameterError

__all__ = ["ParameterBinding", "declare_table", "descriptor_for", "is_structural", "read_values",
           "ros_type"]

_TYPES = {
    "bool": Parameter.Type.BOOL,
    "int": Parameter.Type.INTEGER,
    "double": Parameter.Type.DOUBLE,
    "string": Parameter.Type.STRING,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
    "int_array": Parameter.Type.INTEGER_ARRAY,
    "string_array": Parameter.Type.STRING_ARRAY,
}
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1


def ros_type(spec: ParamSpec) -> Parameter.Type:
    """The rclpy parameter type of a table row."""
    try:
        return _TYPES[spec.kind]
    except KeyError:
        raise FtcParameterError(spec.name, f"unknown parameter kind {spec.kind!r}") from None


def is_structural(spec: ParamSpec) -> bool:
    """A read-only row of a lifecycle node's table that is not a process setting: it changes
    the node's structure (joints, rate, model, engine ...), so it is refused while the node is
    active and accepted while it is unconfigured or inactive (taken in at the next
    activation). Rows with ``extra={"scope": "process"}`` (``autostart``, the OS settings)
    stay read-only."""
    return spec.read_only and spec.extra.get("scope") != "process"


def descriptor_for(spec: ParamSpec, *, lifecycle: bool = False) -> ParameterDescriptor:
    """A ``ParameterDescriptor`` for one table row.

    The description carries the range text (``ParamSpec.range_text``) and
    whether the parameter is read-only (``lifecycle``: a structural row, :func:`is_structural`,
    is writable for rclpy and carries "structural" in its text); scalar numbers with bounds get a
    ``FloatingPointRange`` / ``IntegerRange`` (ROS ranges are closed: open
    bounds such as α in (0, 1) are enforced by the validator, the descriptor
    shows the closure). Arrays carry their range in the text only.
    """
    text = spec.description
    rng = spec.range_text()
    extras = []
    if rng:
        extras.append(f"range {rng}" if not spec.choices else rng)
    if spec.length is not None:
        extras.append("one value per joint" if spec.length == -1 else f"{spec.length} values")
    read_only = spec.read_only
    if lifecycle and is_structural(spec):
        read_only = False
        extras.append("structural: refused while the node is active, accepted while it is "
                      "unconfigured or inactive")
    elif spec.read_only:
        extras.append("read-only: set at start-up only")
    if extras:
        text = f"{text} [{'; '.join(extras)}]"
    desc = ParameterDescriptor(
        name=spec.name, type=ros_type(spec).value, description=text, read_only=read_only,
        additional_constraints=rng)
    if spec.kind == "double" and (spec.low is not None or spec.high is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.low is None else float(spec.low),
            to_value=math.inf if spec.high is None else float(spec.high), step=0.0)]
    elif spec.kind == "int" and (spec.low is not None or spec.high is not None):
        desc.integer_range = [IntegerRange(
            from_value=_INT64_MIN if spec.low is None else math.ceil(spec.low),
            to_value=_INT64_MAX if spec.high is None else math.floor(spec.high), step=0)]
    return desc


def _plain(value: Any) -> Any:
    """rclpy's parameter value as plain Python (array.array and numpy -> list)."""
    if isinstance(value, array.array) or hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


def _coerce(spec: ParamSpec, value: Any) -> Any:
    """Convert a parameter value to the table's kind, or raise naming the parameter.

    Integers become floats for ``double``/``double_array`` (see the module
    docstring); anything else of the wrong type is an error.
    """
    value = _plain(value)
    kind = spec.kind
    if kind == "double":
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, float):
            return value
        raise FtcParameterError(spec.name, f"expected a number (double, e.g. 50.0), got {value!r}")
    if kind == "double_array":
        if isinstance(value, (bytes, list)) and len(value) == 0:
            return []  # rclpy types an empty YAML list as a byte array
        if isinstance(value, list) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]
        raise FtcParameterError(
            spec.name, f"expected a list of numbers (double array, e.g. [1.0, 2.0]), got {value!r}")
    expected = {"bool": bool, "int": int, "string": str}
    if kind in expected:
        ok = isinstance(value, expected[kind]) and (kind == "bool" or not isinstance(value, bool))
        if not ok:
            raise FtcParameterError(spec.name, f"expected a {kind}, got {value!r}")
        return value
    if kind in ("int_array", "string_array"):
        if isinstance(value, bytes) and len(value) == 0:
            return []
        item = int if kind == "int_array" else str
        if isinstance(value, list) and all(
                isinstance(v, item) and not isinstance(v, bool) for v in value):
            return value
        raise FtcParameterError(spec.name, f"expected a list of {item.__name__}s, got {value!r}")
    raise FtcParameterError(spec.name, f"unknown parameter kind {kind!r}")


def read_values(node: Node, table: Sequence[ParamSpec]) -> dict[str, Any]:
    """Current values of a table's parameters on ``node`` as a flat dict (lists, not arrays)."""
    return {s.name: _plain(node.get_parameter(s.name).value) for s in table}


class ParameterBinding:
    """A node's parameter table, its validated object, and the live-change callbacks.

    Create it with :func:`declare_table`.

    Attributes
    ----------
    table : tuple of ParamSpec
    values : dict
        Current flat values (what the node's parameters hold).
    current : object
        What the validator returned for :attr:`values`.
    """

    def __init__(self, node: Node, table: Sequence[ParamSpec],
                 validator: Callable[[dict[str, Any]], Any],
                 apply: Optional[Callable[[Any], None]],
                 state: Optional[Callable[[], str]] = None) -> None:
        self.node = node
        #: a lifecycle node's state label (None: a plain node, validated at declaration)
        self.state = state
        self.structural = {s.name for s in table if state is not None and is_structural(s)}
        #: structural values changed while inactive: the node configures again on activation
        self.restructure = False
        #: start-up values of the wrong type (a lifecycle node's configure reports them)
        self.startup_errors: list[FtcParameterError] = []
        self.table = tuple(table)
        self.by_name = {s.name: s for s in self.table}
        self.validator = validator
        self.apply = apply
        self.values: dict[str, Any] = {}
        self.current: Any = None
        self._pending: Optional[tuple[dict[str, Any], Any]] = None
        self._type_errors: dict[str, FtcParameterError] = {}

    def _pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        """Runs before rclpy's own checks (type, range, read-only) on a live set.

        Integers for ``double`` parameters become floats. A value of any other
        wrong type would meet rclpy's type check, whose reason does not name
        the parameter; it is swapped for a placeholder of the right type and
        the error is kept, so that :meth:`_on_set` rejects the set with a
        message naming the parameter. Nothing is stored in either case.
        """
        self._type_errors = {}
        out = []
        for p in parameters:
            spec = self.by_name.get(p.name)
            if spec is not None and p.type_ != Parameter.Type.NOT_SET:
                try:
                    value = _coerce(spec, p.value)
                except FtcParameterError as exc:
                    self._type_errors[p.name] = exc
                    p = self.node.get_parameter(p.name)
                else:
                    if p.type_ != ros_type(spec):
                        p = Parameter(p.name, ros_type(spec), value)
            out.append(p)
        return out

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p for p in parameters if p.name in self.by_name}
        if not changes:
            return SetParametersResult(successful=True)
        candidate = dict(self.values)
        state = self.state() if self.state is not None else "active"
        try:
            for name in changes:
                if name in self._type_errors:
                    raise self._type_errors[name]
            for name, p in changes.items():
                if p.type_ == Parameter.Type.NOT_SET:
                    raise FtcParameterError(name, "cannot be unset")
                if name in self.structural and state == "active":
                    raise FtcParameterError(
                        name, "structural: refused while the node is active (deactivate it "
                              "with lifecycle_msgs ~/change_state, set it, activate again)")
                candidate[name] = _coerce(self.by_name[name], p.value)
            # unconfigured: the set is validated as a whole by configure
            obj = self.validator(candidate) if state != "unconfigured" else None
        except FtcParameterError as exc:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = (candidate, obj)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        if self._pending is None or not any(p.name in self.by_name for p in parameters):
            return
        (values, obj), self._pending = self._pending, None
        structural = any(values[n] != self.values.get(n) for n in self.structural)
        self.values = values
        if obj is None:               # unconfigured: configure takes it in
            return
        self.current = obj
        if structural:                # inactive: the next activation configures again
            self.restructure = True
        elif self.apply is not None:
            self.apply(self.current)

    def configure(self) -> Any:
        """A lifecycle node's configure: validate the current set as a whole; the object.

        Raises
        ------
        FtcParameterError
            A start-up value of the wrong type, or the validator's refusal (the node stays
            unconfigured).
        """
        if self.startup_errors:
            raise self.startup_errors[0]
        values = read_values(self.node, self.table)
        values = {n: _coerce(self.by_name[n], v) for n, v in values.items()}
        obj = self.validator(dict(values))
        self.values, self.current, self.restructure = values, obj, False
        return obj


def _in_descriptor_range(desc: ParameterDescriptor, value: Any) -> bool:
    """Whether a scalar ``value`` lies in the descriptor's closed range (rclpy's check)."""
    ranges = list(desc.floating_point_range) + list(desc.integer_range)
    if not ranges or isinstance(value, (list, str, bool)):
        return True
    r = ranges[0]
    return r.from_value <= value <= r.to_value


def declare_table(node: Node, table: Sequence[ParamSpec],
                  validator: Callable[[dict[str, Any]], Any],
                  apply: Optional[Callable[[Any], None]] = None, *,
                  unknown: str = "warn",
                  state: Optional[Callable[[], str]] = None) -> ParameterBinding:
    """Declare a parameter table on ``node``, validate it, and watch for live changes.

    Parameters
    ----------
    node : Node
        The node; its parameter overrides (``--params-file``, ``-p``) are used.
    table : sequence of ParamSpec
        The node's parameter table.
    validator : callable(dict) -> object
        Checks a complete flat ``{name: value}`` set and returns the object
        the node works with; raises FtcParameterError naming the culprit
        (e.g. ``lambda v: spec.validate(table, v, n_joints)``).
    apply : callable(object), optional
        Called with the validator's result after a live change was accepted
        and stored (not at start-up: read :attr:`ParameterBinding.current`).
    unknown : {'warn', 'error', 'ignore'}
        What to do with overrides for this node that are not in the table
        (typos in a params file). ``/**`` keys shared by all nodes reach
        every node, hence the default ``'warn'``.
    state : callable() -> str, optional
        A lifecycle node's state label. With it nothing is validated at declaration (a
        value of the wrong type is kept in :attr:`ParameterBinding.startup_errors` and the
        default declared): :meth:`ParameterBinding.configure` validates the set. Structural
        rows (:func:`is_structural`) are writable, refused while ``state()`` is ``active``;
        while ``unconfigured`` a live set is only type-checked.

    Returns
    -------
    ParameterBinding

    Raises
    ------
    FtcParameterError
        If the start-up set is invalid (wrong type, out of range, required
        and missing, rejected by the validator), or with ``unknown='error'``.
    """
    if unknown not in ("warn", "error", "ignore"):
        raise ValueError(f"unknown: expected 'warn', 'error' or 'ignore', got {unknown!r}")
    overrides: Mapping[str, Parameter] = getattr(node, "_parameter_overrides", {})
    names = {s.name for s in table}
    strangers = sorted(n for n in overrides
                       if n not in names and not node.has_parameter(n)
                       and n != "use_sim_time" and not n.startswith("qos_overrides."))
    if strangers and unknown != "ignore":
        known = ", ".join(sorted(names))
        if unknown == "error":
            raise FtcParameterError(strangers[0], f"unknown parameter (known: {known})")
        node.get_logger().warning(
            f"ignoring parameters this node does not know: {', '.join(strangers)} "
            f"(known: {known})")

    binding = ParameterBinding(node, table, validator, apply, state)
    candidate: dict[str, Any] = {}
    for spec in table:
        if spec.name in overrides:
            try:
                candidate[spec.name] = _coerce(spec, overrides[spec.name].value)
                continue
            except FtcParameterError as exc:
                if state is None:
                    raise
                binding.startup_errors.append(exc)   # configure reports it
        if spec.default is not None:
            candidate[spec.name] = _coerce(spec, spec.default)
    obj = None
    if state is None:
        obj = validator(dict(candidate))  # raises FtcParameterError for a bad start-up set
    missing = [s.name for s in table if s.name not in candidate]
    if missing:  # the validator accepted a set without them: it must supply no value
        raise FtcParameterError(missing[0], "required, but not given")

    for spec in table:
        value = candidate[spec.name]
        desc = descriptor_for(spec, lifecycle=state is not None)
        if state is not None and value is not None and not _in_descriptor_range(desc, value):
            # a lifecycle node declares now and validates at configure: a value outside the
            # descriptor's range (rclpy would refuse to declare it) is reported there
            try:
                spec.check(value)
                binding.startup_errors.append(FtcParameterError(
                    spec.name, f"expected a value in {spec.range_text()}, got {value!r}"))
            except FtcParameterError as exc:
                binding.startup_errors.append(exc)
            value = _coerce(spec, spec.default)
        if isinstance(value, list) and not value:
            # rclpy would type [] as a byte array: declare by type, then set it (a read-only
            # parameter refuses the set, so it becomes read-only after the set).
            writable = ParameterDescriptor()
            writable.name, writable.type = desc.name, desc.type
            writable.description = desc.description
            node.declare_parameter(spec.name, ros_type(spec), writable, ignore_override=True)
            node.set_parameters([Parameter(spec.name, ros_type(spec), [])])
            if desc.read_only:
                node.set_descriptor(spec.name, desc)
        else:
            node.declare_parameter(spec.name, value, desc, ignore_override=True)
    binding.values = read_values(node, table)
    binding.current = obj
    node.add_pre_set_parameters_callback(binding._pre_set)
    node.add_on_set_parameters_callback(binding._on_set)
    node.add_post_set_parameters_callback(binding._post_set)
    return binding
