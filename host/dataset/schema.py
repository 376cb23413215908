"""The JSON of a dataset (its manifest) and of a trial (its meta record), checked against one
description of each, with messages that name the field.

A schema is a Python type (str, int, float, bool; float accepts ints, bool is never a
number), a tuple of alternatives, [item] for a list, {str: value} for a mapping of any keys,
or a Fields of named keys, each required unless wrapped in Optional. Small enough to read
here whole; a schema library would add more than it saves.
"""


class Optional:
    def __init__(self, schema):
        self.schema = schema


class Fields(dict):
    """Named keys; other keys are allowed (free metadata)."""


NAMES = [str]
STREAM = Fields(
    channels=NAMES,
    units=NAMES,
    rate_hz=float,
    event_driven=Optional(bool),
    kinds=Optional(NAMES),
    sources=Optional((None, [(str, int)], {str: (str, int)})),
)
LABELS = {str: (str, None)}
MANIFEST = Fields(
    format=str,
    version=int,
    name=Optional(str),
    label_sets={str: NAMES},
    streams={str: STREAM},
    trials=[Fields(file=str, labels=LABELS)],
)
TRIAL_META = Fields(format=str, version=int, labels=LABELS, streams={str: STREAM})

_TYPE_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false",
               None: "null", list: "a list", dict: "an object"}  # fmt: skip


def problem(value, schema, where):
    """What is wrong with value at its first field that schema refuses (naming the field from
    where on), or None."""
    return _problem(value, schema, where)


def _problem(value, schema, where):
    if isinstance(schema, tuple):
        problems = [_problem(value, s, where) for s in schema]
        if all(problems):
            return "%s must be %s, not %s" % (where, " or ".join(_describe(s) for s in schema),
                                              _shown(value))  # fmt: skip
        return None
    if isinstance(schema, Fields):
        if not isinstance(value, dict):
            return "%s must be an object, not %s" % (where, _shown(value))
        return _first(_field(value, key, field, where) for key, field in schema.items())
    if isinstance(schema, list):
        if not isinstance(value, list):
            return "%s must be a list, not %s" % (where, _shown(value))
        return _first(_problem(v, schema[0], "%s[%d]" % (where, i)) for i, v in enumerate(value))
    if isinstance(schema, dict):
        if not isinstance(value, dict):
            return "%s must be an object, not %s" % (where, _shown(value))
        ((_, item),) = schema.items()
        return _first(_problem(v, item, "%s.%s" % (where, k)) for k, v in value.items())
    if schema is None:
        return None if value is None else "%s must be null" % where
    if schema is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif schema is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, schema)
    return None if ok else "%s must be %s, not %s" % (where, _describe(schema), _shown(value))


def _field(value, key, field, where):
    optional = isinstance(field, Optional)
    if key not in value:
        return None if optional else "%s.%s is missing" % (where, key)
    return _problem(value[key], field.schema if optional else field, where + "." + key)


def _first(problems):
    """The first problem of a lazy sequence of them (None when there is none)."""
    return next((p for p in problems if p is not None), None)


def _describe(schema):
    if isinstance(schema, list):
        return "a list"
    if isinstance(schema, (dict, Fields)):
        return "an object"
    return _TYPE_NAMES.get(schema, str(schema))


def _shown(value):
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
