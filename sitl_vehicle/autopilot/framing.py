"""MAVLink 2 frames of pymavlink messages packed in one pass: the bytes pymavlink's ``MAVLink.send``
writes for the same message, at about a third of its cost (the vehicle streams 150 and more a second).

``send(mav, msg)`` writes ``msg`` to ``mav.file`` as ``mav.send(msg)`` would and advances ``mav``'s
sequence number and counters the same way.  The payload is the message class's own ``struct``
(``unpacker``) over its fields in wire order (arrays spread), with MAVLink 2's trailing zero bytes cut (one
byte kept at least); then the header and the CRC over header, payload and the class's ``crc_extra``
(pymavlink's ``x25crc``), by the MAVLink 2 packet layout.  A signed link, and a message with a text field
(STATUSTEXT, PARAM_VALUE: pymavlink packs those from a private copy of the text), go through
``mav.send``: signing stays where it is implemented.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_STX = 253  # MAVLink 2 start byte
#: Per message class: its fields in wire order, each with the array length to spread (0: one value);
#: None for a class with a text field.
_WIRE: dict[type, tuple[tuple[str, int], ...] | None] = {}


def _wire_fields(cls: type) -> tuple[tuple[str, int], ...] | None:
    if cls not in _WIRE:
        kinds = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        # pymavlink lists the types in field order, the array lengths in wire order
        _WIRE[cls] = (
            None
            if "char" in kinds.values()
            else tuple(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        )
    return _WIRE[cls]


def send(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> None:
    """Write ``msg`` to ``mav.file`` as ``mav.send(msg)`` does (module docstring)."""
    fields = _wire_fields(type(msg))
    if fields is None or mav.signing.sign_outgoing:
        mav.send(msg)
        return
    values: list = []
    for name, spread in fields:
        if spread:
            values.extend(getattr(msg, name)[:spread])
        else:
            values.append(getattr(msg, name))
    payload = msg.unpacker.pack(*values)
    payload = payload.rstrip(b"\x00") or payload[:1]
    msg_id = msg.id
    frame = _HEADER.pack(_STX, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                         msg_id & 0xFFFF, msg_id >> 16) + payload  # fmt: skip
    frame += _CRC.pack(mavlink.x25crc(frame[1:] + bytes((msg.crc_extra,))).crc)
    mav.file.write(frame)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(frame)
