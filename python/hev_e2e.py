"""AUTOSAR E2E Profile 11 for python-can restbus scripts on the rig's bus.

Every frame of dbc/hev.dbc carries Profile 11 (DataIDMode BOTH): byte 0 the
CRC-8 (SAE J1850) over the message's 16-bit `E2EDataId` and bytes 1..7, the
low nibble of byte 1 an alive counter 0..14. A script that injects frames
the ECU must accept protects them with this module; one that reads frames
checks them. Written from the PRS on the crccheck library, independently of
the Rust code (the tests compare the two).

    import can, cantools
    from hev_e2e import Protector

    db = cantools.database.load_file("dbc/hev.dbc")
    e2e = Protector(db)
    bus = can.interface.Bus(interface="socketcan", channel="vcan0")
    m = db.get_message_by_name("DRIVER_Command")
    data = m.encode({"ThrottlePedal": 30, "ModeRequest": "SYNERGY", "KeyOn": "ON", ...})
    bus.send(e2e.protect(can.Message(arbitration_id=m.frame_id, data=data, is_extended_id=False)))
"""
from crccheck.crc import Crc8SaeJ1850

__all__ = ["crc", "protect", "Protector"]


def crc(data_id: int, payload: bytes) -> int:
    """Crc_CalculateCRC8 (SAE J1850, IsFirstCall = FALSE) chained over the
    data ID's low byte, high byte and bytes 1..7, then XOR 0xFF."""

    def crc8(data, start_value):
        return Crc8SaeJ1850.calc(data, initvalue=start_value ^ 0xFF)

    c = crc8(bytes([data_id & 0xFF]), 0xFF)
    c = crc8(bytes([data_id >> 8]), c)
    c = crc8(payload[1:], c)
    return c ^ 0xFF


def protect(data_id: int, counter: int, payload: bytes) -> bytes:
    """The payload with `counter` (mod 15) in byte 1's low nibble and the CRC in byte 0."""
    if len(payload) != 8:
        raise ValueError(f"Profile 11 protects 8-byte frames, not {len(payload)} bytes")
    b = bytearray(payload)
    b[1] = (b[1] & 0xF0) | (counter % 15)
    b[0] = crc(data_id, bytes(b))
    return bytes(b)


class Protector:
    """Protects and checks python-can Messages with the data IDs of a
    cantools database, one alive counter per message, as a sender would."""

    def __init__(self, db):
        self._db = db
        self._counters = {}

    def data_id(self, frame_id: int) -> int:
        """The message's E2EDataId; KeyError naming the ID if it has none."""
        try:
            m = self._db.get_message_by_frame_id(frame_id)
        except KeyError:
            raise KeyError(f"0x{frame_id:03X} is not a message of the DBC") from None
        attr = m.dbc.attributes.get("E2EDataId") if m.dbc else None
        if attr is None:
            raise KeyError(f"{m.name} (0x{frame_id:03X}) has no E2EDataId")
        return attr.value

    def protect(self, msg):
        """The message with the next counter of its ID and its CRC (a new Message)."""
        import can

        c = self._counters.get(msg.arbitration_id, 0)
        self._counters[msg.arbitration_id] = (c + 1) % 15
        data = protect(self.data_id(msg.arbitration_id), c, bytes(msg.data))
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id, data=data,
                           timestamp=msg.timestamp, channel=msg.channel)

    def crc_ok(self, msg) -> bool:
        """Whether the message's CRC matches its data ID and bytes."""
        return len(msg.data) == 8 and msg.data[0] == crc(self.data_id(msg.arbitration_id), bytes(msg.data))
