"""
Declare node parameters from a table of specs: each with a description and a range.

Ranges go on the ParameterDescriptor, so ``ros2 param describe`` shows them and rclpy rejects
out-of-range updates; values from ``--params-file`` are checked here at start-up, including list
elements and NaN, and reported as one clear ParameterError instead of a traceback.

A parameter has one default, its ParamSpec. The ROS-free cores keep the specs of their config
next to it (``@defaults_from(SPECS)`` gives the config dataclass those defaults) and the node
declares the same specs and builds the config with ``config_from``; so the specs and the
dataclasses in this module import no ROS package (only ``declare_parameters`` needs rclpy).
"""
import math
from dataclasses import dataclass
from types import SimpleNamespace


class ParameterError(ValueError):
    """A parameter value the node cannot run with; the message says which and why."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: object
    description: str
    min: float = None
    max: float = None
    read_only: bool = True
    # Read-only by default: a parameter the node only reads at start must not pretend to be live.

    def descriptor(self):
        """Build the ParameterDescriptor: description with the range, read-only flag."""
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
        descriptor = ParameterDescriptor(name=self.name, description=self._full_description(),
                                         read_only=self.read_only)
        scalar = self.default if not isinstance(self.default, (list, tuple)) else None
        if self.min is not None and self.max is not None and scalar is not None \
                and not isinstance(scalar, bool):
            if isinstance(scalar, int):
                descriptor.integer_range = [IntegerRange(from_value=int(self.min),
                                                         to_value=int(self.max), step=0)]
            elif isinstance(scalar, float):
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(self.min), to_value=float(self.max), step=0.0)]
        return descriptor

    def _full_description(self):
        if self.min is None and self.max is None:
            return self.description
        return '%s [range %s .. %s]' % (self.description,
                                        '-inf' if self.min is None else self.min,
                                        'inf' if self.max is None else self.max)

    def check(self, value):
        """Raise ParameterError unless ``value`` is finite and within [min, max] (elementwise)."""
        values = value if isinstance(value, (list, tuple)) else [value]
        for element in values:
            if isinstance(element, bool) or not isinstance(element, (int, float)):
                continue
            if isinstance(element, float) and not math.isfinite(element):
                raise ParameterError("parameter '%s' must be finite, got %r"
                                     % (self.name, element))
            if self.min is not None and element < self.min:
                raise ParameterError("parameter '%s' = %r is below its minimum %r (%s)"
                                     % (self.name, element, self.min, self.description))
            if self.max is not None and element > self.max:
                raise ParameterError("parameter '%s' = %r is above its maximum %r (%s)"
                                     % (self.name, element, self.max, self.description))


def attribute_name(spec):
    """Return the spec's name as a value-namespace attribute ('fault.delay' -> 'fault_delay')."""
    return spec.name.replace('.', '_')


def default_values(specs):
    """Return the declared defaults as the namespace ``declare_parameters`` would."""
    return SimpleNamespace(**{attribute_name(spec): spec.default for spec in specs})


def _field_value(value):
    # ROS hands lists; config dataclasses hold tuples (immutable, allowed as field defaults).
    return tuple(value) if isinstance(value, list) else value


def defaults_from(specs):
    """
    Give the config dataclass the specs' defaults (class decorator, below ``@dataclass``).

    Every spec must name a field, and such a field must not write a default of its own: the spec
    is the only one. The specs are kept as ``PARAMETER_SPECS`` for ``config_from``.
    """
    def decorate(cls):
        fields = cls.__dict__.get('__annotations__', {})
        for spec in specs:
            name = attribute_name(spec)
            if name not in fields:
                raise TypeError('%s has no field for parameter %r' % (cls.__name__, spec.name))
            if name in cls.__dict__:
                raise TypeError('%s.%s has a default of its own; its parameter declares it'
                                % (cls.__name__, name))
            setattr(cls, name, _field_value(spec.default))
        cls.PARAMETER_SPECS = tuple(specs)
        return cls
    return decorate


def config_from(config_class, values, **others):
    """
    Build ``config_class`` with every declared-parameter field taken from the value namespace.

    ``values`` is what ``declare_parameters`` (or ``default_values``) returned; ``others`` sets
    fields that are not parameters or need converting first.
    """
    kwargs = {name: _field_value(getattr(values, name))
              for name in map(attribute_name, config_class.PARAMETER_SPECS) if name not in others}
    kwargs.update(others)
    return config_class(**kwargs)


def _coerce_integer_overrides(node, spec):
    # YAML `lens_height: 1` is an integer; a float parameter should still accept it.
    overrides = getattr(node, '_parameter_overrides', None)
    if not overrides or spec.name not in overrides:
        return
    from rclpy.parameter import Parameter
    override = overrides[spec.name]
    if isinstance(spec.default, float) and override.type_ == Parameter.Type.INTEGER:
        overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE, float(override.value))
    elif isinstance(spec.default, (list, tuple)) and spec.default \
            and isinstance(spec.default[0], float) \
            and override.type_ == Parameter.Type.INTEGER_ARRAY:
        overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY,
                                         [float(v) for v in override.value])


def declare_parameters(node, specs):
    """Declare every spec on ``node``; return a namespace of the values (names with '.' -> '_')."""
    from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                                  ParameterException)
    values = {}
    for spec in specs:
        _coerce_integer_overrides(node, spec)
        try:
            value = node.declare_parameter(spec.name, spec.default, spec.descriptor()).value
        except InvalidParameterValueException as exc:
            raise ParameterError("parameter '%s' rejected: %s"
                                 % (spec.name, _one_line(exc))) from None
        except (InvalidParameterTypeException, ParameterException, TypeError) as exc:
            raise ParameterError("parameter '%s' has the wrong type (default %r): %s"
                                 % (spec.name, spec.default, _one_line(exc))) from None
        spec.check(value)
        values[attribute_name(spec)] = value
    return SimpleNamespace(**values)


def values_from_parameters(specs, given):
    """
    Return the namespace declare_parameters would give for the values ``given``, no ROS.

    ``given`` maps names to values (e.g. read from a parameter file); missing names take their
    declared default, names no spec declares are ignored (as rclpy ignores undeclared
    overrides). Integers are taken for floats as declare_parameters takes them; a value of
    another type or out of range is a ParameterError.
    """
    values = {}
    for spec in specs:
        value = given.get(spec.name, spec.default)
        value = _as_declared_type(spec, value)
        spec.check(value)
        values[spec.name.replace('.', '_')] = value
    return SimpleNamespace(**values)


def _as_declared_type(spec, value):
    default = spec.default
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, list) and isinstance(value, list):
        if default and isinstance(default[0], float):
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                     for v in value]
        kind = type(default[0]) if default else None
        if kind is not None and not all(type(v) is kind for v in value):
            raise ParameterError("parameter '%s' must be a list of %s, got %r"
                                 % (spec.name, kind.__name__, value))
        return value
    if type(value) is not type(default):
        raise ParameterError("parameter '%s' must be a %s, got %r"
                             % (spec.name, type(default).__name__, value))
    return value


def _one_line(exc):
    return ' '.join(str(exc).split())
