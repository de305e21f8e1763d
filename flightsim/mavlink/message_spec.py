"""A MAVLink message as its id and the arguments of pymavlink's encoder for it.

The SITL builds its streams in this form and hands every message to its link process in
it (see sitl/link.py): a pymavlink message object does not cross a process boundary cheaply, and
building the object is then the link's work, not the physics process's. ``message_of``
makes the message, with the encoder's defaults for the arguments a spec leaves out;
``fitted`` keeps every integer field of a spec within its type's range.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

Spec = tuple[int, tuple]

_ENCODER = mavlink.MAVLink(None)  # its *_encode methods only build; they send nothing
_ENCODE: dict[int, Callable[..., mavlink.MAVLink_message]] = {}
_INT_RANGES = {
    f"{sign}int{bits}_t": (0, 2**bits - 1) if sign else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
    for sign in ("", "u")
    for bits in (8, 16, 32, 64)
}
# Per message id: (argument index, field name, lowest, highest) of each integer field.
_INT_FIELDS: dict[int, tuple[tuple[int, str, int, int], ...]] = {}


def message_of(spec: Spec) -> mavlink.MAVLink_message:
    """The message a spec stands for, as pymavlink's ``<name>_encode`` builds it."""
    msg_id, args = spec
    encode = _ENCODE.get(msg_id)
    if encode is None:
        name = mavlink.mavlink_map[msg_id].msgname.lower()
        encode = _ENCODE[msg_id] = getattr(_ENCODER, f"{name}_encode")
    return encode(*args)


def fitted(spec: Spec, clamped: Counter[str]) -> Spec:
    """``spec`` with each integer field (and each element of an integer array) within its
    type's range, as struct packs it: a value beyond is clamped to the range and counted in
    ``clamped`` as "MESSAGE.field"."""
    msg_id, args = spec
    fields = _INT_FIELDS.get(msg_id)
    if fields is None:
        cls = mavlink.mavlink_map[msg_id]
        fields = _INT_FIELDS[msg_id] = tuple(
            (i, name, *_INT_RANGES[kind])
            for i, (name, kind) in enumerate(zip(cls.fieldnames, cls.fieldtypes, strict=True))
            if kind in _INT_RANGES
        )
    out = None
    for i, name, low, high in fields:
        if i >= len(args):
            break
        value = args[i]
        if isinstance(value, (list, tuple)):
            if all(low <= v <= high for v in value):
                continue
            values = value
        elif low <= value <= high:
            continue
        else:
            values = (value,)
        clamped[f"{mavlink.mavlink_map[msg_id].msgname}.{name}"] += 1
        fit = [min(max(v, low), high) for v in values]
        out = list(args) if out is None else out
        out[i] = fit if isinstance(value, (list, tuple)) else fit[0]
    return spec if out is None else (msg_id, tuple(out))


def spec_of(msg: mavlink.MAVLink_message) -> Spec:
    """The spec of a message: its fields in the encoder's order. pymavlink keeps a char
    array decoded; it goes back as bytes, exactly for the ASCII that MAVLink strings carry."""
    return msg.get_msgId(), tuple(
        getattr(msg, name).encode() if kind == "char" else getattr(msg, name)
        for name, kind in zip(msg.get_fieldnames(), msg.fieldtypes, strict=True)
    )
