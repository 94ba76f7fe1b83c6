"""AUTOSAR E2E Profile 11 (DataIDMode BOTH), written from the PRS on an
independent CRC library, for the Python peers."""
from crccheck.crc import Crc8SaeJ1850


def crc(data_id: int, payload: bytes) -> int:
    """Crc_CalculateCRC8 (SAE J1850, IsFirstCall = FALSE) chained over the
    data ID's low byte, high byte and bytes 1..7, then XOR 0xFF."""

    def crc_calculate_crc8(data, start_value):
        return Crc8SaeJ1850.calc(data, initvalue=start_value ^ 0xFF)

    c = crc_calculate_crc8(bytes([data_id & 0xFF]), 0xFF)
    c = crc_calculate_crc8(bytes([data_id >> 8]), c)
    c = crc_calculate_crc8(payload[1:], c)
    return c ^ 0xFF


def protect(data_id: int, counter: int, payload: bytes) -> bytes:
    b = bytearray(payload)
    b[1] = (b[1] & 0xF0) | (counter % 15)
    b[0] = crc(data_id, bytes(b))
    return bytes(b)
