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
from collections.abc import Callable, Sequence
from operator import attrgetter

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_STX = 253  # MAVLink 2 start byte


def _crc(data: bytes) -> int:
    """pymavlink's X.25 CRC of ``data`` (its C implementation, when it has one, called directly)."""
    if mavlink.mcrf4xx is not None:
        return mavlink.mcrf4xx(data, 0xFFFF)
    return mavlink.x25crc(data).crc


#: Per message class: a function of a message giving its payload's values in wire order (arrays spread),
#: or None for a class with a text field.
_WIRE: dict[type, Callable[[mavlink.MAVLink_message], Sequence] | None] = {}


def _wire_values(cls: type) -> Callable[[mavlink.MAVLink_message], Sequence] | None:
    if cls not in _WIRE:
        kinds = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        # pymavlink lists the types in field order, the array lengths in wire order
        fields = tuple(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        if "char" in kinds.values():
            _WIRE[cls] = None
        elif not any(n for _, n in fields):
            _WIRE[cls] = attrgetter(*cls.ordered_fieldnames) if len(fields) > 1 else _one(fields[0][0])
        else:
            _WIRE[cls] = _spread(fields)
    return _WIRE[cls]


def _one(name: str) -> Callable[[mavlink.MAVLink_message], Sequence]:
    return lambda msg: (getattr(msg, name),)


def _spread(fields: tuple[tuple[str, int], ...]) -> Callable[[mavlink.MAVLink_message], Sequence]:
    def values(msg: mavlink.MAVLink_message) -> list:
        out: list = []
        for name, n in fields:
            if n:
                out.extend(getattr(msg, name)[:n])
            else:
                out.append(getattr(msg, name))
        return out

    return values


def send(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> None:
    """Write ``msg`` to ``mav.file`` as ``mav.send(msg)`` does (module docstring)."""
    values = _wire_values(type(msg))
    if values is None or mav.signing.sign_outgoing:
        mav.send(msg)
        return
    payload = msg.unpacker.pack(*values(msg))
    payload = payload.rstrip(b"\x00") or payload[:1]
    msg_id = msg.id
    frame = _HEADER.pack(_STX, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                         msg_id & 0xFFFF, msg_id >> 16) + payload  # fmt: skip
    frame += _CRC.pack(_crc(frame[1:] + bytes((msg.crc_extra,))))
    mav.file.write(frame)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(frame)
