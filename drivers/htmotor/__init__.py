"""HT-S-6025 brushless motor on CAN: protocol table, codec, DBC files, driver."""
