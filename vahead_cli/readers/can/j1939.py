"""SAE J1939 on 29-bit CAN ids: PGN, source address, "not available" codes, TP reassembly.

Identifier (J1939-21, 29 bits, most significant first)::

    priority (3) | EDP (1) | DP (1) | PF (8) | PS (8) | SA (8)

The parameter group number is ``EDP·2¹⁷ + DP·2¹⁶ + PF·2⁸ + (PS if PF ≥ 240 else 0)``: in
PDU1 (PF < 240) PS is the destination address and not part of the PGN; in PDU2 (PF ≥ 240) it
is the group extension. :func:`pgn_of` equals ``cantools.j1939.pgn_from_frame_id``.

Multi-packet messages (J1939-21 transport protocol) are reassembled passively by
:class:`TransportReassembler`:

- ``TP.CM`` (PGN 60416 = 0xEC00) opens a session: control byte 32 = BAM (broadcast, DA 255)
  or 16 = RTS (connection mode to one DA); bytes 2–3 are the total size [bytes], byte 4 the
  number of packets, bytes 6–8 the PGN carried. 255 = Abort closes the session.
- ``TP.DT`` (PGN 60160 = 0xEB00) carries packet ``byte 1`` (1, 2, ...) with 7 data bytes.
- A session is one (bus, SA, DA); a new ``TP.CM`` of the same triple replaces an unfinished
  one (counted as incomplete). Packets must arrive in order; a repeated packet (a
  retransmission after CTS) is ignored, a skipped one ends the session as incomplete.
- A session also ends, incomplete, when no packet arrives for :data:`TP_TIMEOUTS` T1
  (750 ms, BAM) or T2 (1250 ms, connection mode) after the previous one.
- The reassembled message is stamped with the time of its last ``TP.DT`` and carries the
  priority of its ``TP.CM``; its id is that of a single frame of the carried PGN from the
  same source address (the DA of the session in PDU1 PGNs), so it is matched to the DBC like
  any other frame. ``TP.DT`` packets without an open session are counted as orphans.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

import numpy as np

from vahead_cli.arrays import BoolArray, U64Array, UIntArray

#: Transport protocol connection management and data transfer PGNs (J1939-21).
PGN_TP_CM: Final = 0xEC00
PGN_TP_DT: Final = 0xEB00
#: TP.CM control bytes (J1939-21 5.10.3) that open or end a session; CTS (17) and
#: end-of-message acknowledgements (19) come from the receiver and need no action here.
TP_RTS: Final = 16
TP_BAM: Final = 32
TP_ABORT: Final = 255
#: Global destination address.
GLOBAL_ADDRESS: Final = 0xFF
#: Largest transported message [bytes]: 255 packets of 7 bytes (J1939-21).
TP_MAX_BYTES: Final = 1785


@dataclass(frozen=True, kw_only=True)
class TransportTimeouts:
    """Gaps [s] after which an unfinished transport session is dropped (J1939-21 5.10.2.4)."""

    #: T1: a receiver waits 750 ms for the next packet of a BAM.
    bam_s: float = 0.75
    #: T2: after a CTS the sender has 1250 ms to send data (connection mode).
    connection_s: float = 1.25


TP_TIMEOUTS: Final = TransportTimeouts()


def pgn_of(can_id: int) -> int:
    """PGN of a 29-bit identifier (module docstring)."""
    pf = (can_id >> 16) & 0xFF
    pgn = (can_id >> 8) & 0x3FFFF
    return pgn if pf >= 240 else pgn & 0x3FF00


def pgns_of(can_ids: UIntArray) -> UIntArray:
    """:func:`pgn_of` of many 29-bit identifiers."""
    ids = np.asarray(can_ids, dtype=np.uint32)
    pf = (ids >> 16) & 0xFF
    pgn = (ids >> 8) & 0x3FFFF
    return np.where(pf >= 240, pgn, pgn & 0x3FF00).astype(np.uint32)


def source_address_of(can_id: int) -> int:
    """Source address (low byte) of a 29-bit identifier."""
    return can_id & 0xFF


def destination_of(can_id: int) -> int:
    """Destination address of a PDU1 identifier; 255 (global) for PDU2."""
    pf = (can_id >> 16) & 0xFF
    return (can_id >> 8) & 0xFF if pf < 240 else GLOBAL_ADDRESS


def priority_of(can_id: int) -> int:
    """Priority (top 3 bits) of a 29-bit identifier."""
    return (can_id >> 26) & 0x7


def frame_id(*, pgn: int, source_address: int, priority: int = 6, destination: int = 255) -> int:
    """The 29-bit identifier of ``pgn`` sent by ``source_address`` (to ``destination`` in PDU1)."""
    pf = (pgn >> 8) & 0xFF
    base = pgn & 0x3FF00 if pf < 240 else pgn & 0x3FFFF
    ps = destination & 0xFF if pf < 240 else 0
    return ((priority & 7) << 26) | (base << 8) | (ps << 8) | (source_address & 0xFF)


def is_proprietary(pgn: int) -> bool:
    """Proprietary A/A2 (0xEF00, 0x1EF00) and B/B2 (0xFF00–0xFFFF, 0x1FF00–0x1FFFF) groups.

    Their data layout is the manufacturer's, so the J1939 "not available" codes do not apply.
    """
    base = pgn & 0xFFFF
    return base == 0xEF00 or base >= 0xFF00


#: Raw values from which an unsigned J1939 parameter of this many bits means "error" or
#: "not available" (J1939-71 5.1.3): 2-bit states 10b/11b, 4-bit 1110b/1111b, and the
#: 0xFB.. "parameter specific / error / not available" ranges of 1-, 2-, 3- and 4-byte values.
NOT_AVAILABLE_FROM: Final[dict[int, int]] = {
    2: 0b10,
    4: 0b1110,
    8: 0xFB,
    16: 0xFB00,
    24: 0xFB0000,
    32: 0xFB000000,
}


def not_available(raw: U64Array, length_bits: int) -> BoolArray:
    """Mask of raw values that are J1939 error / not-available codes for this bit length."""
    limit = NOT_AVAILABLE_FROM.get(length_bits)
    if limit is None:
        return np.zeros(raw.shape, dtype=np.bool_)
    return np.asarray(raw >= np.uint64(limit), dtype=np.bool_)


@dataclass(frozen=True, kw_only=True)
class Reassembled:
    """A multi-packet message put back together."""

    #: Time of its last TP.DT packet [ns].
    t_ns: int
    bus: int
    #: Identifier of the equivalent single frame (module docstring).
    can_id: int
    pgn: int
    source_address: int
    data: bytes
    #: "bam" or "rts".
    mode: str


@dataclass(kw_only=True)
class _Session:
    mode: str
    priority: int
    size: int
    packets: int
    pgn: int
    destination: int
    last_ns: int
    received: int = 0
    data: bytearray = field(default_factory=bytearray)


@dataclass(kw_only=True)
class TransportStats:
    """What the reassembler saw, for ``inspect`` and warnings."""

    completed: int = 0
    #: Sessions dropped: replaced, timed out, a packet skipped, or the log ended.
    incomplete: int = 0
    aborted: int = 0
    #: TP.DT packets without an open session.
    orphan_packets: int = 0
    #: Completed messages per (PGN, SA).
    by_group: dict[tuple[int, int], int] = field(default_factory=dict)


class TransportReassembler:
    """Passive J1939-21 transport protocol reassembly (rules: module docstring).

    Parameters
    ----------
    timeouts
        Gaps after which an unfinished session is dropped.
    """

    def __init__(self, timeouts: TransportTimeouts = TP_TIMEOUTS) -> None:
        self.timeouts = timeouts
        self.stats = TransportStats()
        self._sessions: dict[tuple[int, int, int], _Session] = {}

    def reset(self) -> None:
        """Forget every session and count."""
        self.stats = TransportStats()
        self._sessions.clear()

    def step(self, t_ns: int, bus: int, can_id: int, data: bytes) -> Reassembled | None:
        """Feed one TP.CM or TP.DT frame; return the message it completes, if any.

        Parameters
        ----------
        t_ns
            Frame time [ns]; frames must come in time order.
        bus
            Bus channel.
        can_id
            29-bit identifier (PGN 0xEC00 or 0xEB00; other frames are ignored).
        data
            Frame payload.
        """
        pgn = pgn_of(can_id)
        sa = source_address_of(can_id)
        da = destination_of(can_id)
        key = (bus, sa, da)
        if pgn == PGN_TP_CM:
            self._control(t_ns, key, priority_of(can_id), data)
            return None
        if pgn != PGN_TP_DT or not data:
            return None
        session = self._sessions.get(key)
        if session is None:
            self.stats.orphan_packets += 1
            return None
        limit_s = self.timeouts.bam_s if session.mode == "bam" else self.timeouts.connection_s
        if t_ns - session.last_ns > limit_s * 1e9:
            del self._sessions[key]
            self.stats.incomplete += 1
            self.stats.orphan_packets += 1
            return None
        sequence = data[0]
        if sequence <= session.received:
            return None  # a retransmitted packet
        if sequence != session.received + 1:
            del self._sessions[key]
            self.stats.incomplete += 1
            return None
        session.received = sequence
        session.last_ns = t_ns
        session.data.extend(data[1:8])
        if session.received < session.packets:
            return None
        del self._sessions[key]
        if len(session.data) < session.size:
            self.stats.incomplete += 1
            return None
        self.stats.completed += 1
        group = (session.pgn, sa)
        self.stats.by_group[group] = self.stats.by_group.get(group, 0) + 1
        carried_id = frame_id(
            pgn=session.pgn,
            source_address=sa,
            priority=session.priority,
            destination=session.destination,
        )
        return Reassembled(
            t_ns=t_ns,
            bus=bus,
            can_id=carried_id,
            pgn=session.pgn,
            source_address=sa,
            data=bytes(session.data[: session.size]),
            mode=session.mode,
        )

    def finish(self) -> None:
        """End of the log: every open session is incomplete."""
        self.stats.incomplete += len(self._sessions)
        self._sessions.clear()

    def _control(self, t_ns: int, key: tuple[int, int, int], priority: int, data: bytes) -> None:
        if not data:
            return
        control = data[0]
        if control in (TP_BAM, TP_RTS) and len(data) >= 8:
            if key in self._sessions:
                self.stats.incomplete += 1
            size = data[1] | (data[2] << 8)
            packets = data[3]
            carried = data[5] | (data[6] << 8) | (data[7] << 16)
            if not (9 <= size <= TP_MAX_BYTES) or packets * 7 < size or packets == 0:
                self._sessions.pop(key, None)
                return
            self._sessions[key] = _Session(
                mode="bam" if control == TP_BAM else "rts",
                priority=priority,
                size=size,
                packets=packets,
                pgn=carried & 0x3FFFF,
                destination=key[2],
                last_ns=t_ns,
            )
        elif control == TP_ABORT:
            if self._sessions.pop(key, None) is not None:
                self.stats.aborted += 1
            # an abort from the receiver names the session by the reverse addresses
            reverse = (key[0], key[2], key[1])
            if self._sessions.pop(reverse, None) is not None:
                self.stats.aborted += 1
