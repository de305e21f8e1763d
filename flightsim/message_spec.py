"""A MAVLink message as its id and the arguments of pymavlink's encoder for it.

The SITL builds its streams in this form and hands every message to its link process in
it (see link.py): a pymavlink message object does not cross a process boundary cheaply, and
building the object is then the link's work, not the physics process's. ``message_of``
makes the message, with the encoder's defaults for the arguments a spec leaves out.
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

Spec = tuple[int, tuple]

_ENCODER = mavlink.MAVLink(None)  # its *_encode methods only build; they send nothing
_ENCODE: dict[int, Callable[..., mavlink.MAVLink_message]] = {}


def message_of(spec: Spec) -> mavlink.MAVLink_message:
    """The message a spec stands for, as pymavlink's ``<name>_encode`` builds it."""
    msg_id, args = spec
    encode = _ENCODE.get(msg_id)
    if encode is None:
        name = mavlink.mavlink_map[msg_id].msgname.lower()
        encode = _ENCODE[msg_id] = getattr(_ENCODER, f"{name}_encode")
    return encode(*args)


def spec_of(msg: mavlink.MAVLink_message) -> Spec:
    """The spec of a message: its fields in the encoder's order. pymavlink keeps a char
    array decoded; it goes back as bytes, exactly for the ASCII that MAVLink strings carry."""
    return msg.get_msgId(), tuple(
        getattr(msg, name).encode() if kind == "char" else getattr(msg, name)
        for name, kind in zip(msg.get_fieldnames(), msg.fieldtypes, strict=True)
    )
